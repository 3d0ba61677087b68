"""Live views of the replays while the simulator node replays them.

* :class:`RosLiveTopics` (the simulator node's ``live_topics``, on by default):
  ROS 2 topics for RViz, Foxglove's ROS connection or ``ros2 topic echo``: each replay's
  ``/erm_simulator/<lane>/joint_states``, the marker frames on
  ``/erm_simulator/markers`` (one namespace per lane), ``/tf`` with each lane's robot
  base (``<lane>`` -> ``<lane>/base``) and ``/tf_static`` (world -> every lane's frame),
  latched (transient local, depth 1) as tf2's static broadcaster publishes it, so a
  viewer that starts later still places the lanes. Streamed only while something
  subscribes to the joint states, the markers or /tf (the latched /tf_static always).
* :class:`LiveView` (``live_view``, off by default): a ``foxglove-sdk`` WebSocket server
  on 127.0.0.1 only (``live_view_port``; 0 picks a free port, which the node logs), up
  from the node's start; the same topics, types and ROS 2 schemas as the MCAP recording
  (``ros2msg`` schemas, ``cdr`` messages). Open Foxglove, "Open connection",
  ``ws://127.0.0.1:<port>``.

Both are paced at ``live_view_rate`` times real time (0: as fast as produced); with both
on, :class:`LiveFanout` sends every message to each.
"""

from __future__ import annotations

import time

from rclpy.serialization import serialize_message

from ..message_yaml import message_class, set_message_fields
from ..recording.mcap_io import _full, message_definition

HOST = "127.0.0.1"     # loopback only: the live view is for this machine


class LiveView:
    """A foxglove-sdk WebSocket server with one channel per topic, on loopback."""

    def __init__(self, port: int = 8765, rate: float = 1.0, name: str = "erm_simulator"):
        import foxglove

        self._foxglove = foxglove
        self.context = foxglove.Context()
        self.server = foxglove.start_server(name=name, host=HOST, port=int(port),
                                            context=self.context)
        self.rate = float(rate)
        self._channels: dict = {}
        self.sent = 0

    @property
    def port(self) -> int:
        return int(self.server.port)

    def channel(self, topic: str, type_name: str):
        if topic not in self._channels:
            full = _full(type_name)
            schema = self._foxglove.Schema(name=full, encoding="ros2msg",
                                           data=message_definition(full).encode())
            self._channels[topic] = self._foxglove.Channel(
                topic, message_encoding="cdr", schema=schema, context=self.context)
        return self._channels[topic]

    def log(self, topic: str, type_name: str, msg, log_time_ns: int):
        """Send one message (an rclpy message, or a dict of a builtin-definition type
        such as tf2_msgs/TFMessage, encoded as the MCAP writer does)."""
        if isinstance(msg, dict):
            from mcap_ros2._dynamic import serialize_dynamic
            full = _full(type_name)
            data = serialize_dynamic(full, message_definition(full))[full](msg)
        else:
            data = serialize_message(msg)
        self.channel(topic, type_name).log(data, log_time=int(log_time_ns))
        self.sent += 1

    def stream(self, items, should_stop=None):
        """Send ``(topic, type_name, log_time_ns, msg)`` items (in time order), paced."""
        for topic, type_name, t_ns, msg in paced(items, self.rate, should_stop):
            self.log(topic, type_name, msg, t_ns)

    def close(self):
        self.server.stop()


def paced(items, rate: float, should_stop=None):
    """``(topic, type_name, log_time_ns, msg)`` items (in time order) as they fall due at
    ``rate`` times real time (0: at once); ends early when ``should_stop()``."""
    start_wall, start_log = time.monotonic(), None
    for item in items:
        if should_stop is not None and should_stop():
            return
        t_ns = item[2]
        if rate > 0:
            start_log = t_ns if start_log is None else start_log
            wait = start_wall + (t_ns - start_log) * 1e-9 / rate - time.monotonic()
            if wait > 0:
                time.sleep(min(wait, 1.0))
        yield item


TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
LANE_TOPICS = "/erm_simulator/"       # the lanes' joint states and the markers are under it


class RosLiveTopics:
    """The replays on ROS 2 topics of ``node`` (see the module doc)."""

    def __init__(self, node, rate: float = 1.0):
        from tf2_msgs.msg import TFMessage

        from ..ros.qos import STREAM_QOS, TF_STATIC_QOS

        self.node = node
        self.rate = float(rate)
        self._qos = STREAM_QOS
        self._TFMessage = TFMessage
        self._publishers: dict = {}
        self.tf_static_pub = node.create_publisher(TFMessage, TOPIC_TF_STATIC, TF_STATIC_QOS)
        self.tf_pub = node.create_publisher(TFMessage, TOPIC_TF, STREAM_QOS)
        self._static: dict = {}       # child frame -> its latest static transform
        self.robot: tuple | None = None   # (robot spec, parameters) of the plan streamed
        self.sent = 0

    def set_robot(self, model: str):
        """The robot whose base ``/tf`` places (:meth:`log` of its joint states)."""
        from ..robots import get_robot
        from ..simulation.simulator import get_simulator

        self.robot = (get_robot(model), get_simulator(model).model.parameters)

    def wanted(self) -> bool:
        """Whether anything subscribes to what is streamed (joint states, markers, /tf)."""
        if self.node.count_subscribers(TOPIC_TF):
            return True
        return any(name.startswith(LANE_TOPICS) and self.node.count_subscribers(name)
                   for name, _types in self.node.get_topic_names_and_types()
                   if name.endswith(("/joint_states", "/markers")))

    def _publisher(self, topic: str, type_name: str):
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(
                message_class(type_name), topic, self._qos)
        return self._publishers[topic]

    def log(self, topic: str, type_name: str, msg, log_time_ns: int):
        """Publish one message (a dict of a TFMessage, as the engine gives /tf_static,
        is converted); ``/tf_static`` transforms accumulate, and the whole set is
        published, as tf2's static broadcaster does."""

        if topic == TOPIC_TF_STATIC:
            tf = set_message_fields(self._TFMessage(), msg) if isinstance(msg, dict) \
                else msg
            for transform in tf.transforms:
                self._static[transform.child_frame_id] = transform
            self.tf_static_pub.publish(self._TFMessage(transforms=list(self._static.values())))
        else:
            self._publisher(topic, type_name).publish(msg)
            if topic.endswith("/joint_states") and self.robot is not None:
                self._publish_base(msg)
        self.sent += 1

    def _publish_base(self, js):
        """``<lane>`` -> ``<lane>/base``: the robot's base point (its drawing's first
        keypoint) in the lane's x-z plane."""
        import numpy as np
        from geometry_msgs.msg import TransformStamped

        assert self.robot is not None
        robot, parameters = self.robot
        base = np.asarray(robot.keypoints(np.asarray(js.position, dtype=float),
                                          parameters)).reshape(2, -1)[:, 0]
        t = TransformStamped()
        t.header = js.header
        t.child_frame_id = f"{js.header.frame_id}/base"
        t.transform.translation.x, t.transform.translation.z = float(base[0]), float(base[1])
        t.transform.rotation.w = 1.0
        self.tf_pub.publish(self._TFMessage(transforms=[t]))

    def stream(self, items, should_stop=None):
        for topic, type_name, t_ns, msg in paced(items, self.rate, should_stop):
            self.log(topic, type_name, msg, t_ns)

    def close(self):
        for pub in list(self._publishers.values()) + [self.tf_pub, self.tf_static_pub]:
            self.node.destroy_publisher(pub)
        self._publishers.clear()


class LiveFanout:
    """Several live views as one (what ReplayEngine's ``live`` takes): every message to
    each, paced once."""

    def __init__(self, views, rate: float = 1.0):
        self.views = list(views)
        self.rate = float(rate)

    def log(self, topic: str, type_name: str, msg, log_time_ns: int):
        for view in self.views:
            view.log(topic, type_name, msg, log_time_ns)

    def stream(self, items, should_stop=None):
        for topic, type_name, t_ns, msg in paced(items, self.rate, should_stop):
            self.log(topic, type_name, msg, t_ns)
