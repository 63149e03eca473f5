# Parameters of planner_node (installed to share/lstm_planner_ros/config/planner.yaml).
#   planner_node --ros-args --params-file install/lstm_planner_ros/share/lstm_planner_ros/config/planner.yaml
# The values below are the node's defaults (the core PlannerConfig's); `ros2 param describe
# /planner_node <name>` explains each. Invalid values are rejected with a reason: at start-up
# the node then refuses to start; at run time the set_parameters call fails and nothing changes.
# Doubles must be written with a decimal point (0.0, not 0).
planner_node:
  ros__parameters:
    # Model directory holding model.pt; "" = the shipped model installed in
    # share/lstm_planner_ros/models/ (general when its metrics.json shows it beating paper on
    # unseen maps, as shipped; else paper). Read at start-up only.
    model_path: ""
    # Torch device for recall: cpu, cuda, cuda:N or auto. Read at start-up only.
    device: "cpu"
    # Torch intra-op threads (0: torch's default, one per core); 1 keeps latency steady on a
    # shared CPU. Read at start-up only.
    torch_threads: 1
    # Recall stops within this distance of the goal, then joins it (m, > 0).
    goal_tolerance: 0.05
    # Most nodes recalled per query (>= 1).
    max_recall_steps: 60
    # Recalls per query at most before repair (1..8): while the network's path collides, the
    # query is recalled again on the mirrored / rotated map and the first free path is taken.
    network_attempts: 8
    # Obstacles are inflated by this radius (m, >= 0).
    robot_radius: 0.0
    # A cell with occupancy >= this (0..100) is an obstacle.
    occupied_threshold: 65
    # Unknown (-1) cells are obstacles.
    unknown_is_obstacle: true
    # Repair colliding stretches with OMPL RRT-Connect, full OMPL plan as fallback.
    repair_enabled: true
    # Wall-time budget for the repair of one query (s, > 0).
    repair_time_budget: 0.5
    # Also prune the network's own collision-free paths with checked shortcuts (shorter, but
    # they graze obstacles instead of keeping the learned clearance).
    shortcut_network_paths: false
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
