"""dataset_builder_node with ``backend: ray`` over real DDS (node subprocess from install/).

Each build starts a local Ray instance in the node (several seconds); the dataset must be the
process pool's, byte for byte, and a cancel must stop a Ray build like a pool build.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.node import Node

from lstm_planner_core.dataset import build_dataset
from lstm_planner_msgs.action import BuildDataset
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import spin_until
from lstm_planner_ros.node_process import NodeProcess, installed_executable

# These tests run install/: fail at once when it does not carry the sources (conftest.py).
pytestmark = pytest.mark.usefixtures("fresh_install")
ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 30.0


@pytest.fixture(scope="module")
def driver() -> Iterator[Node]:
    rclpy.init()
    node = Node("ray_builder_test_driver")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def builder(driver: Node, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ActionClient]:
    log = tmp_path_factory.mktemp("logs") / "dataset_builder_node.log"
    root = tmp_path_factory.mktemp("data_root")
    proc = NodeProcess(installed_executable(ROOT / "install", "dataset_builder_node"),
                       ["--ros-args", "-r", "map:=ray_builder_map", "-p", "backend:=ray",
                        "-p", f"data_root:={root}"], log)
    client = ActionClient(driver, BuildDataset, "build_dataset")
    client.data_root = root  # type: ignore[attr-defined]
    try:
        if not client.wait_for_server(timeout_sec=TIMEOUT):
            pytest.fail(f"build_dataset never came up:\n{proc.output()}")
        yield client
    finally:
        client.destroy()
        status = proc.close(timeout_s=30.0)
        assert status == 0, f"node did not exit cleanly ({status}):\n{proc.output()}"


def _goal(name: str, **fields) -> BuildDataset.Goal:
    goal = BuildDataset.Goal(dataset_name=name, num_random_maps=2, pairs_per_map=6,
                             teacher="shortest_clearance", seed=3, workers=2)
    for name, value in fields.items():
        setattr(goal, name, value)
    return goal


def _run(driver: Node, client: ActionClient, goal: BuildDataset.Goal, feedback: list,
         cancel_after_feedback: bool = False, timeout_s: float = 120.0):
    future = client.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback))
    assert spin_until(driver, future.done, TIMEOUT), "goal not answered"
    handle = future.result()
    assert handle.accepted
    if cancel_after_feedback:
        assert spin_until(driver, lambda: bool(feedback), timeout_s), "no feedback"
        cancel = handle.cancel_goal_async()
        assert spin_until(driver, cancel.done, TIMEOUT)
    result = handle.get_result_async()
    assert spin_until(driver, result.done, timeout_s), "no result in time"
    return result.result()


def test_ray_build_gives_the_pool_dataset_and_cancel_stops_it(driver, builder, tmp_path):
    feedback: list = []
    goal = _goal("ray")
    answer = _run(driver, builder, goal, feedback)
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
    assert feedback and feedback[-1].maps_done == 2
    request = conv.dataset_request_from_goal(goal)
    assert build_dataset(tmp_path / "pool", request.config, num_random_maps=2,
                         show_progress_bar=False).ok
    for name in ("manifest.json", "shard_00000.npz", "shard_00001.npz"):
        assert (builder.data_root / "ray" / name).read_bytes() == \
            (tmp_path / "pool" / name).read_bytes()
    # A big Ray build cancelled after its first feedback stops with its finished shards.
    big = _goal("big", num_random_maps=200, pairs_per_map=200, teacher="rrt_paper")
    feedback.clear()
    answer = _run(driver, builder, big, feedback, cancel_after_feedback=True)
    assert answer.status == GoalStatus.STATUS_CANCELED, answer.result.message
    assert not answer.result.success and answer.result.maps < 200
