# Parameters of the planner node (ros2 run erm_planner planner_node).
# These are the node's declared defaults; override them with
#   planner_node --ros-args --params-file my_planner.yaml   (or -p name:=value)
# Scenario defaults of a request (horizon, knots, states, terrain, weights) come
# from config/<model>.yaml, not from here.
erm_planner:
  ros__parameters:
    frame_id: world                 # fixed frame of the trajectories
    queue_depth: 4                  # requests waiting behind the running solve; more -> BUSY
    trajectory_history_depth: 10    # latched answers on ~/trajectory for late subscribers
    max_solve_time: 0.0             # s, limit for requests that set none (0 = none)
    feedback_min_period: 0.1        # s between action feedback messages (0 = every iteration)
    publish_joint_trajectory: true  # also publish trajectory_msgs/JointTrajectory
    # for ros2_control's joint_trajectory_controller: one topic per robot (remap the
    # controller's ~/joint_trajectory to it), reliable + volatile (no old plans)
    joint_trajectory_topic: "~/{robot}/joint_trajectory"
    joint_trajectory_interfaces: [position, velocity]  # + acceleration, effort (B u)
    joint_trajectory_start_delay: 0.0   # s; 0 = stamp zero (start on receipt)
    publish_feedback_gains: true    # also ~/feedback_gains (erm_planner_msgs/FeedbackGains, TVLQR)
    scenario_dir: ""                # "" = the package's config/<model>.yaml
    # Plan library (docs/plan-library.md): each request starts from the nearest converged
    # plan of the same robot and scenario (a request's start: library | cold | best)
    plan_library: true
    plan_library_dir: ""            # "" = the solver worker's memory (lost when it restarts)
    plan_library_mb: 256.0          # MB of stored plans (their JSON); least recently used evicted
    plan_library_candidates: 1      # nearest plans each request is solved from (cheapest kept)
    # Robots from URDF (docs/robots.md): description files loaded at start-up, e.g.
    # [robots/leg.yaml] (relative: the working directory, else the package's config/)
    robot_descriptions: []
    load_descriptions_from_requests: false   # true: a request may name a description path
    # Robustness (docs/reliability.md)
    solver_isolation: process       # solve in a worker process (crash isolation, hard stop) | thread
    worker_start_method: forkserver # forkserver (fast restarts) | spawn; never a fork of the node
    stop_grace: 2.0                 # s a solve may take to stop after a cancel / its time limit before its worker is killed
    solver_cache_mb: 1024.0         # MB the solving process may hold above its start-up RSS (measured)
    action_result_timeout: 60.0     # s a finished goal's result is kept for a late get_result
    max_request_values: 10000       # most values an array field of a request may hold
    solver:
      max_iter: 0                   # IPOPT max_iter (0 = scenario / library default, 5000)
      tol: 0.0                      # IPOPT tol (0 = default, 1e-8)
      print_level: -1               # IPOPT print_level (-1 = default, silent)
      extra_options: ""             # more IPOPT options, YAML mapping, e.g. "{mu_init: 0.01}"
