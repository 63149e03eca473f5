"""demo: the whole ROS loop in one command (what ``make demo`` shows).

    demo                          # shipped model, built-in map, start (-0.75, 0.75) -> (0.8, -0.8)
    demo --map M.yaml --start X Y --goal X Y --out out/demo

Starts planner_node (the installed executable, with the installed config/planner.yaml) as a
subprocess, publishes the map latched on ``map``, sends the start on ``initialpose`` and the
goal on ``goal_pose``, waits for the ``plan``, prints it, checks it with the core's exact
collision checker and writes ``plan.json`` and ``plan.png`` (map + path) to ``--out``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
from rclpy.node import Node

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import print_path, spin_until, split_argv, write_json, xy_arg
from lstm_planner_ros.node_process import NodeProcess, RosoutWatcher, installed_executable
from lstm_planner_ros.parameters import (
    default_model_path,
    default_values,
    models_share_dir,
    planner_settings_from_values,
    share_dir,
)
from lstm_planner_ros.qos import MAP_QOS, PLAN_QOS, POSE_QOS
from lstm_planner_ros.send_goal import draw_png
from lstm_planner_ros.tiny_model import write_tiny_model

BUILTIN_MAP = Path("paper") / "maps" / "map_00.yaml"
"""The shipped map, relative to share/lstm_planner_models/."""


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments."""
    parser = argparse.ArgumentParser(prog="demo", description=__doc__.splitlines()[0])
    parser.add_argument("--map", help="map_server YAML (default: the shipped map_00, else a "
                        "random paper environment)")
    xy_arg(parser, "--start", "start (m, map frame)")
    xy_arg(parser, "--goal", "goal (m, map frame)")
    parser.add_argument("--model", help="model directory (default: the shipped model)")
    parser.add_argument("--out", default="out/demo", help="where plan.json and plan.png go")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per wait")
    return parser


def demo_map(arg: str | None) -> tuple[OccupancyMap, str]:
    """The map to show and where it came from."""
    if arg:
        return load_map(arg), arg
    share = models_share_dir()
    if share is not None and (share / BUILTIN_MAP).is_file():
        return load_map(share / BUILTIN_MAP), str(share / BUILTIN_MAP)
    from lstm_planner_core.environments import generate_environment
    return generate_environment(0).occupancy, "random paper environment 0"


def demo_model(arg: str | None, scratch: Path) -> tuple[str, str]:
    """(model directory, note): the given or shipped model, else an untrained tiny one."""
    if arg:
        return arg, f"model {arg}"
    shipped = Path(default_model_path())
    if (shipped / "model.pt").is_file():
        return str(shipped), f"shipped model {shipped}"
    tiny = write_tiny_model(scratch / "tiny_model")
    return str(tiny), (f"NOTE: no shipped model is installed ({shipped}); using an UNTRAINED "
                       "tiny model, so the path comes from the planner's grid search")


def planner_executable() -> Path:
    """planner_node next to this command (lib/lstm_planner_ros/), else under the install tree.

    Raises:
        FileNotFoundError: not built.
    """
    sibling = Path(sys.argv[0]).resolve().parent / "planner_node"
    if sibling.is_file():
        return sibling
    share = share_dir()
    install = share.parents[2] if share is not None else Path("install")
    return installed_executable(install, "planner_node")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; exit status 0 when a collision-free plan arrived."""
    _, rest = split_argv(argv)
    args = build_parser().parse_args(rest)
    occupancy, map_desc = demo_map(args.map)
    start = tuple(args.start) if args.start else (-0.75, 0.75)
    goal = tuple(args.goal) if args.goal else (0.8, -0.8)
    out = Path(args.out)
    scratch = Path(tempfile.mkdtemp(prefix="lstm-planner-demo-"))
    model, model_note = demo_model(args.model, scratch)
    print(f"map: {map_desc}\n{model_note}")
    share = share_dir()
    params = share / "config" / "planner.yaml" if share is not None else None
    node_args = ["--ros-args"] + (["--params-file", str(params)] if params else []) + \
        ["-p", f"model_path:={model}"]

    rclpy.init()
    driver = Node("demo_driver")
    rosout = RosoutWatcher(driver, ["planner_node"])
    planner = None
    try:
        map_pub = driver.create_publisher(OccupancyGrid, "map", MAP_QOS)
        map_pub.publish(conv.occupancy_map_to_msg(occupancy, driver.get_clock().now().to_msg()))
        print("map published latched on 'map'; starting planner_node ...")
        planner = NodeProcess(planner_executable(), node_args, scratch / "planner_node.log")
        plans: list[PathMsg] = []
        plan_sub = driver.create_subscription(PathMsg, "plan", plans.append, PLAN_QOS)
        goal_pub = driver.create_publisher(PoseStamped, "goal_pose", POSE_QOS)
        start_pub = driver.create_publisher(PoseWithCovarianceStamped, "initialpose", POSE_QOS)
        ready = spin_until(driver, lambda: goal_pub.get_subscription_count() > 0
                           and start_pub.get_subscription_count() > 0
                           and plan_sub.get_publisher_count() > 0, args.timeout)
        if not ready:
            print(f"planner_node did not come up:\n{planner.output()}", file=sys.stderr)
            return 1
        if not rosout.wait_for("map received:", args.timeout):
            print(f"planner_node got no map:\n{planner.output()}", file=sys.stderr)
            return 1
        start_msg = PoseWithCovarianceStamped()
        start_msg.header.frame_id = occupancy.frame_id
        start_msg.pose.pose.position.x, start_msg.pose.pose.position.y = start
        start_pub.publish(start_msg)
        if not rosout.wait_for("start set", args.timeout):
            print(f"planner_node did not take the start:\n{planner.output()}", file=sys.stderr)
            return 1
        goal_msg = PoseStamped()
        goal_msg.header.frame_id = occupancy.frame_id
        goal_msg.pose.position.x, goal_msg.pose.position.y = goal
        mark = rosout.mark()
        sent = time.perf_counter()
        goal_pub.publish(goal_msg)

        def answered() -> bool:
            return bool(plans) or any("goal refused" in m.msg for m in rosout.lines[mark:])

        spin_until(driver, answered, args.timeout)
        if not plans:
            lines = [m.msg for m in rosout.lines[mark:] if "goal refused" in m.msg]
            print(f"no plan: {lines[0] if lines else 'timed out'}", file=sys.stderr)
            return 1
        latency = time.perf_counter() - sent
    finally:
        if planner is not None:
            planner.close()
        driver.destroy_node()
        rclpy.try_shutdown()

    plan = plans[0]
    pts = conv.path_from_msg(plan)
    poses = [(p.pose.position.x, p.pose.position.y, conv.yaw_from_quaternion(p.pose.orientation))
             for p in plan.poses]
    length = sum(math.dist(a, b) for a, b in zip(pts.tolist(), pts.tolist()[1:]))
    blocking = planner_settings_from_values(default_values()).planner.blocking
    free = path_is_free_m(occupancy, pts, blocking)
    print_path(poses, f"plan on '{plan.header.frame_id}': {len(poses)} poses, {length:.3f} m, "
               f"{1e3 * latency:.1f} ms after the goal; collision-free: {free}")
    out.mkdir(parents=True, exist_ok=True)
    write_json(str(out / "plan.json"), {
        "map": map_desc, "model": model_note, "start": list(start), "goal": list(goal),
        "frame_id": plan.header.frame_id, "length_m": length, "collision_free": free,
        "latency_s": latency, "poses": [{"x": x, "y": y, "yaw": yaw} for x, y, yaw in poses]})
    draw_png(str(out / "plan.png"), occupancy, pts)
    print(f"wrote {out / 'plan.json'} and {out / 'plan.png'}")
    return 0 if free else 1


if __name__ == "__main__":
    sys.exit(main())
