"""Robots from URDF (erm_planner/robots/urdf.py, docs/robots.md).

* The pinned URDF-to-CasADi library: adam-robotics, its version the one requirements.txt pins.
* The URDF twins of the block, the cart and the hopper (config/robots/) against the
  hand-derived models at random states: M, C, g, phi, J_N, J_T, energy, keypoints, B,
  bounds to 1e-9 (measured: <= 3e-14).
* Their plans against the built-in robots' plans: the block's reference and ERM plans
  (19 and 83 IPOPT iterations: equal to 1e-9, measured bit-identical) and the cart's ERM
  plan warm-started from one reference (slow). A cart or hopper *reference* from the
  linear guess takes 600-2000 iterations on a nonconvex NLP; model functions that differ
  by 1e-15 (adam's expression graph is not the hand-derived one) change the iterates and
  the two solves end at different local optima (measured: cart 41 knots, costs 125461 vs
  41693), so that comparison says nothing about the models. Instead the built-in hopper
  reference plan is checked to satisfy the twin's dynamics to the plan's own residual.
* The leg, which exists only as a URDF: its description, its geometry from the URDF, and
  its plan through ``erm-plan plan`` (the residuals recomputed from the returned trajectory).
* Names: get_robot(path), PlanRequest(model=path), one name one robot, ProblemShape.
* Bad descriptions: ValueError naming the item.
"""

from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import erm_planner.robots as robots
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import InvalidRequestError, resolve_request
from erm_planner.robots import get_robot, robot_names
from erm_planner.scenario import config_dir, load_scenario

ROOT = Path(__file__).resolve().parents[2]
ROBOT_DIR = config_dir() / "robots"
TWINS = {"block": "block.yaml", "cart": "cart.yaml", "hopper": "hopper.yaml"}
LEG = ROBOT_DIR / "leg.yaml"
ARRAYS = ("q", "v", "u", "lambda_normal", "lambda_tangent_pos", "lambda_tangent_neg")


# robots a test registers (descriptions loaded by it or by the nodes it runs in this
# process) are gone after it: conftest.robot_registry_restored
pytestmark = pytest.mark.usefixtures("robot_registry_restored")


@pytest.mark.heavy
def test_adam_robotics_is_the_pinned_version():
    from adam.casadi import KinDynComputations  # noqa: F401  (the API the loader uses)
    pins = re.findall(r"^adam-robotics(?:\[[^\]]*\])?==(\S+)", (ROOT / "requirements.txt")
                      .read_text(), flags=re.M)
    assert pins == [importlib.metadata.version("adam-robotics")] == ["0.5.0"]


def _random_states(model, rng, count=25):
    lo = np.where(np.isfinite(model.q_lower), model.q_lower, -3.0)
    hi = np.where(np.isfinite(model.q_upper), model.q_upper, 3.0)
    return rng.uniform(lo, hi, (count, model.nq)), rng.uniform(-4, 4, (count, model.nq))


@pytest.mark.parametrize("name", sorted(TWINS))
@pytest.mark.heavy
def test_urdf_twin_equals_the_hand_derived_model(name):
    twin = get_robot(str(ROBOT_DIR / TWINS[name])).model()
    hand = get_robot(name).model()
    assert twin.name == f"{name}_urdf"
    assert (twin.coordinate_names, twin.control_names, twin.contact_names) == \
        (hand.coordinate_names, hand.control_names, hand.contact_names)
    np.testing.assert_array_equal(twin.B, hand.B)
    np.testing.assert_array_equal(twin.q_lower, hand.q_lower)
    np.testing.assert_array_equal(twin.q_upper, hand.q_upper)
    assert twin.total_mass == pytest.approx(hand.total_mass, abs=1e-12)
    rng = np.random.default_rng(14)
    zero = np.zeros(hand.nq)
    for q, v in zip(*_random_states(hand, rng)):
        pairs = {
            "M": (twin.mass_matrix(q), hand.mass_matrix(q)),
            "C": (twin.bias_forces(q, v), hand.bias_forces(q, v)),
            "g": (twin.bias_forces(q, zero), hand.bias_forces(q, zero)),
            "phi": (twin.phi(q, 0.1), hand.phi(q, 0.1)),
            "J_N": (twin.normal_jacobian(q), hand.normal_jacobian(q)),
            "J_T": (twin.tangent_jacobian(q), hand.tangent_jacobian(q)),
            "keypoints": (twin.keypoints(q), hand.keypoints(q)),
            "energy": (np.hstack([float(e) for e in twin.energy(q, v)]),
                       np.hstack([float(e) for e in hand.energy(q, v)])),
        }
        for what, (a, b) in pairs.items():
            np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float),
                                       rtol=0, atol=1e-9, err_msg=f"{name}: {what}")


@pytest.mark.heavy
def test_twin_scenarios_are_the_built_in_ones():
    for name, file in TWINS.items():
        twin = get_robot(str(ROBOT_DIR / file))
        mine, theirs = load_scenario(twin.name), load_scenario(name)
        assert mine.model == twin.name and Path(mine.source) == Path(theirs.source)
        for key in ("duration", "knots", "initial_state", "goal_state", "state_weights",
                    "control_weights", "control_limits", "terrain", "reference", "erm"):
            assert getattr(mine, key) == getattr(theirs, key), (name, key)


def _assert_plans_equal(a, b, atol):
    assert a.success and b.success, (a.summary(), b.summary())
    for name in ARRAYS:
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=atol,
                                   err_msg=name)
    assert b.cost == pytest.approx(a.cost, rel=1e-9)


@pytest.mark.heavy
def test_block_twin_plans_equal_the_block_plans():
    """Reference and ERM (19 / 83 iterations): equal to 1e-9 (measured: identical)."""
    planner = Planner()
    twin = str(ROBOT_DIR / "block.yaml")
    for fields in ({"method": "reference"}, {"method": "erm", "friction_sigma": 0.316}):
        built_in = planner.plan(PlanRequest(model="block", **fields))
        from_urdf = planner.plan(PlanRequest(model=twin, **fields))
        assert from_urdf.request.model == "block_urdf"
        assert from_urdf.iterations == built_in.iterations
        _assert_plans_equal(built_in, from_urdf, 1e-9)
    # two robots, two solvers: the twin never reuses the block's NLP
    models = {key[0].model for key in planner.solvers._solvers}
    assert {"block", get_robot("block_urdf").model().identity} <= models


@pytest.mark.slow
def test_cart_twin_erm_plan_equals_the_cart_erm_plan():
    """The cart's ERM (sigma_phi 1 mm, 41 knots) from one reference plan: equal to 1e-7
    (IPOPT tol 1e-8 on states of up to 22 m and forces of up to 4e3 N; measured 1e-12).
    About 15 s."""
    planner = Planner()
    reference = planner.plan(PlanRequest(model="cart", method="reference", knots=41))
    fields = {"method": "erm", "height_sigma": 0.001, "knots": 41}
    built_in = planner.plan(PlanRequest(model="cart", **fields), warm_start=reference)
    from_urdf = planner.plan(PlanRequest(model=str(ROBOT_DIR / "cart.yaml"), **fields),
                             warm_start=reference)
    _assert_plans_equal(built_in, from_urdf, 1e-7)


def _dynamics_residual(model, result) -> float:
    """max |M(q+)(v+ - v) + h (C(q+, v+) - B u) - c J^T lambda| over the knots, c = 1 for
    impulses (the hopper), recomputed from the returned trajectory."""
    h = float(result.time[1] - result.time[0])
    c = 1.0 if result.request.force_units == "impulse" else h
    worst = 0.0
    for k in range(len(result.u)):
        q1, v0, v1 = result.q[k + 1], result.v[k], result.v[k + 1]
        generalized = model.contact_generalized_force(
            q1, result.lambda_normal[k], result.lambda_tangent_pos[k],
            result.lambda_tangent_neg[k])
        r = (np.asarray(model.mass_matrix(q1)) @ (v1 - v0)
             + h * (np.asarray(model.bias_forces(q1, v1)).ravel() - model.B @ result.u[k])
             - c * np.asarray(generalized).ravel())
        worst = max(worst, float(np.max(np.abs(r))))
    return worst


@pytest.mark.heavy
def test_builtin_hopper_reference_satisfies_the_twins_dynamics(planner):
    result = planner.plan(PlanRequest(model="hopper", method="reference", knots=31))
    assert result.success
    hand = get_robot("hopper").model()
    twin = get_robot(str(ROBOT_DIR / "hopper.yaml")).model()
    own = _dynamics_residual(hand, result)
    assert own < 1e-6
    assert abs(_dynamics_residual(twin, result) - own) < 1e-9


# ------------------------------------------------------------------ the leg (URDF only)
@pytest.mark.heavy
def test_leg_description_and_geometry_from_its_urdf():
    leg = get_robot(str(LEG))
    model = leg.model()
    assert leg.name == "leg" and "leg" in robot_names()
    assert model.coordinate_names == ("slider_z", "hip_pitch", "knee_pitch")
    assert model.control_names == ("tau_hip", "tau_knee")
    np.testing.assert_array_equal(model.B, [[0, 0], [1, 0], [0, 1]])
    np.testing.assert_array_equal(model.q_lower, [-np.inf, -1.5, -2.5])
    np.testing.assert_array_equal(model.q_upper, [np.inf, 1.5, 0.0])
    assert load_scenario("leg").control_limits == [60.0, 60.0]   # the URDF's efforts
    assert model.total_mass == pytest.approx(3.0)
    # the foot by hand: hip at (0, z), links of 0.5 m at absolute angles a1, a1 + a2
    rng = np.random.default_rng(3)
    for q in rng.uniform([0.3, -1.5, -2.5], [1.2, 1.5, 0.0], (20, 3)):
        z, a1, a2 = q
        knee = np.array([0.5 * np.sin(a1), z - 0.5 * np.cos(a1)])
        foot = knee + 0.5 * np.array([np.sin(a1 + a2), -np.cos(a1 + a2)])
        np.testing.assert_allclose(np.asarray(model.contact_positions(q)).ravel(), foot,
                                   atol=1e-12)
        np.testing.assert_allclose(np.asarray(model.keypoints(q)).T,
                                   [[0.0, z], knee, foot], atol=1e-12)
        # potential energy: the hip (2 kg) and two link centres (0.5 kg each)
        potential = 9.81 * (2.0 * z + 0.5 * (z + knee[1]) / 2 + 0.5 * (knee[1] + foot[1]) / 2)
        assert float(model.energy(q, np.zeros(3))[1]) == pytest.approx(potential, abs=1e-9)
    # the scenario's boundary states put the foot on the ground at x = -0.15 and +0.15
    scenario = load_scenario("leg")
    for state, x in ((scenario.initial_state, -0.15), (scenario.goal_state, 0.15)):
        np.testing.assert_allclose(np.asarray(model.contact_positions(state[:3])).ravel(),
                                   [x, 0.0], atol=1e-12)


@pytest.mark.heavy
def test_leg_plans_through_the_command_line(tmp_path):
    """`erm-plan plan --model config/robots/leg.yaml`: the step, its residuals recomputed
    here; then `erm-plan replay` of it. About 4 s."""
    out = tmp_path / "leg.json"
    done = subprocess.run([sys.executable, "-m", "erm_planner.cli", "plan", "--model",
                           str(LEG), "--output", str(out)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    from erm_planner.result import PlanResult
    result = PlanResult.from_json(out)
    assert result.success and result.request.model == "leg"
    assert result.request.robot_description == str(LEG.resolve())
    model = get_robot(result.request.robot_description).model()
    assert _dynamics_residual(model, result) < 1e-6
    phi = np.array([float(model.phi(q)[0]) for q in result.q[1:]])
    lam = np.asarray(result.lambda_normal)[:, 0]
    assert phi.min() > -1e-6 and lam.min() > -1e-6
    assert float(np.max(np.abs(phi * lam))) < 1e-5          # complementarity phi lambda_N
    assert 0.01 < phi.max() < 0.2                            # the foot lifts: a step
    np.testing.assert_allclose(result.q[-1], load_scenario("leg").goal_state[:3], atol=1e-6)
    data = json.loads(out.read_text())
    assert data["request"]["model"] == "leg"
    # `erm-plan replay` of the plan in 2 spawned processes, which load the description
    replays = tmp_path / "replays"
    done = subprocess.run([sys.executable, "-m", "erm_planner.cli", "replay", "--plan",
                           str(out), "--frictions", "0.8,1.0", "--workers", "2",
                           "--output", str(replays)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 LCP failures (ok)" in done.stdout and "over 2 terrains" in done.stdout


@pytest.mark.heavy
def test_cli_refuses_a_bad_description_with_exit_status_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nurdf: missing.urdf\nbase: {type: fixed}\n"
                   "contacts: [{link: a}]\nscenario: {}\n")
    done = subprocess.run([sys.executable, "-m", "erm_planner.cli", "plan", "--model",
                           str(bad), "--output", str(tmp_path / "x.json")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "missing.urdf" in done.stdout + done.stderr
    assert not (tmp_path / "x.json").exists()


# ------------------------------------------------------------------ names
@pytest.mark.heavy
def test_get_robot_by_path_registers_once_and_names_are_unique(tmp_path):
    first = get_robot(str(LEG))
    assert get_robot("leg") is first and get_robot(str(LEG)) is first
    relative = Path("config/robots/leg.yaml")
    if (Path.cwd() / relative).exists():
        assert get_robot(str(relative)) is first
    # another description that calls its robot "leg": refused, naming both
    copy = tmp_path / "leg.yaml"
    copy.write_text(LEG.read_text().replace("urdf: leg.urdf", f"urdf: {ROBOT_DIR}/leg.urdf"))
    with pytest.raises(ValueError, match=r"name 'leg' is already registered from"):
        get_robot(str(copy))
    with pytest.raises(ValueError, match=r"'block' is already registered as a built-in"):
        get_robot(str(_write(tmp_path, "block", LEG_URDF)))


def test_plan_request_with_a_path_resolves_to_the_robots_name():
    resolved = resolve_request(PlanRequest(model=str(LEG)))
    assert resolved.model == "leg" and resolved.robot_description == str(LEG.resolve())
    assert resolved.control_limits == [60.0, 60.0] and resolved.knots == 16
    assert resolve_request(PlanRequest(model="block")).robot_description == ""
    with pytest.raises(InvalidRequestError) as err:
        resolve_request(PlanRequest(model="/nonexistent/robot.yaml"))
    assert err.value.code == "invalid_request" and err.value.field == "model"
    assert "no such file" in str(err.value)


@pytest.mark.heavy
def test_two_descriptions_of_one_robot_name_never_share_a_solver(tmp_path):
    """In one process a name is one robot; across processes (the node's worker, a study
    worker) the solver cache keys on the model's identity, a hash of the description
    and its URDF, so two different robots called 'leg' get two NLPs."""
    one = get_robot(str(LEG)).model()
    robots.ROBOTS.pop("leg")
    robots._BY_PATH.clear()
    heavier = tmp_path / "leg.urdf"
    heavier.write_text((ROBOT_DIR / "leg.urdf").read_text().replace(
        '<mass value="2.0"/>', '<mass value="3.0"/>'))
    description = tmp_path / "leg.yaml"
    description.write_text(LEG.read_text())
    other = get_robot(str(description)).model()
    assert one.name == other.name == "leg"
    assert one.shape_key != other.shape_key and get_robot("block").model().shape_key == "block"


# ------------------------------------------------------------------ bad descriptions
LEG_URDF = (ROBOT_DIR / "leg.urdf").read_text()


def _write(tmp_path, name, urdf_text, **changes):
    description = yaml.safe_load(LEG.read_text())
    description.update({"name": name, "urdf": f"{name}.urdf"}, **changes)
    (tmp_path / f"{name}.urdf").write_text(urdf_text)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(description))
    return path


@pytest.mark.parametrize("case, urdf_edit, changes, words", [
    ("base-link", None, {"base": {"type": "planar", "link": "pelvis", "coordinates": ["z"]}},
     ["base", "'pelvis'", "not a link"]),
    ("contact-link", None, {"contacts": [{"name": "toe", "link": "toe_link",
                                          "point": [0, 0, 0]}]},
     ["contacts[0] (toe)", "'toe_link'", "not a link"]),
    ("revolute-axis", ('<axis xyz="0 -1 0"/>', '<axis xyz="1 0 0"/>'), {},
     ["joint 'hip_pitch'", "not in the x-z plane", "along +-y"]),
    ("joint-rpy", ('<origin xyz="0 0 -0.5" rpy="0 0 0"/>', '<origin xyz="0 0 -0.5" '
                   'rpy="0.3 0 0"/>'), {},
     ["joint 'knee_pitch'", "not in the x-z plane"]),
    ("floating", ('type="revolute">\n    <parent link="hip"/>',
                  'type="floating">\n    <parent link="hip"/>'), {},
     ["joint 'hip_pitch'", "'floating'", "base: {type: planar"]),
    ("malformed", ("</robot>", "</robo>"), {}, ["urdf", "not well-formed XML"]),
    ("actuated", None, {"actuated": [{"joint": "ankle_pitch"}]},
     ["actuated[0]", "'ankle_pitch'"]),
    ("fixed-actuated", None, {"actuated": [{"joint": "foot_fixed"}]},
     ["actuated[0]", "'foot_fixed' is fixed"]),
    ("unknown-key", None, {"contact": []}, ["unknown keys ['contact']"]),
    ("keypoint", None, {"display": {"keypoints": ["hip", "ankle"]}},
     ["display: keypoints", "'ankle'"]),
])
def test_bad_descriptions_name_the_item(tmp_path, case, urdf_edit, changes, words):
    text = LEG_URDF if urdf_edit is None else LEG_URDF.replace(*urdf_edit, 1)
    assert urdf_edit is None or text != LEG_URDF
    path = _write(tmp_path, f"bad-{case}", text, **changes)
    with pytest.raises(ValueError) as err:
        get_robot(str(path))
    for word in words:
        assert word in str(err.value), (case, str(err.value))
    assert f"bad-{case}" not in robot_names()


def test_missing_files_name_the_file(tmp_path):
    with pytest.raises(ValueError, match=r"nowhere\.yaml'.*no such file"):
        get_robot(str(tmp_path / "nowhere.yaml"))
    path = _write(tmp_path, "lost", LEG_URDF, urdf="lost/leg.urdf")
    with pytest.raises(ValueError, match=r"urdf: no file '.*lost/leg\.urdf'"):
        get_robot(str(path))
    unreadable = _write(tmp_path, "binary", LEG_URDF)
    (tmp_path / "binary.urdf").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match=r"urdf: .*binary\.urdf"):
        get_robot(str(unreadable))


@pytest.mark.heavy
def test_leg_study_in_worker_processes(tmp_path):
    """`erm-plan study --model leg.yaml` on a pool of 2 spawned processes, which load the
    description from its path (nothing is registered there). About 5 s."""
    out = tmp_path / "study"
    done = subprocess.run([sys.executable, "-m", "erm_planner.cli", "study", "--model",
                           str(LEG), "--workers", "2", "--no-worst-case", "--no-figures",
                           "--output", str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "local pool (2 processes" in done.stdout
    table = json.loads((out / "table.json").read_text())
    rows = table["table"]
    assert [r["label"] for r in rows] == ["reference", "erm sigma=0.001", "erm sigma=0.01"]
    assert all(r["plan_status"] == "success" for r in rows)


FUNCTIONS = ("mass_matrix", "bias_forces", "contact_positions", "normal_jacobian",
             "tangent_jacobian", "energy", "keypoints")


@pytest.mark.parametrize("name", sorted(TWINS))
def test_a_twin_and_its_hand_derived_model_have_one_interface(name):
    """Both ways to a model end in base.model_from_expressions: the same Functions by
    name, inputs and outputs."""
    twin = get_robot(str(ROBOT_DIR / TWINS[name])).model()
    hand = get_robot(name).model()
    for field in FUNCTIONS:
        a, b = getattr(twin, field), getattr(hand, field)
        assert a.name().removeprefix(twin.name) == b.name().removeprefix(hand.name), field
        assert (a.name_in(), a.name_out()) == (b.name_in(), b.name_out()), field
    assert twin.identity.startswith(f"{twin.name}@") and hand.identity == ""


def test_model_from_expressions_derives_the_contact_jacobians_and_copies_its_arrays():
    import casadi as ca

    from erm_planner.robots.base import model_from_expressions

    q, v = ca.SX.sym("q", 2), ca.SX.sym("v", 2)
    M = ca.diag(ca.vertcat(2.0, 2.0 + ca.sin(q[0]) ** 2))
    P = ca.horzcat(ca.vertcat(q[0] + 0.3 * ca.cos(q[1]), q[1] - 0.3 * ca.sin(q[0])),
                   ca.vertcat(q[0] * q[1], q[1]))
    B = np.array([[1.0], [0.0]])
    lower = np.array([-1.0, -np.inf])
    model = model_from_expressions(
        "toy", q, v, M=M, C=ca.SX.zeros(2), P=P, K=P[:, :1], T=0.5 * v.T @ M @ v,
        V=2.0 * 9.81 * q[1], coordinate_names=["x", "z"], control_names=["f"],
        contact_names=["a", "b"], B=B, q_lower=lower, total_mass=2.0)
    B[0, 0], lower[0] = 5.0, 7.0                 # the model keeps its own copies
    np.testing.assert_array_equal(model.B, [[1.0], [0.0]])
    np.testing.assert_array_equal(model.q_lower, [-1.0, -np.inf])
    assert np.all(model.q_upper == np.inf) and model.coordinate_names == ("x", "z")
    assert model.mass_matrix.name() == "toy_M" and model.energy.name_out() == [
        "kinetic", "potential"]
    rng = np.random.default_rng(5)
    step = 1e-6
    for q0 in rng.uniform(-2.0, 2.0, (5, 2)):
        points = np.asarray(model.contact_positions(q0))
        assert np.allclose(np.asarray(model.phi(q0, 0.1)).ravel(), points[1] - 0.1)
        for row, jacobian in ((1, model.normal_jacobian), (0, model.tangent_jacobian)):
            numeric = np.column_stack([
                (np.asarray(model.contact_positions(q0 + step * e))[row]
                 - np.asarray(model.contact_positions(q0 - step * e))[row]) / (2 * step)
                for e in np.eye(2)])
            np.testing.assert_allclose(np.asarray(jacobian(q0)), numeric, atol=1e-8)
        v0 = rng.uniform(-1.0, 1.0, 2)
        kinetic, potential = model.energy(q0, v0)
        assert float(kinetic) == pytest.approx(0.5 * v0 @ np.asarray(model.mass_matrix(q0))
                                               @ v0, rel=1e-12)
        assert float(potential) == pytest.approx(2.0 * 9.81 * q0[1], rel=1e-12)
