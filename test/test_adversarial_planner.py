"""planner_node under hostile load, over real DDS: concurrent callers, goal bursts, bad maps.

The node runs from install/ in its own namespace (``/adv``), with an untrained tiny model (its
paths are poor; repair and fallback make them valid). Every plan_path call must be answered
(a path, an error code, or OVERLOADED at once); a goal burst must end with the plan of the
newest goal and every other goal counted as preempted; a malformed or oversized map must be
refused with INVALID_MAP and leave the node serving. The large cases (200 calls from 4
processes, 2000 goals, a 10000x10000 map) are slow-marked; scripts/adversarial_figures.py
prints the same figures.
"""

from __future__ import annotations

import array
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import spin_until
from lstm_planner_ros.node_process import NodeProcess, RosoutWatcher, installed_executable
from lstm_planner_ros.qos import MAP_QOS, SERVICE_QOS
from lstm_planner_ros.stress import _pose, concurrent_calls, goal_burst, rss_bytes
from lstm_planner_ros.tiny_model import write_tiny_model

# These tests run install/: fail at once when it does not carry the sources (conftest.py).
pytestmark = pytest.mark.usefixtures("fresh_install")
ROOT = Path(__file__).resolve().parents[1]
NS = "/adv"
R = PlanPath.Response
START = (-0.75, 0.75)
GOAL = (0.8, -0.8)
TIMEOUT = 30.0


def paper_map() -> OccupancyMap:
    grid = np.zeros((100, 100), dtype=np.int8)
    grid[35:65, 35:65] = 100
    return OccupancyMap(grid, 0.02, (-1.0, -1.0), "map")


@pytest.fixture(scope="module")
def driver() -> Iterator[Node]:
    rclpy.init()
    node = Node("adversarial_driver")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def rosout(driver: Node) -> RosoutWatcher:
    return RosoutWatcher(driver, ["adv.planner_node"])


@pytest.fixture(scope="module")
def map_pub(driver: Node):
    pub = driver.create_publisher(OccupancyGrid, f"{NS}/map", MAP_QOS)
    pub.publish(conv.occupancy_map_to_msg(paper_map()))
    return pub


@pytest.fixture(scope="module")
def planner(driver: Node, rosout: RosoutWatcher, map_pub,
            tmp_path_factory: pytest.TempPathFactory) -> Iterator[NodeProcess]:
    model = write_tiny_model(tmp_path_factory.mktemp("model"))
    log = tmp_path_factory.mktemp("logs") / "planner_node.log"
    proc = NodeProcess(installed_executable(ROOT / "install", "planner_node"),
                       ["--ros-args", "-r", f"__ns:={NS}", "-p", f"model_path:={model}",
                        "-p", "repair_time_budget:=0.2"], log)
    try:
        client = driver.create_client(PlanPath, f"{NS}/plan_path")
        if not client.wait_for_service(timeout_sec=90.0):
            pytest.fail(f"plan_path never came up:\n{proc.output()}")
        # The latched map has arrived once a request without a map plans.
        assert spin_until(driver, lambda: _call(driver, client, START, GOAL).error_code
                          != R.NO_MAP, TIMEOUT), proc.output()
        driver.destroy_client(client)
        yield proc
    finally:
        status = proc.close()
        assert status == 0, f"node did not exit cleanly ({status}):\n{proc.output()}"


def _call(driver: Node, client, start, goal, grid: OccupancyGrid | None = None):
    request = PlanPath.Request(start=_pose(*start), goal=_pose(*goal))
    if grid is not None:
        request.map = grid
    future = client.call_async(request)
    assert spin_until(driver, future.done, TIMEOUT), "plan_path not answered"
    return future.result()


def test_many_concurrent_calls_from_one_process_are_all_answered(driver, planner):
    client = driver.create_client(PlanPath, f"{NS}/plan_path", qos_profile=SERVICE_QOS)
    futures = [client.call_async(PlanPath.Request(start=_pose(*START), goal=_pose(*GOAL)))
               for _ in range(100)]
    assert spin_until(driver, lambda: all(f.done() for f in futures), TIMEOUT), \
        f"{sum(f.done() for f in futures)} of 100 answered"
    codes = {int(f.result().error_code) for f in futures}
    assert codes <= {R.NONE, R.OVERLOADED}, codes
    assert any(int(f.result().error_code) == R.NONE for f in futures)
    overloaded = [f.result() for f in futures if f.result().error_code == R.OVERLOADED]
    assert all("max_queued_requests" in r.error_msg for r in overloaded)
    driver.destroy_client(client)


def _grid_msg(width: int, height: int, resolution: float, origin=(0.0, 0.0),
              data: bytes | None = None) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = "map"
    msg.info.width, msg.info.height = width, height
    msg.info.resolution = resolution
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", data if data is not None else bytes(width * height))
    return msg


@pytest.mark.parametrize("grid, needle", [
    (_grid_msg(10, 10, 1e-45), "resolution"),            # float32 denormal: extent collapses
    (_grid_msg(10, 10, 1e-4), "resolution"),             # below the 1 mm minimum
    (_grid_msg(10, 10, float("nan")), "resolution"),
    (_grid_msg(10, 10, 3e38), "resolution"),
    (_grid_msg(10, 10, 0.05, origin=(1e300, 0.0)), "origin"),
    (_grid_msg(10, 10, 0.05, data=bytes(99)), "99 cells"),
    (_grid_msg(5000, 5000, 0.05, data=bytes(1)), "max_map_cells"),  # refused by size first
    (_grid_msg(10, 10, 0.05, data=b"\x7f" * 100), "values"),
])
def test_degenerate_maps_are_refused_and_the_node_keeps_serving(driver, planner, grid,
                                                                 needle):
    client = driver.create_client(PlanPath, f"{NS}/plan_path")
    answer = _call(driver, client, (0.1, 0.1), (0.3, 0.3), grid)
    assert answer.error_code == R.INVALID_MAP, (answer.error_code, answer.error_msg)
    assert needle in answer.error_msg or needle in answer.error_msg.lower(), answer.error_msg
    assert _call(driver, client, START, GOAL).error_code == R.NONE  # the next one plans
    driver.destroy_client(client)


def test_tiny_maps_plan_or_answer_with_a_code(driver, planner):
    client = driver.create_client(PlanPath, f"{NS}/plan_path")
    for width, height in ((1, 1), (1, 200), (200, 1)):
        grid = _grid_msg(width, height, 0.05)
        answer = _call(driver, client, (0.02, 0.02), (0.03, 0.03), grid)
        assert answer.error_code in (R.NONE, R.NO_VALID_PATH, R.GOAL_OUTSIDE_MAP), \
            (width, height, answer.error_code, answer.error_msg)
    driver.destroy_client(client)


def _preempted(rosout: RosoutWatcher, since: int) -> tuple[int, int, int]:
    """(plans published, goals refused, goals preempted) in the node's log lines."""
    published = refused = preempted = 0
    for line in rosout.lines[since:]:
        if line.msg.startswith("plan published"):
            published += 1
        elif line.msg.startswith("goal refused"):
            refused += 1
        found = re.match(r"(\d+) older goal\(s\) preempted", line.msg)
        if found:
            preempted += int(found.group(1))
    return published, refused, preempted


def test_goal_burst_plans_the_newest_and_counts_every_preempted_goal(driver, planner,
                                                                      rosout):
    mark = rosout.mark()
    goals = [(0.8 - 0.001 * (i % 50), -0.8 + 0.001 * (i % 37)) for i in range(299)]
    goals.append((0.7, -0.7))
    report = goal_burst(driver, goals, timeout_s=60.0, goal_topic=f"{NS}/goal_pose",
                        plan_topic=f"{NS}/plan")
    assert report.last_goal_planned, report

    def accounted() -> bool:
        return sum(_preempted(rosout, mark)) == len(goals)

    spin_until(driver, accounted, 10.0)
    published, refused, preempted = _preempted(rosout, mark)
    print(f"FIGURE goal burst of {len(goals)} in {report.send_s:.2f} s: {published} planned, "
          f"{refused} refused, {preempted} preempted (logged); newest goal planned")
    assert published + refused + preempted == len(goals), (published, refused, preempted)
    assert preempted > 0 and published >= 1


@pytest.mark.slow
def test_200_calls_from_4_processes_are_all_answered_within_30s(planner):
    report = concurrent_calls(4, 50, 30.0, START, GOAL, service=f"{NS}/plan_path")
    print(f"FIGURE 200 concurrent plan_path calls from 4 processes: {report.answered}/"
          f"{report.sent} answered ({100 * report.answered / report.sent:.0f}%) within 30 s, "
          f"by code {report.by_code}, slowest answer {report.max_latency_s:.2f} s")
    assert report.sent == 200 and report.answered == 200, report
    assert set(report.by_code) <= {"NONE", "OVERLOADED"}, report
    assert report.max_latency_s < 30.0


@pytest.mark.slow
def test_memory_after_2000_goals_stays_within_10_percent(driver, planner):
    pid = planner.proc.pid
    warm = [(0.8 - 0.002 * (i % 40), -0.8) for i in range(200)]
    assert goal_burst(driver, warm, goal_topic=f"{NS}/goal_pose",
                      plan_topic=f"{NS}/plan").last_goal_planned
    before = rss_bytes(pid)
    for round_ in range(10):
        goals = [(0.8 - 0.002 * ((i + round_) % 40), -0.8 + 0.001 * (i % 30))
                 for i in range(200)]
        assert goal_burst(driver, goals, goal_topic=f"{NS}/goal_pose",
                          plan_topic=f"{NS}/plan").last_goal_planned
    after = rss_bytes(pid)
    print(f"FIGURE node RSS after 2000 goals: {before / 2**20:.1f} -> {after / 2**20:.1f} MiB "
          f"({100 * (after / before - 1):+.1f}%; target within 10%)")
    assert after <= 1.10 * before, f"RSS {before / 2**20:.1f} -> {after / 2**20:.1f} MiB"


@pytest.mark.slow
def test_huge_map_is_refused_and_memory_comes_back(driver, planner, map_pub):
    """The issue's case: a 10000x10000 map on ``map``, then a small map replaces it."""
    pid = planner.proc.pid
    client = driver.create_client(PlanPath, f"{NS}/plan_path")
    assert _call(driver, client, START, GOAL).error_code == R.NONE
    start_rss = rss_bytes(pid)
    side = 10_000
    data = bytearray(side * side)
    data[side // 2::side] = b"\x64" * side  # one wall
    huge = _grid_msg(side, side, 0.05, data=bytes(data))
    del data
    map_pub.publish(huge)
    # Until the huge map is refused, the old map stays in use and plans go on.
    spin_until(driver, lambda: False, 5.0)
    assert _call(driver, client, START, GOAL).error_code == R.NONE
    after_topic = rss_bytes(pid)
    map_pub.publish(conv.occupancy_map_to_msg(paper_map()))  # a small map replaces it
    assert spin_until(driver, lambda: _call(driver, client, START, GOAL).error_code == R.NONE,
                      TIMEOUT)
    end_rss = rss_bytes(pid)
    # The same map inside a plan_path request (another DDS reader, which keeps its own buffer).
    answer = _call(driver, client, (1.0, 1.0), (400.0, 400.0), huge)
    assert answer.error_code == R.INVALID_MAP and "max_map_cells" in answer.error_msg
    del huge
    assert _call(driver, client, START, GOAL).error_code == R.NONE
    after_request = rss_bytes(pid)
    print(f"FIGURE huge map 10000x10000 on 'map': refused INVALID_MAP; node RSS "
          f"{start_rss / 2**20:.0f} MiB at start, {after_topic / 2**20:.0f} after it, "
          f"{end_rss / 2**20:.0f} after a small map replaced it ({end_rss / start_rss:.2f}x; "
          f"target <= 1.5x); the same map in a plan_path request: INVALID_MAP, RSS then "
          f"{after_request / 2**20:.0f} MiB ({after_request / start_rss:.2f}x)")
    assert end_rss <= 1.5 * start_rss, f"RSS {start_rss / 2**20:.0f} -> {end_rss / 2**20:.0f}"
    driver.destroy_client(client)
