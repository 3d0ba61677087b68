"""Live view: replays streamed to Foxglove through the ``foxglove-sdk`` WebSocket server.

Off by default (the simulator node's ``live_view`` parameter). When on, a WebSocket
server listens on 127.0.0.1 only (``live_view_port``; 0 picks a free port, which the
node logs) and every replay's joint states and the marker frames are sent on the
topics, types and ROS 2 schemas of the MCAP recording (``ros2msg`` schemas, ``cdr``
messages, so Foxglove decodes them as it decodes the files), paced at
``live_view_rate`` times real time (0: as fast as they are produced). Open Foxglove,
"Open connection", ``ws://127.0.0.1:<port>``.
"""

from __future__ import annotations

import time

from rclpy.serialization import serialize_message

from .mcap_io import _full, message_definition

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
        start_wall, start_log = time.monotonic(), None
        for topic, type_name, t_ns, msg in items:
            if should_stop is not None and should_stop():
                return
            if self.rate > 0:
                start_log = t_ns if start_log is None else start_log
                wait = start_wall + (t_ns - start_log) * 1e-9 / self.rate - time.monotonic()
                if wait > 0:
                    time.sleep(min(wait, 1.0))
            self.log(topic, type_name, msg, t_ns)

    def close(self):
        self.server.stop()
