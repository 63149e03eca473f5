"""plan_client: call the planner node's ``plan_path`` service once and print the answer.

    plan_client --start -0.75 0.75 --goal 0.8 -0.8              # on the latest map received
    plan_client --start -0.75 0.75 --goal 0.8 -0.8 --map m.yaml # on this map file
    plan_client ... --no-repair --json answer.json

Exit status 0 when the error code is NONE, 3 for any other code, 2 when the service is not
found or does not answer in time.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from rclpy.node import Node

from lstm_planner_core.map_io import load_map
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import print_path, run_command, spin_until, write_json, xy_arg


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments."""
    parser = argparse.ArgumentParser(prog="plan_client",
                                     description="Call plan_path once and print the answer.")
    xy_arg(parser, "--start", "start position in the map frame (m)", required=True)
    xy_arg(parser, "--goal", "goal position in the map frame (m)", required=True)
    parser.add_argument("--map", metavar="YAML",
                        help="plan on this map_server file (default: the node's latest map)")
    parser.add_argument("--frame-id", default="", help="frame of start and goal ('' = map's)")
    parser.add_argument("--no-repair", action="store_true",
                        help="the network alone answers (no grid search)")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait")
    parser.add_argument("--json", metavar="FILE", help="also write the answer as JSON")
    return parser


def build_request(args: argparse.Namespace) -> PlanPath.Request:
    """The PlanPath request of the arguments."""
    request = PlanPath.Request()
    for pose, xy in ((request.start, args.start), (request.goal, args.goal)):
        pose.header.frame_id = args.frame_id
        pose.pose.position.x, pose.pose.position.y = float(xy[0]), float(xy[1])
    if args.map:
        request.map = conv.occupancy_map_to_msg(load_map(args.map))
    request.allow_repair = not args.no_repair
    return request


def _run(node: Node, args: argparse.Namespace) -> int:
    client = node.create_client(PlanPath, "plan_path")
    if not client.wait_for_service(timeout_sec=args.timeout):
        print(f"plan_client: service '{client.srv_name}' not found within {args.timeout:g} s",
              file=sys.stderr)
        return 2
    future = client.call_async(build_request(args))
    if not spin_until(node, future.done, args.timeout) or future.result() is None:
        print("plan_client: no answer in time", file=sys.stderr)
        return 2
    answer: PlanPath.Response = future.result()
    code = conv.status_name(answer.error_code)
    seconds = conv.seconds_from_duration(answer.planning_time)
    poses = [(p.pose.position.x, p.pose.position.y, conv.yaw_from_quaternion(p.pose.orientation))
             for p in answer.path.poses]
    line = (f"{code} ({answer.error_code}): {len(poses)} poses from "
            f"'{answer.source or '-'}' in {1e3 * seconds:.1f} ms")
    if answer.error_msg:
        line += f": {answer.error_msg}"
    print_path(poses, line)
    if args.json:
        write_json(args.json, {
            "error_code": answer.error_code, "error_name": code, "error_msg": answer.error_msg,
            "source": answer.source, "planning_time_s": seconds,
            "frame_id": answer.path.header.frame_id,
            "poses": [{"x": x, "y": y, "yaw": yaw} for x, y, yaw in poses]})
    return 0 if answer.error_code == PlanPath.Response.NONE else 3


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point."""
    return run_command("plan_client", _run, build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
