"""The robot registry (erm_planner.robots): one spec per robot, its dimensions, its display.

The display keypoints are checked against an independent numpy forward kinematics
of each robot (written out here from the paper's geometry), and against the model's
own contact positions, at random configurations.
"""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from erm_planner.request import PlanRequest
from erm_planner.robots import ROBOTS, RobotSpec, get_robot, robot_names
from erm_planner.scenario import load_scenario

PACKAGE = Path(__file__).resolve().parents[2] / "erm_planner"


def _direction(angle):
    return np.array([math.sin(angle), -math.cos(angle)])


def fk_block(q, p):
    return [np.array([q[0], q[1]])], [np.array([q[0], q[1] - p["side"] / 2])]


def fk_cart(q, p):
    l = p["link_length"]
    pivot = np.array([q[0], p["pivot_height"]])
    elbow = pivot + l * _direction(q[1])
    tip = elbow + l * _direction(q[1] + q[2])
    return [pivot, elbow, tip], [tip]


def fk_hopper(q, p):
    l, half = p["link_length"], p["foot_length"] / 2
    base = np.array([q[0], q[1]])
    knee = base + l * _direction(q[2])
    ankle = knee + l * _direction(q[2] + q[3])
    foot = q[2] + q[3] + q[4]
    toe, heel = ankle + half * _direction(foot), ankle - half * _direction(foot)
    return [base, knee, ankle, toe, heel, ankle], [toe, heel]


FK = {"block": fk_block, "cart": fk_cart, "hopper": fk_hopper}
OTHER_PARAMETERS = {"block": {"side": 0.7}, "cart": {"link_length": 0.8, "pivot_height": 1.2},
                    "hopper": {"link_length": 0.9, "foot_length": 0.4}}


def random_configurations(model, rng, count=25):
    lo = np.where(np.isfinite(model.q_lower), model.q_lower, -3.0)
    hi = np.where(np.isfinite(model.q_upper), model.q_upper, 3.0)
    return rng.uniform(lo, hi, size=(count, model.nq))


def test_registry_holds_the_papers_robots():
    assert robot_names() == ("block", "cart", "hopper")
    for name in robot_names():
        spec = get_robot(name)
        assert isinstance(spec, RobotSpec) and spec.name == name and ROBOTS[name] is spec


def test_unknown_robot_names_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown model 'walker'.*\['block', 'cart', 'hopper'\]"):
        get_robot("walker")
    with pytest.raises(ValueError, match="unknown model"):
        get_robot(None)


@pytest.mark.parametrize("name", robot_names())
def test_dimensions_are_the_models(name):
    spec = get_robot(name)
    model = spec.build()
    assert spec.dimensions == (model.nq, model.nu, model.nc)
    assert model.name == name
    assert model.B.shape == (model.nq, model.nu)
    assert np.asarray(model.contact_positions(np.zeros(model.nq))).shape == (2, model.nc)
    scenario = load_scenario(name)                     # config/<name>.yaml, by the spec
    assert Path(scenario.source).name == spec.scenario and scenario.model == name
    assert len(scenario.initial_state) == len(scenario.goal_state) == 2 * model.nq
    assert len(scenario.control_weights) == model.nu


@pytest.mark.parametrize("name", robot_names())
@pytest.mark.parametrize("other", [False, True], ids=["default", "other-parameters"])
def test_display_keypoints_are_the_models_kinematics(name, other):
    spec = get_robot(name)
    parameters = OTHER_PARAMETERS[name] if other else None
    model = spec.model(parameters)
    p = model.parameters
    if other:
        assert all(p[k] == v for k, v in OTHER_PARAMETERS[name].items())
    rng = np.random.default_rng(7)
    for q in random_configurations(model, rng):
        keypoints = spec.keypoints(q, parameters)
        expected, contacts = FK[name](q, p)
        assert keypoints.shape == (2, len(expected))
        np.testing.assert_allclose(keypoints.T, np.array(expected), atol=1e-12)
        # the contacts drawn are the contacts the planner and the simulator use
        np.testing.assert_allclose(np.asarray(model.contact_positions(q)).T, np.array(contacts),
                                   atol=1e-12)
        for c in np.asarray(model.contact_positions(q)).T if len(expected) > 1 else []:
            # a linked robot's contacts are link endpoints: points of its drawing
            assert np.min(np.linalg.norm(keypoints.T - c, axis=1)) < 1e-12


@pytest.mark.parametrize("name", robot_names())
def test_study_defaults_and_display_hints(name):
    spec = get_robot(name)
    fields = {f.name for f in dataclasses.fields(PlanRequest)}
    assert spec.study.sigma_field in fields
    assert set(spec.study.erm_scenario_fields) <= fields
    assert spec.study.frictions is not None or spec.study.height_offsets is not None
    if spec.study.clearance is not None:
        assert spec.study.clearance.file.endswith(".png")
        for index, _ in spec.study.clearance.coordinate_panels:
            assert 0 <= index < spec.dimensions[0]
    assert spec.display.shape in ("cube", "sphere")
    scale = spec.display.scale(spec.model().parameters)
    assert len(scale) == 3 and all(s > 0 for s in scale)


def test_the_paper_study_defaults():
    block, cart, hopper = (get_robot(n).study for n in ("block", "cart", "hopper"))
    assert block.sigma_field == "friction_sigma" and block.clearance is None
    assert list(block.frictions) == np.linspace(0.3, 0.7, 10).tolist()
    assert cart.sigma_field == hopper.sigma_field == "height_sigma"
    assert cart.clearance.file == "fig4_terrain_distance.png"
    assert hopper.clearance.file == "fig5_foot_height.png"
    assert hopper.erm_scenario_fields == ("friction_sigma",)


def _imports(path: Path) -> set[str]:
    """Absolute names of the erm_planner modules that ``path`` imports."""
    module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    package = module.rsplit(".", 1)[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
                names |= {target} | {f"{target}.{a.name}" for a in node.names}
            else:
                names.add(node.module)
    return names


def test_simulation_is_a_leaf():
    """Nothing in erm_planner/simulation imports the study or the ROS nodes."""
    for path in sorted((PACKAGE / "simulation").glob("*.py")):
        bad = {n for n in _imports(path)
               if n.startswith(("erm_planner.study", "erm_planner.ros"))}
        assert not bad, (path.name, bad)


@pytest.mark.heavy
def test_no_model_name_branches_outside_the_robots():
    """Robot names appear as string literals only in the robot modules."""
    names = set(robot_names())
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.parent.name == "robots":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Compare):
                for side in [node.left, *node.comparators]:
                    elts = side.elts if isinstance(side, (ast.Tuple, ast.List, ast.Set)) \
                        else [side]
                    for e in elts:
                        assert not (isinstance(e, ast.Constant) and e.value in names), \
                            (str(path.relative_to(PACKAGE)), node.lineno)


def test_frame_builder_draws_the_keypoints():
    pytest.importorskip("visualization_msgs")
    from visualization_msgs.msg import Marker

    from erm_planner.ros.visualization import FrameBuilder

    for name in robot_names():
        spec = get_robot(name)
        model = spec.model()
        q = random_configurations(model, np.random.default_rng(3), 1)[0]
        builder = FrameBuilder(name, model.parameters, (-1.0, 3.0), 2.0)
        markers = builder.lane("plan", None, q, np.asarray(model.contact_positions(q)).T,
                               [True] * model.nc, height=0.0, friction=0.5, label=name)
        robot = [m for m in markers if m.ns == "plan/robot"]
        keypoints = spec.keypoints(q).T
        base = robot[0]
        assert base.type == {"cube": Marker.CUBE, "sphere": Marker.SPHERE}[spec.display.shape]
        assert (base.pose.position.x, base.pose.position.z) == tuple(keypoints[0])
        assert (base.scale.x, base.scale.y, base.scale.z) == spec.display.scale(model.parameters)
        if len(keypoints) >= 2:
            assert [(p.x, p.z) for p in robot[1].points] == [tuple(k) for k in keypoints]
        else:
            assert len(robot) == 1
