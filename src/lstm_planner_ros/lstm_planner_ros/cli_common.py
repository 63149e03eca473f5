"""Shared plumbing of the small console commands (map_publisher, send_goal, plan_client)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from lstm_planner_ros.spinning import stop_on_sigint


def split_argv(argv: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """(all args for rclpy.init, the non-ROS args for argparse) of a command line."""
    full = list(sys.argv if argv is None else argv)
    return full, remove_ros_args(full)[1:]


def xy_arg(parser: argparse.ArgumentParser, flag: str, help_text: str,
           required: bool = False) -> None:
    """Add an ``--flag X Y`` option of two floats."""
    parser.add_argument(flag, nargs=2, type=float, metavar=("X", "Y"), required=required,
                        help=help_text)


def spin_until(node: Node, done: Callable[[], bool], timeout_s: float) -> bool:
    """Spin ``node`` until ``done()`` holds or ``timeout_s`` passes; whether it held."""
    deadline = time.monotonic() + timeout_s
    while not done():
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            return False
        rclpy.spin_once(node, timeout_sec=min(0.05, remaining))
    return True


def write_json(path: str, data: dict[str, Any]) -> None:
    """Write ``data`` as indented JSON (parent directories created)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def print_path(poses: Sequence[tuple[float, float, float]], header: str) -> None:
    """Print a header line and one 'x y yaw' line per pose."""
    print(header)
    for x, y, yaw in poses:
        print(f"  {x: .4f} {y: .4f} {math.degrees(yaw): 7.1f} deg")


def run_command(name: str, body: Callable[[Node, argparse.Namespace], int],
                parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse args, init rclpy, make a node ``name``, run ``body``, shut down; exit status."""
    full, rest = split_argv(argv)
    args = parser.parse_args(rest)
    stop_on_sigint()
    rclpy.init(args=full)
    node: Node | None = None
    try:
        node = Node(name)
        return body(node, args)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    except (OSError, ValueError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
