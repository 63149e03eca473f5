"""What planner_node does for Nav2: costmaps, the robot's pose, start escapes, replanning,
and the ``compute_path_to_pose`` action (when nav2_msgs is importable).

The node wires this in with a few calls; every plan still goes through the node's one
LearnedPlanner (``plan``), so goal_pose, plan_path and the action share one model.

- Planning surface: the latest map on ``map``, or once one has arrived the latest costmap on
  ``costmap_topic`` (Nav2's global costmap, already inflated: its cells with cost >=
  ``costmap_blocking_cost`` block, see :mod:`lstm_planner_core.costmap`).
- Robot pose: the latest PoseWithCovarianceStamped on ``robot_pose_topic`` (AMCL's
  ``amcl_pose``): the start of ``use_start: false`` goals and of replans. There is no tf2 in
  this environment; docs/NAV2.md shows the tf2 lookup a Jazzy install would use instead.
- Start escape (:mod:`lstm_planner_core.start_escape`, off by default).
- Replanning (:mod:`lstm_planner_core.replanning`): when a new planning surface makes the active
  path collide, its goal is planned again from the robot's latest pose and published on
  ``plan``; replans are rate-limited.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.timer import Timer

from lstm_planner_core.costmap import lethal_cells, obstacle_cells, planning_map_from_costmap
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.planner import LearnedPlanner, PlannerConfig
from lstm_planner_core.planner_types import PlanResult, PlanStatus
from lstm_planner_core.replanning import ActivePath, ReplanDecision, ReplanPolicy
from lstm_planner_core.start_escape import EscapedPlan, plan_with_escape
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.nav2_action import ComputePathToPoseServer, Nav2Answer
from lstm_planner_ros.nav2_params import (
    NAV2_PARAMETERS,
    Nav2Settings,
    nav2_default_values,
    nav2_settings_from_values,
)
from lstm_planner_ros.parameters import parameter_values
from lstm_planner_ros.qos import MAP_QOS, ROBOT_POSE_QOS

# plan(occupancy, start_m, goal_m, allow_repair) -> PlanResult: the node's one planner.
PlanFn = Callable[[OccupancyMap, np.ndarray, np.ndarray, "bool | None"], PlanResult]


@dataclass(frozen=True)
class _Surface:
    """A map to plan on: ``occupancy`` (what the planner sees), where it came from, and for a
    costmap the costmap as received (its lethal cells are the obstacles an escape avoids)."""

    occupancy: OccupancyMap
    source: str                      # "map" or "costmap"
    costmap: OccupancyMap | None     # the costmap as received, for a costmap surface
    arrived_s: float                 # time.perf_counter() when it arrived


@dataclass(frozen=True)
class _Pose:
    xy: np.ndarray
    frame_id: str


class Nav2Bridge:
    """The node's Nav2 behaviour.

    Create it once the node's planner is loaded and before the node registers its own
    parameter callbacks (declaring these parameters would otherwise run them).
    """

    def __init__(self, node: Node, plan: PlanFn, planner: Callable[[], LearnedPlanner],
                 blocking: Callable[[], BlockingConfig],
                 publish_plan: Callable[[Path], None],
                 plan_lock: AbstractContextManager[Any] | None = None) -> None:
        """Declare the Nav2 parameters, open the costmap and pose topics and the action.

        Args:
            node: the planner node.
            plan: the node's planning call (its one planner, errors caught).
            planner: the node's current planner (replans reuse its proposer and model).
            blocking: the node's current blocking config.
            publish_plan: publishes a path on ``plan``.
            plan_lock: held around the replanner's planning (the node's own planning lock,
                so that one plan runs at a time whoever calls).

        Raises:
            ValueError: invalid start-up values of the Nav2 parameters.
        """
        self._node = node
        self._plan_fn = plan
        self._planner = planner
        self._replanner: tuple[LearnedPlanner, PlannerConfig, LearnedPlanner] | None = None
        self._plan_lock = plan_lock if plan_lock is not None else nullcontext()
        self._blocking = blocking
        self._publish_plan = publish_plan
        defaults = nav2_default_values()
        for spec in NAV2_PARAMETERS:
            node.declare_parameter(spec.name, defaults[spec.name], spec.descriptor())
        self.settings: Nav2Settings = nav2_settings_from_values(self._values())
        node.add_on_set_parameters_callback(self._validate_parameters)
        node.add_post_set_parameters_callback(self._apply_parameters)
        self._map: _Surface | None = None
        self._costmap: _Surface | None = None
        self._pose: _Pose | None = None
        self._active: ActivePath | None = None
        self._policy = ReplanPolicy(self.settings.replan)
        self._replan_timer: Timer | None = None
        node.create_subscription(PoseWithCovarianceStamped, self.settings.robot_pose_topic,
                                 self._on_robot_pose, ROBOT_POSE_QOS)
        if self.settings.costmap_topic:
            node.create_subscription(OccupancyGrid, self.settings.costmap_topic,
                                     self._on_costmap, MAP_QOS)
        self._action: ComputePathToPoseServer | None = self._open_action()

    # --- parameters ----------------------------------------------------------------------

    def _values(self, overrides: list[Parameter] | None = None) -> dict[str, Any]:
        return parameter_values(self._node, NAV2_PARAMETERS, overrides)

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        try:
            nav2_settings_from_values(self._values(params))
        except (ValueError, TypeError) as exc:
            self._node.get_logger().warning(f"parameter change rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        del params
        previous = self.settings.costmap
        self.settings = nav2_settings_from_values(self._values())
        self._policy.config = self.settings.replan
        raw = self._costmap.costmap if self._costmap is not None else None
        if self.settings.costmap != previous and raw is not None:
            # The latest costmap under the new blocking cost (then checked like a new one).
            self._costmap = _Surface(planning_map_from_costmap(raw, self.settings.costmap),
                                     "costmap", raw, time.perf_counter())
            self._surface_changed(self._costmap)

    # --- the action ----------------------------------------------------------------------

    def _open_action(self) -> ComputePathToPoseServer | None:
        logger = self._node.get_logger()
        if not self.settings.action_server:
            logger.info("compute_path_to_pose not served (nav2_action_server is false)")
            return None
        try:
            from nav2_msgs.action import ComputePathToPose
        except ImportError:
            logger.info("compute_path_to_pose not served: nav2_msgs is not importable (on a "
                        "Jazzy install: apt install ros-jazzy-nav2-msgs); goal_pose, plan_path "
                        "and replanning work without it")
            return None
        server = ComputePathToPoseServer(self._node, ComputePathToPose, self,
                                         self.settings.action_name)
        logger.info(f"serving {server.name} (nav2_msgs/action/ComputePathToPose) as planner_id "
                    f"'{self.settings.planner_id}'")
        return server

    def has_surface(self) -> bool:
        return self._surface() is not None

    def map_wait_timeout_s(self) -> float:
        return self.settings.map_wait_timeout_s

    def compute(self, goal: Any) -> Nav2Answer:
        """Plan one ComputePathToPose goal; every failure is a Nav2 error code."""
        from nav2_msgs.action import ComputePathToPose
        codes = ComputePathToPose.Result
        surface = self._surface()
        frame = surface.occupancy.frame_id if surface is not None else conv.DEFAULT_MAP_FRAME
        if goal.planner_id not in ("", self.settings.planner_id):
            return Nav2Answer(codes.INVALID_PLANNER,
                              f"planner_id '{goal.planner_id}' is not this planner's "
                              f"('{self.settings.planner_id}' or empty)", frame_id=frame)
        if surface is None:
            return Nav2Answer(codes.TIMEOUT, "no map or costmap received yet", frame_id=frame)
        occupancy = surface.occupancy
        try:
            goal_xy, goal_frame = conv.xy_from_pose_stamped(goal.goal)
            conv.check_frame(goal_frame, frame, "goal")
            if goal.use_start:
                start_xy, start_frame = conv.xy_from_pose_stamped(goal.start)
                conv.check_frame(start_frame, frame, "start")
            else:
                start_xy = self._robot_xy(frame)
        except conv.ConversionError as exc:
            return Nav2Answer(conv.nav2_error_code(exc.code, codes), str(exc), frame_id=frame)
        planned = self._plan_on(surface, start_xy, goal_xy)
        result = planned.result
        if not result.ok:
            return Nav2Answer(conv.nav2_error_code(int(result.status), codes), result.message,
                              frame_id=frame, planning_time_s=result.planning_time_s)
        self._publish(result.path_m, frame)
        self._set_active(occupancy, goal_xy, planned)
        return Nav2Answer(codes.NONE, planned.note, result.path_m, frame,
                          result.planning_time_s)

    def _robot_xy(self, frame: str) -> np.ndarray:
        """The robot's latest pose, for use_start: false (TF_ERROR when there is none)."""
        if self._pose is None:
            raise conv.ConversionError(
                f"use_start is false but no robot pose arrived on "
                f"'{self._node.resolve_topic_name(self.settings.robot_pose_topic)}' (and there "
                "is no tf2 here to look it up)", PlanPath.Response.TF_ERROR)
        conv.check_frame(self._pose.frame_id, frame, "robot pose")
        return self._pose.xy

    # --- what the node calls ----------------------------------------------------------------

    def planning_map(self, map_occupancy: OccupancyMap | None) -> OccupancyMap | None:
        """The map goals plan on: the latest costmap once one arrived, else ``map_occupancy``."""
        if self._costmap is not None:
            return self._costmap.occupancy
        return map_occupancy

    def plan(self, occupancy: OccupancyMap, start_xy: np.ndarray,
             goal_xy: np.ndarray) -> EscapedPlan:
        """Plan on ``occupancy`` (from :meth:`planning_map`), escaping an occupied start when
        allowed."""
        surface = self._costmap if (self._costmap is not None
                                    and occupancy is self._costmap.occupancy) else \
            _Surface(occupancy, "map", None, time.perf_counter())
        return self._plan_on(surface, start_xy, goal_xy)

    def goal_planned(self, occupancy: OccupancyMap, goal_xy: np.ndarray,
                     planned: EscapedPlan) -> None:
        """A goal_pose goal's path was published: it becomes the active path."""
        self._set_active(occupancy, goal_xy, planned)
        if planned.note:
            self._node.get_logger().info(planned.note)

    def on_map(self, occupancy: OccupancyMap) -> None:
        """A new valid map arrived on ``map``."""
        self._map = _Surface(occupancy, "map", None, time.perf_counter())
        self._surface_changed(self._map)

    # --- topics --------------------------------------------------------------------------

    def _on_costmap(self, msg: OccupancyGrid) -> None:
        arrived = time.perf_counter()
        try:
            costmap = conv.occupancy_map_from_msg(msg)
        except conv.ConversionError as exc:
            self._node.get_logger().error(
                f"costmap rejected [{conv.status_name(exc.code)}]: {exc}")
            return
        first = self._costmap is None
        occupancy = planning_map_from_costmap(costmap, self.settings.costmap)
        self._costmap = _Surface(occupancy, "costmap", costmap, arrived)
        if first:
            radius = self._blocking().robot_radius_m
            extra = (f"; robot_radius {radius:g} m inflates the already inflated costmap "
                     "again (set it to 0)") if radius > 0.0 else ""
            topic = self._node.resolve_topic_name(self.settings.costmap_topic)
            self._node.get_logger().info(
                f"costmap received on '{topic}': {costmap.width_cells}x"
                f"{costmap.height_cells} cells; goals now plan on the costmap (cost >= "
                f"{self.settings.costmap.blocking_cost} blocks){extra}")
        self._surface_changed(self._costmap)

    def _on_robot_pose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            xy, frame = conv.xy_from_pose_stamped(msg)
        except conv.ConversionError as exc:
            self._node.get_logger().warning(
                f"robot pose rejected [{conv.status_name(exc.code)}]: {exc}")
            return
        self._pose = _Pose(xy, frame)

    # --- planning and replanning -----------------------------------------------------------

    def _surface(self) -> _Surface | None:
        return self._costmap if self._costmap is not None else self._map

    def _plan_on(self, surface: _Surface, start_xy: np.ndarray, goal_xy: np.ndarray,
                 replan: bool = False) -> EscapedPlan:
        occupancy = surface.occupancy
        blocking = self._blocking()

        def plan(start: np.ndarray, goal: np.ndarray) -> PlanResult:
            if replan:
                return self._replan_query(occupancy, start, goal)
            return self._plan_fn(occupancy, start, goal, None)

        if not self.settings.escape.enabled:
            return EscapedPlan(plan(start_xy, goal_xy))
        obstacles = lethal_cells(surface.costmap) if surface.costmap is not None else \
            obstacle_cells(occupancy, blocking)
        return plan_with_escape(plan, occupancy, occupancy.blocked(blocking), obstacles,
                                start_xy, goal_xy, self.settings.escape)

    def _replan_query(self, occupancy: OccupancyMap, start: np.ndarray,
                      goal: np.ndarray) -> PlanResult:
        """One replan query: the node's planner with replan_network_attempts recalls.

        The same proposer (and so the same loaded model) under another attempt count; only
        the planner's per-map cache is its own.
        """
        base = self._planner()
        attempts = self.settings.replan_network_attempts
        if attempts == 0 or attempts == base.config.network_attempts:
            return self._plan_fn(occupancy, start, goal, None)
        config = replace(base.config, network_attempts=attempts)
        if self._replanner is None or self._replanner[0] is not base \
                or self._replanner[1] != config:
            self._replanner = (base, config, LearnedPlanner(base.proposer, config))
        try:
            with self._plan_lock:
                return self._replanner[2].plan(occupancy, start, goal)
        except Exception as exc:  # noqa: BLE001 - bad input must never kill the node
            self._node.get_logger().error(f"planner raised {type(exc).__name__}: {exc}")
            return PlanResult(status=PlanStatus.UNKNOWN,
                              message=f"planner error: {type(exc).__name__}: {exc}")

    def _set_active(self, occupancy: OccupancyMap, goal_xy: np.ndarray,
                    planned: EscapedPlan) -> None:
        """Remember the path to watch; an escape's stretch (blocked by design) is left out."""
        path = planned.result.path_m
        if planned.escape is not None and planned.escape.found:
            path = path[len(planned.escape.path_m) - 1:]
        self._active = ActivePath(np.asarray(goal_xy, dtype=np.float64).copy(), path,
                                  occupancy.frame_id)

    def _publish(self, path_m: np.ndarray, frame: str) -> None:
        self._publish_plan(conv.path_to_msg(path_m, frame, self._node.get_clock().now().to_msg()))

    def _surface_changed(self, surface: _Surface) -> None:
        if self._action is not None:
            self._action.surface_ready()
        if surface is self._surface():
            self._check_replan()

    def _check_replan(self) -> None:
        surface = self._surface()
        if surface is None or self._active is None or not self._policy.config.enabled:
            return                       # nothing to check: skip the blocked mask
        occupancy = surface.occupancy
        blocked = occupancy.blocked(self._blocking())
        robot = self._pose.xy if self._pose is not None and self._active is not None \
            and self._pose.frame_id in ("", self._active.frame_id) else None
        verdict = self._policy.decide(self._active, occupancy, blocked, time.monotonic(), robot)
        if verdict.decision == ReplanDecision.DEFER:
            if self._replan_timer is None:
                self._replan_timer = self._node.create_timer(verdict.wait_s,
                                                             self._on_replan_timer)
            return
        if verdict.decision == ReplanDecision.STILL_FREE:
            self._node.get_logger().debug(f"active path still free on the new {surface.source}")
        if verdict.decision == ReplanDecision.REPLAN:
            self._replan(surface)

    def _on_replan_timer(self) -> None:
        self._stop_replan_timer()
        self._check_replan()

    def _stop_replan_timer(self) -> None:
        if self._replan_timer is not None:
            self._replan_timer.cancel()
            self._node.destroy_timer(self._replan_timer)
            self._replan_timer = None

    def _replan(self, surface: _Surface) -> None:
        """Plan the active goal again from the robot's latest pose and publish it."""
        active = self._active
        if active is None:
            return
        self._policy.replanned(time.monotonic())
        start = active.path_m[0]
        if self._pose is not None and self._pose.frame_id in ("", active.frame_id):
            start = self._pose.xy
        planned = self._plan_on(surface, start, active.goal_m, replan=True)
        result = planned.result
        logger = self._node.get_logger()
        if not result.ok:
            logger.warning(f"replan failed [{conv.status_name(int(result.status))}]: "
                           f"{result.message}; the previous path is no longer valid")
            return
        self._publish(result.path_m, surface.occupancy.frame_id)
        self._set_active(surface.occupancy, active.goal_m, planned)
        elapsed_ms = 1e3 * (time.perf_counter() - surface.arrived_s)
        logger.info(f"replanned: the active path collided on the new {surface.source}; "
                    f"{len(result.path_m)} poses published {elapsed_ms:.1f} ms after its "
                    f"arrival (planning {1e3 * result.planning_time_s:.1f} ms)")
