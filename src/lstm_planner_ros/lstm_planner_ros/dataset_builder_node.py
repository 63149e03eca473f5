"""dataset_builder_node: the core's dataset builder behind a ROS 2 action.

Interface (names are relative, so they remap):
    action      build_dataset  lstm_planner_msgs/action/BuildDataset (feedback, cancel)
    subscribes  map            nav_msgs/OccupancyGrid (reliable, transient_local, depth 1): every
                               distinct valid map is kept, in order, for goals that ask for
                               ``num_random_maps: 0`` (the changing environment)
    parameters  data_root (string, "" = ~/.local/share/lstm_planner/datasets): every dataset
                               is written below it, created if missing (read-only)
                max_workers (int, 0 = the machine's cores): workers per build at most
                max_random_maps, max_pairs_per_map (int, 10000 each): larger goals are refused
                max_received_maps (int, default 1000): oldest maps are dropped beyond it
                max_received_cells (int, default 64 M): ... and beyond this many cells in all
                max_map_cells (int, default 4096 * 4096): larger maps on ``map`` are refused
                backend (local | ray), ray_address (builder_backend.py): where maps are planned

A goal names a dataset (``dataset_name``, relative, inside data_root), never a path: absolute
names, ``..`` and symlinks below the root are refused with a reason
(lstm_planner_ros.dataset_goals). The core builder never deletes or replaces a file it did not
create (a foreign file in the dataset directory aborts the goal and is left untouched).

One build runs at a time (a second goal is rejected while one runs). The build itself runs in a
plain background thread (``lstm_planner_core.dataset.build_dataset``, which spawns its own
worker processes); that thread never touches rclpy. The action's execute callback, on a
MultiThreadedExecutor with a reentrant callback group, relays progress as feedback and a cancel
request as ``should_cancel``, so the executor keeps serving maps, goals and cancels meanwhile.
The output has the CLI's format and a cancelled build resumes when the same goal is sent again.
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import traceback
from collections import deque
from pathlib import Path
from typing import Any

import rclpy
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from lstm_planner_core.dataset_ray import BuildBackend
from lstm_planner_core.map_limits import MapLimits
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_msgs.action import BuildDataset
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.builder_backend import declare_build_backend
from lstm_planner_ros.dataset_goals import (
    DEFAULT_MAX_PAIRS_PER_MAP,
    DEFAULT_MAX_RANDOM_MAPS,
    BuilderLimits,
    DatasetGoalError,
    available_cores,
    dataset_dir,
    prepare_data_root,
)
from lstm_planner_ros.qos import MAP_QOS
from lstm_planner_ros.spinning import spin_until_shutdown, stop_on_sigint

NODE_NAME = "dataset_builder_node"
# How often the execute callback relays progress and checks for a cancel request.
_POLL_S = 0.1


class BuildJob:
    """One core build running in a background thread (no rclpy in it)."""

    def __init__(self, request: conv.DatasetBuildRequest, output_dir: Path,
                 maps: list[OccupancyMap] | None, backend: BuildBackend | None = None) -> None:
        """Prepare the build into ``output_dir``; :meth:`start` runs it."""
        self.request = request
        self.output_dir = output_dir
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
                self.output_dir, self.request.config,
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
        limit = self._int_parameter("max_received_maps", 1000, 1, 1_000_000,
                                    "Most maps received on 'map' kept for builds with "
                                    "num_random_maps 0 (the oldest are dropped first).")
        self._max_received_cells = self._int_parameter(
            "max_received_cells", 64 * 2**20, 1, 2**40,
            "Most cells of all maps kept from 'map' together (the oldest are dropped first).")
        self._map_limits = MapLimits(max_map_cells=self._int_parameter(
            "max_map_cells", MapLimits().max_map_cells, 1, 2**31 - 1,
            "Maps on 'map' with more cells (width * height) are refused; so are resolutions "
            "below 1 mm/cell."))
        cores = available_cores()
        max_workers = self._int_parameter(
            "max_workers", 0, 0, 4096,
            f"Worker processes per build at most (0: the machine's cores, {cores} here); goals "
            "asking for more get this many.")
        self._limits = BuilderLimits(
            max_workers=min(max_workers or cores, cores),
            max_random_maps=self._int_parameter(
                "max_random_maps", DEFAULT_MAX_RANDOM_MAPS, 1, 10**9,
                "Goals asking for more random maps are refused."),
            max_pairs_per_map=self._int_parameter(
                "max_pairs_per_map", DEFAULT_MAX_PAIRS_PER_MAP, 1, 10**9,
                "Goals asking for more start/goal pairs per map are refused."))
        root = self.declare_parameter(
            "data_root", "", ParameterDescriptor(
                description="Directory every dataset is written below (created if missing); "
                            "goals name a dataset inside it. Empty: "
                            "$XDG_DATA_HOME/lstm_planner/datasets (~/.local/share/...).",
                read_only=True)).value
        self._root = prepare_data_root(str(root))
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
            f"'{self.resolve_topic_name('map')}', datasets under {self._root} (at most "
            f"{self._limits.max_workers} workers)")

    def _int_parameter(self, name: str, default: int, low: int, high: int,
                       description: str) -> int:
        """Declare a read-only integer parameter in [low, high]; its value."""
        return int(self.declare_parameter(
            name, default, ParameterDescriptor(
                description=description, read_only=True,
                integer_range=[IntegerRange(from_value=low, to_value=high, step=1)])).value)

    # --- maps ----------------------------------------------------------------------------

    def _on_map(self, msg: OccupancyGrid) -> None:
        """Keep every distinct valid map (a re-sent identical map is not added twice)."""
        try:
            occupancy = conv.occupancy_map_from_msg(msg, self._map_limits)
        except conv.ConversionError as exc:
            self.get_logger().error(f"map rejected [{conv.status_name(exc.code)}]: {exc}")
            return
        with self._maps_lock:
            if self._maps and _same_map(self._maps[-1], occupancy):
                return
            self._maps.append(occupancy)
            while len(self._maps) > 1 and sum(m.grid.size for m in self._maps) \
                    > self._max_received_cells:
                self._maps.popleft()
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
        self.get_logger().info(f"build_dataset goal accepted: dataset {goal.dataset_name!r}")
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
            output_dir = dataset_dir(self._root, request.dataset_name)
            self._limits.check_counts(request.num_random_maps, request.config.pairs_per_map)
        except (conv.ConversionError, DatasetGoalError) as exc:
            return self._abort(goal_handle, f"invalid goal: {exc}")
        workers = self._limits.workers(request.config.workers)
        if request.config.workers > workers:
            self.get_logger().warning(f"workers {request.config.workers} capped at {workers} "
                                      "(max_workers, at most the machine's cores)")
        request = dataclasses.replace(
            request, config=dataclasses.replace(request.config, workers=workers))
        maps = None
        if request.num_random_maps == 0:
            maps = self.received_maps()
            if not maps:
                return self._abort(goal_handle, "num_random_maps is 0 and no map was received "
                                   f"on '{self.resolve_topic_name('map')}' yet")
        job = BuildJob(request, output_dir, maps, self._backend)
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
    stop_on_sigint()
    rclpy.init(args=args)
    node: DatasetBuilderNode | None = None
    executor = MultiThreadedExecutor(num_threads=4)
    status = 0
    try:
        node = DatasetBuilderNode()
        executor.add_node(node)
        spin_until_shutdown(executor)
    except DatasetGoalError as exc:  # the data root cannot be used
        rclpy.logging.get_logger(NODE_NAME).fatal(f"not starting: {exc}")
        status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.stop_builds()
        executor.shutdown(timeout_sec=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
