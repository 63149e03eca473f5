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
from nav_msgs.msg import OccupancyGrid
from rclpy.action import ActionClient
from rclpy.node import Node

from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_msgs.action import BuildDataset
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import spin_until
from lstm_planner_ros.node_process import NodeProcess, installed_executable
from lstm_planner_ros.qos import MAP_QOS

# These tests run install/: fail at once when it does not carry the sources (conftest.py).
pytestmark = pytest.mark.usefixtures("fresh_install")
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
def data_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The node's data root: every dataset of these tests lies below it."""
    return tmp_path_factory.mktemp("data_root")


@pytest.fixture(scope="module")
def builder(driver: Node, data_root: Path,
            tmp_path_factory: pytest.TempPathFactory) -> Iterator[ActionClient]:
    """The node under test and an action client connected to it."""
    log = tmp_path_factory.mktemp("logs") / "dataset_builder_node.log"
    proc = NodeProcess(installed_executable(ROOT / "install", "dataset_builder_node"),
                       ["--ros-args", "-r", "map:=builder_map", "-p",
                        f"data_root:={data_root}"], log)
    client = ActionClient(driver, BuildDataset, "build_dataset")
    try:
        if not client.wait_for_server(timeout_sec=TIMEOUT):
            pytest.fail(f"build_dataset never came up:\n{proc.output()}")
        yield client
    finally:
        client.destroy()
        status = proc.close(timeout_s=30.0)
        assert status == 0, f"node did not exit cleanly ({status}):\n{proc.output()}"


def _goal(name: str, **fields) -> BuildDataset.Goal:
    goal = BuildDataset.Goal(dataset_name=name, num_random_maps=1, pairs_per_map=4,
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
    handle = _send(driver, builder, _goal("none", num_random_maps=0))
    answer = _result(driver, handle)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert not answer.result.success and "no map was received" in answer.result.message


@pytest.mark.parametrize("fields, needle", [
    ({"teacher": "bogus"}, "unknown teacher"),
    ({"dataset_name": ""}, "dataset_name is empty"),
    ({"pairs_per_map": 0}, "pairs_per_map"),
])
def test_invalid_goal_is_aborted_with_reason(driver, builder, tmp_path, fields, needle):
    answer = _result(driver, _send(driver, builder, _goal("bad", **fields)))
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert needle in answer.result.message


def test_random_map_build_gives_feedback_and_a_dataset(driver, builder, data_root):
    feedback: list[BuildDataset.Feedback] = []
    out = data_root / "random"
    answer = _result(driver, _send(driver, builder, _goal("random"), feedback))
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
    result = answer.result
    assert result.success and result.maps == 1 and result.paths_attempted == 4
    assert 0 < result.paths_kept <= 4 and Path(result.dataset_path) == out
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True
    assert feedback, "no feedback"
    assert feedback[-1].maps_total == 1 and feedback[-1].maps_done == 1
    assert feedback[-1].paths_done == 4


def test_build_on_received_maps(driver, builder, data_root):
    grid = np.zeros((100, 100), dtype=np.int8)
    grid[30:70, 45:55] = 100
    occupancy = OccupancyMap(grid, 0.02, (-1.0, -1.0))
    pub = driver.create_publisher(OccupancyGrid, "builder_map", MAP_QOS)
    pub.publish(conv.occupancy_map_to_msg(occupancy))
    spin_until(driver, lambda: pub.get_subscription_count() > 0, TIMEOUT)
    # The map is latched; the node keeps it once received. Retry until it has arrived.
    out = data_root / "received"
    answer = None
    for _ in range(20):
        answer = _result(driver, _send(driver, builder,
                                       _goal("received", num_random_maps=0,
                                             pairs_per_map=3)))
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
    big = _goal("big", num_random_maps=200, pairs_per_map=200, workers=2,
                teacher="rrt_paper")
    handle = _send(driver, builder, big, feedback)
    # A second goal while one runs is rejected, not queued.
    second = builder.send_goal_async(_goal("other"))
    assert spin_until(driver, second.done, TIMEOUT) and not second.result().accepted
    assert spin_until(driver, lambda: bool(feedback), 60.0), "no feedback from the build"
    assert feedback[-1].maps_total == 200
    cancel = handle.cancel_goal_async()
    assert spin_until(driver, cancel.done, TIMEOUT)
    answer = _result(driver, handle, timeout_s=60.0)
    assert answer.status == GoalStatus.STATUS_CANCELED, answer.result.message
    assert not answer.result.success and answer.result.maps < 200
    # The node takes the next goal.
    answer = _result(driver, _send(driver, builder, _goal("after")))
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message


# ---------------------------------------------------------------------- hostile goals

def _snapshot(top: Path) -> dict[str, tuple[int, bytes]]:
    """Every file (and symlink) below ``top``: its size and content (symlinks: the target)."""
    out = {}
    for path in sorted(top.rglob("*")):
        if path.is_symlink():
            out[str(path)] = (-1, str(path.readlink()).encode())
        elif path.is_file():
            out[str(path)] = (path.stat().st_size, path.read_bytes())
        else:
            out[str(path)] = (0, b"dir")
    return out


def test_hostile_goals_touch_nothing_outside_the_data_root(driver, builder, data_root,
                                                           tmp_path):
    outside = data_root.parent / "outside"
    outside.mkdir(exist_ok=True)
    (outside / "shard_00000.npz").write_bytes(b"someone else's shard")
    (outside / ".keep.tmp-1").write_bytes(b"someone else's temporary file")
    (data_root / "link").symlink_to(outside, target_is_directory=True)
    foreign = data_root / "foreign"
    foreign.mkdir()
    (foreign / "shard_00000.npz").write_bytes(b"not a shard of any build")
    (foreign / ".shard_00000.npz.tmp-1").write_bytes(b"looks temporary, is not ours")
    bad_manifest = data_root / "bad_manifest"
    bad_manifest.mkdir()
    (bad_manifest / "manifest.json").write_text("{not json")
    linked_manifest = data_root / "linked_manifest"
    linked_manifest.mkdir()
    (linked_manifest / "manifest.json").symlink_to(outside / "manifest.json")
    before_outside = _snapshot(data_root.parent)
    hostile = [
        (str(outside), "not a path"), ("../outside", "'..'"), ("../../../tmp/x", "'..'"),
        ("a/../../outside", "'..'"), ("~/x", "not a path"), (".hidden", "not starting"),
        ("a//b", "empty"), ("a\\b", "not a path"), ("link", "symlink"),
        ("link/sub", "symlink"), ("foreign", "not a shard of this build"),
        ("bad_manifest", "corrupt"), ("linked_manifest", "symlink"),
        ("a/b/c/d/e", "more than 4 parts"),
    ]
    for name, needle in hostile:
        answer = _result(driver, _send(driver, builder, _goal(name)))
        assert answer.status == GoalStatus.STATUS_ABORTED, (name, answer.result.message)
        assert needle in answer.result.message, (name, answer.result.message)
    for fields, needle in (({"num_random_maps": 200_000}, "max_random_maps"),
                           ({"pairs_per_map": 1_000_000}, "max_pairs_per_map")):
        answer = _result(driver, _send(driver, builder, _goal("too_big", **fields)))
        assert answer.status == GoalStatus.STATUS_ABORTED and needle in answer.result.message
    # workers=8 on this machine is capped at its cores (the build itself succeeds).
    answer = _result(driver, _send(driver, builder, _goal("capped", workers=8)))
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.message
    after = _snapshot(data_root.parent)
    changed = {p for p in set(before_outside) | set(after)
               if before_outside.get(p) != after.get(p)}
    inside = str(data_root / "capped")
    logs = str(data_root.parent / "logs")  # the node's own log file, written as it runs
    outside_changes = sorted(p for p in changed if not p.startswith((inside, logs)))
    print(f"FIGURE hostile builder goals: {len(hostile) + 3} goals, {len(outside_changes)} "
          "files written or deleted outside the data root (or foreign files inside it)")
    assert outside_changes == [], f"files written or deleted elsewhere: {outside_changes}"
    assert not (data_root / "too_big").exists()
