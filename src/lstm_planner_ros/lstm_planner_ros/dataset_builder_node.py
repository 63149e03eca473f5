"""dataset_builder_node: the core's dataset builder behind a ROS 2 action.

Interface (names are relative, so they remap):
    action      build_dataset  lstm_planner_msgs/action/BuildDataset (feedback, cancel)
    subscribes  map            nav_msgs/OccupancyGrid (reliable, transient_local, depth 1): every
                               distinct valid map is kept, in order, for goals that ask for
                               ``num_random_maps: 0`` (the changing environment)
    parameters  max_received_maps (int, default 1000): oldest maps are dropped beyond it
                backend (local | ray), ray_address (builder_backend.py): where maps are planned

One build runs at a time (a second goal is rejected while one runs). The build itself runs in a
plain background thread (``lstm_planner_core.dataset.build_dataset``, which spawns its own
worker processes); that thread never touches rclpy. The action's execute callback, on a
MultiThreadedExecutor with a reentrant callback group, relays progress as feedback and a cancel
request as ``should_cancel``, so the executor keeps serving maps, goals and cancels meanwhile.
The output has the CLI's format and a cancelled build resumes when the same goal is sent again.
"""

from __future__ import annotations

import sys
import threading
import traceback
from collections import deque
from typing import Any

import rclpy
from lstm_planner_core.dataset_ray import BuildBackend
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_msgs.action import BuildDataset
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from lstm_planner_ros import conversions as conv
from lstm_planner_ros.builder_backend import declare_build_backend
from lstm_planner_ros.qos import MAP_QOS

NODE_NAME = "dataset_builder_node"
# How often the execute callback relays progress and checks for a cancel request.
_POLL_S = 0.1


class BuildJob:
    """One core build running in a background thread (no rclpy in it)."""

    def __init__(self, request: conv.DatasetBuildRequest,
                 maps: list[OccupancyMap] | None, backend: BuildBackend | None = None) -> None:
        """Prepare the build; :meth:`start` runs it."""
        self.request = request
        self.maps = maps
        self.backend = backend
        self.cancel = threading.Event()
        self.done = threading.Event()
        self.summary: Any = None
        self.error: str = ""
        self.traceback: str = ""
        self._progress: Any = None
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="dataset-build", daemon=True)

    def start(self) -> None:
        """Start the build thread."""
        self._thread.start()

    def latest_progress(self) -> Any:
        """The newest BuildProgress reported (None before the first)."""
        with self._lock:
            return self._progress

    def _on_progress(self, progress: Any) -> None:
        with self._lock:
            self._progress = progress

    def _run(self) -> None:
        from lstm_planner_core.dataset import build_dataset
        try:
            self.summary = build_dataset(
                self.request.output_dir, self.request.config,
                num_random_maps=self.request.num_random_maps, maps=self.maps,
                progress=self._on_progress, should_cancel=self.cancel.is_set,
                show_progress_bar=False, backend=self.backend)
        except Exception as exc:  # noqa: BLE001 - reported as the goal's result
            self.error = f"{type(exc).__name__}: {exc}"
            self.traceback = traceback.format_exc()
        finally:
            self.done.set()

    def join(self, timeout_s: float) -> None:
        """Wait for the thread to end."""
        self._thread.join(timeout_s)


class DatasetBuilderNode(Node):
    """Serves build_dataset; keeps the maps received on ``map``."""

    def __init__(self, **node_kwargs: Any) -> None:
        """Declare the parameter, subscribe ``map`` and open the action server."""
        super().__init__(NODE_NAME, **node_kwargs)
        limit = self.declare_parameter(
            "max_received_maps", 1000,
            ParameterDescriptor(description="Most maps received on 'map' kept for builds with "
                                "num_random_maps 0 (the oldest are dropped first).",
                                integer_range=[IntegerRange(from_value=1, to_value=1_000_000,
                                                            step=1)])).value
        self._maps: deque[OccupancyMap] = deque(maxlen=int(limit))
        self._backend = declare_build_backend(self)
        self._maps_lock = threading.Lock()
        self._job: BuildJob | None = None
        self._busy = False
        self._job_lock = threading.Lock()
        self._shutting_down = threading.Event()
        group = ReentrantCallbackGroup()
        self.create_subscription(OccupancyGrid, "map", self._on_map, MAP_QOS,
                                 callback_group=group)
        self._server = ActionServer(self, BuildDataset, "build_dataset",
                                    execute_callback=self._execute,
                                    goal_callback=self._on_goal,
                                    cancel_callback=self._on_cancel, callback_group=group)
        self.get_logger().info(
            f"ready: action '{self.resolve_service_name('build_dataset')}', maps from "
            f"'{self.resolve_topic_name('map')}'")

    # --- maps ----------------------------------------------------------------------------

    def _on_map(self, msg: OccupancyGrid) -> None:
        """Keep every distinct valid map (a re-sent identical map is not added twice)."""
        try:
            occupancy = conv.occupancy_map_from_msg(msg)
        except conv.ConversionError as exc:
            self.get_logger().error(f"map rejected [{conv.status_name(exc.code)}]: {exc}")
            return
        with self._maps_lock:
            if self._maps and _same_map(self._maps[-1], occupancy):
                return
            self._maps.append(occupancy)
            count = len(self._maps)
        self.get_logger().info(
            f"map received: {occupancy.width_cells}x{occupancy.height_cells}; {count} kept")

    def received_maps(self) -> list[OccupancyMap]:
        """A snapshot of the maps kept so far, oldest first."""
        with self._maps_lock:
            return list(self._maps)

    # --- action --------------------------------------------------------------------------

    def _on_goal(self, goal: BuildDataset.Goal) -> GoalResponse:
        """Accept one build at a time (invalid goals are accepted and aborted with a reason)."""
        with self._job_lock:
            if self._busy:
                self.get_logger().warning("build_dataset goal rejected: a build is running")
                return GoalResponse.REJECT
            self._busy = True
        self.get_logger().info(f"build_dataset goal accepted: output {goal.output_dir!r}")
        return GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle: ServerGoalHandle) -> CancelResponse:
        """Always accept a cancel: the build stops at its next check and keeps its shards."""
        del goal_handle
        self.get_logger().info("build_dataset cancel requested")
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle: ServerGoalHandle) -> BuildDataset.Result:
        """Run the build in its thread, relay feedback and cancel; return the result."""
        try:
            return self._run_goal(goal_handle)
        finally:
            with self._job_lock:
                self._job = None
                self._busy = False

    def _run_goal(self, goal_handle: ServerGoalHandle) -> BuildDataset.Result:
        try:
            request = conv.dataset_request_from_goal(goal_handle.request)
        except conv.ConversionError as exc:
            return self._abort(goal_handle, f"invalid goal: {exc}")
        maps = None
        if request.num_random_maps == 0:
            maps = self.received_maps()
            if not maps:
                return self._abort(goal_handle, "num_random_maps is 0 and no map was received "
                                   f"on '{self.resolve_topic_name('map')}' yet")
        job = BuildJob(request, maps, self._backend)
        with self._job_lock:
            self._job = job
        job.start()
        sent = None
        while not job.done.wait(_POLL_S):
            if self._stopping():
                job.cancel.set()
            elif goal_handle.is_cancel_requested:
                job.cancel.set()
            else:
                sent = self._relay(goal_handle, job, sent)
        if self._stopping():  # rclpy is shutting down: no more ROS calls on this goal
            return BuildDataset.Result(success=False, message="node shut down; the build "
                                       "stopped and resumes when sent again")
        self._relay(goal_handle, job, sent)
        if job.error:
            self.get_logger().error(f"build failed: {job.error}")
            return self._abort(goal_handle, f"build failed: {job.error}")
        result = conv.summary_to_result(job.summary)
        if job.summary.cancelled and goal_handle.is_cancel_requested:
            goal_handle.canceled()
            self.get_logger().info(f"build cancelled: {job.summary.message}")
        elif job.summary.ok:
            goal_handle.succeed()
            self.get_logger().info(f"build done: {job.summary.message}")
        else:
            goal_handle.abort()
            self.get_logger().warning(f"build incomplete: {job.summary.message}")
        return result

    def _relay(self, goal_handle: ServerGoalHandle, job: BuildJob, sent: Any) -> Any:
        """Publish feedback when the progress changed; the progress now sent."""
        progress = job.latest_progress()
        if progress is not None and progress is not sent and goal_handle.is_active:
            goal_handle.publish_feedback(conv.progress_to_feedback(progress))
        return progress

    def _abort(self, goal_handle: ServerGoalHandle, message: str) -> BuildDataset.Result:
        self.get_logger().warning(f"build_dataset goal aborted: {message}")
        goal_handle.abort()
        return BuildDataset.Result(success=False, message=message)

    def _stopping(self) -> bool:
        """Whether the node is shutting down (Ctrl-C or rclpy shutdown)."""
        return self._shutting_down.is_set() or not self.context.ok()

    def stop_builds(self, timeout_s: float = 30.0) -> None:
        """Ask a running build to stop (at shutdown) and wait for its thread."""
        self._shutting_down.set()
        with self._job_lock:
            job = self._job
        if job is not None:
            job.cancel.set()
            job.join(timeout_s)


def _same_map(a: OccupancyMap, b: OccupancyMap) -> bool:
    """Whether two maps have the same content and geometry."""
    return (a.grid.shape == b.grid.shape and a.resolution_m == b.resolution_m
            and a.origin_xy_m == b.origin_xy_m and a.frame_id == b.frame_id
            and bool((a.grid == b.grid).all()))


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run lstm_planner_ros dataset_builder_node``)."""
    rclpy.init(args=args)
    node: DatasetBuilderNode | None = None
    executor = MultiThreadedExecutor(num_threads=4)
    try:
        node = DatasetBuilderNode()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.stop_builds()
        executor.shutdown(timeout_sec=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
