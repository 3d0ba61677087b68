"""Replay orchestration: planned trajectories replayed under perturbed terrain and
recorded (:mod:`.engine`, the simulator node's work without the node) and live views of
the replays (:mod:`.live`: a Foxglove WebSocket server or ROS topics)."""
