"""Message <-> library conversions, the YAML -> message converter and the MCAP schema
texts (no node, no DDS, no solve)."""
import math

import numpy as np
import pytest
import yaml
from erm_planner.message_yaml import (MessageFieldError, message_class, message_from_yaml,
                                      message_to_dict)
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest
from mcap_ros2._dynamic import generate_dynamic

from erm_planner.outcome import Outcome
from erm_planner.request import InvalidRequestError, resolve_request
from erm_planner.result import OUTCOMES, PlanResult
from erm_planner.ros import conversions as conv
from erm_planner.recording.mcap_io import SEPARATOR, message_definition, qos_metadata
from erm_planner.ros.plan_check import PlanRefused, check_plan
from erm_planner.ros.qos import TF_STATIC_QOS


README_YAML = ("{request_id: demo, model: block, method: erm, "
               "terrain: {friction_mean: 0.5, friction_sigma: 0.1}}")


def test_readme_yaml_is_a_complete_request():
    msg = message_from_yaml(PlanRequest, README_YAML)
    assert (msg.request_id, msg.model, msg.method) == ("demo", "block", "erm")
    assert msg.terrain.friction_mean == 0.5 and msg.terrain.friction_sigma == 0.1
    lib = conv.request_from_msg(msg)
    assert lib.friction_mean == 0.5 and lib.friction_sigma == 0.1
    # everything left out takes the scenario default
    for name in ("duration", "knots", "initial_state", "goal_state", "height_mean",
                 "height_sigma", "erm_weight", "worst_case_frictions", "max_solve_time",
                 "contact_handling"):
        assert getattr(lib, name) is None, name
    resolved = resolve_request(lib)
    assert resolved.knots == 101 and resolved.duration == 1.0
    assert resolved.goal_state == [5.0, 0.5, 0.0, 0.0]
    assert resolved.contact_handling == "erm-friction-penalty"     # the block scenario's


def test_yaml_nested_messages_arrays_and_header():
    msg = message_from_yaml(
        PlanRequest, "{header: {frame_id: map, stamp: {sec: 7, nanosec: 9}}, knots: 51, "
                     "duration: 2, initial_state: [0, 0.5, 0, 0], worst_case_frictions: "
                     "[0.3, 0.7], terrain: {height_mean: 0.1}}")
    assert msg.header.frame_id == "map" and msg.header.stamp.sec == 7
    assert msg.knots == 51 and msg.duration == 2.0      # an int YAML value in a float field
    assert list(msg.initial_state) == [0.0, 0.5, 0.0, 0.0]
    assert list(msg.worst_case_frictions) == [0.3, 0.7]
    assert msg.terrain.height_mean == 0.1
    assert message_from_yaml(PlanRequest, "") == PlanRequest()
    # dict in, dict out
    data = message_to_dict(msg)
    assert data["terrain"]["height_mean"] == 0.1 and data["initial_state"][1] == 0.5
    assert message_from_yaml(PlanRequest, data) == msg


@pytest.mark.parametrize("text,field", [
    ("{modle: block}", "modle"),
    ("{terrain: {fricton_mean: 0.5}}", "terrain.fricton_mean"),
    ("{knots: -1}", "knots"),
    ("{knots: 2.5}", "knots"),
    ("{initial_state: 3}", "initial_state"),
    ("{initial_state: [0, a, 0, 0]}", "initial_state[1]"),
    ("{model: [block]}", "model"),
    ("{terrain: 0.5}", "terrain"),
])
def test_yaml_errors_name_the_field(text, field):
    with pytest.raises(MessageFieldError) as info:
        message_from_yaml(PlanRequest, text)
    assert info.value.path == field
    assert str(info.value).startswith(field)


@pytest.mark.parametrize("text", ["[1, 2]", "{a: [}", "just text"])
def test_yaml_that_is_not_a_mapping(text):
    with pytest.raises(ValueError):
        message_from_yaml(PlanRequest, text)


def test_zero_means_default_and_nan_is_rejected_by_field():
    lib = conv.request_from_msg(PlanRequest())
    assert lib.model == "block" and lib.method == "reference"
    assert lib.knots is None and lib.duration is None and lib.friction_mean is None
    msg = message_from_yaml(PlanRequest, "{model: block, duration: .nan}")
    with pytest.raises(InvalidRequestError) as info:
        resolve_request(conv.request_from_msg(msg))
    assert (info.value.code, info.value.field) == ("invalid_horizon", "duration")
    answer = conv.error_from_exception(msg, info.value)
    assert answer.error_code == PlannedTrajectory.INVALID_HORIZON
    assert "duration" in answer.error_msg and answer.num_knots == 0


def test_every_library_outcome_has_an_error_code():
    for outcome in OUTCOMES:
        code = conv.error_code(outcome)
        assert code != PlannedTrajectory.UNKNOWN, outcome
        assert conv.ERROR_CODE_OUTCOMES[code] == outcome
        assert conv.OUTCOME_ERROR_CODES[conv.outcome_of(code)] == code
    assert conv.error_code("success") == PlannedTrajectory.NONE
    assert conv.error_code("busy") == PlannedTrajectory.BUSY
    assert conv.error_code("no such status") == PlannedTrajectory.UNKNOWN


def _fake_result(n=6, nq=2, nu=1, nc=1) -> PlanResult:
    rng = np.random.default_rng(3)
    req = resolve_request(conv.request_from_msg(
        message_from_yaml(PlanRequest, f"{{request_id: fake, knots: {n}}}"))).to_dict()
    return PlanResult(
        status="success", message="converged", request=req, solver_status="Solve_Succeeded",
        iterations=5, solve_time=0.1, cost=1.5, max_complementarity_violation=1e-9,
        max_dynamics_residual=1e-12, coordinate_names=["x", "z"], control_names=["force_x"],
        contact_names=["bottom"], time=np.linspace(0, 1, n), q=rng.normal(size=(n, nq)),
        v=rng.normal(size=(n, nq)), u=rng.normal(size=(n - 1, nu)),
        lambda_normal=rng.normal(size=(n - 1, nc)),
        lambda_tangent_pos=rng.normal(size=(n - 1, nc)),
        lambda_tangent_neg=rng.normal(size=(n - 1, nc)), gamma=rng.normal(size=(n - 1, nc)))


def test_result_message_round_trip_has_one_row_per_interval():
    result = _fake_result()
    request = message_from_yaml(PlanRequest, "{request_id: fake, header: {stamp: {sec: 5}}}")
    msg = conv.trajectory_from_result(result, request)
    assert msg.error_code == PlannedTrajectory.NONE and msg.error_msg == ""
    assert (msg.num_knots, msg.nq, msg.nu, msg.nc) == (6, 2, 1, 1)
    assert len(msg.q) == 6 * 2 and len(msg.u) == 5 * 1 and len(msg.gamma) == 5
    assert len(msg.lambda_tangent) == 5 * 2
    assert list(msg.lambda_tangent[:2]) == [result.lambda_tangent_pos[0, 0],
                                            result.lambda_tangent_neg[0, 0]]
    assert msg.request.header.stamp.sec == 5          # the request's stamp is echoed
    assert msg.request.knots == 6 and msg.request.duration == 1.0
    back = conv.result_from_trajectory(msg)
    for name in PlanResult.ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(result, name), name)
    assert back.request.knots == 6 and back.request.goal_state == [5.0, 0.5, 0.0, 0.0]


def test_force_units_travel_in_the_message():
    result = _fake_result()                                 # a block request: forces
    msg = conv.trajectory_from_result(result, PlanRequest())
    assert msg.force_units == PlannedTrajectory.FORCE_UNITS_FORCE == result.force_units
    # The replay side reads the units from the message, not from its scenario files:
    msg.force_units = PlannedTrajectory.FORCE_UNITS_IMPULSE
    assert conv.result_from_trajectory(msg).force_units == "impulse"
    result.force_units = "impulse"
    assert conv.trajectory_from_result(result).force_units == "impulse"
    # a message that does not say (recorded before the field existed) takes the scenario's
    msg.force_units = ""
    assert conv.result_from_trajectory(msg).force_units == "force"
    msg.force_units = "newtons"
    with pytest.raises(ValueError, match="force_units"):
        conv.result_from_trajectory(msg)
    # an error answer carries no arrays and no units
    error = conv.error_trajectory(PlanRequest(), "busy", "queue full")
    assert error.error_code == PlannedTrajectory.BUSY and error.force_units == ""


def test_outcome_table_is_the_one_mapping():
    assert set(conv.OUTCOME_ERROR_CODES) == set(Outcome)
    assert len(set(conv.OUTCOME_ERROR_CODES.values())) == len(Outcome)
    for outcome, code in conv.OUTCOME_ERROR_CODES.items():
        assert conv.outcome_of(code) is outcome and conv.error_code(outcome) == code
        name = conv.error_code_name(code)
        assert getattr(PlannedTrajectory, name) == code
        assert name == ("NONE" if outcome is Outcome.SUCCESS else outcome.name)
    assert conv.outcome_of(999) is Outcome.UNKNOWN


ALL_INTERFACES = ("position", "velocity", "acceleration", "effort")


def test_joint_trajectory_has_actuated_joints_q_v_a_and_feed_forward_effort():
    result = _fake_result()
    result.v[-1] = 0.0                                   # the plan ends at rest
    B = np.array([[1.0], [0.0]])
    jt = conv.joint_trajectory_from_result(result, B, interfaces=ALL_INTERFACES)
    assert jt.joint_names == ["x"] and len(jt.points) == 6      # z is not actuated
    h = 0.2
    for k, point in enumerate(jt.points):
        np.testing.assert_array_equal(point.positions, result.q[k, :1])
        np.testing.assert_array_equal(point.velocities, result.v[k, :1])
        if k < 5:
            np.testing.assert_allclose(point.accelerations,
                                       (result.v[k + 1, :1] - result.v[k, :1]) / h)
        np.testing.assert_array_equal(point.effort, (B @ result.u[min(k, 4)])[:1])
    assert list(jt.points[-1].accelerations) == [0.0]            # at rest: no acceleration
    assert jt.points[-1].time_from_start.sec == 1
    assert conv.joint_trajectory_problems(jt, ["x"], command_interfaces=["effort"]) == []
    assert conv.joint_trajectory_problems(jt, ["x"], command_interfaces=["position",
                                                                         "effort"]) == []


# The controller configurations the stock Jazzy joint_trajectory_controller accepts for
# one command interface, and the usual combination.
CONTROLLERS = [["position"], ["velocity"], ["effort"], ["position", "velocity"],
               ["position", "velocity", "acceleration"]]


@pytest.mark.parametrize("command_interfaces", CONTROLLERS)
def test_default_joint_trajectory_is_accepted_by_position_velocity_and_effort_controllers(
        command_interfaces):
    """By default a plan carries positions and velocities only, stamp zero (start on
    receipt) and ends at rest: every one of these controllers takes it."""
    result = _fake_result()
    result.v[-1] = [3e-9, -2e-9]           # the solver's residual of the at-rest goal
    jt = conv.joint_trajectory_from_result(result, np.array([[1.0], [0.0]]))
    assert all(len(p.effort) == 0 and len(p.accelerations) == 0 for p in jt.points)
    assert list(jt.points[-1].velocities) == [0.0]
    assert conv.stamp_to_ns(jt.header.stamp) == 0
    assert conv.joint_trajectory_problems(jt, ["x"], command_interfaces=command_interfaces,
                                          now_ns=10 ** 18) == []


def test_joint_trajectory_problems_model_the_controllers_rules():
    """Each rule of the controller's validate_trajectory_msg, one at a time."""
    result = _fake_result()
    result.v[-1] = 0.0
    B = np.array([[1.0], [0.0]])

    def jt(**kwargs):
        return conv.joint_trajectory_from_result(result, B, **kwargs)

    def problems(msg, *args, **kwargs):
        return " | ".join(conv.joint_trajectory_problems(msg, *args, **kwargs))

    with_effort = jt(interfaces=ALL_INTERFACES)
    assert "effort" in problems(with_effort, ["x"], command_interfaces=["position"])
    assert "effort" in problems(with_effort, ["x"], command_interfaces=["velocity"])
    assert problems(with_effort, ["x"], command_interfaces=["effort"]) == ""
    # partial goals: refused unless allow_partial_joints_goal
    assert "don't match" in problems(jt(), ["x", "y"])
    assert problems(jt(), ["x", "y"], allow_partial_joints_goal=True) == ""
    assert "not one of the controller's" in problems(jt(), ["y"])
    # the last point's velocity: float32 epsilon, unless allowed
    moving = jt()
    moving.points[-1].velocities = [1e-6]
    assert "last point" in problems(moving, ["x"])
    assert problems(moving, ["x"], allow_nonzero_velocity_at_trajectory_end=True) == ""
    tiny = jt()
    tiny.points[-1].velocities = [1e-8]                # within float32's epsilon
    assert problems(tiny, ["x"]) == ""
    # a chosen start time whose end has passed
    stale = jt(stamp=conv.ns_to_stamp(1_000_000_000))
    assert "in the past" in problems(stale, ["x"], now_ns=5_000_000_000)
    assert problems(stale, ["x"], now_ns=1_500_000_000) == ""
    assert problems(jt(), ["x"], now_ns=5_000_000_000) == ""        # zero: on receipt
    # times strictly increasing (the first point's time is not checked)
    bad = jt()
    bad.points[3].time_from_start = bad.points[2].time_from_start
    assert "increase" in problems(bad, ["x"])
    # sizes: positions required (unless integration), the others empty or one per joint
    bad = jt()
    bad.points[1].positions = []
    assert "positions" in problems(bad, ["x"])
    assert problems(bad, ["x"], allow_integration_in_goal_trajectories=True) == ""
    bad.points[1].velocities = []
    assert "no positions, velocities" in problems(
        bad, ["x"], allow_integration_in_goal_trajectories=True)
    bad = jt()
    bad.points[1].velocities = [0.0, 1.0]
    assert "velocities" in problems(bad, ["x"])
    for invalid in (["velocity", "effort"], ["effort", "position", "velocity"],
                    ["acceleration"], ["torque"]):   # configurations the controller refuses
        with pytest.raises(ValueError, match="command_interfaces"):
            conv.joint_trajectory_problems(jt(), ["x"], command_interfaces=invalid)
    with pytest.raises(ValueError, match="position"):
        conv.joint_trajectory_from_result(result, B, interfaces=["velocity"])


def _duration_s(d):
    return d.sec + d.nanosec * 1e-9


def test_joint_trajectory_checker_catches_what_the_controller_refuses():
    result = _fake_result()
    B = np.array([[1.0], [0.0]])
    good = conv.joint_trajectory_from_result(result, B)
    assert conv.joint_trajectory_problems(good, ["z"])            # wrong joints
    bad = conv.joint_trajectory_from_result(result, B)
    bad.points[3].time_from_start = bad.points[2].time_from_start
    assert any("increase" in p for p in conv.joint_trajectory_problems(bad))
    bad = conv.joint_trajectory_from_result(result, B)
    bad.points[1].velocities = [0.0, 1.0]
    assert any("velocities" in p for p in conv.joint_trajectory_problems(bad))
    bad = conv.joint_trajectory_from_result(result, B, interfaces=ALL_INTERFACES)
    bad.points[2].effort = [float("nan")]
    assert any("not finite" in p for p in conv.joint_trajectory_problems(bad))
    bad = conv.joint_trajectory_from_result(result, B)
    bad.joint_names = ["x", "x"]
    assert conv.joint_trajectory_problems(bad)


@pytest.mark.parametrize("model,joints", [("block", ["x"]), ("cart", ["theta1", "theta2"]),
                                          ("hopper", None)])
def test_joint_trajectory_of_each_robot_meets_the_controllers_rules(model, joints):
    """ros2_control's joint_trajectory_controller rules, at the message level: the
    actuated joints' names (unique), time_from_start from 0 strictly increasing, every
    point's arrays one value per joint, nothing NaN; plus the contact forces and gains."""
    from erm_planner.robots import get_robot
    from erm_planner.simulation import tracking

    m = get_robot(model).model()
    n = 8
    rng = np.random.default_rng(1)
    req = resolve_request(conv.request_from_msg(message_from_yaml(
        PlanRequest, f"{{request_id: r, model: {model}, knots: {n}}}"))).to_dict()
    result = PlanResult(
        status="success", message="", request=req, coordinate_names=list(m.coordinate_names),
        control_names=list(m.control_names), contact_names=list(m.contact_names),
        time=np.linspace(0, 1, n), q=rng.normal(size=(n, m.nq)) * 0.1 + 1.0,
        v=np.vstack([rng.normal(size=(n - 1, m.nq)), np.zeros((1, m.nq))]),
        u=rng.normal(size=(n - 1, m.nu)),
        lambda_normal=np.abs(rng.normal(size=(n - 1, m.nc))),
        lambda_tangent_pos=np.abs(rng.normal(size=(n - 1, m.nc))),
        lambda_tangent_neg=np.zeros((n - 1, m.nc)), gamma=np.zeros((n - 1, m.nc)))
    jt = conv.joint_trajectory_from_result(result, m.B)
    actuated = [m.coordinate_names[i] for i in conv.actuated_joints(m.B, m.coordinate_names)]
    assert len(actuated) == m.nu
    if joints is not None:
        assert actuated == joints
    assert jt.joint_names == actuated
    assert conv.joint_trajectory_problems(jt, actuated) == []
    assert _duration_s(jt.points[0].time_from_start) == 0.0
    forces = conv.contact_forces_from_result(result)
    assert len(forces.normal_force) == (n - 1) * m.nc == len(forces.modes)
    gains = tracking.tvlqr(result, m)
    msg = conv.feedback_gains_msg(gains, "r")
    assert (msg.num_intervals, msg.control_dim, msg.state_dim) == (n - 1, m.nu, 2 * m.nq)
    assert len(msg.time_from_start) == n and list(msg.control_names) == list(m.control_names)
    np.testing.assert_array_equal(conv.gains_from_msg(msg), gains.K)
    # as a controller of the JointTrajectory's joints reads them: one row per actuated
    # joint (its effort), the columns the whole state [q; v] in state_names order
    joint_gains = conv.feedback_gains_msg(gains, "r", B=m.B, coordinate_names=m.coordinate_names)
    assert list(joint_gains.control_names) == list(jt.joint_names)
    assert list(joint_gains.state_names) == (list(m.coordinate_names)
                                             + [f"{c}_dot" for c in m.coordinate_names])
    B = np.asarray(m.B, dtype=float)
    rows = conv.actuated_joints(m.B, m.coordinate_names)
    K = conv.gains_from_msg(joint_gains)
    dx = rng.normal(size=2 * m.nq)
    for k in (0, n - 2):      # the joint efforts of the law u = u_ff - K dx, through B
        np.testing.assert_allclose(K[k] @ dx, (B @ (gains.K[k] @ dx))[rows], atol=1e-12)
    effort_bounds = np.array([B @ np.clip(u, gains.u_lower, gains.u_upper)
                              for u in rng.normal(size=(200, m.nu)) * 1e3])[:, rows]
    assert np.all(effort_bounds >= np.asarray(joint_gains.u_lower) - 1e-9)
    assert np.all(effort_bounds <= np.asarray(joint_gains.u_upper) + 1e-9)


@pytest.mark.parametrize("type_name", ["erm_planner_msgs/msg/PlannedTrajectory",
                                       "visualization_msgs/msg/MarkerArray",
                                       "tf2_msgs/msg/TFMessage", "sensor_msgs/msg/JointState"])
def test_schema_text_lists_every_dependency_once(type_name):
    text = message_definition(type_name)
    names = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert len(names) == len(set(names))
    assert text.count(SEPARATOR) == len(names)
    assert "std_msgs/Header" in names and "builtin_interfaces/Time" in names
    decoders = generate_dynamic(type_name, text)     # mcap-ros2's own parser reads it
    assert type_name in decoders or type_name.replace("/msg/", "/") in decoders


def test_offered_qos_profiles_metadata():
    profiles = yaml.safe_load(qos_metadata(TF_STATIC_QOS))
    assert profiles[0]["durability"] == "transient_local"
    assert profiles[0]["reliability"] == "reliable" and profiles[0]["depth"] == 1
    assert not math.isnan(profiles[0]["deadline"]["sec"])


# ------------------------------------------------------------------ request limits
def _at_path(msg, path):
    for name in path.split("."):
        msg = getattr(msg, name)
    return msg


def _set_path(msg, path, value):
    *parents, name = path.split(".")
    for parent in parents:
        msg = getattr(msg, parent)
    setattr(msg, name, value)


def _limited_request() -> PlanRequest:
    """A request with something in every field the limits guard, each within its limit."""
    msg = message_from_yaml(PlanRequest, (
        "{request_id: r1, model: block, method: erm, contact_handling: erm-friction, "
        "header: {frame_id: map, stamp: {sec: 3}}, initial_state: [0, 0.5, 0, 0], "
        "goal_state: [5, 0.5, 0, 0], worst_case_frictions: [0.3], control_limits: [100], "
        "terrain: {height_distribution: gaussian, friction_distribution: logistic, "
        "friction_sigma: 0.1}, terrain_profile: {x: [0, 1], height_mean: [0, 0], "
        "height_sigma: [0, 0], friction_mean: [0.5, 0.5], friction_sigma: [0, 0], "
        "interpolation: linear}}"))
    return msg


@pytest.mark.parametrize("path", sorted(conv.REQUEST_LIMITS))
def test_each_request_limit_is_named_refused_and_trimmed_from_its_table_row(path):
    limit = conv.REQUEST_LIMITS[path]
    max_values = 10
    most = max_values if limit.max_chars is None else limit.max_chars
    msg = _limited_request()
    at_limit = [0.5] * most if limit.max_chars is None else "a" * most
    _set_path(msg, path, at_limit)
    conv.check_request_limits(msg, max_values)              # at the limit: accepted
    assert conv.trimmed_request(msg, max_values) is msg     # and echoed as it is
    over = [0.5] * (most + 1) if limit.max_chars is None else "a" * (most + 1)
    _set_path(msg, path, over)
    before = message_to_dict(msg)
    with pytest.raises(InvalidRequestError) as info:
        conv.check_request_limits(msg, max_values)
    assert info.value.field == path and info.value.code == limit.code
    if limit.max_chars is None:
        assert str(info.value).endswith(f"{most + 1} values, more than the {most} a request "
                                        f"may carry (max_request_values)"), str(info.value)
    else:
        assert str(info.value).endswith(f"{most + 1} characters, more than {most}")
    echo = conv.trimmed_request(msg, max_values)
    conv.check_request_limits(echo, max_values)             # the echo is within every limit
    assert message_to_dict(msg) == before              # the request is left as it was
    if limit.echo_clears is not None:
        assert _at_path(echo, limit.echo_clears) == type(_at_path(msg, limit.echo_clears))()
    elif limit.max_chars is None:
        assert len(_at_path(echo, path)) == 0
    else:
        assert _at_path(echo, path) == "a" * most
    # every other field is echoed as sent
    sent, echoed = message_to_dict(msg), message_to_dict(echo)
    cleared = (limit.echo_clears or path).split(".")
    parent_sent, parent_echoed = sent, echoed
    for name in cleared[:-1]:
        parent_sent, parent_echoed = parent_sent[name], parent_echoed[name]
    parent_sent.pop(cleared[-1])
    parent_echoed.pop(cleared[-1])
    assert echoed == sent


def test_the_first_field_over_its_limit_in_table_order_is_the_one_named():
    msg = _limited_request()
    msg.model = "m" * 100
    msg.goal_state = [0.0] * 11
    msg.header.frame_id = "f" * 1000
    with pytest.raises(InvalidRequestError) as info:
        conv.check_request_limits(msg, 10)
    assert info.value.field == "goal_state"
    echo = conv.trimmed_request(msg, 10)
    assert len(echo.goal_state) == 0 and echo.model == "m" * conv.MAX_NAME_CHARS
    assert echo.header.frame_id == "f" * conv.MAX_ID_CHARS and echo.header.stamp.sec == 3
    assert msg.header.frame_id == "f" * 1000        # the request's own header untouched


def _unbounded_fields(msg_type, prefix=""):
    """Dotted paths of every string and array field of a message type, nested ones too."""
    out = []
    for name, type_name in msg_type.get_fields_and_field_types().items():
        path = f"{prefix}{name}"
        if type_name.startswith(("string", "sequence<")) or type_name.endswith("]"):
            out.append(path)
        elif "/" in type_name:
            out += _unbounded_fields(message_class(type_name), f"{path}.")
    return out


def test_every_string_and_array_of_a_request_has_a_limit():
    """A field added to PlanRequest.msg (or a message it holds) without a row in
    REQUEST_LIMITS would let a hostile request echo megabytes back."""
    fields = _unbounded_fields(PlanRequest)
    assert "replay_controller" in fields and "terrain_profile.x" in fields
    assert sorted(fields) == sorted(conv.REQUEST_LIMITS)


# ------------------------------------------------------------------ plan checks
def _plan_message() -> PlannedTrajectory:
    """A plan message the simulator accepts: 6 knots over the request's 1 s, 2 / 1 / 1."""
    msg = conv.trajectory_from_result(_fake_result())
    check_plan(msg, 2, 1, 1)
    return msg


@pytest.mark.parametrize("name", list(conv.trajectory_layout(PlannedTrajectory())))
def test_plan_check_and_the_replay_refuse_a_misshapen_array_with_one_text(name):
    msg = _plan_message()
    setattr(msg, name, list(getattr(msg, name))[:-1])
    with pytest.raises(PlanRefused) as refused:
        check_plan(msg, 2, 1, 1)
    with pytest.raises(ValueError) as unreadable:
        conv.result_from_trajectory(msg)
    assert str(refused.value) == str(unreadable.value)        # one check, one text
    rows, cols = conv.trajectory_layout(msg)[name]
    assert str(refused.value) == (f"{name}: expected {rows} x {cols} = {rows * cols} "
                                  f"values, got {rows * cols - 1}")


@pytest.mark.parametrize("name", list(conv.trajectory_layout(PlannedTrajectory())))
def test_plan_check_refuses_a_value_that_is_not_finite_naming_it(name):
    msg = _plan_message()
    values = list(getattr(msg, name))
    values[-1] = float("inf") if name == "time" else float("nan")
    setattr(msg, name, values)
    with pytest.raises(PlanRefused, match=rf"^{name}\[{len(values) - 1}\] is .*finite"):
        check_plan(msg, 2, 1, 1)


def test_type_hashes_are_the_installed_ones_and_computed_the_same_without(monkeypatch):
    """RIHS01 hashes (REP-2011): each installed type description names its own; where
    tf2_msgs is not installed, TFMessage's is computed from its fields and the installed
    descriptions it references, and comes out as rosbags computes it on its own."""
    from rosbags.typesys import Stores, get_typestore

    from erm_planner.recording import mcap_io

    store = get_typestore(Stores.ROS2_JAZZY)
    for name in ("sensor_msgs/msg/JointState", "visualization_msgs/msg/MarkerArray",
                 "geometry_msgs/msg/WrenchStamped", "tf2_msgs/msg/TFMessage"):
        assert mcap_io.type_description_hash(name) == store.hash_rihs01(name), name
    installed = mcap_io._type_description_file

    def without_tf2_msgs(type_name):
        return None if type_name.startswith("tf2_msgs/") else installed(type_name)

    monkeypatch.setattr(mcap_io, "_type_description_file", without_tf2_msgs)
    assert mcap_io.type_description_hash("tf2_msgs/msg/TFMessage") == \
        store.hash_rihs01("tf2_msgs/msg/TFMessage")
    with pytest.raises(FileNotFoundError, match="erm_planner_msgs/NoSuchType"):
        mcap_io.type_description_hash("erm_planner_msgs/msg/NoSuchType")
