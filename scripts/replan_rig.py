"""Shared rig of the replanning demo and benchmark: a planner node, a map, a robot, a goal.

:class:`ReplanRig` starts planner_node from install/ (run ``make build`` first) as a
subprocess, publishes a latched map on ``map`` and the robot's pose on ``amcl_pose``, sends a
goal on ``goal_pose`` and collects every path the node publishes on ``plan`` with its arrival
time. :func:`obstacle_on_path` builds the changed map: the base map plus a square obstacle on
a point of the active path.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
from rclpy.node import Node

from lstm_planner_core.collision import path_is_free_m, points_blocked
from lstm_planner_core.models import choose_model
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import spin_until
from lstm_planner_ros.node_process import NodeProcess, RosoutWatcher, installed_executable
from lstm_planner_ros.qos import MAP_QOS, PLAN_QOS, POSE_QOS, ROBOT_POSE_QOS
from lstm_planner_ros.tiny_model import write_tiny_model

ROOT = Path(__file__).resolve().parents[1]
BLOCKING = BlockingConfig()   # the node's defaults


def pick_model(arg: str | None, tmp: Path) -> tuple[Path, str]:
    """(model directory, description): ``arg``, else models/paper, else a tiny model."""
    if arg:
        return Path(arg), f"model {arg}"
    paper = ROOT / "models" / "paper"
    if (paper / "model.pt").is_file():
        return paper, "shipped model models/paper"
    choice = choose_model(ROOT / "models")
    if (choice.path / "model.pt").is_file():
        return choice.path, f"shipped model models/{choice.name}"
    return write_tiny_model(tmp / "tiny"), "untrained tiny model (no shipped model found)"


def obstacle_on_path(base: OccupancyMap, path_m: np.ndarray, fraction: float,
                     half_cells: int, keep_free: list[np.ndarray]) -> OccupancyMap | None:
    """``base`` plus a square of ``2 * half_cells`` cells centred on the point a ``fraction``
    along ``path_m``; None when the square would cover one of ``keep_free``."""
    seg = np.hypot(*np.diff(path_m, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    point = np.array([np.interp(fraction * along[-1], along, path_m[:, k]) for k in (0, 1)])
    col, row = np.floor(base.world_to_cell(point)).astype(int)
    grid = base.grid.copy()
    rows = slice(max(row - half_cells, 0), row + half_cells)
    grid[rows, max(col - half_cells, 0):col + half_cells] = 100
    moved = base.with_grid(grid)
    blocked = moved.blocked(BLOCKING)
    for xy in keep_free:
        if points_blocked(blocked, moved.world_to_cell(np.asarray(xy))[None, :])[0]:
            return None
    return moved


class ReplanRig:
    """One planner node on a map with a robot and a goal; see the module doc."""

    def __init__(self, model: Path, occupancy: OccupancyMap, robot_xy, extra_args=()) -> None:
        self.tmp = Path(tempfile.mkdtemp(prefix="replan-rig-"))
        rclpy.init()
        self.driver = Node("replan_driver")
        self.rosout = RosoutWatcher(self.driver, ["planner_node"])
        self.plans: list[tuple[float, PathMsg]] = []
        self.driver.create_subscription(
            PathMsg, "plan", lambda m: self.plans.append((time.perf_counter(), m)), PLAN_QOS)
        self.map_pub = self.driver.create_publisher(OccupancyGrid, "map", MAP_QOS)
        self.goal_pub = self.driver.create_publisher(PoseStamped, "goal_pose", POSE_QOS)
        self.start_pub = self.driver.create_publisher(PoseWithCovarianceStamped, "initialpose",
                                                      POSE_QOS)
        self.pose_pub = self.driver.create_publisher(PoseWithCovarianceStamped, "amcl_pose",
                                                     ROBOT_POSE_QOS)
        self.publish_map(occupancy)
        self.node = NodeProcess(installed_executable(ROOT / "install", "planner_node"),
                                ["--ros-args", "-p", f"model_path:={model}",
                                 "-p", "replan_min_interval:=0.0", *extra_args],
                                self.tmp / "planner_node.log")
        ok = spin_until(self.driver, lambda: self.goal_pub.get_subscription_count() > 0
                        and self.pose_pub.get_subscription_count() > 0
                        and self.start_pub.get_subscription_count() > 0, 90.0)
        if not ok or not self.rosout.wait_for("map received", 30.0):
            self.close()
            raise RuntimeError(f"planner_node did not come up:\n{self.node.output()}")
        pose = PoseWithCovarianceStamped()
        pose.header.frame_id = occupancy.frame_id
        pose.pose.pose.position.x, pose.pose.pose.position.y = map(float, robot_xy)
        self.pose_pub.publish(pose)
        self.start_pub.publish(pose)
        self.frame = occupancy.frame_id

    def publish_map(self, occupancy: OccupancyMap) -> float:
        """Publish a map (latched); the time just before publishing."""
        msg = conv.occupancy_map_to_msg(occupancy, self.driver.get_clock().now().to_msg())
        sent = time.perf_counter()
        self.map_pub.publish(msg)
        return sent

    def send_goal(self, goal_xy) -> float:
        """Publish a goal on goal_pose; the time just before publishing."""
        msg = PoseStamped()
        msg.header.frame_id = self.frame
        msg.pose.position.x, msg.pose.position.y = map(float, goal_xy)
        sent = time.perf_counter()
        self.goal_pub.publish(msg)
        return sent

    def wait_plan(self, count: int, timeout_s: float = 10.0) -> tuple[float, np.ndarray] | None:
        """The ``count``-th plan (1-based): (arrival time, points), or None on timeout."""
        spin_until(self.driver, lambda: len(self.plans) >= count, timeout_s)
        if len(self.plans) < count:
            return None
        stamp, msg = self.plans[count - 1]
        return stamp, conv.path_from_msg(msg)

    def settle(self, seconds: float) -> None:
        """Spin for ``seconds`` (collects late messages)."""
        spin_until(self.driver, lambda: False, seconds)

    def close(self) -> None:
        self.node.close()
        self.driver.destroy_node()
        rclpy.try_shutdown()


def is_free(occupancy: OccupancyMap, path_m: np.ndarray) -> bool:
    """Whether a path is collision-free on a map under the node's default blocking."""
    return path_is_free_m(occupancy, path_m, BLOCKING)


def fail(message: str) -> int:
    print(message, file=sys.stderr)
    return 1
