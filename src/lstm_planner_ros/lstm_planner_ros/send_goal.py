"""send_goal: what RViz's "2D Pose Estimate" + "2D Goal Pose" do, from a terminal.

    send_goal --goal 0.8 -0.8                       # start: the node's default / last one
    send_goal --start -0.75 0.75 --goal 0.8 -0.8    # publish initialpose first
    send_goal --goal 0.8 -0.8 --json plan.json --png plan.png

Publishes the start (if given) on ``initialpose`` and the goal on ``goal_pose``, waits for one
``plan`` (nav_msgs/Path) and prints it; optionally writes it as JSON and draws it over the map
received on ``map`` as a PNG. Exit status 0 when a plan arrived, 3 when the planner node
refused the goal (its warning, read from /rosout, is printed), 2 when no planner node or no
answer was found in time.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.plotting import draw_occupancy, pyplot, save_figure
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import print_path, run_command, spin_until, write_json, xy_arg
from lstm_planner_ros.qos import MAP_QOS, PLAN_QOS, POSE_QOS

ROSOUT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments."""
    parser = argparse.ArgumentParser(
        prog="send_goal",
        description="Publish a start on initialpose and a goal on goal_pose; print the plan.")
    xy_arg(parser, "--goal", "goal position in the map frame (m)", required=True)
    xy_arg(parser, "--start", "start position (published on initialpose first)")
    parser.add_argument("--goal-yaw", type=float, default=0.0, help="goal heading (rad)")
    parser.add_argument("--frame-id", default="map", help="frame of start and goal (map)")
    parser.add_argument("--timeout", type=float, default=10.0,
                        help="seconds to wait for the planner node and for the plan")
    parser.add_argument("--json", metavar="FILE", help="also write the plan as JSON")
    parser.add_argument("--png", metavar="FILE",
                        help="also draw the plan over the map received on 'map'")
    parser.add_argument("--quiet", action="store_true", help="print only the summary line")
    parser.add_argument("--planner-name", default="planner_node",
                        help="name of the planner node whose refusals are reported")
    return parser


def _pose_stamped(node: Node, xy: Sequence[float], yaw: float, frame: str) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.pose.position.x, msg.pose.position.y = float(xy[0]), float(xy[1])
    msg.pose.orientation = conv.yaw_to_quaternion(yaw)
    return msg


def _run(node: Node, args: argparse.Namespace) -> int:
    plans: list[Path] = []
    maps: list[OccupancyGrid] = []
    plan_sub = node.create_subscription(Path, "plan", plans.append, PLAN_QOS)
    refusals: list[str] = []
    sent_at: list[float] = []

    def on_log(msg: Log) -> None:
        """Catch the planner node's refusal of our goal (it has no reply channel)."""
        stamp = msg.stamp.sec + 1e-9 * msg.stamp.nanosec
        if sent_at and stamp >= sent_at[0] and msg.level >= Log.WARN \
                and msg.name.endswith(args.planner_name) and "goal refused" in msg.msg:
            refusals.append(msg.msg)

    node.create_subscription(Log, "/rosout", on_log, ROSOUT_QOS)
    if args.png:
        node.create_subscription(OccupancyGrid, "map", maps.append, MAP_QOS)
    goal_pub = node.create_publisher(PoseStamped, "goal_pose", POSE_QOS)
    start_pub = node.create_publisher(PoseWithCovarianceStamped, "initialpose", POSE_QOS)

    def matched() -> bool:
        """Whether the planner node's readers and its plan writer are all matched."""
        return (goal_pub.get_subscription_count() > 0 and plan_sub.get_publisher_count() > 0
                and (args.start is None or start_pub.get_subscription_count() > 0))

    if not spin_until(node, matched, args.timeout):
        print(f"send_goal: no planner node found on '{goal_pub.topic_name}' within "
              f"{args.timeout:g} s", file=sys.stderr)
        return 2
    if args.start is not None:
        pose = _pose_stamped(node, args.start, 0.0, args.frame_id)
        start = PoseWithCovarianceStamped()
        start.header, start.pose.pose = pose.header, pose.pose
        start_pub.publish(start)
    sent = time.perf_counter()
    goal = _pose_stamped(node, args.goal, args.goal_yaw, args.frame_id)
    sent_at.append(goal.header.stamp.sec + 1e-9 * goal.header.stamp.nanosec)
    goal_pub.publish(goal)
    if not spin_until(node, lambda: bool(plans or refusals), args.timeout):
        print(f"send_goal: no plan within {args.timeout:g} s; the planner node's log says why",
              file=sys.stderr)
        return 2
    if not plans:
        print(f"send_goal: {refusals[0]}", file=sys.stderr)
        return 3
    latency = time.perf_counter() - sent
    plan = plans[0]
    poses = [(p.pose.position.x, p.pose.position.y, conv.yaw_from_quaternion(p.pose.orientation))
             for p in plan.poses]
    length = sum(math.dist(a[:2], b[:2]) for a, b in zip(poses, poses[1:]))
    summary = (f"plan: {len(poses)} poses, {length:.3f} m, frame '{plan.header.frame_id}', "
               f"received {1e3 * latency:.1f} ms after the goal")
    if args.quiet:
        print(summary)
    else:
        print_path(poses, summary)
    if args.json:
        write_json(args.json, {
            "frame_id": plan.header.frame_id,
            "stamp": {"sec": plan.header.stamp.sec, "nanosec": plan.header.stamp.nanosec},
            "start": list(args.start) if args.start is not None else None,
            "goal": list(args.goal), "latency_s": latency, "length_m": length,
            "poses": [{"x": x, "y": y, "yaw": yaw} for x, y, yaw in poses]})
    if args.png:
        spin_until(node, lambda: bool(maps), 1.0)
        occupancy = conv.occupancy_map_from_msg(maps[-1]) if maps else None
        draw_png(args.png, occupancy, conv.path_from_msg(plan))
    return 0


def draw_png(path: str, occupancy: OccupancyMap | None, points: np.ndarray) -> None:
    """Draw the path (and the map, when known) to a PNG file."""
    plt = pyplot()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    fig, ax = plt.subplots(figsize=(5, 5), dpi=100)
    if occupancy is not None:
        draw_occupancy(ax, occupancy)
    ax.plot(pts[:, 0], pts[:, 1], "-o", color="tab:blue", markersize=3, linewidth=1.5)
    ax.plot(pts[:1, 0], pts[:1, 1], "s", color="tab:green", markersize=8, label="start")
    ax.plot(pts[-1:, 0], pts[-1:, 1], "*", color="tab:red", markersize=12, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point."""
    return run_command("send_goal", _run, build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
