"""dataset_client: send one ``build_dataset`` goal to dataset_builder_node, show its progress,
cancel it on Ctrl-C.

    dataset_client --name ros_v1 --maps 10 --pairs 100           # 10 random maps
    dataset_client --name ros_v1 --maps 0 --pairs 100             # the maps received
    dataset_client --name ros_v1 --teacher shortest_clearance --workers 2 --no-progress

The goal's fields are lstm_planner_msgs/action/BuildDataset's (``--name`` fills
``dataset_name``: a relative name inside the node's ``data_root`` parameter). Ctrl-C asks the
node to cancel and waits for its answer (a cancelled build resumes when the same goal is sent
again). Exit status 0 when the dataset is complete, 3 when the node aborted the build (the
reason is printed), 130 when cancelled, 2 when the action server is not found or does not
answer in time.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

import rclpy
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from lstm_planner_core.cli_help import DefaultsHelpFormatter
from lstm_planner_msgs.action import BuildDataset
from lstm_planner_ros.cli_common import spin_until, split_argv

NAME = "dataset_client"
# How long a cancel request and the build's last answer may take after Ctrl-C (seconds).
CANCEL_TIMEOUT_S = 30.0


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (the goal's fields, with the action's defaults)."""
    defaults = BuildDataset.Goal()
    parser = argparse.ArgumentParser(prog=NAME, description=__doc__,
                                     formatter_class=DefaultsHelpFormatter)
    parser.add_argument("--name", required=True, metavar="NAME",
                        help="the dataset's name inside the node's data_root (dataset_name); "
                             "a finished or interrupted build of that name is resumed")
    parser.add_argument("--maps", type=int, default=defaults.num_random_maps,
                        help="random maps to generate; 0 = the maps the node received on map")
    parser.add_argument("--pairs", type=int, default=defaults.pairs_per_map,
                        help="start/goal pairs per map")
    parser.add_argument("--teacher", default="",
                        help="rrt_paper, rrt_connect, rrt_star or shortest_clearance; "
                             "'' = the node's default (rrt_paper)")
    parser.add_argument("--seed", type=int, default=defaults.seed,
                        help="seeds the random maps and the pair sampling")
    parser.add_argument("--workers", type=int, default=defaults.workers,
                        help="worker processes of the node; 0 = one per core")
    parser.add_argument("--timeout", type=float, default=10.0,
                        help="seconds to wait for the action server and for the goal's "
                             "acceptance (the build itself may take as long as it needs)")
    parser.add_argument("--no-progress", action="store_true",
                        help="one line per feedback message instead of a progress bar")
    return parser


def build_goal(args: argparse.Namespace) -> BuildDataset.Goal:
    """The goal of the arguments.

    Raises:
        ValueError: a count is negative (the message fields are unsigned).
    """
    for flag, value in (("--maps", args.maps), ("--pairs", args.pairs),
                        ("--seed", args.seed), ("--workers", args.workers)):
        if value < 0:
            raise ValueError(f"{flag} must be >= 0, got {value}")
    return BuildDataset.Goal(dataset_name=str(args.name), num_random_maps=args.maps,
                             pairs_per_map=args.pairs, teacher=args.teacher, seed=args.seed,
                             workers=args.workers)


class _Progress:
    """Feedback shown as a tqdm bar over maps (or as plain lines)."""

    def __init__(self, plain: bool) -> None:
        self._plain = plain
        self._bar: Any = None

    def update(self, feedback: BuildDataset.Feedback) -> None:
        eta = f"{feedback.eta_seconds:.0f} s" if feedback.eta_seconds >= 0.0 else "?"
        if self._plain:
            print(f"maps {feedback.maps_done}/{feedback.maps_total}, paths "
                  f"{feedback.paths_done}, {feedback.paths_per_second:.1f} paths/s, eta {eta}",
                  flush=True)
            return
        if self._bar is None:
            from tqdm import tqdm
            self._bar = tqdm(total=feedback.maps_total, unit="map", desc="build_dataset")
        self._bar.n = feedback.maps_done
        self._bar.set_postfix_str(f"{feedback.paths_done} paths, "
                                  f"{feedback.paths_per_second:.1f}/s, eta {eta}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _report(result: BuildDataset.Result, status: int) -> int:
    """Print the build's answer; the exit status."""
    line = (f"{result.maps} maps, {result.paths_kept} of {result.paths_attempted} paths kept, "
            f"{result.dataset_path or '-'}: {result.message}")
    if status == GoalStatus.STATUS_SUCCEEDED and result.success:
        print(f"done: {line}")
        return 0
    if status == GoalStatus.STATUS_CANCELED:
        print(f"cancelled: {line}")
        return 130
    print(f"{NAME}: build failed: {line}", file=sys.stderr)
    return 3


def _cancel(node: Node, handle: Any, result_future: Any) -> int:
    """Ask the node to cancel the goal and wait for the build's last answer."""
    print(f"{NAME}: cancelling ...", file=sys.stderr)
    cancel = handle.cancel_goal_async()
    spin_until(node, cancel.done, CANCEL_TIMEOUT_S)
    if spin_until(node, result_future.done, CANCEL_TIMEOUT_S) and result_future.result():
        answer = result_future.result()
        code = _report(answer.result, answer.status)
        return 130 if code == 0 else code
    print(f"{NAME}: no answer to the cancel request in {CANCEL_TIMEOUT_S:g} s", file=sys.stderr)
    return 130


def run(node: Node, args: argparse.Namespace) -> int:
    """Send the goal, show feedback until the result; Ctrl-C cancels."""
    goal = build_goal(args)
    client = ActionClient(node, BuildDataset, "build_dataset")
    progress = _Progress(plain=args.no_progress)
    try:
        if not client.wait_for_server(timeout_sec=args.timeout):
            print(f"{NAME}: action server '{node.resolve_topic_name('build_dataset')}' not "
                  f"found within {args.timeout:g} s", file=sys.stderr)
            return 2
        sent = client.send_goal_async(goal,
                                      feedback_callback=lambda msg: progress.update(msg.feedback))
        if not spin_until(node, sent.done, args.timeout) or sent.result() is None:
            print(f"{NAME}: the goal was not answered in time", file=sys.stderr)
            return 2
        handle = sent.result()
        if not handle.accepted:
            print(f"{NAME}: the goal was rejected", file=sys.stderr)
            return 3
        result_future = handle.get_result_async()
        try:
            while not result_future.done():
                rclpy.spin_once(node, timeout_sec=0.1)
        except KeyboardInterrupt:
            progress.close()
            return _cancel(node, handle, result_future)
        progress.close()
        answer = result_future.result()
        return _report(answer.result, answer.status)
    finally:
        progress.close()
        client.destroy()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point. rclpy's own SIGINT handler is off, so Ctrl-C reaches the wait loop as
    KeyboardInterrupt while the context still works, and the cancel request can be sent."""
    full, rest = split_argv(argv)
    args = build_parser().parse_args(rest)
    rclpy.init(args=full, signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    try:
        node = Node(NAME)
        return run(node, args)
    except KeyboardInterrupt:  # before the goal was accepted: nothing to cancel
        return 130
    except ValueError as exc:
        print(f"{NAME}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
