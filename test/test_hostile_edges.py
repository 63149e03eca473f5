"""The edges that face hostile callers, without ROS traffic: the planning queue, dataset names
inside the data root, builder limits and map limits."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core.map_io import load_map
from lstm_planner_core.map_limits import MapLimitError, MapLimits
from lstm_planner_core.occupancy_map import MapError, OccupancyMap
from lstm_planner_ros.dataset_goals import (
    BuilderLimits,
    DatasetGoalError,
    dataset_dir,
    prepare_data_root,
)
from lstm_planner_ros.plan_service import Admission, PlanWorker

# ---------------------------------------------------------------------- the planning queue


def test_calls_beyond_the_queue_are_refused_at_once_and_the_rest_all_run():
    worker = PlanWorker(max_queued=3)
    gate = threading.Event()
    outcomes: list = []
    lock = threading.Lock()

    def caller(i: int) -> None:
        outcome = worker.call(lambda: (gate.wait(10.0), i)[1])
        with lock:
            outcomes.append(outcome)

    threads = [threading.Thread(target=caller, args=(i,)) for i in range(10)]
    for t in threads:
        t.start()
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:  # 7 of 10 are refused while 3 wait on the gate
        with lock:
            if len(outcomes) == 7:
                break
        time.sleep(0.01)
    with lock:
        assert len(outcomes) == 7
        assert all(o.admission is Admission.OVERLOADED for o in outcomes)
    gate.set()
    for t in threads:
        t.join(10.0)
    done = [o for o in outcomes if o.admission is Admission.DONE]
    assert len(done) == 3 and len(outcomes) == 10
    stats = worker.stats()
    assert (stats.calls_done, stats.calls_overloaded, stats.calls_queued) == (3, 7, 0)
    worker.stop()


def test_a_job_error_is_raised_in_the_caller_and_the_worker_goes_on():
    worker = PlanWorker(max_queued=2)
    with pytest.raises(ZeroDivisionError):
        worker.call(lambda: 1 / 0)
    assert worker.call(lambda: 42).value == 42
    worker.stop()
    assert worker.call(lambda: 1).admission is Admission.STOPPED


def test_the_newest_goal_preempts_older_ones_and_is_delivered():
    worker = PlanWorker(max_queued=2)
    gate = threading.Event()
    delivered: list[int] = []
    worker.call(lambda: None)  # the thread is up
    # The first goal blocks the planner; 98 more arrive meanwhile; only the newest is planned
    # after it, and the first one's plan is stale by then.
    worker.submit_goal(lambda: gate.wait(10.0) and 0, delivered.append)
    time.sleep(0.05)
    for i in range(1, 100):
        worker.submit_goal(lambda i=i: i, delivered.append)
    gate.set()
    deadline = time.monotonic() + 10.0
    while worker.stats().goals_planned + worker.stats().goals_preempted < 100 \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    stats = worker.stats()
    assert delivered == [99]
    assert (stats.goals_received, stats.goals_planned, stats.goals_preempted) == (100, 1, 99)
    worker.stop()


def test_goals_and_calls_alternate_so_neither_starves():
    worker = PlanWorker(max_queued=50)
    order: list[str] = []
    gate = threading.Event()
    worker.submit_goal(lambda: gate.wait(10.0), lambda _: order.append("goal0"))
    time.sleep(0.05)
    threads = [threading.Thread(target=worker.call, args=(lambda: order.append("call"),))
               for _ in range(5)]
    for t in threads:
        t.start()
    time.sleep(0.1)
    worker.submit_goal(lambda: None, lambda _: order.append("goal1"))
    gate.set()
    for t in threads:
        t.join(10.0)
    deadline = time.monotonic() + 5.0
    while "goal1" not in order and time.monotonic() < deadline:
        time.sleep(0.01)
    assert "goal1" in order and order.index("goal1") < len(order) - 1  # before the last call
    worker.stop()


# ---------------------------------------------------------------------- dataset names


@pytest.fixture
def root(tmp_path: Path) -> Path:
    return prepare_data_root(tmp_path / "root")


@pytest.mark.parametrize("name", ["/etc", "../x", "a/../../x", "..", ".", "~/x", ".hidden",
                                  "a//b", "a\\b", "a/./b", "", "  ", "x" * 200,
                                  "a/b/c/d/e", "a b", "a\0b", "-/../x"])
def test_dataset_names_that_could_leave_the_root_are_refused(root, name):
    with pytest.raises(DatasetGoalError):
        dataset_dir(root, name)


def test_valid_names_stay_inside_and_symlinks_are_refused(root, tmp_path):
    assert dataset_dir(root, "paper_v8") == root / "paper_v8"
    assert dataset_dir(root, "runs/2026-12/a.b") == root / "runs" / "2026-12" / "a.b"
    outside = tmp_path / "outside"
    outside.mkdir()
    (root / "out").symlink_to(outside)
    (root / "in").symlink_to(root / "paper_v8")
    (root / "file").write_text("x")
    for name in ("out", "out/x", "in", "file", "file/x"):
        with pytest.raises(DatasetGoalError):
            dataset_dir(root, name)


def test_the_data_root_is_created_and_must_be_a_directory(tmp_path):
    made = prepare_data_root(tmp_path / "a" / "b")
    assert made.is_dir() and (made.stat().st_mode & 0o777) == 0o700
    (tmp_path / "f").write_text("x")
    with pytest.raises(DatasetGoalError):
        prepare_data_root(tmp_path / "f")


def test_builder_limits_cap_workers_and_refuse_big_goals():
    limits = BuilderLimits(max_workers=2, max_random_maps=10, max_pairs_per_map=100)
    assert (limits.workers(0), limits.workers(1), limits.workers(8)) == (2, 1, 2)
    limits.check_counts(10, 100)
    for maps, pairs in ((11, 1), (1, 101), (200_000, 100)):
        with pytest.raises(DatasetGoalError):
            limits.check_counts(maps, pairs)
    with pytest.raises(ValueError):
        BuilderLimits(max_workers=0)


# ---------------------------------------------------------------------- map limits


def test_map_limits_refuse_size_resolution_and_extent():
    limits = MapLimits(max_map_cells=100)
    limits.check(10, 10, 0.05, (0.0, 0.0))
    for args in ((11, 10, 0.05, (0.0, 0.0)), (10, 10, 1e-45, (0.0, 0.0)),
                 (10, 10, float("nan"), (0.0, 0.0)), (10, 10, 1e30, (0.0, 0.0)),
                 (10, 10, 0.05, (1e300, 0.0)), (10, 10, 0.05, (0.0, float("inf")))):
        with pytest.raises(MapLimitError):
            limits.check(*args)
    with pytest.raises(MapLimitError, match="max_map_cells"):
        limits.check_map(OccupancyMap(np.zeros((20, 20), np.int8), 0.05))
    assert issubclass(MapLimitError, MapError)
    with pytest.raises(ValueError):
        MapLimits(max_map_cells=0)
    with pytest.raises(ValueError):
        MapLimits(min_resolution_m=1.0, max_resolution_m=0.5)


def test_load_map_refuses_an_oversized_image_from_its_header(tmp_path):
    # 20000 x 20000 pixels declared, 64 bytes present: refused before anything is decoded.
    (tmp_path / "huge.pgm").write_bytes(b"P5\n20000 20000\n255\n" + bytes(64))
    (tmp_path / "huge.yaml").write_text("image: huge.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapLimitError):
        load_map(tmp_path / "huge.yaml")
    (tmp_path / "mid.pgm").write_bytes(b"P5\n300 300\n255\n" + bytes(90_000))
    (tmp_path / "mid.yaml").write_text("image: mid.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    assert load_map(tmp_path / "mid.yaml").grid.shape == (300, 300)
    with pytest.raises(MapLimitError, match="max_map_cells"):
        load_map(tmp_path / "mid.yaml", MapLimits(max_map_cells=80_000))
