"""map_publisher: publish a map file latched on ``map``, like nav2 map_server does.

    map_publisher MAP.yaml                  # a map_server YAML (+ its PGM/PNG image)
    map_publisher --random 3                # the paper's random environment number 3
    map_publisher MAP.yaml --duration 30    # exit after 30 s (default: until Ctrl-C)

The map is published once, reliable + transient_local (depth 1), so every subscriber that
joins while this command runs receives it; then the command just keeps the map available.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import rclpy
from nav_msgs.msg import OccupancyGrid
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import MapError, OccupancyMap
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import run_command
from lstm_planner_ros.qos import MAP_QOS


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments."""
    parser = argparse.ArgumentParser(
        prog="map_publisher", description="Publish a map latched on 'map' (map_server-like).")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("map_yaml", nargs="?", help="map_server YAML file")
    source.add_argument("--random", type=int, metavar="SEED",
                        help="publish the paper's random environment with this seed instead")
    parser.add_argument("--frame-id", default=None, help="override the map's frame (map)")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="exit after this many seconds (0: run until Ctrl-C)")
    return parser


def load_occupancy(args: argparse.Namespace) -> OccupancyMap:
    """The map the arguments name."""
    if args.random is not None:
        from lstm_planner_core.environments import generate_environment
        occupancy = generate_environment(args.random).occupancy
    else:
        occupancy = load_map(args.map_yaml)
    if args.frame_id:
        occupancy = OccupancyMap(occupancy.grid, occupancy.resolution_m, occupancy.origin_xy_m,
                                 args.frame_id)
    return occupancy


def _run(node: Node, args: argparse.Namespace) -> int:
    try:
        occupancy = load_occupancy(args)
    except MapError as exc:
        print(f"map_publisher: {exc}", file=sys.stderr)
        return 1
    deadline = time.monotonic() + args.duration if args.duration > 0 else None
    # Ctrl-C is how this command normally ends, also just after the map went out (a test or a
    # user stopping it as soon as the log line appears).
    try:
        publisher = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
        publisher.publish(conv.occupancy_map_to_msg(occupancy, node.get_clock().now().to_msg()))
        node.get_logger().info(
            f"published {occupancy.width_cells}x{occupancy.height_cells} map "
            f"({occupancy.resolution_m:g} m/cell, frame '{occupancy.frame_id}') latched on "
            f"'{publisher.topic_name}'")
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            rclpy.spin_once(node, timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point."""
    return run_command("map_publisher", _run, build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
