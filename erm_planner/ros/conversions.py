"""Conversions between the ROS 2 interfaces and the core library.

* :func:`request_from_msg` / :func:`request_to_msg`: ``erm_planner_msgs/PlanRequest``
  <-> :class:`erm_planner.request.PlanRequest`. Empty strings, empty arrays and
  zero numbers in the message mean "scenario default" (``None`` in the library).
* :func:`trajectory_from_result` / :func:`error_trajectory`: a
  :class:`~erm_planner.result.PlanResult` (or a refused request) ->
  ``erm_planner_msgs/PlannedTrajectory`` with its nav2-style ``error_code``.
* :func:`result_from_trajectory`: the way back (the simulator node replays
  trajectories it received or read from an MCAP file).
* :func:`joint_trajectory_from_result`: ``trajectory_msgs/JointTrajectory`` (actuated
  joints, for ros2_control), checked by :func:`joint_trajectory_problems`;
  :func:`contact_forces_from_result` and :func:`feedback_gains_msg` beside it.

YAML -> message (what ``ros2 topic pub`` does) is :mod:`erm_planner.message_yaml`.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

import numpy as np
from builtin_interfaces.msg import Duration, Time
from erm_planner_msgs.msg import PlannedTrajectory
from erm_planner_msgs.msg import PlanRequest as PlanRequestMsg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..diagnostics import ContactDiagnostics
from ..ids import shown_id
from ..library import StartReport
from ..outcome import Outcome
from ..request import InvalidRequestError, PlanRequest, ResolvedRequest, resolve_request
from ..result import PlanResult

DEFAULT_FRAME_ID = "world"

# The one mapping between the library's outcomes and the PlannedTrajectory error codes
# (an Outcome compares equal to its string, so PlanResult.status and
# InvalidRequestError.code strings look up here too).
OUTCOME_ERROR_CODES: dict[Outcome, int] = {
    Outcome.SUCCESS: PlannedTrajectory.NONE,
    Outcome.INVALID_REQUEST: PlannedTrajectory.INVALID_REQUEST,
    Outcome.UNKNOWN_MODEL: PlannedTrajectory.UNKNOWN_MODEL,
    Outcome.UNKNOWN_METHOD: PlannedTrajectory.UNKNOWN_METHOD,
    Outcome.INVALID_TERRAIN: PlannedTrajectory.INVALID_TERRAIN,
    Outcome.INVALID_STATE: PlannedTrajectory.INVALID_STATE,
    Outcome.INVALID_HORIZON: PlannedTrajectory.INVALID_HORIZON,
    Outcome.SOLVER_FAILED: PlannedTrajectory.SOLVER_FAILED,
    Outcome.INFEASIBLE: PlannedTrajectory.INFEASIBLE,
    Outcome.MAX_ITERATIONS: PlannedTrajectory.MAX_ITERATIONS,
    Outcome.TIMEOUT: PlannedTrajectory.TIMEOUT,
    Outcome.NUMERICAL_ERROR: PlannedTrajectory.NUMERICAL_ERROR,
    Outcome.CANCELED: PlannedTrajectory.CANCELED,
    Outcome.BUSY: PlannedTrajectory.BUSY,
    Outcome.DUPLICATE_REQUEST: PlannedTrajectory.DUPLICATE_REQUEST,
    Outcome.UNKNOWN: PlannedTrajectory.UNKNOWN,
}
# The reverse: error code -> Outcome.
ERROR_CODE_OUTCOMES: dict[int, Outcome] = {code: outcome for outcome, code
                                           in OUTCOME_ERROR_CODES.items()}
# Error code -> its constant's name in PlannedTrajectory.msg ("NONE", "BUSY", ...).
ERROR_CODE_NAMES: dict[int, str] = {
    code: next(name for name in dir(PlannedTrajectory)
               if name.isupper() and getattr(PlannedTrajectory, name) == code
               and not name.startswith("FORCE_UNITS"))
    for code in ERROR_CODE_OUTCOMES}
FORCE_UNITS = (PlannedTrajectory.FORCE_UNITS_FORCE, PlannedTrajectory.FORCE_UNITS_IMPULSE)


def error_code(outcome: Outcome | str) -> int:
    """The PlannedTrajectory error code of an outcome (or of its string); UNKNOWN for a
    string that is no outcome."""
    return OUTCOME_ERROR_CODES[Outcome.parse(outcome)]


def outcome_of(code: int) -> Outcome:
    """The Outcome of a PlannedTrajectory error code (UNKNOWN for a code not listed)."""
    return ERROR_CODE_OUTCOMES.get(int(code), Outcome.UNKNOWN)


def error_code_name(code: int) -> str:
    return ERROR_CODE_NAMES.get(int(code), f"CODE_{int(code)}")


def answer_label(code: int) -> str:
    """An answer's outcome for a person: ``success`` for error_code NONE, else
    ``error <NAME>`` (NONE, the nav2-style name of success, reads as a failure)."""
    return "success" if int(code) == PlannedTrajectory.NONE else f"error {error_code_name(code)}"


# --------------------------------------------------------------------- requests
def _opt_number(value: float) -> float | None:
    """0 means "default"; anything else (NaN included) is passed on for validation."""
    return None if value == 0 else float(value)


def request_from_msg(msg: PlanRequestMsg) -> PlanRequest:
    """A library request from a PlanRequest message (empty / zero -> ``None``).

    An empty ``model`` or ``method`` takes the library's default (``block``,
    ``reference``), like every other field left empty. NaN and infinities are passed
    through: :func:`erm_planner.request.resolve_request` rejects them with an error
    naming the field.
    """
    terrain = msg.terrain
    return PlanRequest(
        model=msg.model or PlanRequest.model,
        method=msg.method or PlanRequest.method,
        contact_handling=msg.contact_handling or None,
        friction_mean=_opt_number(terrain.friction_mean),
        friction_sigma=_opt_number(terrain.friction_sigma),
        height_mean=_opt_number(terrain.height_mean),
        height_sigma=_opt_number(terrain.height_sigma),
        height_distribution=terrain.height_distribution or None,
        friction_distribution=terrain.friction_distribution or None,
        erm_weight=_opt_number(msg.erm_weight),
        initial_state=list(msg.initial_state) or None,
        goal_state=list(msg.goal_state) or None,
        duration=_opt_number(msg.duration),
        knots=int(msg.knots) or None,
        worst_case_frictions=list(msg.worst_case_frictions) or None,
        max_solve_time=_opt_number(msg.max_solve_time),
        control_limits=list(msg.control_limits) or None,
        request_id=msg.request_id,
        terrain_profile=profile_from_msg(msg.terrain_profile),
        start=msg.start or None,
    )


def profile_from_msg(msg) -> dict | None:
    """A TerrainProfile message as the request's ``terrain_profile`` mapping (None for an
    empty x: the scenario's profile or flat terrain). Validation is the request's
    (errors name ``terrain_profile.<field>``)."""
    if len(msg.x) == 0:
        return None
    return {"x": list(msg.x), "height_mean": list(msg.height_mean),
            "height_sigma": list(msg.height_sigma), "friction_mean": list(msg.friction_mean),
            "friction_sigma": list(msg.friction_sigma),
            "interpolation": msg.interpolation or None, "smoothing": float(msg.smoothing),
            "correlation_length": float(msg.correlation_length)}


def profile_to_msg(profile, msg) -> None:
    """Fill the TerrainProfile message ``msg`` from a profile (or its dict; None: empty)."""
    from ..terrain_profile import as_profile
    value = as_profile(profile)
    if value is None:
        return
    for name in ("x", "height_mean", "height_sigma", "friction_mean", "friction_sigma"):
        setattr(msg, name, [float(v) for v in getattr(value, name)])
    msg.interpolation = value.interpolation
    msg.smoothing = float(value.smoothing)
    msg.correlation_length = float(value.correlation_length)


def request_to_msg(request: dict | PlanRequest | ResolvedRequest,
                   header=None) -> PlanRequestMsg:
    """A PlanRequest message from a library request (``None`` -> empty / zero).

    ``request`` may be a :class:`PlanRequest`, a resolved request
    (``PlanResult.request``: the echo of the request as it was solved) or its dict.
    """
    data = request.to_dict() if hasattr(request, "to_dict") else dict(request)
    msg = PlanRequestMsg()
    if header is not None:
        msg.header = header
    msg.request_id = str(data.get("request_id") or "")
    msg.model = str(data.get("model") or "")
    msg.method = str(data.get("method") or "")
    msg.contact_handling = str(data.get("contact_handling") or "")
    msg.initial_state = [float(x) for x in data.get("initial_state") or []]
    msg.goal_state = [float(x) for x in data.get("goal_state") or []]
    msg.duration = float(data.get("duration") or 0.0)
    msg.knots = int(data.get("knots") or 0)
    msg.terrain.height_mean = float(data.get("height_mean") or 0.0)
    msg.terrain.height_sigma = float(data.get("height_sigma") or 0.0)
    msg.terrain.friction_mean = float(data.get("friction_mean") or 0.0)
    msg.terrain.friction_sigma = float(data.get("friction_sigma") or 0.0)
    msg.terrain.height_distribution = str(data.get("height_distribution") or "")
    msg.terrain.friction_distribution = str(data.get("friction_distribution") or "")
    msg.erm_weight = float(data.get("erm_weight") or 0.0)
    msg.worst_case_frictions = [float(x) for x in data.get("worst_case_frictions") or []]
    msg.max_solve_time = float(data.get("max_solve_time") or 0.0)
    msg.control_limits = [float(x) for x in data.get("control_limits") or []]
    profile_to_msg(data.get("terrain_profile"), msg.terrain_profile)
    msg.start = str(data.get("start") or "")
    return msg


# Size limits of a request message, checked before anything else looks at it (a
# hostile request of millions of values must cost neither memory nor an answer of
# the same size). Each limit's error code is the one of the field it guards.
MAX_REQUEST_VALUES = 10000          # default of the node's max_request_values
MAX_ID_CHARS = 256
MAX_NAME_CHARS = 64


class FieldLimit(NamedTuple):
    """The size limit of one string or array field of a PlanRequest message.

    ``max_chars``: a string's most characters; None: an array of at most
    ``max_request_values`` values. ``echo_clears``: what the answer's echo of an
    oversized request resets to its default when this field is over (a dotted path);
    None: the field itself (an array emptied, a string cut to ``max_chars``).
    """

    code: Outcome
    max_chars: int | None = None
    echo_clears: str | None = None


# The one table of the request's limits, keyed by dotted field path, in the order they
# are checked (check_request_limits names the first field over its limit;
# trimmed_request cuts every one). Every string and array of the message is here
# (test_ros_conversions checks that). A terrain profile over a limit is echoed empty
# as a whole: a part of it would not be a profile.
REQUEST_LIMITS: dict[str, FieldLimit] = {
    "initial_state": FieldLimit(Outcome.INVALID_STATE),
    "goal_state": FieldLimit(Outcome.INVALID_STATE),
    "worst_case_frictions": FieldLimit(Outcome.INVALID_TERRAIN),
    "control_limits": FieldLimit(Outcome.INVALID_REQUEST),
    **{f"terrain_profile.{name}": FieldLimit(Outcome.INVALID_TERRAIN,
                                             echo_clears="terrain_profile")
       for name in ("x", "height_mean", "height_sigma", "friction_mean", "friction_sigma")},
    "request_id": FieldLimit(Outcome.INVALID_REQUEST, MAX_ID_CHARS),
    "model": FieldLimit(Outcome.UNKNOWN_MODEL, MAX_NAME_CHARS),
    "method": FieldLimit(Outcome.UNKNOWN_METHOD, MAX_NAME_CHARS),
    "contact_handling": FieldLimit(Outcome.UNKNOWN_METHOD, MAX_NAME_CHARS),
    "terrain.height_distribution": FieldLimit(Outcome.INVALID_TERRAIN, MAX_NAME_CHARS),
    "terrain.friction_distribution": FieldLimit(Outcome.INVALID_TERRAIN, MAX_NAME_CHARS),
    "terrain_profile.interpolation": FieldLimit(Outcome.INVALID_TERRAIN, MAX_NAME_CHARS,
                                                echo_clears="terrain_profile"),
    "header.frame_id": FieldLimit(Outcome.INVALID_REQUEST, MAX_ID_CHARS),
    "replay_controller": FieldLimit(Outcome.INVALID_REQUEST, MAX_NAME_CHARS),
    "start": FieldLimit(Outcome.INVALID_REQUEST, MAX_NAME_CHARS),
}


def answer_id(request_id: str) -> str:
    """The ``request_id`` an answer carries: the id in full (it is the key a caller
    matches on) when it is within MAX_ID_CHARS, else (the request was refused for it)
    a bounded form, so an oversized id is never published in full."""
    return shown_id(request_id, MAX_ID_CHARS)


def _field(msg, path: str):
    """The value of the field at dotted ``path`` of ``msg`` (``terrain.height_mean``)."""
    for name in path.split("."):
        msg = getattr(msg, name)
    return msg


def _replaced(msg, path: str, value):
    """A copy of ``msg`` with the field at dotted ``path`` set to ``value``; ``msg`` and
    the messages it holds are left as they are (the ones along the path are copied, the
    others shared)."""
    out = type(msg)()
    for name in msg.get_fields_and_field_types():
        setattr(out, name, getattr(msg, name))
    head, _, rest = path.partition(".")
    setattr(out, head, _replaced(getattr(msg, head), rest, value) if rest else value)
    return out


def _over_limits(msg: PlanRequestMsg, max_values: int):
    """(path, limit, size, most) of each field of ``msg`` over its limit, in table order."""
    for path, limit in REQUEST_LIMITS.items():
        size = len(_field(msg, path))
        most = max_values if limit.max_chars is None else limit.max_chars
        if size > most:
            yield path, limit, size, most


def check_request_limits(msg: PlanRequestMsg, max_values: int = MAX_REQUEST_VALUES) -> None:
    """Raise InvalidRequestError (naming the field) for an oversized request: the first
    field of :data:`REQUEST_LIMITS` over its limit."""
    for path, limit, size, most in _over_limits(msg, max_values):
        if limit.max_chars is None:
            raise InvalidRequestError(limit.code.value, path,
                                      f"{size} values, more than the {most} a "
                                      f"request may carry (max_request_values)")
        raise InvalidRequestError(limit.code.value, path,
                                  f"{size} characters, more than {most}")


def trimmed_request(msg: PlanRequestMsg, max_values: int = MAX_REQUEST_VALUES
                    ) -> PlanRequestMsg:
    """``msg`` for echoing in an answer: oversized arrays emptied, oversized strings cut,
    an oversized terrain profile emptied (:data:`REQUEST_LIMITS`); ``msg`` itself when
    nothing is over (the answer's own request_id field keeps the id in full, so it can
    be matched). ``msg`` is not changed."""
    out = msg
    for path, limit, _, most in list(_over_limits(msg, max_values)):
        if limit.echo_clears is not None:
            out = _replaced(out, limit.echo_clears, type(_field(out, limit.echo_clears))())
        elif limit.max_chars is None:
            out = _replaced(out, path, [])
        else:
            out = _replaced(out, path, _field(out, path)[:most])
    return out


def strip_arrays(msg: PlannedTrajectory) -> PlannedTrajectory:
    """Remove the trajectory from an answer (keep its statistics and error)."""
    msg.num_knots = 0
    for name in ("time", "q", "v", "u", "lambda_normal", "lambda_tangent", "gamma"):
        setattr(msg, name, [])
    return msg


# --------------------------------------------------------------------- results
def _flat(array_2d) -> list[float]:
    if array_2d is None:
        return []
    return np.asarray(array_2d, dtype=float).ravel(order="C").tolist()


def _stamp(stamp) -> Time:
    return stamp if stamp is not None else Time()


def error_trajectory(request_msg: PlanRequestMsg, status: Outcome | str, message: str, *,
                     request_id: str | None = None, stamp=None,
                     frame_id: str = DEFAULT_FRAME_ID) -> PlannedTrajectory:
    """A PlannedTrajectory that carries only an error (no arrays)."""
    out = PlannedTrajectory()
    out.header.stamp = _stamp(stamp)
    out.header.frame_id = request_msg.header.frame_id or frame_id
    out.request_id = request_msg.request_id if request_id is None else request_id
    out.error_code = error_code(status)
    out.error_msg = message
    out.request = request_msg
    out.min_phi = out.distance_impulse_fraction = math.nan
    out.max_phi_under_load = out.friction_cone_excess = math.nan
    out.start_distance = math.nan
    return out


def error_from_exception(request_msg: PlanRequestMsg, exc: InvalidRequestError,
                         **kwargs) -> PlannedTrajectory:
    """The answer to a request the library refused (``exc.field`` is in the message)."""
    return error_trajectory(request_msg, exc.code, str(exc), **kwargs)


def trajectory_from_result(result: PlanResult, request_msg: PlanRequestMsg | None = None, *,
                           stamp=None, frame_id: str = DEFAULT_FRAME_ID) -> PlannedTrajectory:
    """A PlannedTrajectory from a solved (or failed) plan.

    ``request`` echoes the resolved request (every default filled in) with the
    original request's header, so a client can match the answer by request id and
    stamp. q and v are num_knots x nq row-major; u, lambda_normal, gamma
    (num_knots - 1) x nu / nc (one row per interval, as in :class:`PlanResult`);
    lambda_tangent (num_knots - 1) x 2 nc with, per contact, +t then -t.
    """
    header = request_msg.header if request_msg is not None else None
    out = PlannedTrajectory()
    out.header.stamp = _stamp(stamp)
    out.header.frame_id = (header.frame_id if header is not None and header.frame_id
                           else frame_id)
    out.request_id = result.request_id
    out.error_code = error_code(result.status)
    out.error_msg = "" if result.success else f"{result.status}: {result.message}"
    out.request = request_to_msg(result.request, header)
    out.resolved_request_json = result.request.to_json()
    if request_msg is not None:       # not the planner's: echoed for the simulator
        out.request.replay_controller = request_msg.replay_controller
    out.solver_status = result.solver_status
    out.iterations = int(result.iterations)
    out.solve_time = float(result.solve_time)
    out.cost = float(result.cost)
    out.max_complementarity_violation = float(result.max_complementarity_violation)
    out.max_dynamics_residual = float(result.max_dynamics_residual)
    contact = result.contact
    out.min_phi = float(contact.min_phi)
    out.distance_impulse_fraction = float(contact.distance_impulse_fraction)
    out.max_phi_under_load = float(contact.max_phi_under_load)
    out.friction_cone_excess = float(contact.friction_cone_excess)
    start_to_msg(result.start, out)
    out.coordinate_names = list(result.coordinate_names)
    out.control_names = list(result.control_names)
    out.contact_names = list(result.contact_names)
    if result.q is not None:
        q = np.asarray(result.q, dtype=float)
        out.num_knots, out.nq = q.shape
        out.nu = len(result.control_names)
        out.nc = len(result.contact_names)
        out.time = _flat(result.time)
        out.q = _flat(q)
        out.v = _flat(result.v)
        out.u = _flat(result.u)
        out.lambda_normal = _flat(result.lambda_normal)
        pos = np.asarray(result.lambda_tangent_pos, dtype=float)
        neg = np.asarray(result.lambda_tangent_neg, dtype=float)
        tangent = np.empty((pos.shape[0], 2 * pos.shape[1]))
        tangent[:, 0::2], tangent[:, 1::2] = pos, neg
        out.lambda_tangent = _flat(tangent)
        out.gamma = _flat(result.gamma)
        out.force_units = str(result.force_units)
    return out


def start_to_msg(start, out: PlannedTrajectory) -> None:
    """The plan's :class:`~erm_planner.library.StartReport` into ``out``'s start_* fields
    (the note carries the other start's outcome of a ``best`` request)."""
    out.start_source = str(start.source)
    out.start_entry = str(start.entry)
    out.start_distance = float(start.distance)
    note = start.note
    other = start.alternative
    if other:
        note += (f" (other start: {other.get('source')} {other.get('status')}, cost "
                 f"{float(other.get('cost') or math.nan):.6g}, {other.get('iterations')} "
                 f"iterations)")
    out.start_note = note.strip()


def trajectory_layout(msg: PlannedTrajectory) -> dict[str, tuple[int, int]]:
    """(rows, columns) of each array of a PlannedTrajectory, from its num_knots, nq, nu
    and nc (see :func:`trajectory_from_result`): the one statement of the layout that
    :func:`trajectory_arrays` reads and the simulator's plan check
    (:mod:`.plan_check`) holds a plan to."""
    n, nq, nu, nc = int(msg.num_knots), int(msg.nq), int(msg.nu), int(msg.nc)
    m = max(n - 1, 0)
    return {"time": (n, 1), "q": (n, nq), "v": (n, nq), "u": (m, nu),
            "lambda_normal": (m, nc), "lambda_tangent": (m, 2 * nc), "gamma": (m, nc)}


def trajectory_arrays(msg: PlannedTrajectory) -> dict[str, np.ndarray]:
    """The arrays of a PlannedTrajectory, reshaped (see :func:`trajectory_from_result`);
    ValueError naming the first array (in :func:`trajectory_layout` order) whose size
    does not fit. Empty for a message without knots."""
    if int(msg.num_knots) == 0:
        return {}
    shaped = {}
    for name, (rows, cols) in trajectory_layout(msg).items():
        arr = np.asarray(getattr(msg, name), dtype=float)
        if arr.size != rows * cols:
            raise ValueError(f"{name}: expected {rows} x {cols} = {rows * cols} values, "
                             f"got {arr.size}")
        shaped[name] = arr.reshape(rows, cols)
    tangent = shaped.pop("lambda_tangent")
    return {**shaped, "time": shaped["time"].ravel(),
            "lambda_tangent_pos": tangent[:, 0::2].copy(),
            "lambda_tangent_neg": tangent[:, 1::2].copy()}


def result_from_trajectory(msg: PlannedTrajectory) -> PlanResult:
    """A PlanResult (what the simulator replays) from a PlannedTrajectory.

    Its request is the planner's (:func:`resolved_request_of`). The contact arrays'
    units come from the message's ``force_units`` (see :func:`force_units_of`). Raises
    ValueError / InvalidRequestError for a malformed message.
    """
    resolved = resolved_request_of(msg)
    resolved.request_id = msg.request_id
    arrays = trajectory_arrays(msg)
    return PlanResult(
        status=outcome_of(msg.error_code),
        message=msg.error_msg or "converged", request=resolved,
        solver_status=msg.solver_status, iterations=int(msg.iterations),
        solve_time=float(msg.solve_time), cost=float(msg.cost),
        max_complementarity_violation=float(msg.max_complementarity_violation),
        max_dynamics_residual=float(msg.max_dynamics_residual),
        coordinate_names=list(msg.coordinate_names), control_names=list(msg.control_names),
        contact_names=list(msg.contact_names),
        force_units=force_units_of(msg, resolved.force_units),
        contact=ContactDiagnostics(
            min_phi=float(msg.min_phi),
            distance_impulse_fraction=float(msg.distance_impulse_fraction),
            max_phi_under_load=float(msg.max_phi_under_load),
            friction_cone_excess=float(msg.friction_cone_excess)),
        start=StartReport(mode=resolved.start, source=msg.start_source or "cold",
                          entry=msg.start_entry, distance=float(msg.start_distance),
                          note=msg.start_note),
        **arrays)  # type: ignore[arg-type]


def resolved_request_of(msg: PlannedTrajectory) -> ResolvedRequest:
    """The request the plan was solved with: from ``resolved_request_json`` (the
    planner's weights, tracking weights, velocity limits, dynamics form and solve plan;
    nothing resolved again here), a ValueError naming the field when it does not load or
    is of another robot than the echoed request. Only a message without it (recorded
    before the field existed) is resolved again from the echoed ``request`` against this
    process's scenario config."""
    if not msg.resolved_request_json:
        return resolve_request(request_from_msg(msg.request))
    try:
        resolved = ResolvedRequest.from_json(msg.resolved_request_json)
    except ValueError as exc:
        raise ValueError(f"resolved_request_json: {exc}") from None
    if resolved.model != msg.request.model:
        raise ValueError(f"resolved_request_json: model {resolved.model!r} is not the "
                         f"echoed request.model {msg.request.model!r}")
    return resolved


def force_units_of(msg: PlannedTrajectory, default: str | None = None) -> str:
    """What the message's contact arrays hold (``msg.force_units``).

    A message that does not say (empty: recorded before the field existed, or from
    another tool) takes ``default`` (the scenario's); a value that is not one of the
    FORCE_UNITS_* constants raises ValueError.
    """
    units = str(msg.force_units)
    if not units and default is not None:
        return default
    if units not in FORCE_UNITS:
        raise ValueError(f"force_units: expected one of {list(FORCE_UNITS)}, got {units!r}")
    return units


def _duration(seconds: float) -> Duration:
    ns = int(round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def actuated_joints(B, coordinate_names) -> list[int]:
    """Indices of the coordinates the controls act on (rows of B with a nonzero entry),
    in coordinate order: the joints of ~/joint_trajectory."""
    B = np.atleast_2d(np.asarray(B, dtype=float))
    return [i for i in range(len(coordinate_names)) if np.any(B[i] != 0.0)]


# ros2_control's command / state interface names and the JointTrajectoryPoint field
# each one reads.
INTERFACE_FIELDS = {"position": "positions", "velocity": "velocities",
                    "acceleration": "accelerations", "effort": "effort"}
# What a plan's JointTrajectory carries by default: accepted by a position, a velocity
# and an effort joint_trajectory_controller alike (every point needs positions; effort
# is refused unless the controller commands effort).
DEFAULT_TRAJECTORY_INTERFACES = ("position", "velocity")
# A final velocity within this of zero is IPOPT's residual of the at-rest goal, written
# as an exact 0 (the controller refuses a last point whose |velocity| exceeds float32's
# epsilon unless allow_nonzero_velocity_at_trajectory_end).
REST_TOLERANCE = 1e-6
FLOAT32_EPSILON = float(np.finfo(np.float32).eps)


def check_trajectory_interfaces(interfaces) -> tuple[str, ...]:
    """The interface names a JointTrajectory is to carry, validated: a subset of
    position / velocity / acceleration / effort that includes position (the controller
    refuses a point without positions unless allow_integration_in_goal_trajectories)."""
    names = tuple(str(i) for i in interfaces)
    unknown = [n for n in names if n not in INTERFACE_FIELDS]
    if unknown:
        raise ValueError(f"joint_trajectory_interfaces: unknown interface(s) {unknown}; "
                         f"expected a subset of {list(INTERFACE_FIELDS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"joint_trajectory_interfaces: {list(names)} names one twice")
    if "position" not in names:
        raise ValueError("joint_trajectory_interfaces: must include 'position' (the "
                         "joint_trajectory_controller refuses points without positions)")
    return names


def joint_trajectory_from_result(result: PlanResult, B=None, *, stamp=None,
                                 frame_id: str = DEFAULT_FRAME_ID,
                                 interfaces=DEFAULT_TRAJECTORY_INTERFACES
                                 ) -> JointTrajectory:
    """The plan as a JointTrajectory that ros2_control's joint trajectory controller takes.

    ``joint_names``: the ACTUATED coordinates only (rows of ``B`` with a nonzero entry;
    the cart's track, a floating base and the block's z are not joints a controller
    drives); one point per knot, ``time_from_start`` the knot time from the plan's
    start (0, then strictly increasing). ``interfaces`` (controller interface names, see
    :func:`check_trajectory_interfaces`) says which fields the points carry: positions,
    velocities, accelerations ``(v[k+1] - v[k]) / h`` (the backward Euler's) and effort
    ``B u`` on those joints as feed-forward (point k: the control held over
    [t_k, t_k+1); the last point repeats the last control). By default positions and
    velocities: what a position, velocity or effort controller all accept.

    The last point is the goal at rest when the plan ends there: velocities within
    :data:`REST_TOLERANCE` of zero are written as 0 and its accelerations are 0.
    ``stamp``: None or zero (the controller starts on receipt) or the start time.
    Without ``B`` every coordinate is taken as actuated and the effort is ``u`` itself
    (only meaningful when nu == nq).
    """
    fields = {INTERFACE_FIELDS[i] for i in check_trajectory_interfaces(interfaces)}
    out = JointTrajectory()
    out.header.stamp = _stamp(stamp)
    out.header.frame_id = frame_id
    names = list(result.coordinate_names)
    q = np.asarray(result.q, dtype=float)
    v = np.asarray(result.v, dtype=float)
    u = np.asarray(result.u, dtype=float)
    t = np.asarray(result.time, dtype=float)
    if B is not None:
        joints = actuated_joints(B, names)
        effort = (u @ np.asarray(B, dtype=float).T)[:, joints] if u.size else u
    else:
        joints = list(range(len(names)))
        effort = u
    out.joint_names = [names[j] for j in joints]
    accel = np.diff(v, axis=0) / np.diff(t)[:, None] if t.size > 1 else np.zeros_like(v)
    v_end = v[-1, joints] if v.shape[0] else np.zeros(len(joints))
    at_rest = bool(np.all(np.abs(v_end) <= REST_TOLERANCE))
    last = len(t) - 1
    for k, tk in enumerate(t):
        point = JointTrajectoryPoint()
        point.positions = q[k, joints].tolist()
        if "velocities" in fields:
            velocities = v[k, joints]
            if k == last:
                velocities = np.where(np.abs(velocities) <= REST_TOLERANCE, 0.0, velocities)
            point.velocities = velocities.tolist()
        if "accelerations" in fields and accel.shape[0]:
            if k == last and at_rest:
                point.accelerations = [0.0] * len(joints)
            else:
                point.accelerations = accel[min(k, accel.shape[0] - 1), joints].tolist()
        if "effort" in fields and effort.shape[0]:
            point.effort = [float(x) for x in effort[min(k, effort.shape[0] - 1)]]
        point.time_from_start = _duration(float(tk - t[0]))
        out.points.append(point)
    return out


def check_command_interfaces(command_interfaces) -> tuple[str, ...]:
    """A joint_trajectory_controller's ``command_interfaces``, validated as the
    controller validates them (command_interface_type_combinations): effort alone or
    with position; velocity alone or with position; acceleration with position or
    velocity."""
    names = tuple(str(i) for i in command_interfaces)
    if not names or any(n not in INTERFACE_FIELDS for n in names):
        raise ValueError(f"command_interfaces: expected a non-empty subset of "
                         f"{list(INTERFACE_FIELDS)}, got {list(names)}")
    if "velocity" in names and len(names) > 1 and "position" not in names:
        raise ValueError("command_interfaces: 'velocity' is used alone or with 'position'")
    if "acceleration" in names and "velocity" not in names and "position" not in names:
        raise ValueError("command_interfaces: 'acceleration' needs 'velocity' or "
                         "'position'")
    if "effort" in names and not (len(names) == 1
                                  or (len(names) == 2 and "position" in names)):
        raise ValueError("command_interfaces: 'effort' is used alone or with 'position'")
    return names


def _seconds(value) -> float:
    """A builtin_interfaces Time or Duration in seconds."""
    return int(value.sec) + int(value.nanosec) * 1e-9


def _joint_name_problems(names: list, expected_joints, allow_partial_joints_goal: bool,
                         has_points: bool) -> list[str]:
    """The controller's rules on the joint names (and that points are given)."""
    problems = []
    if (expected_joints is not None and not allow_partial_joints_goal
            and len(names) != len(expected_joints)):
        problems.append(f"joints on the trajectory {names} don't match the controller's "
                        f"{list(expected_joints)}")
    if not names:
        problems.append("no joint names")
    if not has_points:
        problems.append("no points")
    if expected_joints is not None:
        for name in names:
            if name not in expected_joints:
                problems.append(f"joint {name!r} is not one of the controller's "
                                f"{list(expected_joints)}")
    if len(set(names)) != len(names):
        problems.append(f"joint names not unique: {names}")
    return problems


def _trajectory_end_problems(msg: JointTrajectory, names: list,
                             allow_nonzero_velocity_at_trajectory_end: bool,
                             now_ns: int | None) -> list[str]:
    """The controller's rules on the last point: at rest, and not ending in the past
    when the header chooses a start time."""
    problems: list[str] = []
    if not msg.points:
        return problems
    if not allow_nonzero_velocity_at_trajectory_end:
        for name, value in zip(names, msg.points[-1].velocities):
            if not abs(value) <= FLOAT32_EPSILON:
                problems.append(f"velocity of the last point of joint {name!r} is not "
                                f"zero: {value!r} (allow_nonzero_velocity_at_trajectory_end"
                                f" is false)")
    start = _seconds(msg.header.stamp)
    if start != 0.0 and now_ns is not None:
        end = start + _seconds(msg.points[-1].time_from_start)
        if end < now_ns * 1e-9:
            problems.append(f"non-zero start time {start:.9f} and the trajectory ends in "
                            f"the past ({end:.9f} < now {now_ns * 1e-9:.9f})")
    return problems


def _point_problems(k: int, point, n: int, interfaces, previous: float,
                    allow_integration_in_goal_trajectories: bool) -> list[str]:
    """The rules on point ``k`` of a trajectory of ``n`` joints whose previous point's
    time_from_start is ``previous``."""
    problems = []
    t = _seconds(point.time_from_start)
    if k > 0 and t <= previous:
        problems.append(f"point {k}: time_from_start {t} does not increase strictly "
                        f"(previous {previous})")
    sizes = {f: len(getattr(point, f)) for f in INTERFACE_FIELDS.values()}
    if allow_integration_in_goal_trajectories:
        if not (sizes["positions"] or sizes["velocities"] or sizes["accelerations"]):
            problems.append(f"point {k}: no positions, velocities or accelerations")
        required: tuple[str, ...] = ()
    else:
        required = ("positions",)
    for field in ("positions", "velocities", "accelerations"):
        if (field in required or sizes[field]) and sizes[field] != n:
            problems.append(f"point {k}: {sizes[field]} {field} for {n} joints")
    if sizes["effort"] and "effort" not in interfaces:
        problems.append(f"point {k}: effort given, which only a controller with the "
                        f"'effort' command interface takes (it has {list(interfaces)})")
    for field in INTERFACE_FIELDS.values():
        if not all(np.isfinite(getattr(point, field))):
            problems.append(f"point {k}: {field} not finite")
    return problems


def joint_trajectory_problems(msg: JointTrajectory, expected_joints=None, *,
                              command_interfaces=("position",),
                              allow_partial_joints_goal: bool = False,
                              allow_nonzero_velocity_at_trajectory_end: bool = False,
                              allow_integration_in_goal_trajectories: bool = False,
                              now_ns: int | None = None) -> list[str]:
    """Why ros2_control's joint_trajectory_controller (Jazzy) would refuse ``msg``
    (empty when it accepts it), for a controller of joints ``expected_joints`` with
    these ``command_interfaces`` and parameters (their defaults are the controller's).

    The rules are those of the controller's ``validate_trajectory_msg``, in its order:
    all the controller's joints unless allow_partial_joints_goal; joint names given and
    each one of the controller's; points given; the last point's velocities within
    float32's epsilon of 0 unless allow_nonzero_velocity_at_trajectory_end; a non-zero
    header stamp (a chosen start time) plus the last time_from_start not before
    ``now_ns`` (when given); time_from_start strictly increasing; every point's
    positions one per joint and velocities / accelerations empty or one per joint
    (allow_integration_in_goal_trajectories: any of the three, each empty or one per
    joint); effort only for a controller that commands effort. Beyond the controller
    (which takes them as they are): joint names unique, no NaN or infinity.
    """
    interfaces = check_command_interfaces(command_interfaces)
    names = list(msg.joint_names)
    problems = _joint_name_problems(names, expected_joints, allow_partial_joints_goal,
                                    bool(msg.points))
    problems += _trajectory_end_problems(msg, names, allow_nonzero_velocity_at_trajectory_end,
                                         now_ns)
    previous = 0.0
    for k, point in enumerate(msg.points):
        problems += _point_problems(k, point, len(names), interfaces, previous,
                                    allow_integration_in_goal_trajectories)
        previous = _seconds(point.time_from_start)
    return problems


def contact_forces_from_result(result: PlanResult, *, stamp=None,
                               frame_id: str = DEFAULT_FRAME_ID):
    """``erm_planner_msgs/ContactForceTrajectory``: the plan's contact forces (N) and
    planned contact modes per knot interval, beside ~/joint_trajectory."""
    from erm_planner_msgs.msg import ContactForceTrajectory

    from ..simulation.tracking import planned_modes

    t = np.asarray(result.time, dtype=float)
    scale = 1.0 / float(np.min(np.diff(t))) if result.force_units == "impulse" else 1.0
    ln = np.asarray(result.lambda_normal, dtype=float) * scale
    ft = (np.asarray(result.lambda_tangent_pos, dtype=float)
          - np.asarray(result.lambda_tangent_neg, dtype=float)) * scale
    out = ContactForceTrajectory()
    out.header.stamp = _stamp(stamp)
    out.header.frame_id = frame_id
    out.request_id = result.request.request_id
    out.contact_names = list(result.contact_names)
    out.time_from_start = (t[:ln.shape[0]] - t[0]).tolist()
    out.normal_force = ln.ravel().tolist()
    out.friction_force = ft.ravel().tolist()
    out.modes = bytes(int(m) for m in planned_modes(result).ravel())
    return out


def feedback_gains_msg(gains, request_id: str, *, stamp=None,
                       frame_id: str = DEFAULT_FRAME_ID, B=None, coordinate_names=None):
    """``erm_planner_msgs/FeedbackGains`` of a :class:`~erm_planner.simulation.tracking.
    TrackingGains` (see the message's comments for the layout).

    With the robot's ``B`` (and ``coordinate_names``) the rows are the EFFORTS of the
    actuated joints, the joints of the plan's JointTrajectory in its order: row j of
    interval k is ``(B K[k])[joint j]``, so ``effort = effort_ff - K_joint (x - x_ref)``
    with the JointTrajectory's feed-forward effort ``B u``; the saturation becomes the
    range of ``B u`` over the controls' box per joint (exact when each joint is driven
    by one control, as on every built-in robot). Without ``B``: the rows are the
    controls ``u`` themselves. The columns are the whole state in ``state_names`` order
    (every coordinate, then every rate), unactuated ones included."""
    from erm_planner_msgs.msg import FeedbackGains

    out = FeedbackGains()
    out.header.stamp = _stamp(stamp)
    out.header.frame_id = frame_id
    out.request_id = request_id
    out.state_names = list(gains.state_names)
    K = np.asarray(gains.K, dtype=float)
    lower = np.asarray(gains.u_lower, dtype=float)
    upper = np.asarray(gains.u_upper, dtype=float)
    control_names = list(gains.control_names)
    if B is not None:
        names = list(coordinate_names)
        joints = actuated_joints(B, names)
        Bj = np.atleast_2d(np.asarray(B, dtype=float))[joints]
        K = np.einsum("ji,kix->kjx", Bj, K)
        low_terms = np.where(Bj > 0, Bj * lower, np.where(Bj < 0, Bj * upper, 0.0))
        high_terms = np.where(Bj > 0, Bj * upper, np.where(Bj < 0, Bj * lower, 0.0))
        lower, upper = low_terms.sum(axis=1), high_terms.sum(axis=1)
        control_names = [names[j] for j in joints]
    out.control_names = control_names
    n, nu, nx = K.shape
    out.num_intervals, out.control_dim, out.state_dim = int(n), int(nu), int(nx)
    t = np.asarray(gains.time, dtype=float)
    out.time_from_start = (t[:n + 1] - t[0]).tolist()
    out.gains = np.ascontiguousarray(K).ravel().tolist()
    out.num_contacts = int(gains.modes.shape[1]) if gains.modes.ndim == 2 else 0
    out.modes = bytes(int(m) for m in np.asarray(gains.modes).ravel())
    out.u_lower = [float(x) for x in lower]
    out.u_upper = [float(x) for x in upper]
    return out


def gains_from_msg(msg) -> np.ndarray:
    """The K matrices of a FeedbackGains message: (num_intervals, control_dim, state_dim)."""
    return np.asarray(msg.gains, dtype=float).reshape(
        int(msg.num_intervals), int(msg.control_dim), int(msg.state_dim))


def ros_name_token(name: str) -> str:
    """``name`` as one token of a ROS topic name (letters, digits, underscores; not
    starting with a digit): a robot's name in its topics."""
    token = re.sub(r"[^A-Za-z0-9_]", "_", str(name)) or "_"
    return f"_{token}" if token[0].isdigit() else token


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))
