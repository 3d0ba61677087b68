"""Replaying planned trajectories under perturbed terrain and recording them to MCAP.

:class:`ReplayEngine` is the simulator node's work without the node: the node
(``erm_simulator``) feeds it the PlannedTrajectory messages it receives, and
``erm-plan replay-mcap FILE.mcap`` feeds it those read from a file. For each plan it

1. rebuilds the :class:`~erm_planner.result.PlanResult` from the message,
2. picks the terrains (:func:`erm_planner.simulation.terrain.terrain_set`: friction
   and height-offset lists, or samples of the plan's own uncertainty with a seed),
3. replays the controls open loop on each (:func:`erm_planner.simulation.simulator.replay`),
4. writes one MCAP file (``<output_dir>/<request_id>.mcap``) and returns one
   ReplayReport per replay.

What the MCAP holds (ROS 2 conventions, see :mod:`.mcap_io`):

==========================================  ==========================================
topic                                       type
==========================================  ==========================================
``/tf_static``                              tf2_msgs/msg/TFMessage: world -> replay_NN, plan
``/erm_planner/goal``                       erm_planner_msgs/msg/PlanRequest (as solved)
``/erm_planner/trajectory``                 erm_planner_msgs/msg/PlannedTrajectory
``/erm_simulator/replay``                   erm_planner_msgs/msg/ReplayReport, one per replay
``/erm_simulator/replay_NN/joint_states``   sensor_msgs/msg/JointState per step: q, v, B u
``/erm_simulator/replay_NN/contact/NAME``   geometry_msgs/msg/WrenchStamped per step:
                                            force.z = normal force, force.x = net friction
                                            (+t minus -t), in N
``/erm_simulator/markers``                  visualization_msgs/msg/MarkerArray frames
==========================================  ==========================================

Standard message types were chosen over a custom "replay state" message so that
Foxglove's plot and 3D panels and ``ros2 topic echo`` read everything without
this package's interfaces; the replays of one plan share a time axis (t = 0 at the
start of the recording), one topic set per replay.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ..simulation.simulator import ReplayResult, get_simulator, replay
from ..simulation.terrain import Terrain, nominal_terrain, parse_values, terrain_set
from . import conversions as conv
from .mcap_io import McapRecorder, now_ns, read_messages
from .visualization import FrameBuilder, static_transforms

PAPER_FRICTIONS = "0.3:0.7:10"     # the paper's block study: linspace(0.3, 0.7, 10)

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
PLAN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
REPORT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

TOPIC_GOAL = "/erm_planner/goal"
TOPIC_TRAJECTORY = "/erm_planner/trajectory"
TOPIC_REPLAY = "/erm_simulator/replay"
TOPIC_MARKERS = "/erm_simulator/markers"
TOPIC_TF_STATIC = "/tf_static"


class SkipPlan(Exception):
    """A plan that is not replayed (failed plan, no trajectory); the text says why."""


@dataclass
class ReplaySettings:
    """How plans are replayed (the simulator node's parameters)."""

    frictions: str = PAPER_FRICTIONS      # "a:b:n", "a,b,c" or "" (the plan's mean)
    height_offsets: str = ""              # added to the plan's mean height; "" = none
    samples: int = 0                      # > 0: draw the unlisted quantities
    seed: int = 0
    dt: float = 0.0                       # simulation step (0 = the plan's knot step)
    output_dir: str = "out"
    record_mcap: bool = True
    marker_period: float = 0.02           # s of simulated time between marker frames
    lane_spacing: float = 1.5             # m between the replays' frames (y)
    max_marker_lanes: int = 20
    frame_id: str = "world"
    replay_failed_plans: bool = False

    def validate(self):
        for name in ("frictions", "height_offsets"):
            try:
                parse_values(getattr(self, name))
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from None
        if self.samples < 0:
            raise ValueError(f"samples: must be >= 0, got {self.samples}")
        if (self.samples and parse_values(self.frictions) is not None
                and parse_values(self.height_offsets) is not None):
            raise ValueError("samples: frictions and height_offsets are both listed, "
                             "nothing is left to sample (clear one of them)")


@dataclass
class ReplayBatch:
    """What one plan's replays produced."""

    request_id: str
    reports: list[ReplayReport]
    results: list[ReplayResult]
    mcap_path: str = ""
    errors: list[str] = field(default_factory=list)


def safe_name(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("._")
    return name or "plan"


def _time_msg(ns: int):
    return conv.ns_to_stamp(ns)


class ReplayEngine:
    """Replays PlannedTrajectory messages (see the module doc)."""

    def __init__(self, settings: ReplaySettings, *, clock_ns: Callable[[], int] = now_ns,
                 log: Callable[[str], None] | None = None):
        settings.validate()
        self.settings = settings
        self.clock_ns = clock_ns
        self.log = log or (lambda text: None)

    # -------------------------------------------------------------- terrains
    def terrains(self, plan) -> list[Terrain]:
        s = self.settings
        req = plan.request
        return terrain_set(nominal_terrain(req), parse_values(s.frictions),
                           parse_values(s.height_offsets), samples=int(s.samples),
                           seed=int(s.seed), friction_sigma=float(req.get("friction_sigma", 0)),
                           height_sigma=float(req.get("height_sigma", 0)))

    # -------------------------------------------------------------- one plan
    def process(self, msg: PlannedTrajectory, mcap_path: str | Path | None = None
                ) -> ReplayBatch:
        """Replay ``msg`` on every configured terrain; record and report.

        Raises :class:`SkipPlan` for a plan that is not to be replayed and
        ValueError for a malformed message.
        """
        s = self.settings
        if msg.error_code != PlannedTrajectory.NONE and not s.replay_failed_plans:
            raise SkipPlan(f"plan {msg.request_id!r} has error_code "
                           f"{conv.error_code_name(msg.error_code)} ({msg.error_msg}); "
                           f"not replayed (replay_failed_plans is false)")
        if msg.num_knots < 2:
            raise SkipPlan(f"plan {msg.request_id!r} has no trajectory to replay "
                           f"({conv.error_code_name(msg.error_code)}: {msg.error_msg})")
        plan = conv.result_from_trajectory(msg)
        terrains = self.terrains(plan)
        if s.record_mcap:
            path = Path(mcap_path) if mcap_path else \
                Path(s.output_dir) / f"{safe_name(msg.request_id)}.mcap"
            path = path.resolve()
        else:
            path = None
        base_ns = self.clock_ns()
        results, errors, used = [], [], []
        dt = s.dt if s.dt > 0 else None
        for index, terrain in enumerate(terrains):
            try:
                results.append(replay(plan, terrain, dt))
                used.append(index)
            except Exception as exc:  # noqa: BLE001 - one bad terrain does not stop the rest
                errors.append(f"replay {index} on {terrain.label()}: {exc}")
        finished = self.clock_ns()
        reports = [self._report(msg, plan, r, i, str(path) if path else "", finished)
                   for i, r in zip(used, results)]
        batch = ReplayBatch(msg.request_id, reports, results, str(path) if path else "", errors)
        if path is not None:
            self._record(path, msg, plan, results, used, reports, base_ns)
        return batch

    def _report(self, msg, plan, result: ReplayResult, index: int, path: str,
                stamp_ns: int) -> ReplayReport:
        report = ReplayReport()
        report.header.stamp = _time_msg(stamp_ns)
        report.header.frame_id = self.settings.frame_id
        report.request_id = msg.request_id
        report.method = str(plan.request.get("method", ""))
        report.replay_index = int(index)
        report.friction = float(result.terrain.friction)
        report.height_offset = float(result.terrain.height)
        report.final_state = [float(x) for x in result.final_state]
        report.final_position_error = float(result.final_position_error)
        report.lcp_failures = len(result.lcp_failures)
        report.lcp_failure_times = [float(t) for t, _ in result.lcp_failures]
        report.mcap_path = path
        return report

    # -------------------------------------------------------------- recording
    def _record(self, path: Path, msg: PlannedTrajectory, plan, results, used, reports,
                base_ns: int):
        s = self.settings
        model_name = plan.request["model"]
        model = get_simulator(model_name).model
        B = np.asarray(model.B, dtype=float)
        lanes = [(f"replay_{i:02d}", (k + 1) * s.lane_spacing)
                 for k, i in enumerate(used[:s.max_marker_lanes])]
        rec = McapRecorder(path, metadata={"request_id": msg.request_id, "model": model_name,
                                           "method": plan.request.get("method", ""),
                                           "replays": len(results)})
        try:
            stamp0 = _time_msg(base_ns)
            rec.channel(TOPIC_TF_STATIC, "tf2_msgs/msg/TFMessage", LATCHED)
            rec.write(TOPIC_TF_STATIC, static_transforms(
                [("plan", 0.0)] + lanes, s.frame_id, stamp0), base_ns)
            rec.channel(TOPIC_GOAL, "erm_planner_msgs/msg/PlanRequest", STREAM_QOS)
            rec.write(TOPIC_GOAL, msg.request, base_ns)
            rec.channel(TOPIC_TRAJECTORY, "erm_planner_msgs/msg/PlannedTrajectory", PLAN_QOS)
            rec.write(TOPIC_TRAJECTORY, msg, base_ns)

            names = list(model.coordinate_names)
            for index, result in zip(used, results):
                prefix = f"/erm_simulator/replay_{index:02d}"
                rec.channel(f"{prefix}/joint_states", "sensor_msgs/msg/JointState", STREAM_QOS)
                contact_topics = [f"{prefix}/contact/{c}" for c in model.contact_names]
                for topic in contact_topics:
                    rec.channel(topic, "geometry_msgs/msg/WrenchStamped", STREAM_QOS)
                effort = np.asarray(result.u, dtype=float) @ B.T
                for k, t in enumerate(result.time):
                    t_ns = base_ns + int(round(float(t) * 1e9))
                    if not np.all(np.isfinite(result.q[k])):
                        break
                    js = JointState()
                    js.header.stamp = _time_msg(t_ns)
                    js.header.frame_id = f"replay_{index:02d}"
                    js.name = names
                    js.position = result.q[k].tolist()
                    js.velocity = result.v[k].tolist()
                    if effort.shape[0]:
                        js.effort = effort[min(k, effort.shape[0] - 1)].tolist()
                    rec.write(f"{prefix}/joint_states", js, t_ns)
                    if k < result.lambda_normal.shape[0]:
                        for c, topic in enumerate(contact_topics):
                            w = WrenchStamped()
                            w.header = js.header
                            w.wrench.force.z = _finite(result.lambda_normal[k, c])
                            w.wrench.force.x = _finite(result.lambda_tangent[k, c, 0]
                                                       - result.lambda_tangent[k, c, 1])
                            rec.write(topic, w, t_ns)

            rec.channel(TOPIC_MARKERS, "visualization_msgs/msg/MarkerArray", STREAM_QOS)
            for t_ns, frame in self._marker_frames(model, plan, results, used, base_ns):
                rec.write(TOPIC_MARKERS, frame, t_ns)

            rec.channel(TOPIC_REPLAY, "erm_planner_msgs/msg/ReplayReport", REPORT_QOS)
            end_ns = base_ns + int(round(float(plan.time[-1]) * 1e9))
            for report in reports:
                rec.write(TOPIC_REPLAY, report,
                          max(conv.stamp_to_ns(report.header.stamp), end_ns + 1))
            rec.close()
        except BaseException:
            rec.abort()
            raise

    def _marker_frames(self, model, plan, results, used, base_ns: int):
        s = self.settings
        horizon = float(plan.time[-1])
        period = s.marker_period if s.marker_period > 0 else (results[0].dt if results else
                                                              horizon)
        frames = int(math.floor(horizon / period + 1e-9)) + 1
        times = np.minimum(np.arange(frames) * period, horizon)
        if times[-1] < horizon - 1e-9:
            times = np.append(times, horizon)
        xs = [np.nanmin(plan.q[:, 0]), np.nanmax(plan.q[:, 0])]
        for r in results:
            xs += [np.nanmin(r.q[:, 0]), np.nanmax(r.q[:, 0])]
        x0, x1 = float(np.nanmin(xs)) - 1.0, float(np.nanmax(xs)) + 1.0
        goal_x = float(plan.request["goal_state"][0])
        frictions = [r.terrain.friction for r in results] or [plan.request["friction_mean"]]
        builder = FrameBuilder(plan.request["model"], model.parameters, (x0, x1), goal_x,
                               (min(frictions), max(frictions)))
        nominal = nominal_terrain(plan.request)
        lanes = list(zip(used, results))[:s.max_marker_lanes]
        for t in times:
            t_ns = base_ns + int(round(float(t) * 1e9))
            stamp = _time_msg(t_ns)
            markers = []
            q_plan = np.array([np.interp(t, plan.time, plan.q[:, j])
                               for j in range(plan.q.shape[1])])
            k_plan = min(int(np.searchsorted(plan.time, t, side="right")) - 1,
                         plan.lambda_normal.shape[0] - 1)
            markers += builder.lane(
                "plan", stamp, q_plan, _contacts(model, q_plan),
                plan.lambda_normal[max(k_plan, 0)] > 1e-6, height=nominal.height,
                friction=nominal.friction,
                label=f"plan ({plan.request.get('method')}) mu={nominal.friction:.3g}",
                ghost=True)
            for index, r in lanes:
                k = min(int(np.searchsorted(r.time, t + 1e-12, side="right")) - 1,
                        r.q.shape[0] - 1)
                q = r.q[k]
                if not np.all(np.isfinite(q)):
                    continue
                active = r.lambda_normal[min(k, r.lambda_normal.shape[0] - 1)] > 1e-6
                markers += builder.lane(
                    f"replay_{index:02d}", stamp, q, _contacts(model, q), active,
                    height=r.terrain.height, friction=r.terrain.friction,
                    label=f"#{index} mu={r.terrain.friction:.3g} h={r.terrain.height:+.3g}")
            yield t_ns, MarkerArray(markers=markers)

    # -------------------------------------------------------------- files
    @staticmethod
    def plans_in_mcap(path: str | Path) -> list[PlannedTrajectory]:
        """Every PlannedTrajectory recorded in an MCAP file, in log-time order."""
        return [m for _topic, _t, m in read_messages(path, PlannedTrajectory)]

    @staticmethod
    def requests_in_mcap(path: str | Path) -> list[PlanRequest]:
        return [m for _topic, _t, m in read_messages(path, PlanRequest)]


def _finite(x) -> float:
    x = float(x)
    return x if math.isfinite(x) else 0.0


def _contacts(model, q) -> list:
    p = np.asarray(model.contact_positions(q), dtype=float)
    return [p[:, c] for c in range(p.shape[1])]


def spread_summary(reports: list[ReplayReport]) -> dict:
    """Mean / min / max / spread (max - min) of the final position errors."""
    errors = np.array([r.final_position_error for r in reports], dtype=float)
    finite = errors[np.isfinite(errors)]
    if not finite.size:
        return {"count": len(reports), "finite": 0}
    return {"count": len(reports), "finite": int(finite.size), "mean": float(finite.mean()),
            "min": float(finite.min()), "max": float(finite.max()),
            "spread": float(finite.max() - finite.min()),
            "lcp_failures": int(sum(r.lcp_failures for r in reports))}
