"""URDFs as vendors publish them (erm_planner/robots/urdf.py, docs/robots.md).

* test/data/published_style_leg.urdf is config/robots/leg.urdf written the way published
  URDFs are (joints and inertials without <origin>, meshes behind package:// URIs that do
  not exist here, a continuous hip about +y, an abduction joint about x locked at 0,
  transmissions and simulator tags): its model equals the leg's with the hip angle's sign
  changed, exactly.
* A joint locked at an angle equals the unlocked model held at that angle (the mass
  matrix block and bias rows of the other coordinates, contacts, Jacobians), also at
  -pi/2, where the folded origin's rpy has its gimbal singularity.
* A joint origin that flips y (rpy pi 0 pi, a rotation about y by pi) keeps the plane.
* The published Solo 12 and Bolt (config/robots/, vendored from example-robot-data):
  their feet where hand-written forward kinematics of the URDF's numbers put them, their
  mass and weight from the URDF's <mass> elements, their default drawing every link.
* Errors name the joint, its child link and the fix.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from erm_planner.robots import get_robot
from erm_planner.robots.urdf import DescriptionError, load_description
from erm_planner.scenario import config_dir

pytestmark = pytest.mark.usefixtures("robot_registry_restored")

DATA = Path(__file__).resolve().parents[1] / "data"
ROBOT_DIR = config_dir() / "robots"
LEG = ROBOT_DIR / "leg.yaml"


def _assert_close(a, b, what, atol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    np.testing.assert_allclose(a.reshape(b.shape) if a.size == b.size else a, b, rtol=0,
                               atol=atol, err_msg=what)


def _states(rng, nq, count=12):
    return rng.uniform(-1.4, 1.4, (count, nq)), rng.uniform(-3.0, 3.0, (count, nq))


@pytest.mark.heavy
def test_a_published_style_urdf_equals_the_leg():
    twin = get_robot(str(DATA / "published_style_leg.yaml")).model()
    leg = get_robot(str(LEG)).model()
    assert twin.coordinate_names == ("slider_z", "hip_pitch", "knee_pitch")
    assert twin.control_names == ("tau_hip", "tau_knee")
    np.testing.assert_array_equal(twin.q_lower, leg.q_lower)
    np.testing.assert_array_equal(twin.q_upper, leg.q_upper)
    assert twin.total_mass == leg.total_mass == 3.0
    S = np.diag([1.0, -1.0, 1.0])          # the hip about +y: its angle has the other sign
    for q, v in zip(*_states(np.random.default_rng(3), 3)):
        _assert_close(twin.mass_matrix(q), S @ np.asarray(leg.mass_matrix(S @ q)) @ S, "M")
        _assert_close(twin.bias_forces(q, v), S @ np.asarray(leg.bias_forces(S @ q, S @ v)),
                      "C")
        _assert_close(twin.phi(q), leg.phi(S @ q), "phi")
        _assert_close(twin.normal_jacobian(q), np.asarray(leg.normal_jacobian(S @ q)) @ S,
                      "J_N")
        _assert_close(twin.tangent_jacobian(q), np.asarray(leg.tangent_jacobian(S @ q)) @ S,
                      "J_T")


@pytest.mark.heavy
def test_the_published_style_leg_plans_the_legs_step():
    """The leg's step from the published-style URDF: the same optimum (IPOPT takes
    another path to it: the functions differ in their last bits; measured: costs equal to
    4e-10 relative, q to 3e-10), the hip angle and torque of the other sign."""
    from erm_planner.planner import Planner, PlanRequest

    planner = Planner()
    leg = planner.plan(PlanRequest(model=str(LEG)))
    twin = planner.plan(PlanRequest(model=str(DATA / "published_style_leg.yaml")))
    assert leg.success and twin.success
    assert twin.cost == pytest.approx(leg.cost, rel=1e-7)
    S = np.diag([1.0, -1.0, 1.0])
    _assert_close(twin.q, leg.q @ S, "q", 1e-6)
    _assert_close(twin.u, leg.u * np.array([-1.0, 1.0]), "u", 1e-4)


def _description(tmp_path: Path, name: str, urdf: Path, **changes) -> Path:
    """The leg's description under another name, its URDF ``urdf``, with ``changes``."""
    data = yaml.safe_load(LEG.read_text())
    data.update(name=name, urdf=str(urdf), **changes)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("angle", [-1.2, -math.pi / 2])
@pytest.mark.heavy
def test_a_locked_joint_equals_the_unlocked_model_at_its_angle(tmp_path, angle):
    data = yaml.safe_load(LEG.read_text())
    scenario = data["scenario"]
    scenario["initial_state"] = [0.8, 0.4, 0.0, 0.0]     # only its size matters here
    scenario["goal_state"] = [0.8, 0.4, 0.0, 0.0]
    scenario["state_weights"] = [1.0] * 4
    scenario["control_weights"] = [1.0]
    path = _description(tmp_path, "leg_knee_locked", ROBOT_DIR / "leg.urdf",
                        locked={"knee_pitch": angle}, actuated=[{"joint": "hip_pitch"}],
                        scenario=scenario)
    locked = load_description(path).model()
    leg = get_robot(str(LEG)).model()
    assert locked.coordinate_names == ("slider_z", "hip_pitch")
    keep = [0, 1]
    for q2, v2 in zip(*_states(np.random.default_rng(5), 2)):
        q = np.array([q2[0], q2[1], angle])
        v = np.array([v2[0], v2[1], 0.0])             # a locked joint does not move
        M = np.asarray(leg.mass_matrix(q))
        _assert_close(locked.mass_matrix(q2), M[np.ix_(keep, keep)], "M")
        _assert_close(locked.bias_forces(q2, v2), np.asarray(leg.bias_forces(q, v))[keep],
                      "C")
        _assert_close(locked.contact_positions(q2), leg.contact_positions(q), "contacts")
        _assert_close(locked.normal_jacobian(q2), np.asarray(leg.normal_jacobian(q))[:, keep],
                      "J_N")


@pytest.mark.heavy
def test_an_origin_that_flips_y_keeps_the_plane(tmp_path):
    """rpy (pi, 0, pi) is a rotation about y by pi: the thigh hangs from the hip turned
    by pi, i.e. the leg's model at hip angle q - pi (the leg's hip is about -y)."""
    root = ET.parse(ROBOT_DIR / "leg.urdf").getroot()
    hip = next(j for j in root.findall("joint") if j.get("name") == "hip_pitch")
    hip.find("origin").set("rpy", f"{math.pi!r} 0 {math.pi!r}")
    urdf = tmp_path / "flipped.urdf"
    urdf.write_text(ET.tostring(root, encoding="unicode"))
    data = yaml.safe_load(LEG.read_text())
    flipped = load_description(_description(
        tmp_path, "leg_flipped", urdf, joint_bounds={"hip_pitch": [None, None]},
        scenario={**data["scenario"], "initial_state": [0.8, 0.0, -1.0, 0, 0, 0],
                  "goal_state": [0.8, 0.0, -1.0, 0, 0, 0]})).model()
    leg = get_robot(str(LEG)).model()
    shift = np.array([0.0, math.pi, 0.0])
    for q, v in zip(*_states(np.random.default_rng(8), 3)):
        _assert_close(flipped.mass_matrix(q), leg.mass_matrix(q - shift), "M", 1e-9)
        _assert_close(flipped.bias_forces(q, v), leg.bias_forces(q - shift, v), "C", 1e-9)
        _assert_close(flipped.contact_positions(q), leg.contact_positions(q - shift),
                      "contacts", 1e-9)


@pytest.mark.heavy
def test_a_rigid_frame_turned_out_of_the_plane_is_accepted(tmp_path):
    """A sensor frame on the hip turned any way (published URDFs have IMU and camera
    links so) moves nothing out of the plane: the model is the leg's, and a contact on it
    is where its origin puts it."""
    root = ET.parse(ROBOT_DIR / "leg.urdf").getroot()
    ET.SubElement(root, "link", {"name": "imu"})
    joint = ET.SubElement(root, "joint", {"name": "imu_fixed", "type": "fixed"})
    ET.SubElement(joint, "parent", {"link": "hip"})
    ET.SubElement(joint, "child", {"link": "imu"})
    ET.SubElement(joint, "origin", {"xyz": "0.05 0.02 0.03", "rpy": "0.3 -0.2 1.1"})
    urdf = tmp_path / "imu.urdf"
    urdf.write_text(ET.tostring(root, encoding="unicode"))
    contacts = yaml.safe_load(LEG.read_text())["contacts"] + [
        {"name": "imu_point", "link": "imu", "point": [0.0, 0.0, 0.0]}]
    model = load_description(_description(tmp_path, "leg_imu", urdf,
                                          contacts=contacts)).model()
    leg = get_robot(str(LEG)).model()
    for q, v in zip(*_states(np.random.default_rng(9), 3)):
        _assert_close(model.mass_matrix(q), leg.mass_matrix(q), "M")
        _assert_close(model.bias_forces(q, v), leg.bias_forces(q, v), "C")
        P = np.asarray(model.contact_positions(q))
        _assert_close(P[:, 0], np.asarray(leg.contact_positions(q))[:, 0], "foot")
        _assert_close(P[:, 1], [0.05, q[0] + 0.03], "imu")     # on the hip, which only rises


def _masses(urdf: Path) -> float:
    return sum(float(m.get("value")) for m in ET.parse(urdf).getroot().iter("mass"))


def _leg_geometry(urdf: Path, prefix: str):
    """The hip's x offset in the base and the (x, z) offsets of knee and foot, read from
    the URDF's joint origins."""
    root = ET.parse(urdf).getroot()
    origin = {j.get("name"): [float(v) for v in j.find("origin").get("xyz").split()]
              for j in root.findall("joint")}
    haa, hfe = origin[f"{prefix}_HAA"], origin[f"{prefix}_HFE"]
    return (haa[0] + hfe[0], haa[2] + hfe[2], origin[f"{prefix}_KFE"],
            origin[f"{prefix}_ANKLE"])


def _ry(angle):
    """Rotation about +y acting on (x, z)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s], [-s, c]])


@pytest.mark.parametrize("file, legs", [("solo12.yaml", ("FL", "FR", "HL", "HR")),
                                        ("bolt.yaml", ("FL", "FR"))])
@pytest.mark.heavy
def test_the_published_robots_feet_follow_their_urdf(file, legs):
    """Each foot of the planar model is where the URDF's numbers put it by hand: base at
    (x, z) turned by pitch about -y, hip, upper leg about +y (HFE), lower leg (KFE)."""
    spec = get_robot(str(ROBOT_DIR / file))
    model = spec.model()
    urdf = ROBOT_DIR / file.replace(".yaml", ".urdf")
    assert model.coordinate_names[:3] == ("x", "z", "pitch")
    assert model.nq == 3 + 2 * len(legs) and model.nc == len(legs) == model.nu // 2
    total = _masses(urdf)
    assert model.total_mass == pytest.approx(total, abs=1e-12)
    rng = np.random.default_rng(11)
    for q in rng.uniform(-1.0, 1.0, (10, model.nq)):
        M = np.asarray(model.mass_matrix(q))
        assert M[0, 0] == pytest.approx(total) and M[1, 1] == pytest.approx(total)
        g = np.asarray(model.bias_forces(q, np.zeros(model.nq))).ravel()
        assert g[1] == pytest.approx(total * 9.81) and abs(g[0]) < 1e-12
        P = np.asarray(model.contact_positions(q))
        for i, leg in enumerate(legs):
            hip_x, hip_z, knee, ankle = _leg_geometry(urdf, leg)
            a1 = q[model.coordinate_names.index(f"{leg}_HFE")]
            a2 = q[model.coordinate_names.index(f"{leg}_KFE")]
            local = (np.array([hip_x, hip_z]) + _ry(a1) @ np.array([knee[0], knee[2]])
                     + _ry(a1 + a2) @ np.array([ankle[0], ankle[2]]))
            foot = q[:2] + _ry(-q[2]) @ local
            _assert_close(P[:, i], foot, f"{file} {leg} foot", 1e-12)
    # the start and the goal of the scenario stand on the ground with every foot
    scenario = spec.scenario_data
    for state in (scenario["initial_state"], scenario["goal_state"]):
        _assert_close(model.phi(np.array(state[:model.nq])), np.zeros(model.nc), "phi", 1e-9)
    # the default drawing: one polyline from the body through every link and foot
    names = set(model.contact_names)
    keypoints = model.keypoints(np.array(scenario["initial_state"][:model.nq]))
    K = np.asarray(keypoints)
    assert K.shape[1] > 4 * len(legs)
    _assert_close(K[:, 0], scenario["initial_state"][:2], "base keypoint")
    for i in range(model.nc):
        foot = np.asarray(model.contact_positions(np.array(
            scenario["initial_state"][:model.nq])))[:, i]
        assert np.min(np.linalg.norm(K - foot[:, None], axis=0)) < 1e-12, names


def _error(tmp_path, urdf: Path, **changes) -> str:
    with pytest.raises(DescriptionError) as raised:
        load_description(_description(tmp_path, "bad_leg", urdf, **changes))
    return str(raised.value)


def test_joints_out_of_the_plane_are_named_with_the_fix(tmp_path):
    urdf = DATA / "published_style_leg.urdf"
    text = _error(tmp_path, urdf, actuated=[{"joint": "hip_pitch", "effort": 60},
                                            {"joint": "knee_pitch"}])
    assert "'hip_abduction' (child link 'hip_abduction_link')" in text
    assert "locked: {hip_abduction: 0.0}" in text
    text = _error(tmp_path, urdf, locked={"hip_abduction": 0.3})
    assert "'hip_abduction'" in text and "locked at 0.3" in text and "lock it at 0" in text
    assert "outside the joint's URDF limits" in _error(tmp_path, urdf,
                                                       locked={"hip_abduction": 0.9})
    assert "not a joint of the URDF" in _error(tmp_path, urdf, locked={"ankle": 0.0})
    text = _error(tmp_path, urdf, locked={"hip_abduction": 0.0, "knee_pitch": -1.0})
    assert "actuated[1]: joint 'knee_pitch' is locked" in text
    text = _error(tmp_path, urdf, locked={"hip_abduction": 0.0},
                  joint_bounds={"hip_abduction": [-0.1, 0.1]})
    assert "joint_bounds: 'hip_abduction' is locked" in text
    root = ET.parse(ROBOT_DIR / "leg.urdf").getroot()
    knee = next(j for j in root.findall("joint") if j.get("name") == "knee_pitch")
    knee.find("origin").set("rpy", "0 0 0.3")
    turned = tmp_path / "turned.urdf"
    turned.write_text(ET.tostring(root, encoding="unicode"))
    text = _error(tmp_path, turned)
    assert "'knee_pitch' (child link 'shank')" in text and "<origin rpy>" in text


@pytest.mark.slow
@pytest.mark.parametrize("file", ["bolt.yaml", "solo12.yaml"])
def test_the_published_robots_step_through_the_command_line(tmp_path, file):
    """`erm-plan plan --model config/robots/X.yaml --method erm` of the scenario's step at
    sigma_phi 5 mm (it solves the reference first: its stages are in the plan), the dynamics
    residual recomputed here from the returned trajectory, every foot on the ground at the
    start and at the goal, the contact diagnostics of the plan. About 30-60 s each; the
    references alone: bench/published_robots.py."""
    import subprocess
    import sys

    from erm_planner.result import PlanResult
    from test_urdf import _dynamics_residual

    out = tmp_path / "plan.json"
    done = subprocess.run([sys.executable, "-m", "erm_planner.cli", "plan", "--model",
                           str(ROBOT_DIR / file), "--method", "erm", "--height-sigma",
                           "0.005", "--output", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    result = PlanResult.from_json(out)
    assert result.success, result.summary()
    labels = [s.label for s in result.stages]
    assert any(label.startswith("reference") for label in labels), labels
    model = get_robot(result.request.robot_description).model()
    assert _dynamics_residual(model, result) < 1e-6
    scenario = get_robot(result.request.robot_description).scenario_data
    np.testing.assert_allclose(result.q[-1], scenario["goal_state"][:model.nq], atol=1e-6)
    phi = np.array([np.asarray(model.phi(q), dtype=float).ravel() for q in result.q])
    _assert_close(phi[0], np.zeros(model.nc), "phi at the start", 1e-9)
    _assert_close(phi[-1], np.zeros(model.nc), "phi at the goal", 1e-6)
    # contact diagnostics: no force from a distance; the distance ERM penetrates by less
    # than a millimetre (the trade it makes for robustness)
    assert result.contact.distance_impulse_fraction < 0.01
    assert result.contact.min_phi > -1e-3
    assert result.contact.min_phi == pytest.approx(phi[1:].min(), abs=1e-9)
    # a step: every foot leaves the ground by more than 3 mm
    lifted = phi.max(axis=0)
    assert lifted.min() > 0.003, dict(zip(model.contact_names, lifted))
