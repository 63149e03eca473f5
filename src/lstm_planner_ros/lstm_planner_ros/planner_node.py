"""planner_node: a thin ROS 2 shell around the core's LearnedPlanner.

Interface (names are relative, so they remap):
    subscribes  map          nav_msgs/OccupancyGrid (reliable, transient_local, depth 1)
                goal_pose    geometry_msgs/PoseStamped (RViz "2D Goal Pose"): plans on arrival
                initialpose  geometry_msgs/PoseWithCovarianceStamped (RViz "2D Pose Estimate")
    publishes   plan         nav_msgs/Path in the map's frame, stamped, only for valid paths
    serves      plan_path    lstm_planner_msgs/srv/PlanPath
                compute_path_to_pose  nav2_msgs/action/ComputePathToPose (when importable),
                with costmaps, the robot pose and replanning: lstm_planner_ros.nav2_bridge
    parameters  see lstm_planner_ros.parameters (installed config/planner.yaml lists them)

The node converts messages (lstm_planner_ros.conversions), validates what the core cannot know
about (frames, a missing map or start), calls ``LearnedPlanner.plan`` and converts the answer.
Bad input is answered (an error code on the service, a warning log line on the topics) and the
node keeps serving. The model is loaded once at start-up; without it the node does not start.

Concurrency (lstm_planner_ros.plan_service): one thread plans. plan_path calls queue for it up
to ``max_queued_requests``; beyond that a call is answered at once with OVERLOADED. On
``goal_pose`` the newest goal preempts older ones (counted and logged); its plan is published.
Maps beyond ``max_map_cells`` (or finer than 1 mm/cell) are refused with INVALID_MAP.
"""

from __future__ import annotations

import sys
import threading
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.planner import LearnedPlanner, ModelLoadError, PlannerConfig
from lstm_planner_core.planner_types import PathSource, PlanResult, PlanStatus
from lstm_planner_core.start_escape import EscapedPlan
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.errors import LstmPlannerRosError
from lstm_planner_ros.nav2_bridge import Nav2Bridge
from lstm_planner_ros.nav2_params import NAV2_PARAMETERS
from lstm_planner_ros.parameters import (
    PLANNER_PARAMETERS,
    PlannerNodeSettings,
    default_values,
    model_load_hint,
    parameter_values,
    planner_settings_from_values,
)
from lstm_planner_ros.plan_service import SPARE_THREADS, Admission, PlanWorker
from lstm_planner_ros.qos import GOAL_QOS, MAP_QOS, PLAN_QOS, POSE_QOS, SERVICE_QOS
from lstm_planner_ros.spinning import spin_until_shutdown, stop_on_sigint

NODE_NAME = "planner_node"
# Edge (cells) of the empty map planned on once at start-up.
WARM_UP_CELLS = 100


class StartupError(LstmPlannerRosError, RuntimeError):
    """The node cannot start (invalid parameters, missing or corrupt model)."""


@dataclass(frozen=True)
class _Start:
    """The latest start pose received on initialpose."""

    xy: np.ndarray
    frame_id: str


class PlannerNode(Node):
    """ROS 2 node serving a LearnedPlanner on topics and the plan_path service."""

    def __init__(self, **node_kwargs: Any) -> None:
        """Declare parameters, load the model, then open the topics and the service.

        Raises:
            StartupError: invalid parameter values, or the model cannot be loaded.
        """
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self._settings = self._declare_parameters()
            self._planner = self._load_planner(self._settings)
        except StartupError:
            self.destroy_node()
            raise
        self._map: OccupancyMap | None = None
        self._start: _Start | None = None
        # One plan at a time, whoever calls (topics, service, the Nav2 action, replans).
        self._plan_lock = threading.RLock()
        self._preempted_logged = 0  # preempted goals already reported in a log line
        self._worker = PlanWorker(self._settings.max_queued_requests, on_goal_error=lambda exc:
                                  self.get_logger().error(f"goal planning raised {exc!r}"))
        # Costmap, robot pose, start escape, replanning and compute_path_to_pose.
        try:
            self._nav2 = Nav2Bridge(self, self._plan, lambda: self._planner,
                                    lambda: self.config.blocking,
                                    lambda msg: self._plan_pub.publish(msg),
                                    plan_lock=self._plan_lock)
        except (ValueError, ParameterException) as exc:
            self.destroy_node()
            raise StartupError(f"invalid parameter: {exc}") from exc
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._plan_pub = self.create_publisher(Path, "plan", PLAN_QOS)
        self.create_subscription(OccupancyGrid, "map", self._on_map, MAP_QOS)
        # initialpose before goal_pose: when both are pending, the start is taken first.
        self.create_subscription(PoseWithCovarianceStamped, "initialpose", self._on_start,
                                 POSE_QOS)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, GOAL_QOS)
        # Reentrant: calls wait for the planning thread in executor threads of their own.
        self.create_service(PlanPath, "plan_path", self._on_plan_path, qos_profile=SERVICE_QOS,
                            callback_group=ReentrantCallbackGroup())
        self.get_logger().info(
            f"ready: model {self._settings.model_path}; waiting for a map on "
            f"'{self.resolve_topic_name('map')}', goals on "
            f"'{self.resolve_topic_name('goal_pose')}', requests on "
            f"'{self.resolve_service_name('plan_path')}'")

    # --- parameters ----------------------------------------------------------------------

    def _declare_parameters(self) -> PlannerNodeSettings:
        """Declare every parameter with its descriptor and validate the start-up values."""
        defaults = default_values()
        try:
            for spec in PLANNER_PARAMETERS:
                self.declare_parameter(spec.name, defaults[spec.name], spec.descriptor())
        except (InvalidParameterTypeException, InvalidParameterValueException,
                ParameterException) as exc:
            raise StartupError(f"invalid parameter: {exc}") from exc
        self._warn_unknown_overrides()
        try:
            return planner_settings_from_values(self._parameter_values())
        except ValueError as exc:
            raise StartupError(f"invalid parameter: {exc}") from exc

    def _warn_unknown_overrides(self) -> None:
        """Warn about given parameters this node does not have (a typo is otherwise silent)."""
        given = set(getattr(self, "_parameter_overrides", {}))
        specs = (*PLANNER_PARAMETERS, *NAV2_PARAMETERS)
        known = {spec.name for spec in specs} | {"use_sim_time"}
        unknown = sorted(n for n in given - known if not n.startswith("qos_overrides."))
        if unknown:
            self.get_logger().warning(
                f"unknown parameter(s) ignored: {', '.join(unknown)} (known: "
                f"{', '.join(spec.name for spec in specs)})")

    def _parameter_values(self, overrides: list[Parameter] | None = None) -> dict[str, Any]:
        """Current values of the planner parameters, with ``overrides`` applied."""
        return parameter_values(self, PLANNER_PARAMETERS, overrides)

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Accept a parameter change only if the resulting settings are valid."""
        try:
            planner_settings_from_values(self._parameter_values(params),
                                         base=self._settings.planner)
        except (ValueError, TypeError) as exc:
            self.get_logger().warning(f"parameter change rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Rebuild the planner's configuration after an accepted change."""
        del params
        settings = planner_settings_from_values(self._parameter_values(),
                                                base=self._settings.planner)
        if settings.planner != self._settings.planner:
            # Same loaded weights, new settings (the per-map caches start afresh).
            self._planner.reconfigure(settings.planner)
        self._settings = settings
        self.get_logger().info(f"parameters updated: {settings.planner}")

    def _load_planner(self, settings: PlannerNodeSettings) -> LearnedPlanner:
        """Load the model once (after setting torch's thread count)."""
        if settings.torch_threads > 0:
            from lstm_planner_core.networks import set_torch_threads
            set_torch_threads(settings.torch_threads)
        try:
            planner = LearnedPlanner.from_model_dir(settings.model_path, settings.planner)
        except ModelLoadError as exc:
            hint = model_load_hint(str(self.get_parameter("model_path").value),
                                   settings.model_path)
            raise StartupError(f"cannot load the model: {exc}. {hint}") from exc
        self.get_logger().info(f"loaded model {settings.model_path}")
        self._warm_up(planner)
        return planner

    def _warm_up(self, planner: LearnedPlanner) -> None:
        """Plan once on an empty map, so the first real goal does not pay torch's start-up."""
        grid = np.zeros((WARM_UP_CELLS, WARM_UP_CELLS), dtype=np.int8)
        occupancy = OccupancyMap(grid, 2.0 / WARM_UP_CELLS, (-1.0, -1.0))
        # The network alone: an empty map's straight line would not run it.
        result = planner.plan(occupancy, np.array([-0.5, -0.5]), np.array([0.5, 0.5]),
                              allow_repair=False)
        self.get_logger().debug(f"warm-up plan: {result.status.name} in "
                                f"{1e3 * result.planning_time_s:.0f} ms")

    @property
    def config(self) -> PlannerConfig:
        """The planner configuration in use."""
        return self._settings.planner

    # --- topics --------------------------------------------------------------------------

    def _on_map(self, msg: OccupancyGrid) -> None:
        """Keep the latest valid map; a bad one is logged and the previous map kept."""
        try:
            occupancy = conv.occupancy_map_from_msg(msg, self._settings.map_limits)
        except conv.ConversionError as exc:
            keep = "keeping the previous map" if self._map is not None else "no map yet"
            self.get_logger().error(
                f"map rejected [{conv.status_name(exc.code)}]: {exc}; {keep}")
            return
        self._map = occupancy
        x0, x1, y0, y1 = occupancy.extent_m
        self.get_logger().info(
            f"map received: {occupancy.width_cells}x{occupancy.height_cells} cells at "
            f"{occupancy.resolution_m:g} m, x [{x0:g}, {x1:g}] y [{y0:g}, {y1:g}] in frame "
            f"'{occupancy.frame_id}'")
        self._nav2.on_map(occupancy)

    def _on_start(self, msg: PoseWithCovarianceStamped) -> None:
        """Remember the start pose (checked against the map's frame when one is known)."""
        try:
            xy, frame = conv.xy_from_pose_stamped(msg)
            if self._map is not None:
                conv.check_frame(frame, self._map.frame_id, "start (initialpose)")
        except conv.ConversionError as exc:
            self.get_logger().warning(
                f"start rejected [{conv.status_name(exc.code)}]: {exc}")
            return
        self._start = _Start(xy, frame)
        self.get_logger().info(f"start set to ({xy[0]:.3f}, {xy[1]:.3f})")

    def _on_goal(self, msg: PoseStamped) -> None:
        """Plan from the current start to this goal and publish the path on success."""
        occupancy = self._nav2.planning_map(self._map)
        if occupancy is None:
            self._log_goal_refused(PlanPath.Response.NO_MAP,
                                   f"no map received on '{self.resolve_topic_name('map')}' "
                                   "yet (publish one, latched)")
            return
        try:
            goal_xy, goal_frame = conv.xy_from_pose_stamped(msg)
            conv.check_frame(goal_frame, occupancy.frame_id, "goal (goal_pose)")
            start_xy = self._current_start(occupancy)
        except conv.ConversionError as exc:
            self._log_goal_refused(exc.code, str(exc))
            return
        # Newest goal wins: planned on the planning thread; a newer goal preempts this one.
        self._worker.submit_goal(lambda: self._nav2.plan(occupancy, start_xy, goal_xy),
                                 lambda planned: self._publish_goal_plan(planned, occupancy,
                                                                         goal_xy))

    def _publish_goal_plan(self, planned: EscapedPlan, occupancy: OccupancyMap,
                           goal_xy: np.ndarray) -> None:
        """Publish the plan of the newest goal (or log why there is none)."""
        result = planned.result
        stats = self._worker.stats()
        preempted = stats.goals_preempted - self._preempted_logged
        self._preempted_logged = stats.goals_preempted
        if preempted:
            self.get_logger().info(
                f"{preempted} older goal(s) preempted by newer ones (newest goal wins; "
                f"{stats.goals_preempted} of {stats.goals_received} goals so far)")
        if not result.ok:
            self._log_goal_refused(int(result.status), result.message)
            return
        self._plan_pub.publish(conv.path_to_msg(result.path_m, occupancy.frame_id,
                                                self.get_clock().now().to_msg()))
        self._nav2.goal_planned(occupancy, goal_xy, planned)
        self.get_logger().info(
            f"plan published: {len(result.path_m)} poses from "
            f"{cast(PathSource, result.source).value} in "
            f"{1e3 * result.planning_time_s:.1f} ms")

    def _current_start(self, occupancy: OccupancyMap) -> np.ndarray:
        """The start for a topic goal: the latest initialpose, else the default start."""
        if self._start is not None:
            conv.check_frame(self._start.frame_id, occupancy.frame_id, "start (initialpose)")
            return self._start.xy
        if self._settings.default_start_xy is None:
            raise conv.ConversionError(
                f"no start yet: publish one on '{self.resolve_topic_name('initialpose')}' "
                "(or set use_default_start)", PlanPath.Response.INVALID_INPUT)
        return np.asarray(self._settings.default_start_xy, dtype=np.float64)

    def _log_goal_refused(self, code: int, message: str) -> None:
        """The one warning line a refused topic goal gets (there is no reply channel)."""
        self.get_logger().warning(f"goal refused [{conv.status_name(code)}]: {message}")

    # --- service -------------------------------------------------------------------------

    def _on_plan_path(self, request: PlanPath.Request,
                      response: PlanPath.Response) -> PlanPath.Response:
        """Queue one PlanPath request for the planning thread; OVERLOADED at once when full."""
        outcome = self._worker.call(lambda: self._answer_plan_path(request, response))
        if outcome.admission is Admission.DONE:
            return outcome.value
        frame = self._map.frame_id if self._map is not None else conv.DEFAULT_MAP_FRAME
        if outcome.admission is Admission.OVERLOADED:
            message = (f"overloaded: {self._worker.max_queued} plan_path calls are already "
                       "waiting or being planned (max_queued_requests); retry later")
            code = PlanPath.Response.OVERLOADED
        else:
            message, code = "the node is shutting down", PlanPath.Response.UNKNOWN
        self.get_logger().warning(f"plan_path refused [{conv.status_name(code)}]: {message}",
                                  throttle_duration_sec=1.0)
        return conv.error_response(code, message, frame, self.get_clock().now().to_msg(),
                                   response)

    def _answer_plan_path(self, request: PlanPath.Request,
                          response: PlanPath.Response) -> PlanPath.Response:
        """Answer one PlanPath request; every failure is an error code, never an exception."""
        stamp = self.get_clock().now().to_msg()
        try:
            occupancy = self._request_map(request.map)
            conv.check_frame(request.start.header.frame_id, occupancy.frame_id, "start")
            conv.check_frame(request.goal.header.frame_id, occupancy.frame_id, "goal")
            start_xy = conv.xy_from_pose(request.start.pose)
            goal_xy = conv.xy_from_pose(request.goal.pose)
        except conv.ConversionError as exc:
            frame = self._map.frame_id if self._map is not None else conv.DEFAULT_MAP_FRAME
            self.get_logger().warning(
                f"plan_path refused [{conv.status_name(exc.code)}]: {exc}")
            return conv.error_response(exc.code, str(exc), frame, stamp, response)
        # false forbids repair for this request; true leaves it to repair_enabled.
        allow_repair = None if request.allow_repair else False
        result = self._plan(occupancy, start_xy, goal_xy, allow_repair)
        if not result.ok:
            self.get_logger().warning(
                f"plan_path failed [{conv.status_name(int(result.status))}]: {result.message}")
        return conv.plan_result_to_response(result, occupancy.frame_id, stamp, response)

    def _request_map(self, msg: OccupancyGrid) -> OccupancyMap:
        """The map a request names: its own, or the latest received when it has none."""
        if not conv.is_empty_map(msg):
            return conv.occupancy_map_from_msg(msg, self._settings.map_limits)
        if self._map is None:
            raise conv.ConversionError(
                f"the request has no map and none was received on "
                f"'{self.resolve_topic_name('map')}' yet", PlanPath.Response.NO_MAP)
        return self._map

    # --- planning ------------------------------------------------------------------------

    def _plan(self, occupancy: OccupancyMap, start_xy: np.ndarray, goal_xy: np.ndarray,
              allow_repair: bool | None) -> PlanResult:
        """Call the core planner; an unexpected exception becomes an UNKNOWN result."""
        try:
            with self._plan_lock:  # one plan at a time, whoever calls
                return self._planner.plan(occupancy, start_xy, goal_xy,
                                          allow_repair=allow_repair)
        except Exception as exc:  # noqa: BLE001 - bad input must never kill the node
            self.get_logger().error(f"planner raised {type(exc).__name__}: {exc}")
            return PlanResult(status=PlanStatus.UNKNOWN,
                              message=f"planner error: {type(exc).__name__}: {exc}")

    def destroy_node(self) -> None:
        """Stop the planning thread, then the node."""
        worker = getattr(self, "_worker", None)
        if worker is not None:
            worker.stop()
        super().destroy_node()

    @property
    def executor_threads(self) -> int:
        """Executor threads this node needs: one per queued call, plus spare ones."""
        return self._settings.max_queued_requests + SPARE_THREADS


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run lstm_planner_ros planner_node``); returns the exit status."""
    stop_on_sigint()
    rclpy.init(args=args)
    node: PlannerNode | None = None
    status = 0
    executor: MultiThreadedExecutor | None = None
    try:
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=node.executor_threads)
        executor.add_node(node)
        spin_until_shutdown(executor)
    except StartupError as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(f"not starting: {exc}")
        status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
