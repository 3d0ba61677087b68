"""The simulator node: ``ros2 run erm_planner simulator_node`` (node name ``erm_simulator``).

* Subscribes ``plan_topic`` (default ``/erm_planner/trajectory``, reliable +
  transient_local, so plans published before it started are replayed too).
* Replays each successful plan open loop on the terrains its parameters name
  (``frictions`` / ``height_offsets`` lists, or ``samples`` draws from the plan's own
  uncertainty with ``seed``; by default the paper's ten frictions 0.3 ... 0.7) and
  publishes one ``erm_planner_msgs/ReplayReport`` per replay on ``~/replay``, after
  the plan's MCAP file (``output_dir/<safe id>-<id hash>.mcap``) is complete.
* ``replay_mcap``: an MCAP file whose PlannedTrajectory messages are replayed at
  start-up (``erm-plan replay-mcap FILE`` does the same without a node).
* Live (``live_topics``, on): while a plan's replays are shown, each lane's
  ``~/<lane>/joint_states``, ``~/markers``, ``/tf`` (each lane's robot base) and
  ``/tf_static`` (latched), for RViz and Foxglove without a file; ``live_view``: the
  Foxglove WebSocket view, up from the node's start (:mod:`.live`).

Replays run on the worker thread of a bounded queue (the request broker's
:class:`~erm_planner.service.broker.WorkQueue`); a plan that cannot be replayed
(failed plan, malformed message, full queue) is logged with the reason.
See :mod:`erm_planner.replay.engine` for what the MCAP files hold.

Crash safety of the recordings: each MCAP file is written as the replays run, in
chunks of at most ``mcap_chunk_size`` bytes, each closed (and handed to the OS)
after the plan, after every replay and whenever it has been open
``mcap_flush_period`` s; SIGKILL at any moment leaves a file whose messages up to
its last closed chunk read back with a streaming reader. SIGINT (and any other
shutdown) stops the replay in progress and finalizes its file (summary, indexes,
``recording`` metadata ``status: interrupted``). An unwritable or full
``output_dir`` costs only the file: the node logs the error, keeps replaying and
publishing (reports with an empty ``mcap_path``) and reports the error on
``~/status`` (std_srvs/Trigger, JSON).
"""

from __future__ import annotations

from typing import Any

import json
import os
import sys
import tempfile
import threading
import traceback

import rclpy
from erm_planner_msgs.msg import PlannedTrajectory, ReplayReport
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from ..ids import id_hash, shown_id
from ..simulation.terrain import parse_values
from . import conversions as conv
from ..recording.mcap_io import DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_PERIOD
from .params import (ParamSpec, declare, load_yaml_parameters, on_set_validator,
                     package_config, register_robot_descriptions, robot_descriptions_spec)
from .qos import DEFAULT_SERVICE_QOS, PLAN_QOS, REPORT_QOS
from ..replay.engine import (CONTROLLER_CHOICES, MESSAGE_ORDERS, PAPER_FRICTIONS,
                             ReplayEngine, ReplaySettings, SkipPlan, spread_summary)
from ..jsonio import nan_to_none
from ..service.broker import WorkQueue
from ..simulation.outcomes import outcome_counts, success_rate

NODE_NAME = "erm_simulator"


def values_text(value) -> str:
    """A list parameter as text: '0.3:0.7:10' and 'a,b,c' stay, numbers and lists of
    numbers (``-p frictions:=0.5``, ``-p frictions:=[0.4,0.6]``) become 'a,b,c'."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        raise ValueError(f"expected numbers, got {value!r}")
    if isinstance(value, (int, float)):
        return repr(float(value))
    return ",".join(repr(float(v)) for v in value)


def _values_check(name):
    def check(value):
        try:
            parse_values(values_text(value))
        except (TypeError, ValueError) as exc:
            return f"{name}: {exc} (expected 'START:STOP:COUNT', 'a,b,c', a number, a " \
                   f"list of numbers, or '')"
        return None
    return check


def _choice_check(name: str, choices):
    def check(value):
        return None if value in choices else f"{name}: expected one of {list(choices)}"
    return check


PARAMETERS = [
    robot_descriptions_spec(),
    ParamSpec("plan_topic", "/erm_planner/trajectory",
              "PlannedTrajectory topic to replay (read-only).", read_only=True),
    ParamSpec("frictions", PAPER_FRICTIONS, "Friction coefficients to replay on: "
              "'START:STOP:COUNT' (linspace), 'a,b,c' (or a number / list of numbers), "
              "or '' for the plan's mean.", check=_values_check("frictions"), dynamic=True),
    ParamSpec("height_offsets", "", "Terrain height offsets (m) added to the plan's mean "
              "height, same forms as frictions; '' = none.",
              check=_values_check("height_offsets"), dynamic=True),
    ParamSpec("samples", 0, "If > 0: draw this many terrains from the plan's own "
              "N(mean, sigma^2) for each quantity without a list.", 0, 10000),
    ParamSpec("seed", 0, "Seed of the samples.", 0, 2 ** 31 - 1),
    ParamSpec("dt", 0.0, "Simulation step (s); 0 = the plan's knot step.", 0.0, 1.0),
    ParamSpec("output_dir", "out", "Directory of the MCAP files (one per plan)."),
    ParamSpec("record_mcap", True, "Write an MCAP file per plan."),
    ParamSpec("mcap_chunk_size", DEFAULT_CHUNK_SIZE, "Bytes of messages per MCAP chunk: "
              "a crash loses at most the chunk being written.", 1024, 1 << 30),
    ParamSpec("mcap_flush_period", DEFAULT_FLUSH_PERIOD, "Seconds an MCAP chunk may stay "
              "open before it is closed and written out (0 = after every message).",
              0.0, 3600.0),
    ParamSpec("marker_period", 0.02, "Simulated time (s) between MarkerArray frames "
              "(0 = every step).", 0.0, 10.0),
    ParamSpec("lane_spacing", 1.5, "Distance (m) between replays in the 3-D view.",
              0.0, 100.0),
    ParamSpec("max_marker_lanes", 20, "Replays drawn as markers at most.", 0, 1000),
    ParamSpec("frame_id", "world", "Fixed frame of the markers and /tf_static."),
    ParamSpec("replay_failed_plans", False, "Replay plans whose error_code is not NONE "
              "(when they carry a trajectory)."),
    ParamSpec("replay_mcap", "", "MCAP file whose PlannedTrajectory messages are "
              "replayed at start-up ('' = none).", read_only=True),
    ParamSpec("queue_depth", 16, "Plans that may wait for replay; more are refused "
              "(logged).", 1, 1000, read_only=True),
    ParamSpec("controller", "open-loop", "'open-loop', 'tvlqr' (the plan's time-varying "
              "LQR, closed loop) or 'both' (each terrain open and closed loop, reports side "
              "by side).", check=_choice_check("controller", CONTROLLER_CHOICES)),
    ParamSpec("joint_stops", False, "The robot's joint limits as stops in the simulator's "
              "contact LCP (semi-implicit integrator); false: a joint passes its limit and "
              "the replay's outcome is joint_limit."),
    ParamSpec("start_on_terrain", False, "Start each replay on the ground it replays: the "
              "plan's first state moved vertically so that its contacts on the planned "
              "ground stand on the replayed ground (and its goal alike); false: the plan's "
              "first state."),
    ParamSpec("bag_folder", False, "Record each plan into a rosbag2 bag folder "
              "<output_dir>/<name>/ (the .mcap and its metadata.yaml)."),
    ParamSpec("live_topics", True, "Publish each replay live on ROS topics while it is "
              "shown: ~/<lane>/joint_states, ~/markers, /tf (lane -> <lane>/base) and "
              "/tf_static (latched); streamed only while something subscribes "
              "(read-only).", read_only=True),
    ParamSpec("live_view", False, "Stream each replay's joint states and markers to "
              "Foxglove live through a foxglove-sdk WebSocket server on 127.0.0.1.",
              read_only=True),
    ParamSpec("live_view_port", 8765, "Port of the live view (0 = any free port, logged).",
              0, 65535, read_only=True),
    ParamSpec("live_view_rate", 1.0, "Live-view speed: multiples of real time (0 = as fast "
              "as the replays are computed).", 0.0, 1000.0),
    ParamSpec("mcap_message_order", "log_time", "'log_time' (every message of a file in "
              "log-time order) or 'replay' (each replay written as soon as simulated).",
              check=_choice_check("mcap_message_order", MESSAGE_ORDERS)),
]

SETTINGS_FIELDS = ("frictions", "height_offsets", "samples", "seed", "dt", "output_dir",
                   "record_mcap", "marker_period", "lane_spacing", "max_marker_lanes",
                   "frame_id", "replay_failed_plans", "mcap_chunk_size", "mcap_flush_period",
                   "controller", "mcap_message_order", "bag_folder", "joint_stops",
                   "start_on_terrain")


def settings_from(values: dict) -> ReplaySettings:
    fields = {k: values[k] for k in SETTINGS_FIELDS if k in values}
    for name in ("frictions", "height_offsets"):
        if name in fields:
            fields[name] = values_text(fields[name])
    return ReplaySettings(**fields)


class SimulatorNode(Node):
    """Replays planned trajectories and records them."""

    live: Any = None        # the .live.LiveView when live_view is on (started with the node)
    live_topics: Any = None  # the .live.RosLiveTopics when live_topics is on

    def __init__(self, *, defaults_file: str | None = None, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._start(defaults_file)
        except BaseException:
            self._release_after_failed_start()
            raise

    def _start(self, defaults_file: str | None):
        yaml_file = defaults_file if defaults_file is not None else \
            package_config("simulator.yaml")
        self._p = declare(self, PARAMETERS, load_yaml_parameters(NODE_NAME, yaml_file))
        settings_from(self._p).validate()
        self.add_on_set_parameters_callback(on_set_validator(PARAMETERS, self._apply))
        # robots from URDF whose plans this node replays (ValueError naming the item)
        self.robot_description_names = register_robot_descriptions(
            self._p["robot_descriptions"])

        self._lock = threading.Lock()        # the counters and the plans seen
        # (plan message, source) pairs waiting for replay, replayed in order
        self._replays = WorkQueue(self._replay, depth=int(self._p["queue_depth"]),
                                  name="erm_simulator_worker", log=self._log)
        self._seen: set[tuple] = set()
        self.processed = 0
        self.outcomes = outcome_counts(())      # replays so far, per ReplayOutcome
        self.refused = 0            # plans not replayed (plan_check, malformed)
        self.recording_errors = 0
        self.last_recording_error = ""
        self.recorded = 0
        self.interrupted = 0

        self.report_pub = self.create_publisher(ReplayReport, "~/replay", REPORT_QOS)
        self.plan_sub = self.create_subscription(PlannedTrajectory, self._p["plan_topic"],
                                                 self._on_plan, PLAN_QOS)
        self.status_srv = self.create_service(Trigger, "~/status", self._on_status,
                                              qos_profile=DEFAULT_SERVICE_QOS)
        self._replays.start()
        if self._p["record_mcap"]:
            self._check_output_dir(self._p["output_dir"])
        if self._p["live_topics"]:
            try:
                from ..replay.live import RosLiveTopics
                self.live_topics = RosLiveTopics(self, float(self._p["live_view_rate"]))
            except ImportError as exc:      # no tf2_msgs: scripts/setup.sh builds it
                self.get_logger().warning(f"live_topics: off, {exc}")
        self._live_view()        # the WebSocket view is up before the first replay
        if self._p["replay_mcap"]:
            self._enqueue_mcap(self._p["replay_mcap"])
        self.get_logger().info(
            f"ready: replaying {self.plan_sub.topic_name} on frictions "
            f"{self._p['frictions']!r}, height offsets {self._p['height_offsets']!r}, "
            f"samples {self._p['samples']}; MCAP files in {self._p['output_dir']!r}")

    def _release_after_failed_start(self):
        """A node that cannot start gives back what it made (its replay worker, its live
        view and its rcl node) rather than leaving them to the garbage collector, which
        would unregister the /rosout publisher of a later node of the same name."""
        replays = getattr(self, "_replays", None)
        if replays is not None:
            replays.stop()
        for name in ("live_topics", "live"):
            part = getattr(self, name, None)
            if part is not None:
                part.close()
                setattr(self, name, None)
        Node.destroy_node(self)

    def _log(self, level: str, text: str):
        logger = self.get_logger()
        if level == "error":
            logger.error(text)
        else:
            logger.warning(text)

    def _apply(self, changes: dict) -> str | None:
        try:
            settings_from({**self._p, **changes}).validate()
        except ValueError as exc:
            return str(exc)
        self._p.update(changes)
        if "output_dir" in changes and self._p["record_mcap"]:
            self._check_output_dir(changes["output_dir"])
        return None

    def _check_output_dir(self, directory: str) -> str:
        """Log a clear error now if MCAP files cannot be written to ``directory``
        (the node still runs: replays are published, unrecorded)."""
        try:
            os.makedirs(directory, exist_ok=True)
            with tempfile.TemporaryFile(dir=directory):
                pass
        except OSError as exc:
            text = (f"output_dir {directory!r} is not writable ({exc}): plans will be "
                    f"replayed and reported, but not recorded")
            self._recording_failed(text)
            return text
        return ""

    def _recording_failed(self, text: str):
        with self._lock:
            self.recording_errors += 1
            self.last_recording_error = text
        self.get_logger().error(text)

    def _on_status(self, request, response):
        with self._lock:
            state = {"state": "replaying" if self._replays.running is not None else "idle",
                     "queued": len(self._replays), "processed": self.processed,
                     "refused": self.refused,
                     "recorded": self.recorded, "interrupted": self.interrupted,
                     "replay_outcomes": dict(self.outcomes),
                     "replay_success_rate": nan_to_none(success_rate(
                         [k for k, n in self.outcomes.items() for _ in range(n)])),
                     "recording_errors": self.recording_errors,
                     "last_recording_error": self.last_recording_error,
                     "output_dir": self._p["output_dir"]}
        response.success = not state["recording_errors"]
        response.message = json.dumps(state)
        return response

    # ------------------------------------------------------------------ intake
    def _enqueue_mcap(self, path: str):
        try:
            plans = ReplayEngine.plans_in_mcap(path)
        except Exception as exc:
            self.get_logger().error(f"replay_mcap {path!r}: cannot read: {exc}")
            return
        self.get_logger().info(f"replay_mcap {path!r}: {len(plans)} planned trajectories")
        for msg in plans:
            self._enqueue(msg, source=f"mcap {path}", dedupe=False)

    def _on_plan(self, msg: PlannedTrajectory):
        self._enqueue(msg, source=self.plan_sub.topic_name)

    def _enqueue(self, msg: PlannedTrajectory, source: str, dedupe: bool = True):
        key = (id_hash(msg.request_id, 16), msg.header.stamp.sec, msg.header.stamp.nanosec)
        with self._lock:
            if dedupe and key in self._seen:
                return      # the same message again (latched history): already replayed
            self._seen.add(key)
        why = self._replays.put((msg, source))
        if why is WorkQueue.FULL:
            self.get_logger().error(f"[{shown_id(msg.request_id)}] not replayed: replay "
                                    f"queue full ({self._p['queue_depth']} plans waiting)")

    # ------------------------------------------------------------------ worker
    def _replay(self, item: tuple[PlannedTrajectory, str]):
        """The queue's handler: replay one plan and publish its reports."""
        msg, source = item
        logger = self.get_logger()
        rid = shown_id(msg.request_id)
        engine = ReplayEngine(settings_from(dict(self._p)),
                              clock_ns=lambda: self.get_clock().now().nanoseconds,
                              live=self._live_for(msg))
        try:
            batch = engine.process(msg, should_stop=lambda: self._replays.stopping)
        except SkipPlan as exc:
            logger.warning(f"[{rid}] {exc}")
            return
        except ValueError as exc:            # a malformed or refused plan (plan_check)
            why = str(exc)[:2000]
            logger.error(f"[{rid}] not replayed: {why}")
            self._publish_refusal(msg, f"not replayed: {why}")
            return
        except Exception as exc:
            logger.error(f"[{rid}] replay failed: {exc}\n{traceback.format_exc()}")
            return
        for error in batch.errors:
            logger.error(f"[{rid}] {error}")
        if batch.recording_error:
            self._recording_failed(f"[{rid}] {batch.recording_error}")
        with self._lock:
            self.processed += 1
            self.recorded += bool(batch.mcap_path)
            self.interrupted += batch.interrupted
            for outcome, count in outcome_counts(r.outcome for r in batch.reports).items():
                self.outcomes[outcome] += count
        if batch.interrupted:
            logger.warning(f"[{rid}] stopped after {len(batch.reports)} replays "
                           f"(shutting down); MCAP {batch.mcap_path or '(not recorded)'} "
                           f"finalized as interrupted")
        s = spread_summary(batch.reports)
        if s.get("finite"):
            logger.info(f"[{rid}] {s['count']} replays ({source}): {s['outcomes']}; final error "
                        f"mean {s['mean']:+.4f} m, range [{s['min']:+.4f}, {s['max']:+.4f}] "
                        f"(spread {s['spread']:.4f} m), {s['lcp_failures']} LCP failures; "
                        f"MCAP {batch.mcap_path or '(not recorded)'}")
        else:
            logger.warning(f"[{rid}] {len(batch.reports)} replays ({s['outcomes']}), no "
                           f"finite final error; MCAP {batch.mcap_path or '(not recorded)'}")
        for report in batch.reports:
            try:
                self.report_pub.publish(report)
            except Exception as exc:
                print(f"[{NODE_NAME}] report not published: {exc}", file=sys.stderr)
                return

    def _publish_refusal(self, msg: PlannedTrajectory, text: str):
        """One ReplayReport that says why ``msg`` was not replayed (nothing recorded)."""
        with self._lock:
            self.refused += 1
        report = ReplayReport()
        report.header.stamp = self.get_clock().now().to_msg()
        report.header.frame_id = str(self._p["frame_id"])
        report.request_id = conv.answer_id(msg.request_id)
        report.method = str(msg.request.method)[:64]
        report.error_msg = text[:2000]
        try:
            self.report_pub.publish(report)
        except Exception as exc:
            print(f"[{NODE_NAME}] report not published: {exc}", file=sys.stderr)

    # ------------------------------------------------------------------ shutdown
    def stop(self, timeout: float = 30.0):
        """Stop the replay in progress (its file is finalized) and drop the queued plans."""
        pending = self._replays.stop(timeout)
        if pending:
            print(f"[{NODE_NAME}] shutting down: {len(pending)} queued plans not replayed",
                  file=sys.stderr)

    def _live_view(self):
        """The Foxglove live-view server (parameter live_view), started on first use."""
        if not self._p.get("live_view"):
            return None
        if self.live is None:
            from ..replay.live import HOST, LiveView
            self.live = LiveView(port=int(self._p["live_view_port"]),
                                 rate=float(self._p["live_view_rate"]))
            self.get_logger().info(f"live view: Foxglove WebSocket server on "
                                   f"ws://{HOST}:{self.live.port}")
        self.live.rate = float(self._p["live_view_rate"])    # settable between plans
        return self.live

    def _live_for(self, msg: PlannedTrajectory):
        """What ``msg``'s replays are streamed to: the WebSocket view and the live
        topics (while anything subscribes to them), None for neither."""
        views = [] if self._live_view() is None else [self.live]
        topics = self.live_topics
        if topics is not None and topics.wanted():
            try:
                topics.set_robot(msg.request.model)
            except ValueError:
                topics.robot = None          # an unknown robot: refused by the engine
            topics.rate = float(self._p["live_view_rate"])
            views.append(topics)
        if len(views) < 2:
            return views[0] if views else None
        from ..replay.live import LiveFanout
        return LiveFanout(views, float(self._p["live_view_rate"]))

    def destroy_node(self):
        self.stop()
        if self.live_topics is not None:
            self.live_topics.close()
            self.live_topics = None
        if self.live is not None:
            self.live.close()
            self.live = None
        return super().destroy_node()


def main(args=None):
    argv = list(sys.argv if args is None else args)
    rclpy.init(args=argv)
    node = None
    try:
        node = SimulatorNode()
        executor = MultiThreadedExecutor(num_threads=2)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        print(f"{NODE_NAME}: invalid parameter: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
