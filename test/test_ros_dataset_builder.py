"""dataset_builder_node end to end over real DDS: the node runs as a subprocess from install/.

The node listens on a remapped map topic (``builder_map``) so that maps latched by other tests
cannot reach it. Builds are tiny (one map, a few pairs, the fast grid teacher); the cancel test
starts a big build on two spawned worker processes and cancels it after the first feedback.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from action_msgs.msg import GoalStatus
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_msgs.action import BuildDataset
from nav_msgs.msg import OccupancyGrid
from rclpy.action import ActionClient
from rclpy.node import Node

from lstm_planner_ros import conversions as conv
from lstm_planner_ros.harness import NodeProcess, installed_executable, spin_until
from lstm_planner_ros.qos import MAP_QOS

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 30.0
TEACHER = "shortest_clearance"


@pytest.fixture(scope="module")
def driver() -> Iterator[Node]:
    rclpy.init()
    node = Node("builder_test_driver")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def builder(driver: Node, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ActionClient]:
    """The node under test and an action client connected to it."""
    log = tmp_path_factory.mktemp("logs") / "dataset_builder_node.log"
    proc = NodeProcess(installed_executable(ROOT / "install", "dataset_builder_node"),
                       ["--ros-args", "-r", "map:=builder_map"], log)
    client = ActionClient(driver, BuildDataset, "build_dataset")
    try:
        if not client.wait_for_server(timeout_sec=TIMEOUT):
            pytest.fail(f"build_dataset never came up:\n{proc.output()}")
        yield client
    finally:
        client.destroy()
        status = proc.close(timeout_s=30.0)
        assert status == 0, f"node did not exit cleanly ({status}):\n{proc.output()}"


def _goal(out: Path, **fields) -> BuildDataset.Goal:
    goal = BuildDataset.Goal(output_dir=str(out), num_random_maps=1, pairs_per_map=4,
                             teacher=TEACHER, seed=3, workers=1)
    for name, value in fields.items():
        setattr(goal, name, value)
    return goal


def _send(driver: Node, client: ActionClient, goal: BuildDataset.Goal,
          feedback: list | None = None):
    """Send a goal; the accepted goal handle (fails the test when rejected)."""
    future = client.send_goal_async(
        goal, feedback_callback=(lambda msg: feedback.append(msg.feedback))
        if feedback is not None else None)
    assert spin_until(driver, future.done, TIMEOUT), "goal not answered"
    handle = future.result()
    assert handle.accepted, "goal rejected"
    return handle


def _result(driver: Node, handle, timeout_s: float = 60.0):
    future = handle.get_result_async()
    assert spin_until(driver, future.done, timeout_s), "no result in time"
    return future.result()


def test_received_maps_needed_when_no_random_maps(driver, builder, tmp_path):
    handle = _send(driver, builder, _goal(tmp_path / "none", num_random_maps=0))
    answer = _result(driver, handle)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert not answer.result.success and "no map was received" in answer.result.message


@pytest.mark.parametrize("fields, needle", [
    ({"teacher": "bogus"}, "unknown teacher"),
    ({"output_dir": ""}, "output_dir is empty"),
    ({"pairs_per_map": 0}, "pairs_per_map"),
])
def test_invalid_goal_is_aborted_with_reason(driver, builder, tmp_path, fields, needle):
    answer = _result(driver, _send(driver, builder, _goal(tmp_path / "bad", **fields)))
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert needle in answer.result.message


def test_random_map_build_gives_feedback_and_a_dataset(driver, builder, tmp_path):
    feedback: list[BuildDataset.Feedback] = []
    out = tmp_path / "random"
    answer = _result(driver, _send(driver, builder, _goal(out), feedback))
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
    result = answer.result
    assert result.success and result.maps == 1 and result.paths_attempted == 4
    assert 0 < result.paths_kept <= 4 and Path(result.dataset_path) == out
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True
    assert feedback, "no feedback"
    assert feedback[-1].maps_total == 1 and feedback[-1].maps_done == 1
    assert feedback[-1].paths_done == 4


def test_build_on_received_maps(driver, builder, tmp_path):
    grid = np.zeros((100, 100), dtype=np.int8)
    grid[30:70, 45:55] = 100
    occupancy = OccupancyMap(grid, 0.02, (-1.0, -1.0))
    pub = driver.create_publisher(OccupancyGrid, "builder_map", MAP_QOS)
    pub.publish(conv.occupancy_map_to_msg(occupancy))
    spin_until(driver, lambda: pub.get_subscription_count() > 0, TIMEOUT)
    # The map is latched; the node keeps it once received. Retry until it has arrived.
    out = tmp_path / "received"
    answer = None
    for _ in range(20):
        answer = _result(driver, _send(driver, builder,
                                       _goal(out, num_random_maps=0, pairs_per_map=3)))
        if "no map was received" not in answer.result.message:
            break
        spin_until(driver, lambda: False, 0.2)
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
    assert answer.result.maps == 1 and answer.result.paths_attempted == 3
    with np.load(out / "shard_00000.npz") as shard:
        assert np.array_equal(shard["grid"], grid)
    driver.destroy_publisher(pub)


def test_cancel_stops_a_parallel_build_and_the_node_keeps_serving(driver, builder, tmp_path):
    feedback: list[BuildDataset.Feedback] = []
    big = _goal(tmp_path / "big", num_random_maps=200, pairs_per_map=200, workers=2,
                teacher="rrt_paper")
    handle = _send(driver, builder, big, feedback)
    # A second goal while one runs is rejected, not queued.
    second = builder.send_goal_async(_goal(tmp_path / "other"))
    assert spin_until(driver, second.done, TIMEOUT) and not second.result().accepted
    assert spin_until(driver, lambda: bool(feedback), 60.0), "no feedback from the build"
    assert feedback[-1].maps_total == 200
    cancel = handle.cancel_goal_async()
    assert spin_until(driver, cancel.done, TIMEOUT)
    answer = _result(driver, handle, timeout_s=60.0)
    assert answer.status == GoalStatus.STATUS_CANCELED, answer.result.message
    assert not answer.result.success and answer.result.maps < 200
    # The node takes the next goal.
    answer = _result(driver, _send(driver, builder, _goal(tmp_path / "after")))
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
