# Parameters of planner_node (installed to share/lstm_planner_ros/config/planner.yaml).
#   planner_node --ros-args --params-file install/lstm_planner_ros/share/lstm_planner_ros/config/planner.yaml
# The values below are the node's defaults (the core PlannerConfig's); `ros2 param describe
# /planner_node <name>` explains each. Invalid values are rejected with a reason: at start-up
# the node then refuses to start; at run time the set_parameters call fails and nothing changes.
# Doubles must be written with a decimal point (0.0, not 0).
planner_node:
  ros__parameters:
    # Model directory holding model.pt; "" = the shipped model installed in
    # share/lstm_planner_models/, chosen by each model's metrics.json (scale_free as shipped:
    # it beats general on real maps, which beats paper on unseen maps). Read at start-up only.
    model_path: ""
    # Torch device of the network's map encoder: cpu, cuda, cuda:N or auto (recall runs on
    # the CPU). Read at start-up only.
    device: "cpu"
    # Torch intra-op threads (0: torch's default, one per core); 1 keeps latency steady on a
    # shared CPU. Read at start-up only.
    torch_threads: 1
    # Recall stops within this distance of the goal, then joins it (m, > 0).
    goal_tolerance: 0.05
    # Most nodes recalled per query (>= 1); 0 = the model's own (its checkpoint's).
    max_recall_steps: 0
    # Recalls per query at most before the search (1..8): while the network's path collides, the
    # query is recalled again on the mirrored / rotated map and the first free path is taken.
    network_attempts: 8
    # The scale-free network follows the map's coarse route (block graph) instead of steering
    # for the goal alone (the paper's network ignores it).
    coarse_route: true
    # Obstacles are inflated by this radius (m, >= 0).
    robot_radius: 0.0
    # A cell with occupancy >= this (0..100) is an obstacle.
    occupied_threshold: 65
    # Unknown (-1) cells are obstacles.
    unknown_is_obstacle: true
    # The guarantee: what the network does not answer with a free, near-optimal path, the
    # complete grid search answers (NO_VALID_PATH then means no path exists).
    repair_enabled: true
    # Wall-time budget of the complete search of one query (s, > 0); TIMEOUT past it.
    repair_time_budget: 1.0
    # Pull the network's free paths tight (false: keep the clearance it learned).
    shortcut_network_paths: true
    # When the network is asked before the search: auto (where a probe of the map, when it
    # arrives, shows its paths near-optimal and cheaper than searching), always, or off.
    network_mode: "auto"
    # Start used for goal_pose goals until a pose arrives on initialpose ([x, y] in the map
    # frame; the paper's start region centre). With use_default_start false, goals before any
    # initialpose are refused.
    use_default_start: true
    default_start: [-0.75, 0.75]
    # Maps (on `map` or in a plan_path request) with more cells than this (width * height) are
    # refused with INVALID_MAP before they are copied (default 4096 * 4096); so are
    # resolutions below 1 mm/cell and maps reaching beyond 1e7 m.
    max_map_cells: 16777216
    # plan_path calls waiting or being planned at once at most; one beyond it is answered at
    # once with OVERLOADED. Sizes the executor (this + 4 threads). Read at start-up only.
    max_queued_requests: 32
    # --- Nav2 (docs/NAV2.md) ---
    # Serve nav2_msgs/action/ComputePathToPose on compute_path_to_pose when nav2_msgs is
    # importable (a log line says when it is not). Read at start-up only.
    nav2_action_server: true
    # The action's name (relative: in the node's namespace). A -r remap does not rename an
    # action in Jazzy's rclpy: set this. Read at start-up only.
    action_name: "compute_path_to_pose"
    # The planner_id goals may name (Nav2's default behaviour trees ask for GridBased); an
    # empty planner_id is accepted too, any other is INVALID_PLANNER.
    planner_id: "GridBased"
    # A goal arriving before any map or costmap waits this long for one, then TIMEOUT (s).
    map_wait_timeout: 1.0
    # The robot's pose (PoseWithCovarianceStamped, reliable + transient_local like AMCL):
    # the start of use_start=false goals and of replans. Read at start-up only.
    robot_pose_topic: "amcl_pose"
    # Nav2's global costmap (OccupancyGrid, costs 0..100); once one arrives, goals plan on it
    # instead of the map. "" = no costmap. Read at start-up only.
    costmap_topic: "global_costmap/costmap"
    # A costmap cell with cost >= this blocks (99 inscribed, 100 lethal).
    costmap_blocking_cost: 99
    # A start inside an obstacle or its inflation: begin the path with the shortest escape to
    # free space (the result says so) instead of START_OCCUPIED.
    allow_start_escape: false
    # Free space must be within this distance of an occupied start (m, > 0).
    start_escape_max_distance: 0.5
    # Replan the active path (the last goal's) when a new map or costmap makes it collide.
    replan_on_map_change: true
    # Network recalls per replan before the search (1..8; 0: network_attempts): a moved obstacle
    # is new to the network, so one recall and then the search is faster.
    replan_network_attempts: 1
    # Replans at least this far apart (s, 0: no limit).
    replan_min_interval: 0.1
