#!/usr/bin/env python3
"""Benchmark goal_pose -> plan latency of planner_node over loopback DDS (target p50 <= 5 ms).

    scripts/with_env.sh python scripts/bench_ros_latency.py            # shipped model if any
    scripts/with_env.sh python scripts/bench_ros_latency.py --model DIR --goals 200 --map M.yaml

Starts planner_node from install/ (run `make build` first) as a subprocess, publishes a map
latched on `map` (default: the paper's random environment 0) and a start on `initialpose`,
then sends goals one at a time on `goal_pose` and times each until its `plan` arrives. Goals
are drawn (seeded) from free cells of the paper's goal region. It also calls `plan_path` for
the same queries and reports the node's own planning time, so transport and planning can be
told apart. Without a shipped model it uses an untrained tiny model (then most paths come from
repair, which is slower than a trained network's): say which in any figure you quote.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
from rclpy.node import Node

from lstm_planner_core.collision import points_blocked
from lstm_planner_core.environments import GOAL_REGION, generate_environment
from lstm_planner_core.map_io import load_map
from lstm_planner_core.models import choose_model
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import spin_until
from lstm_planner_ros.node_process import NodeProcess, RosoutWatcher, installed_executable
from lstm_planner_ros.qos import MAP_QOS, PLAN_QOS, POSE_QOS
from lstm_planner_ros.tiny_model import write_tiny_model

ROOT = Path(__file__).resolve().parents[1]
START = (-0.75, 0.75)


def free_goals(occupancy: OccupancyMap, count: int, seed: int) -> np.ndarray:
    """``[count, 2]`` goals in the paper's goal region that touch no blocked cell."""
    rng = np.random.default_rng(seed)
    blocked = occupancy.blocked(BlockingConfig())
    goals = []
    while len(goals) < count:
        cand = GOAL_REGION.sample(rng, 4 * count)
        ok = ~points_blocked(blocked, occupancy.world_to_cell(cand))
        goals.extend(cand[ok].tolist())
    return np.asarray(goals[:count])


def pick_model(arg: str | None, tmp: Path) -> tuple[Path, str]:
    """(model directory, description) to benchmark."""
    if arg:
        return Path(arg), f"model {arg}"
    choice = choose_model(ROOT / "models")        # the planner node's default
    if (choice.path / "model.pt").is_file():
        return choice.path, f"shipped model models/{choice.name}"
    return write_tiny_model(tmp / "tiny"), "untrained tiny model (no shipped model found)"


def percentiles(values_s: list[float]) -> dict[str, float]:
    """p50 / p95 / mean / max in milliseconds."""
    ms = 1e3 * np.asarray(values_s)
    return {"p50_ms": float(np.percentile(ms, 50)), "p95_ms": float(np.percentile(ms, 95)),
            "mean_ms": float(ms.mean()), "max_ms": float(ms.max()), "n": int(ms.size)}


def main() -> int:
    """Run the benchmark; print a table and optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="model directory (default: shipped, else tiny)")
    parser.add_argument("--map", help="map_server YAML (default: random environment 0)")
    parser.add_argument("--goals", type=int, default=200, help="timed goals")
    parser.add_argument("--warmup", type=int, default=10, help="untimed goals first")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args()

    occupancy = load_map(args.map) if args.map else generate_environment(0).occupancy
    goals = free_goals(occupancy, args.warmup + args.goals, args.seed)
    tmp = Path(tempfile.mkdtemp(prefix="bench-ros-"))
    model, model_desc = pick_model(args.model, tmp)

    rclpy.init()
    driver = Node("bench_driver")
    rosout = RosoutWatcher(driver, ["planner_node"])
    map_pub = driver.create_publisher(OccupancyGrid, "map", MAP_QOS)
    map_pub.publish(conv.occupancy_map_to_msg(occupancy))
    node = NodeProcess(installed_executable(ROOT / "install", "planner_node"),
                       ["--ros-args", "-p", f"model_path:={model}", "--log-level", "warn"],
                       tmp / "planner_node.log")
    try:
        plans: list[tuple[float, PathMsg]] = []
        driver.create_subscription(
            PathMsg, "plan", lambda m: plans.append((time.perf_counter(), m)), PLAN_QOS)
        goal_pub = driver.create_publisher(PoseStamped, "goal_pose", POSE_QOS)
        start_pub = driver.create_publisher(PoseWithCovarianceStamped, "initialpose", POSE_QOS)
        client = driver.create_client(PlanPath, "plan_path")
        if not client.wait_for_service(timeout_sec=60.0):
            print(f"planner_node did not come up:\n{node.output()}", file=sys.stderr)
            return 1
        spin_until(driver, lambda: goal_pub.get_subscription_count() > 0
                   and start_pub.get_subscription_count() > 0, 10.0)
        start = PoseWithCovarianceStamped()
        start.header.frame_id = occupancy.frame_id
        start.pose.pose.position.x, start.pose.pose.position.y = START
        start_pub.publish(start)

        topic_s: list[float] = []
        refused = 0
        for i, (gx, gy) in enumerate(goals):
            msg = PoseStamped()
            msg.header.frame_id = occupancy.frame_id
            msg.pose.position.x, msg.pose.position.y = float(gx), float(gy)
            count = len(plans)
            mark = rosout.mark()
            sent = time.perf_counter()
            goal_pub.publish(msg)
            got = spin_until(driver, lambda: len(plans) > count or len(rosout.lines) > mark,
                             10.0)
            if not got or len(plans) == count:
                refused += 1
                continue
            if i >= args.warmup:
                topic_s.append(plans[-1][0] - sent)

        service_s: list[float] = []
        planning_s: list[float] = []
        sources: dict[str, int] = {}
        for i, (gx, gy) in enumerate(goals):
            req = PlanPath.Request()
            req.start.pose.position.x, req.start.pose.position.y = START
            req.goal.pose.position.x, req.goal.pose.position.y = float(gx), float(gy)
            sent = time.perf_counter()
            future = client.call_async(req)
            spin_until(driver, future.done, 10.0)
            answer = future.result()
            if i < args.warmup or answer is None:
                continue
            service_s.append(time.perf_counter() - sent)
            planning_s.append(conv.seconds_from_duration(answer.planning_time))
            key = answer.source or conv.status_name(answer.error_code)
            sources[key] = sources.get(key, 0) + 1
    finally:
        node.close()
        driver.destroy_node()
        rclpy.try_shutdown()

    report = {"model": model_desc, "map": args.map or "random environment 0",
              "goal_pose_to_plan": percentiles(topic_s) if topic_s else None,
              "plan_path_round_trip": percentiles(service_s) if service_s else None,
              "node_planning_time": percentiles(planning_s) if planning_s else None,
              "sources": sources, "refused_goals": refused}
    print(f"model: {model_desc}; map: {report['map']}; sources: {sources}; "
          f"refused topic goals: {refused}")
    for key in ("goal_pose_to_plan", "plan_path_round_trip", "node_planning_time"):
        row = report[key]
        if row:
            print(f"  {key:22s} p50 {row['p50_ms']:7.2f} ms  p95 {row['p95_ms']:7.2f} ms  "
                  f"mean {row['mean_ms']:7.2f} ms  max {row['max_ms']:7.2f} ms  (n={row['n']})")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
