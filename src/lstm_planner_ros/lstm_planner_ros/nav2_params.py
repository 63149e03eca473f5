"""The planner node's Nav2 parameters: action server, costmap, robot pose, escape, replanning.

Declared next to the planner's own (:mod:`lstm_planner_ros.parameters`), with descriptors;
:func:`nav2_settings_from_values` turns them into the frozen :class:`Nav2Settings`, or raises
ValueError with the reason, at start-up and for every later ``set_parameters``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import ParameterType

from lstm_planner_core.costmap import INSCRIBED_COST, LETHAL_COST, CostmapConfig
from lstm_planner_core.replanning import ReplanConfig
from lstm_planner_core.start_escape import EscapeConfig
from lstm_planner_core.symmetric_recall import MAX_ATTEMPTS
from lstm_planner_ros.parameters import ParameterSpec, finite_value

# Nav2's default behaviour trees ask for this planner_id.
DEFAULT_PLANNER_ID = "GridBased"

NAV2_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("nav2_action_server", ParameterType.PARAMETER_BOOL,
                  "Serve the Nav2 action compute_path_to_pose (nav2_msgs/action/"
                  "ComputePathToPose) when nav2_msgs is importable.", read_only=True),
    ParameterSpec("action_name", ParameterType.PARAMETER_STRING,
                  "Name of the ComputePathToPose action server (relative names are in the "
                  "node's namespace). A -r remap rule does not rename an action in Jazzy's "
                  "rclpy: set this instead.", read_only=True),
    ParameterSpec("planner_id", ParameterType.PARAMETER_STRING,
                  "The planner_id this node answers to on compute_path_to_pose; an empty "
                  "planner_id in a goal is accepted too, any other is INVALID_PLANNER."),
    ParameterSpec("map_wait_timeout", ParameterType.PARAMETER_DOUBLE,
                  "A compute_path_to_pose goal that arrives before any map or costmap waits "
                  "this long for one, then fails with TIMEOUT (seconds; Nav2's "
                  "costmap_update_timeout).", float_range=(0.0, 3600.0)),
    ParameterSpec("robot_pose_topic", ParameterType.PARAMETER_STRING,
                  "geometry_msgs/PoseWithCovarianceStamped topic of the robot's pose (AMCL's "
                  "amcl_pose, reliable + transient_local): the start of use_start=false goals "
                  "and of replans.", read_only=True),
    ParameterSpec("costmap_topic", ParameterType.PARAMETER_STRING,
                  "nav_msgs/OccupancyGrid topic of Nav2's global costmap (costs 0..100); once "
                  "one arrives, every goal plans on the latest costmap instead of the map. "
                  "Empty: no costmap.", read_only=True),
    ParameterSpec("costmap_blocking_cost", ParameterType.PARAMETER_INTEGER,
                  f"A costmap cell with cost >= this blocks the robot's centre ({INSCRIBED_COST}"
                  f" = inscribed, {LETHAL_COST} = lethal).", int_range=(1, LETHAL_COST)),
    ParameterSpec("allow_start_escape", ParameterType.PARAMETER_BOOL,
                  "A start inside an obstacle or its inflation: let the path begin with the "
                  "shortest escape to free space (the result says so) instead of answering "
                  "START_OCCUPIED."),
    ParameterSpec("start_escape_max_distance", ParameterType.PARAMETER_DOUBLE,
                  "Free space must be within this distance of an occupied start to escape to "
                  "(metres).", float_range=(0.0, 100.0), constraints="> 0"),
    ParameterSpec("replan_on_map_change", ParameterType.PARAMETER_BOOL,
                  "When a new map or costmap makes the active path (the last goal's) collide, "
                  "plan that goal again from the robot's latest pose and publish it on plan."),
    ParameterSpec("replan_network_attempts", ParameterType.PARAMETER_INTEGER,
                  "Network recalls per replan before repair (1..8; 0: network_attempts). A "
                  "moved obstacle is new to the network, so further recalls rarely help and a "
                  "replan with one is about twice as fast.", int_range=(0, MAX_ATTEMPTS)),
    ParameterSpec("replan_min_interval", ParameterType.PARAMETER_DOUBLE,
                  "Replans are at least this far apart; a map arriving sooner is checked when "
                  "the interval has passed (seconds, 0: no limit).", float_range=(0.0, 3600.0)),
)


@dataclass(frozen=True)
class Nav2Settings:
    """The Nav2 side of the planner node, validated.

    Attributes:
        action_server: serve compute_path_to_pose (when nav2_msgs is importable).
        action_name: the action server's name.
        planner_id: the id goals may name ("" is accepted too).
        map_wait_timeout_s: how long a goal waits for a first map.
        robot_pose_topic: topic of the robot's pose.
        costmap_topic: topic of the global costmap ("" = none).
        costmap: how costs block.
        escape: the start escape.
        replan: replanning on map changes.
        replan_network_attempts: network recalls per replan (0: the planner's own setting).
    """

    action_server: bool = True
    action_name: str = "compute_path_to_pose"
    planner_id: str = DEFAULT_PLANNER_ID
    map_wait_timeout_s: float = 1.0
    robot_pose_topic: str = "amcl_pose"
    costmap_topic: str = "global_costmap/costmap"
    costmap: CostmapConfig = CostmapConfig()
    escape: EscapeConfig = EscapeConfig()
    replan: ReplanConfig = ReplanConfig()
    replan_network_attempts: int = 1


def nav2_default_values() -> dict[str, Any]:
    """The declared default of every Nav2 parameter."""
    s = Nav2Settings()
    return {
        "nav2_action_server": s.action_server,
        "action_name": s.action_name,
        "planner_id": s.planner_id,
        "map_wait_timeout": float(s.map_wait_timeout_s),
        "robot_pose_topic": s.robot_pose_topic,
        "costmap_topic": s.costmap_topic,
        "costmap_blocking_cost": int(s.costmap.blocking_cost),
        "allow_start_escape": bool(s.escape.enabled),
        "start_escape_max_distance": float(s.escape.max_distance_m),
        "replan_on_map_change": bool(s.replan.enabled),
        "replan_network_attempts": int(s.replan_network_attempts),
        "replan_min_interval": float(s.replan.min_interval_s),
    }


def nav2_settings_from_values(values: Mapping[str, Any]) -> Nav2Settings:
    """Validate the Nav2 parameter values into :class:`Nav2Settings`.

    Raises:
        ValueError: the reason the first invalid value is rejected.
    """
    wait = finite_value(values, "map_wait_timeout")
    if wait < 0.0:
        raise ValueError(f"map_wait_timeout must be >= 0 s, got {wait}")
    reach = finite_value(values, "start_escape_max_distance")
    if reach <= 0.0:
        raise ValueError(f"start_escape_max_distance must be > 0 m, got {reach}")
    interval = finite_value(values, "replan_min_interval")
    if interval < 0.0:
        raise ValueError(f"replan_min_interval must be >= 0 s, got {interval}")
    cost = int(values["costmap_blocking_cost"])
    if not 1 <= cost <= LETHAL_COST:
        raise ValueError(f"costmap_blocking_cost must be in 1..{LETHAL_COST}, got {cost}")
    attempts = int(values["replan_network_attempts"])
    if not 0 <= attempts <= MAX_ATTEMPTS:
        raise ValueError(f"replan_network_attempts must be in 0..{MAX_ATTEMPTS}, got {attempts}")
    pose_topic = str(values["robot_pose_topic"]).strip()
    if not pose_topic:
        raise ValueError("robot_pose_topic must not be empty")
    action_name = str(values["action_name"]).strip()
    if not action_name:
        raise ValueError("action_name must not be empty")
    return Nav2Settings(
        action_server=bool(values["nav2_action_server"]), action_name=action_name,
        planner_id=str(values["planner_id"]).strip(),
        map_wait_timeout_s=wait, robot_pose_topic=pose_topic,
        costmap_topic=str(values["costmap_topic"]).strip(),
        costmap=CostmapConfig(blocking_cost=cost),
        escape=EscapeConfig(enabled=bool(values["allow_start_escape"]), max_distance_m=reach),
        replan=ReplanConfig(enabled=bool(values["replan_on_map_change"]),
                            min_interval_s=interval),
        replan_network_attempts=attempts)

