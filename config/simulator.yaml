# Parameters of the simulator node (ros2 run erm_planner simulator_node) and the
# defaults of `erm-plan replay-mcap`. Override with
#   simulator_node --ros-args --params-file my_simulator.yaml   (or -p name:=value)
erm_simulator:
  ros__parameters:
    plan_topic: /erm_planner/trajectory
    robot_descriptions: []          # robots from URDF whose plans are replayed (docs/robots.md)
    # Terrains each plan is replayed on: every combination of the friction list and
    # the height-offset list. A list is "START:STOP:COUNT" (linspace), "a,b,c", or
    # "" (keep the plan's mean). Default: the paper's block study, ten frictions
    # linspace(0.3, 0.7, 10) at the plan's mean height.
    frictions: "0.3:0.7:10"
    height_offsets: ""              # m, added to the plan's mean terrain height
    samples: 0                      # > 0: draw unlisted quantities from the plan's N(mean, sigma^2)
    seed: 0
    dt: 0.0                         # s, simulation step (0 = the plan's knot step)
    output_dir: out                 # one MCAP per plan: <output_dir>/<request_id>.mcap
    record_mcap: true
    # Crash safety: a chunk is closed (written out) at this size, after each replay and
    # when it has been open mcap_flush_period s; SIGKILL loses at most that chunk.
    mcap_chunk_size: 262144         # bytes of messages per MCAP chunk
    mcap_flush_period: 1.0          # s
    # log_time: replays simulated first, then every message in log-time order (rosbag2,
    # mcap doctor --strict-message-order); replay: each replay written when simulated
    mcap_message_order: log_time
    joint_stops: false              # true: the joint limits are stops in the simulator's LCP
    start_on_terrain: false         # true: each replay starts on the ground it replays
    bag_folder: false               # true: <output_dir>/<name>/<name>.mcap + metadata.yaml (rosbag2)
    # open-loop | tvlqr (the plan's time-varying LQR) | both (open and closed loop per terrain)
    controller: open-loop
    # Foxglove live view (foxglove-sdk WebSocket server on 127.0.0.1): off by default
    live_view: false
    live_view_port: 8765            # 0 = any free port (logged)
    live_view_rate: 1.0             # x real time (0 = as fast as computed)
    marker_period: 0.02             # s of simulated time between MarkerArray frames
    lane_spacing: 1.5               # m between the replays in the 3-D view
    max_marker_lanes: 20
    frame_id: world
    replay_failed_plans: false      # also replay plans with error_code != NONE
    replay_mcap: ""                 # MCAP file whose plans are replayed at start-up
    queue_depth: 16
