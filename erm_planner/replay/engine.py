"""Replaying planned trajectories under perturbed terrain and recording them to MCAP.

:class:`ReplayEngine` is the simulator node's work without the node: the node
(``erm_simulator``) feeds it the PlannedTrajectory messages it receives, and
``erm-plan replay-mcap FILE.mcap`` feeds it those read from a file. For each plan it

1. rebuilds the :class:`~erm_planner.result.PlanResult` from the message,
2. picks the terrains (:func:`erm_planner.simulation.terrain.terrain_set`: friction
   and height-offset lists, or samples of the plan's own uncertainty with a seed),
3. replays the controls on each, open loop and / or under the plan's TVLQR (setting
   ``controller``; :func:`erm_planner.simulation.simulator.replay`),
4. writes one MCAP file (``<output_dir>/<safe id>-<id hash>.mcap``, or a bag folder of
   that name with ``bag_folder``) and returns one
   ReplayReport per replay.

What the MCAP holds (ROS 2 conventions, see :mod:`erm_planner.recording.mcap_io`):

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

With ``controller: both`` (or ``tvlqr``) the closed-loop replays (the plan's TVLQR,
:mod:`erm_planner.simulation.tracking`) are recorded under ``/erm_simulator/closed_NN/``
in frames ``closed_NN``, and their reports carry ``controller: tvlqr``.

Message order (``mcap_message_order``): ``log_time`` (default) simulates the plan's
replays first, then writes the plan and request, every replay's states and forces and
the marker frames merged by log time, then the reports: log times never go back
within the file (``mcap doctor --strict-message-order``). ``replay`` streams instead:
each replay's states and forces as soon as that replay is simulated (log times go back
between replays), then the marker frames and the reports. Either way (see
:class:`~erm_planner.recording.mcap_io.McapRecorder`) a chunk is closed after the plan,
when it is full or old, and (``replay``) after each replay, so a simulator killed
mid-recording leaves a file whose every message up to its last closed chunk reads back.
``bag_folder`` records into ``<output_dir>/<name>/`` with a rosbag2 ``metadata.yaml``
(:mod:`erm_planner.recording.bag`).
A recording that cannot be written (an unwritable or full ``output_dir``) costs only
the file: the replays go on, the reports are published with an empty ``mcap_path``
and the batch carries the error.

Standard message types were chosen over a custom "replay state" message so that
Foxglove's plot and 3D panels and ``ros2 topic echo`` read everything without
this package's interfaces; the replays of one plan share a time axis (t = 0 at the
start of the recording), one topic set per replay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Callable

import numpy as np
from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest, ReplayReport
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ..ids import file_stem, shown_id
from ..robots import get_robot, robot_names
from ..simulation.outcomes import outcome_summary, success_rate
from ..simulation.simulator import ReplayResult, get_simulator, replay
from ..simulation.terrain import (Terrain, nominal_terrain, parse_values,
                                  profile_terrain_set, terrain_set)
from ..ros import conversions as conv
from ..ros.plan_check import PlanRefused, check_plan
from ..recording.mcap_io import (DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_PERIOD, McapRecorder,
                                 now_ns, read_messages)
from ..ros.qos import PLAN_QOS, REPORT_QOS, STREAM_QOS, TF_STATIC_QOS
from ..ros.visualization import FrameBuilder, static_transforms

PAPER_FRICTIONS = "0.3:0.7:10"     # the paper's block study: linspace(0.3, 0.7, 10)

TOPIC_GOAL = "/erm_planner/goal"
TOPIC_TRAJECTORY = "/erm_planner/trajectory"
TOPIC_REPLAY = "/erm_simulator/replay"
TOPIC_MARKERS = "/erm_simulator/markers"
TOPIC_TF_STATIC = "/tf_static"


CONTROLLER_CHOICES = ("open-loop", "tvlqr", "both")
MESSAGE_ORDERS = ("log_time", "replay")


def lane_name(index: int, controller: str = "open-loop") -> str:
    """The frame / topic namespace of replay ``index``: replay_NN, closed_NN (TVLQR)."""
    return f"{'closed' if controller == 'tvlqr' else 'replay'}_{index:02d}"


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
    mcap_chunk_size: int = DEFAULT_CHUNK_SIZE     # bytes of messages per MCAP chunk
    mcap_flush_period: float = DEFAULT_FLUSH_PERIOD   # s a chunk may stay open
    # "open-loop", "tvlqr" (closed loop only) or "both" (each terrain open and closed
    # loop, reports side by side)
    controller: str = "open-loop"
    # "log_time": replays simulated first, then every message written in log-time
    # order (what mcap doctor --strict-message-order and rosbag2 want); "replay": each
    # replay written as soon as simulated (log times go back between replays)
    mcap_message_order: str = "log_time"
    # record each plan into a rosbag2 bag folder <output_dir>/<name>/<name>.mcap with
    # metadata.yaml beside it (what ros2 bag info / play open)
    bag_folder: bool = False
    # the robot's joint limits as stops in the simulator's LCP (simulation/simulator.py)
    joint_stops: bool = False
    # each replay starts on the ground it replays, not at the plan's first state
    # (simulation/start.py)
    start_on_terrain: bool = False

    def validate(self):
        for name in ("frictions", "height_offsets"):
            try:
                parse_values(getattr(self, name))
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from None
        if self.samples < 0:
            raise ValueError(f"samples: must be >= 0, got {self.samples}")
        if self.controller not in CONTROLLER_CHOICES:
            raise ValueError(f"controller: expected one of {CONTROLLER_CHOICES}, "
                             f"got {self.controller!r}")
        if self.mcap_message_order not in MESSAGE_ORDERS:
            raise ValueError(f"mcap_message_order: expected one of {MESSAGE_ORDERS}, "
                             f"got {self.mcap_message_order!r}")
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
    mcap_path: str = ""                 # "" when nothing (complete) was recorded
    errors: list[str] = field(default_factory=list)
    recording_error: str = ""           # why the MCAP file could not be written
    interrupted: bool = False           # stopped early (shutdown): fewer replays


def safe_name(text: str) -> str:
    """The file name stem of request id ``text`` (see :func:`erm_planner.ids.file_stem`:
    unique per id, bounded in length)."""
    return file_stem(text)


def unused_path(path: Path, folder: bool = False) -> Path:
    """``path``, or ``<stem>.<n><suffix>`` (n = 1, 2, ...) if it exists: never an overwrite.
    ``folder``: ``path`` names a bag folder (taken when it exists at all)."""
    candidate, n = path, 0
    while candidate.exists() if folder else candidate.is_file():
        n += 1
        candidate = path.with_name(f"{path.stem}.{n}{path.suffix}")
    return candidate


def _time_msg(ns: int):
    return conv.ns_to_stamp(ns)


class ReplayEngine:
    """Replays PlannedTrajectory messages (see the module doc)."""

    def __init__(self, settings: ReplaySettings, *, clock_ns: Callable[[], int] = now_ns,
                 log: Callable[[str], None] | None = None, live=None):
        settings.validate()
        self.settings = settings
        self.clock_ns = clock_ns
        self.log = log or (lambda text: None)
        self.live = live        # a .live.LiveView: replays streamed to Foxglove too

    # -------------------------------------------------------------- terrains
    def terrains(self, plan) -> list[Terrain]:
        s = self.settings
        req = plan.request
        profile = req.profile
        if profile is not None:     # whole profiles sampled from the plan's, or lists
            return profile_terrain_set(profile, parse_values(s.frictions),
                                       parse_values(s.height_offsets), samples=int(s.samples),
                                       seed=int(s.seed),
                                       height_distribution=req.height_distribution,
                                       friction_distribution=req.friction_distribution)
        return terrain_set(nominal_terrain(req), parse_values(s.frictions),
                           parse_values(s.height_offsets), samples=int(s.samples),
                           seed=int(s.seed), friction_sigma=req.friction_sigma,
                           height_sigma=req.height_sigma,
                           friction_distribution=req.friction_distribution,
                           height_distribution=req.height_distribution)

    # -------------------------------------------------------------- one plan
    def process(self, msg: PlannedTrajectory, mcap_path: str | Path | None = None,
                should_stop: Callable[[], bool] | None = None) -> ReplayBatch:
        """Replay ``msg`` on every configured terrain; record and report.

        Raises :class:`SkipPlan` for a plan that is not to be replayed and
        ValueError for a malformed message. A recording that fails (disk full,
        unwritable directory) does not raise: see ``ReplayBatch.recording_error``.
        ``should_stop`` (polled between replays and marker frames) ends the work
        early with the recording finalized as ``interrupted``.
        """
        stop = should_stop or (lambda: False)
        self._check_replayable(msg)
        plan = conv.result_from_trajectory(msg)
        loops = self.controllers(msg)
        terrains = self.terrains(plan)
        path = self._recording_path(msg, mcap_path) if self.settings.record_mcap else None
        base_ns = self.clock_ns()
        batch = ReplayBatch(msg.request_id, [], [])
        model = get_simulator(plan.request.model).model
        rec = self._open(path, msg, plan, terrains, base_ns, batch) if path else None

        results, used, rec = self._replay_terrains(plan, model, terrains, loops, batch, rec,
                                                   base_ns, stop)
        streamed = self.settings.mcap_message_order == "replay"
        if rec is not None and not streamed:
            rec = self._guard(rec, batch, self._record_ordered, rec, model, plan, results,
                              used, base_ns, stop)
        if self.live is not None and results:
            try:
                self._stream_live(model, plan, results, used, base_ns, stop,
                                  self._lanes(len(terrains), loops))
            except Exception as exc:
                batch.errors.append(f"live view: {exc}")
        finished = self.clock_ns()
        reports = [self._report(msg, plan, r, i, str(path) if rec is not None else "",
                                finished) for i, r in zip(used, results)]
        rec = self._finish_recording(rec, batch, model, plan, results, used, reports,
                                     len(terrains), base_ns, stop)
        if rec is not None:
            batch.mcap_path = str(path)
        else:
            for report in reports:
                report.mcap_path = ""
        batch.reports, batch.results = reports, results
        return batch

    def _check_replayable(self, msg: PlannedTrajectory) -> None:
        """Raise SkipPlan for a plan not to be replayed (a failed plan unless
        replay_failed_plans, no trajectory), PlanRefused for an unknown model and
        ValueError for a malformed one."""
        if msg.error_code != PlannedTrajectory.NONE and not self.settings.replay_failed_plans:
            raise SkipPlan(f"plan {shown_id(msg.request_id)!r} has error_code "
                           f"{conv.error_code_name(msg.error_code)} ({msg.error_msg}); "
                           f"not replayed (replay_failed_plans is false)")
        if msg.num_knots < 2:
            raise SkipPlan(f"plan {shown_id(msg.request_id)!r} has no trajectory to replay "
                           f"({conv.error_code_name(msg.error_code)}: {msg.error_msg})")
        if msg.request.model not in robot_names():
            raise PlanRefused(f"request.model: unknown model {msg.request.model[:64]!r}")
        check_plan(msg, *get_robot(msg.request.model).dimensions)

    def _recording_path(self, msg: PlannedTrajectory, mcap_path: str | Path | None) -> Path:
        """Where the plan's recording goes: ``mcap_path``, else a new name under
        output_dir (a bag folder <name>/<name>.mcap when bag_folder)."""
        s = self.settings
        name = safe_name(msg.request_id)
        if mcap_path:
            path = Path(mcap_path)
        elif s.bag_folder:                # <name>/<name>.mcap beside metadata.yaml
            folder = unused_path(Path(s.output_dir) / name, folder=True)
            path = folder / f"{folder.name}.mcap"
        else:
            path = unused_path(Path(s.output_dir) / f"{name}.mcap")
        return path.parent.resolve() / path.name

    def _replay_terrains(self, plan, model, terrains, loops: list[str], batch: ReplayBatch,
                         rec, base_ns: int, stop: Callable[[], bool]):
        """Replay ``plan`` on each terrain under each controller of ``loops`` (a
        replay that raises is noted in ``batch.errors``), recording each as it ends
        when the messages go in replay order. Returns the results, the terrain index
        of each, and the recording (None once it failed)."""
        s = self.settings
        results, used = [], []
        dt = s.dt if s.dt > 0 else None
        streamed = s.mcap_message_order == "replay"
        gains = None
        for index, terrain in enumerate(terrains):
            if stop():
                batch.interrupted = True
                break
            for controller in loops:
                try:
                    if controller == "tvlqr" and gains is None:
                        from ..simulation.tracking import tvlqr
                        gains = tvlqr(plan, model)
                    result = replay(plan, terrain, dt,
                                    controller=gains if controller == "tvlqr" else None,
                                    joint_stops=s.joint_stops,
                                    start_on_terrain=s.start_on_terrain)
                except Exception as exc:
                    batch.errors.append(f"replay {index} ({controller}) on "
                                        f"{terrain.label()}: {exc}")
                    continue
                results.append(result)
                used.append(index)
                if rec is not None and streamed:
                    rec = self._guard(rec, batch, self._record_replay, rec, model, index,
                                      result, base_ns)
        return results, used, rec

    def _finish_recording(self, rec, batch: ReplayBatch, model, plan, results, used, reports,
                          n_terrains: int, base_ns: int, stop: Callable[[], bool]):
        """Write the reports (and, in replay order, the end of the recording), close it
        as complete or interrupted and write a bag folder's metadata. Returns the
        recording, None when there is none or it failed."""
        s = self.settings
        if rec is not None and s.mcap_message_order == "replay":
            rec = self._guard(rec, batch, self._record_end, rec, model, plan, results, used,
                              reports, base_ns, stop)
        elif rec is not None:
            rec = self._guard(rec, batch, self._record_reports, rec, plan, reports, base_ns)
        if rec is not None:
            status = "interrupted" if batch.interrupted else "complete"
            rec = self._guard(rec, batch, rec.close, status, replays=len(results),
                              replays_planned=n_terrains)
        if rec is not None and s.bag_folder:
            from ..recording.bag import write_bag_metadata
            rec = self._guard(rec, batch, write_bag_metadata, rec.path)
        return rec

    def _lanes(self, n_terrains: int, loops: list[str]) -> list[tuple[str, float]]:
        """(frame name, y offset) of each drawn replay: terrain by terrain (the first
        ``max_marker_lanes``), each under every controller of ``loops``; the recording's
        and the live view's transforms."""
        s = self.settings
        return [(lane_name(i, c), (len(loops) * i + j + 1) * s.lane_spacing)
                for i in range(min(n_terrains, s.max_marker_lanes))
                for j, c in enumerate(loops)]

    def _open(self, path: Path, msg, plan, terrains, base_ns: int, batch: ReplayBatch):
        """Start the recording: the transforms, the request and the plan (one chunk)."""
        s = self.settings
        try:
            rec = McapRecorder(path, metadata={"request_id": conv.answer_id(msg.request_id),
                                               "model": plan.request.model,
                                               "method": plan.request.method,
                                               "replays": len(terrains)},
                               chunk_size=s.mcap_chunk_size, flush_period=s.mcap_flush_period)
        except Exception as exc:
            batch.recording_error = (f"MCAP file {str(path)!r} not written: cannot create it: "
                                     f"{exc}")
            return None
        lanes = self._lanes(len(terrains), self.controllers(msg))

        def header():
            stamp0 = _time_msg(base_ns)
            rec.channel(TOPIC_TF_STATIC, "tf2_msgs/msg/TFMessage", TF_STATIC_QOS)
            rec.write(TOPIC_TF_STATIC, static_transforms(
                [("plan", 0.0)] + lanes, s.frame_id, stamp0), base_ns)
            rec.channel(TOPIC_GOAL, "erm_planner_msgs/msg/PlanRequest", STREAM_QOS)
            rec.write(TOPIC_GOAL, msg.request, base_ns)
            rec.channel(TOPIC_TRAJECTORY, "erm_planner_msgs/msg/PlannedTrajectory", PLAN_QOS)
            rec.write(TOPIC_TRAJECTORY, msg, base_ns)
            rec.checkpoint()
        return self._guard(rec, batch, header)

    def _guard(self, rec: McapRecorder, batch: ReplayBatch, fn, *args, **kwargs):
        """Run a recording step; on failure end the recording (not the replays)."""
        try:
            fn(*args, **kwargs)
            return rec
        except Exception as exc:
            written = rec.messages
            try:
                rec.abort()
            except OSError:
                pass
            batch.recording_error = (
                f"MCAP file {str(rec.path)!r} incomplete: writing failed after {written} "
                f"messages: {exc}; what it holds up to its last complete chunk is readable")
            return None

    def controllers(self, msg) -> list[str]:
        """The controllers each terrain of ``msg`` (a PlannedTrajectory) is replayed
        under: its request's ``replay_controller`` when set (per plan), else the
        ``controller`` setting; "both" is open loop, then the TVLQR. An unknown
        ``replay_controller`` raises ValueError (the plan is refused, logged)."""
        choice = str(getattr(msg.request, "replay_controller", "") or "") \
            or self.settings.controller
        if choice not in CONTROLLER_CHOICES:
            raise ValueError(f"request.replay_controller: expected one of "
                             f"{CONTROLLER_CHOICES} or empty, got {choice!r}")
        return ["open-loop", "tvlqr"] if choice == "both" else [choice]

    def _record_replay(self, rec: McapRecorder, model, index: int, result: ReplayResult,
                       base_ns: int):
        """One replay's joint states and contact wrenches, then a checkpoint."""
        for topic, t_ns, msg in self._replay_messages(rec, model, index, result, base_ns):
            rec.write(topic, msg, t_ns)
        rec.checkpoint()

    def _record_ordered(self, rec: McapRecorder, model, plan, results, used, base_ns: int,
                        stop: Callable[[], bool]):
        """Every replay's messages and the marker frames, merged in log-time order."""
        import heapq

        streams = [self._replay_messages(rec, model, i, r, base_ns)
                   for i, r in zip(used, results)]
        rec.channel(TOPIC_MARKERS, "visualization_msgs/msg/MarkerArray", STREAM_QOS)
        if results:
            streams.append((TOPIC_MARKERS, t_ns, frame) for t_ns, frame in
                           self._marker_frames(model, plan, results, used, base_ns))
        for topic, t_ns, msg in heapq.merge(*streams, key=lambda item: item[1]):
            if topic == TOPIC_MARKERS and stop():
                break
            rec.write(topic, msg, t_ns)
        rec.checkpoint()

    def _stream_live(self, model, plan, results, used, base_ns: int, stop, lanes):
        """The replays' joint states and the marker frames to the live view, in time order
        (``lanes``: as the recording's transforms, :meth:`_lanes`)."""
        import heapq

        B = np.asarray(model.B, dtype=float)
        names = list(model.coordinate_names)
        streams = []
        for index, result in zip(used, results):
            lane = lane_name(index, result.controller)
            prefix = f"/erm_simulator/{lane}"
            streams.append(
                (topic, t_ns, msg) for topic, t_ns, msg in
                self._replay_stream(result, names, B, [], prefix, lane, base_ns)
                if topic.endswith("/joint_states"))
        streams.append((TOPIC_MARKERS, t_ns, frame) for t_ns, frame in
                       self._marker_frames(model, plan, results, used, base_ns))
        types = {TOPIC_MARKERS: "visualization_msgs/msg/MarkerArray"}
        self.live.log(TOPIC_TF_STATIC, "tf2_msgs/msg/TFMessage",
                      static_transforms([("plan", 0.0)] + lanes, self.settings.frame_id,
                                        _time_msg(base_ns)), base_ns)
        self.live.stream(((topic, types.get(topic, "sensor_msgs/msg/JointState"), t_ns, msg)
                          for topic, t_ns, msg in heapq.merge(*streams,
                                                              key=lambda item: item[1])),
                         should_stop=stop)

    def _record_reports(self, rec: McapRecorder, plan, reports, base_ns: int):
        rec.channel(TOPIC_REPLAY, "erm_planner_msgs/msg/ReplayReport", REPORT_QOS)
        end_ns = base_ns + int(round(float(plan.time[-1]) * 1e9))
        times = [max(conv.stamp_to_ns(r.header.stamp), end_ns + 1) for r in reports]
        for t_ns, report in sorted(zip(times, reports), key=lambda item: item[0]):
            rec.write(TOPIC_REPLAY, report, t_ns)

    def _replay_messages(self, rec: McapRecorder, model, index: int, result: ReplayResult,
                         base_ns: int):
        """(topic, log time, message) of one replay's joint states and wrenches, in time
        order (a generator; registers the channels first)."""
        B = np.asarray(model.B, dtype=float)
        names = list(model.coordinate_names)
        lane = lane_name(index, result.controller)
        prefix = f"/erm_simulator/{lane}"
        rec.channel(f"{prefix}/joint_states", "sensor_msgs/msg/JointState", STREAM_QOS)
        contact_topics = [f"{prefix}/contact/{c}" for c in model.contact_names]
        for topic in contact_topics:
            rec.channel(topic, "geometry_msgs/msg/WrenchStamped", STREAM_QOS)
        return self._replay_stream(result, names, B, contact_topics, prefix, lane, base_ns)

    @staticmethod
    def _replay_stream(result, names, B, contact_topics, prefix, lane, base_ns):
        effort = np.asarray(result.u, dtype=float) @ B.T
        for k, t in enumerate(result.time):
            t_ns = base_ns + int(round(float(t) * 1e9))
            if not np.all(np.isfinite(result.q[k])):
                break
            js = JointState()
            js.header.stamp = _time_msg(t_ns)
            js.header.frame_id = lane
            js.name = names
            js.position = result.q[k].tolist()
            js.velocity = result.v[k].tolist()
            if effort.shape[0]:
                js.effort = effort[min(k, effort.shape[0] - 1)].tolist()
            yield f"{prefix}/joint_states", t_ns, js
            if k < result.lambda_normal.shape[0]:
                for c, topic in enumerate(contact_topics):
                    w = WrenchStamped()
                    w.header = js.header
                    w.wrench.force.z = _finite(result.lambda_normal[k, c])
                    w.wrench.force.x = _finite(result.lambda_tangent[k, c, 0]
                                               - result.lambda_tangent[k, c, 1])
                    yield topic, t_ns, w

    def _record_end(self, rec: McapRecorder, model, plan, results, used, reports,
                    base_ns: int, stop: Callable[[], bool]):
        """The marker frames (of the replays done) and the reports."""
        rec.channel(TOPIC_MARKERS, "visualization_msgs/msg/MarkerArray", STREAM_QOS)
        if results:
            for t_ns, frame in self._marker_frames(model, plan, results, used, base_ns):
                if stop():
                    break
                rec.write(TOPIC_MARKERS, frame, t_ns)
        self._record_reports(rec, plan, reports, base_ns)

    def _report(self, msg, plan, result: ReplayResult, index: int, path: str,
                stamp_ns: int) -> ReplayReport:
        report = ReplayReport()
        report.header.stamp = _time_msg(stamp_ns)
        report.header.frame_id = self.settings.frame_id
        report.request_id = conv.answer_id(msg.request_id)
        report.method = str(plan.request.method)
        report.replay_index = int(index)
        report.friction = float(result.terrain.friction)
        report.height_offset = float(result.terrain.height)
        report.final_state = [float(x) for x in result.final_state]
        report.final_position_error = float(result.final_position_error)
        report.lcp_failures = len(result.lcp_failures)
        report.lcp_failure_times = [float(t) for t, _ in result.lcp_failures]
        report.mcap_path = path
        report.controller = str(result.controller)
        for key in ("tracking_rms", "tracking_max", "control_effort", "mode_mismatch",
                    "goal_tolerance", "goal_distance", "min_body_clearance",
                    "joint_limit_violation"):
            setattr(report, key, float(getattr(result, key)))
        report.outcome = str(result.outcome)
        return report

    def _marker_frames(self, model, plan, results, used, base_ns: int):
        s = self.settings
        horizon = float(plan.time[-1])
        period = s.marker_period if s.marker_period > 0 else (results[0].dt if results else
                                                              horizon)
        frames = int(math.floor(horizon / period + 1e-9)) + 1
        times = np.minimum(np.arange(frames) * period, horizon)
        if times[-1] < horizon - 1e-9:
            times = np.append(times, horizon)
        xs = _horizontal_positions(model, [plan.q] + [r.q for r in results])
        x0, x1 = float(np.nanmin(xs)) - 1.0, float(np.nanmax(xs)) + 1.0
        goal_x = float(_horizontal_positions(
            model, [np.asarray(plan.request.goal_state, float)[None, :model.nq]])[0])
        frictions = [r.terrain.friction for r in results] or [plan.request.friction_mean]
        for profile in [plan.request.profile] + [r.terrain.profile for r in results]:
            if profile is not None:     # colour the patches over the profiles' range
                frictions += [min(profile.friction_mean), max(profile.friction_mean)]
        builder = FrameBuilder(plan.request.model, model.parameters, (x0, x1), goal_x,
                               (min(frictions), max(frictions)))
        nominal = nominal_terrain(plan.request)
        loops = len({r.controller for r in results}) or 1
        lanes = list(zip(used, results))[:s.max_marker_lanes * loops]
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
                friction=nominal.friction, profile=plan.request.profile,
                label=f"plan ({plan.request.method}) mu={nominal.friction:.3g}",
                ghost=True)
            for index, r in lanes:
                k = min(int(np.searchsorted(r.time, t + 1e-12, side="right")) - 1,
                        r.q.shape[0] - 1)
                q = r.q[k]
                if not np.all(np.isfinite(q)):
                    continue
                active = r.lambda_normal[min(k, r.lambda_normal.shape[0] - 1)] > 1e-6
                markers += builder.lane(
                    lane_name(index, r.controller), stamp, q, _contacts(model, q), active,
                    height=r.terrain.height, friction=r.terrain.friction,
                    profile=r.terrain.profile,
                    label=f"#{index}{' TVLQR' if r.controller == 'tvlqr' else ''} "
                          f"mu={r.terrain.friction:.3g} h={r.terrain.height:+.3g}")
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
    """Mean / min / max / spread (max - min) of the final position errors, and how the
    replays ended: ``outcomes`` (the text of
    :func:`erm_planner.simulation.outcomes.outcome_summary`),
    ``success_rate`` (the fraction reached)."""
    outcomes = [r.outcome for r in reports]
    ends = {"outcomes": outcome_summary(outcomes), "success_rate": success_rate(outcomes)}
    errors = np.array([r.final_position_error for r in reports], dtype=float)
    finite = errors[np.isfinite(errors)]
    if not finite.size:
        return {"count": len(reports), "finite": 0, **ends}
    return {"count": len(reports), "finite": int(finite.size), "mean": float(finite.mean()),
            "min": float(finite.min()), "max": float(finite.max()),
            "spread": float(finite.max() - finite.min()),
            "lcp_failures": int(sum(r.lcp_failures for r in reports)), **ends}


def _horizontal_positions(model, trajectories) -> np.ndarray:
    """The world x of the robot over configurations (rows of each q array): its ``x``
    coordinate where it has one (every built-in robot), else its drawing's base point
    (the first display keypoint: a robot on a vertical slider, such as the leg, has no x)."""
    names = list(model.coordinate_names)
    if "x" in names:
        i = names.index("x")
        return np.concatenate([np.asarray(q, float)[:, i] for q in trajectories])
    out = []
    for q in trajectories:
        q = np.asarray(q, float)
        step = max(1, len(q) // 100)            # a drawing's extent needs no every-step FK
        rows = [r for r in q[::step] if np.all(np.isfinite(r))]
        out += [float(np.asarray(model.keypoints(r)).reshape(2, -1)[0, 0]) for r in rows]
    return np.asarray(out if out else [0.0])
