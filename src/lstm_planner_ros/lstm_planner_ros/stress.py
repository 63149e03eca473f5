"""Drive a running planner node hard, over real DDS: concurrent callers, goal bursts, memory.

Used by the adversarial tests (``test/test_adversarial_planner.py``) and by
``scripts/adversarial_figures.py``, which prints the figures:

- :func:`concurrent_calls` starts ``processes`` client processes (this module run as
  ``python -m lstm_planner_ros.stress client``), each firing ``calls_each`` plan_path calls at
  once, and counts how many were answered within the timeout, by error code;
- :func:`goal_burst` publishes goals as fast as it can and waits for the plan of the last;
- :func:`rss_bytes` reads a process's resident memory from /proc.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import spin_until
from lstm_planner_ros.qos import PLAN_QOS, SERVICE_QOS

# The burst publisher keeps every goal until the node has it (a depth-10 one drops them).
BURST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


def rss_bytes(pid: int) -> int:
    """Resident memory of process ``pid`` in bytes (Linux /proc)."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


@dataclass
class CallReport:
    """What became of concurrent plan_path calls.

    Attributes:
        sent: calls sent.
        answered: calls answered within the timeout.
        by_code: answered calls by error-code name (NONE, OVERLOADED, ...).
        max_latency_s: the slowest answer's time from sending (s).
        wall_s: from the first send to the last answer (or the timeout), per process, max.
    """

    sent: int = 0
    answered: int = 0
    by_code: dict[str, int] = field(default_factory=dict)
    max_latency_s: float = 0.0
    wall_s: float = 0.0

    def add(self, part: dict[str, Any]) -> None:
        """Fold one client process's counts in."""
        self.sent += int(part["sent"])
        self.answered += int(part["answered"])
        for name, count in part["by_code"].items():
            self.by_code[name] = self.by_code.get(name, 0) + int(count)
        self.max_latency_s = max(self.max_latency_s, float(part["max_latency_s"]))
        self.wall_s = max(self.wall_s, float(part["wall_s"]))


def _pose(x: float, y: float) -> PoseStamped:
    pose = PoseStamped()
    pose.pose.position.x = float(x)
    pose.pose.position.y = float(y)
    pose.pose.orientation.w = 1.0
    return pose


def run_client(calls: int, timeout_s: float, start: tuple[float, float],
               goal: tuple[float, float], service: str = "plan_path") -> dict[str, Any]:
    """Fire ``calls`` plan_path calls at once from this process; their counts (a dict)."""
    rclpy.init()
    node = Node(f"stress_client_{os.getpid()}")
    try:
        # A client's answers wait in its own reader: rmw's default service QoS keeps 10, and
        # with more calls in flight the oldest answers would be overwritten unread.
        client = node.create_client(PlanPath, service, qos_profile=SERVICE_QOS)
        if not client.wait_for_service(timeout_sec=30.0):
            raise RuntimeError(f"no {service} service within 30 s")
        sent_at = []
        futures = []
        t0 = time.monotonic()
        for _ in range(calls):
            request = PlanPath.Request(start=_pose(*start), goal=_pose(*goal))
            sent_at.append(time.monotonic())
            futures.append(client.call_async(request))
        done_at: dict[int, float] = {}

        def all_done() -> bool:
            now = time.monotonic()
            for i, future in enumerate(futures):
                if i not in done_at and future.done():
                    done_at[i] = now
            return len(done_at) == len(futures)

        spin_until(node, all_done, timeout_s)
        codes: Counter[str] = Counter()
        for i in done_at:
            codes[conv.status_name(int(futures[i].result().error_code))] += 1
        latencies = [done_at[i] - sent_at[i] for i in done_at]
        return {"sent": calls, "answered": len(done_at), "by_code": dict(codes),
                "max_latency_s": max(latencies, default=0.0),
                "wall_s": max(done_at.values(), default=t0 + timeout_s) - t0}
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def concurrent_calls(processes: int, calls_each: int, timeout_s: float,
                     start: tuple[float, float], goal: tuple[float, float],
                     service: str = "plan_path", env: dict[str, str] | None = None
                     ) -> CallReport:
    """``processes`` client processes, ``calls_each`` concurrent calls each; the totals."""
    command = [sys.executable, "-m", "lstm_planner_ros.stress", "client",
               "--calls", str(calls_each), "--timeout", str(timeout_s),
               "--start", str(start[0]), str(start[1]), "--goal", str(goal[0]), str(goal[1]),
               "--service", service]
    procs = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              env=dict(os.environ if env is None else env), text=True)
             for _ in range(processes)]
    report = CallReport()
    for proc in procs:
        out, err = proc.communicate(timeout=timeout_s + 60.0)
        if proc.returncode != 0:
            raise RuntimeError(f"stress client failed ({proc.returncode}): {err[-2000:]}")
        report.add(json.loads(out.strip().splitlines()[-1]))
    return report


@dataclass
class BurstReport:
    """A goal burst: goals sent, seconds to send them, and the plans seen meanwhile.

    Attributes:
        sent: goals published.
        send_s: seconds the publishing took.
        plans: plans received on ``plan`` until the one for the last goal.
        last_goal_planned: a plan ending at the last goal arrived within the timeout.
    """

    sent: int
    send_s: float
    plans: int
    last_goal_planned: bool


def goal_burst(driver: Node, goals: list[tuple[float, float]], timeout_s: float = 60.0,
               goal_topic: str = "goal_pose", plan_topic: str = "plan") -> BurstReport:
    """Publish ``goals`` back to back on ``goal_topic``; wait for the plan of the last one."""
    plans: list[PathMsg] = []
    sub = driver.create_subscription(PathMsg, plan_topic, plans.append, PLAN_QOS)
    pub = driver.create_publisher(PoseStamped, goal_topic, BURST_QOS)
    try:
        if not spin_until(driver, lambda: pub.get_subscription_count() > 0
                          and sub.get_publisher_count() > 0, 30.0):
            raise RuntimeError(f"no planner node on {goal_topic} / {plan_topic}")
        t0 = time.monotonic()
        for x, y in goals:
            msg = _pose(x, y)
            msg.header.frame_id = "map"
            pub.publish(msg)
        send_s = time.monotonic() - t0
        last = goals[-1]

        def last_planned() -> bool:
            return any(p.poses and abs(p.poses[-1].pose.position.x - last[0]) < 1e-9
                       and abs(p.poses[-1].pose.position.y - last[1]) < 1e-9 for p in plans)

        ok = spin_until(driver, last_planned, timeout_s)
        return BurstReport(len(goals), send_s, len(plans), bool(ok))
    finally:
        driver.destroy_publisher(pub)
        driver.destroy_subscription(sub)


def main(argv: list[str] | None = None) -> int:
    """``python -m lstm_planner_ros.stress client ...``: one client process (JSON out)."""
    parser = argparse.ArgumentParser(prog="lstm_planner_ros.stress")
    sub = parser.add_subparsers(dest="command", required=True)
    client = sub.add_parser("client", help="fire concurrent plan_path calls")
    client.add_argument("--calls", type=int, default=50)
    client.add_argument("--timeout", type=float, default=30.0)
    client.add_argument("--start", nargs=2, type=float, default=(-0.75, 0.75))
    client.add_argument("--goal", nargs=2, type=float, default=(0.8, -0.8))
    client.add_argument("--service", default="plan_path")
    args = parser.parse_args(argv)
    print(json.dumps(run_client(args.calls, args.timeout, tuple(args.start),
                                tuple(args.goal), args.service)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
