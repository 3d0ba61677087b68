"""Recordings: ROS 2 MCAP files written and read the way rosbag2 does
(:mod:`.mcap_io`) and rosbag2 bag folders (:mod:`.bag`). Message types are
serialized with rclpy's serializer; nothing here is a node."""
