"""Expert planners: valid paths for every teacher, determinism, failures, any map geometry."""

from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core.collision import path_is_free_m, segments_blocked
from lstm_planner_core.dataset import resample_path
from lstm_planner_core.environments import GOAL_REGION, START_REGION, generate_environment
from lstm_planner_core.expert import (
    CellWalkChecker,
    ExpertConfig,
    ExpertPlanner,
    ExpertStatus,
    Teacher,
)
from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap

ROOT = Path(__file__).resolve().parents[1]

# RRT* runs a fixed iteration budget; keep it small in tests.
CONFIGS = {
    Teacher.RRT_PAPER: ExpertConfig(teacher=Teacher.RRT_PAPER),
    Teacher.RRT_CONNECT: ExpertConfig(teacher=Teacher.RRT_CONNECT),
    Teacher.RRT_STAR: ExpertConfig(teacher=Teacher.RRT_STAR, rrt_star_iterations=400),
    Teacher.SHORTEST_CLEARANCE: ExpertConfig(teacher=Teacher.SHORTEST_CLEARANCE,
                                             clearance_m=0.06),
}


@pytest.fixture(scope="module")
def env():
    return generate_environment(3)


@pytest.fixture(scope="module")
def queries():
    rng = np.random.default_rng(11)
    return START_REGION.sample(rng, 6), GOAL_REGION.sample(rng, 6)


@pytest.mark.parametrize("teacher", list(Teacher))
def test_paths_are_valid_with_exact_endpoints(env, queries, teacher):
    planner = ExpertPlanner(env.occupancy, config=CONFIGS[teacher])
    starts, goals = queries
    for k in range(4):
        result = planner.plan(starts[k], goals[k], seed=k)
        assert result.status == ExpertStatus.SOLVED, result.message
        path = result.path_m
        assert path.dtype == np.float64 and path.ndim == 2 and path.shape[1] == 2
        assert len(path) >= 2
        assert np.array_equal(path[0], starts[k]) and np.array_equal(path[-1], goals[k])
        assert path_is_free_m(env.occupancy, path)
        assert result.time_s >= 0.0


@pytest.mark.parametrize("teacher", list(Teacher))
def test_same_query_gives_identical_path_whatever_ran_before(env, queries, teacher):
    starts, goals = queries
    planner = ExpertPlanner(env.occupancy, config=CONFIGS[teacher])
    first = planner.plan(starts[0], goals[0], seed=5).path_m
    # Other queries, another planner and another map in between must not change the answer.
    planner.plan(starts[1], goals[1], seed=9)
    other = ExpertPlanner(generate_environment(4).occupancy, config=CONFIGS[teacher])
    other.plan(starts[2], goals[2], seed=5)
    planner.plan(starts[0], goals[0], seed=6)
    again = ExpertPlanner(env.occupancy, config=CONFIGS[teacher]).plan(starts[0], goals[0],
                                                                       seed=5).path_m
    assert first.shape[0] >= 2
    assert np.array_equal(first, again)
    assert first.tobytes() == planner.plan(starts[0], goals[0], seed=5).path_m.tobytes()


def test_the_seed_changes_rrt_paths(env, queries):
    starts, goals = queries
    planner = ExpertPlanner(env.occupancy, config=CONFIGS[Teacher.RRT_PAPER])
    paths = [planner.plan(starts[0], goals[0], seed=s).path_m for s in range(4)]
    assert any(not np.array_equal(paths[0], p) for p in paths[1:])


def test_rrt_paper_node_counts_follow_bspline_subdivision(env, queries):
    """smoothBSpline(k) subdivides every segment of the reduced path j times, 1 <= j <= k: the
    same query and seed without smoothing has v nodes, with it (v - 1) * 2^j + 1."""
    steps = CONFIGS[Teacher.RRT_PAPER].bspline_steps
    smoothed = ExpertPlanner(env.occupancy, config=CONFIGS[Teacher.RRT_PAPER])
    raw = ExpertPlanner(env.occupancy,
                        config=ExpertConfig(teacher=Teacher.RRT_PAPER, bspline_steps=0))
    starts, goals = queries
    for k in range(len(starts)):
        n = len(smoothed.plan(starts[k], goals[k], seed=k).path_m)
        v = len(raw.plan(starts[k], goals[k], seed=k).path_m)
        assert v >= 2 and n - 1 in {(v - 1) * 2 ** j for j in range(1, steps + 1)}, (k, v, n)


@pytest.mark.parametrize("teacher", list(Teacher))
def test_blocked_outside_and_disconnected_queries_fail_cleanly(teacher):
    grid = np.zeros((40, 40), dtype=np.int8)
    grid[:, 19:21] = 100  # a wall from bottom to top: left and right halves disconnected
    grid[5, 5] = 100
    occ = OccupancyMap(grid, 0.05, (0.0, 0.0))
    planner = ExpertPlanner(occ, config=CONFIGS[teacher])
    left, right = np.array([0.5, 1.0]), np.array([1.5, 1.0])
    blocked_point = np.array([5.5 * 0.05, 5.5 * 0.05])
    cases = [(blocked_point, left, ExpertStatus.INVALID_START),
             (np.array([-1.0, 0.5]), left, ExpertStatus.INVALID_START),
             (left, blocked_point, ExpertStatus.INVALID_GOAL),
             (left, np.array([0.5, 9.0]), ExpertStatus.INVALID_GOAL),
             (left, right, ExpertStatus.NO_SOLUTION)]
    for start, goal, status in cases:
        result = planner.plan(start, goal, seed=1)
        assert result.status == status, (start, goal, result)
        assert result.path_m.shape == (0, 2) and result.message
    assert planner.plan(left, np.array([0.3, 1.8]), seed=1).ok


@pytest.mark.parametrize("teacher", list(Teacher))
def test_any_map_size_resolution_and_origin(teacher):
    grid = np.zeros((30, 70), dtype=np.int8)
    grid[0:22, 20:24] = 100
    grid[8:30, 45:49] = 100
    occ = OccupancyMap(grid, 0.1, (3.0, -2.0))
    blocking = BlockingConfig(robot_radius_m=0.1)
    planner = ExpertPlanner(occ, blocking, CONFIGS[teacher])
    start, goal = np.array([3.5, -1.5]), np.array([9.5, -1.2])
    result = planner.plan(start, goal, seed=3)
    assert result.ok, result.message
    assert path_is_free_m(occ, result.path_m, blocking)
    assert (result.path_m[:, 0] >= 3.0).all() and (result.path_m[:, 0] <= 10.0).all()


def test_iteration_budget_gives_no_solution_independent_of_time(env, queries):
    starts, goals = queries
    planner = ExpertPlanner(env.occupancy, config=ExpertConfig(max_iterations=1))
    result = planner.plan(starts[0], goals[0], seed=0)
    assert result.status == ExpertStatus.NO_SOLUTION


def test_shortest_clearance_keeps_its_margin_and_is_consistent(env):
    cfg = CONFIGS[Teacher.SHORTEST_CLEARANCE]
    planner = ExpertPlanner(env.occupancy, config=cfg)
    margin = BlockingConfig(robot_radius_m=cfg.clearance_m)
    start, goal = np.array([-0.75, 0.75]), np.array([0.75, -0.75])
    path = planner.plan(start, goal, seed=0).path_m
    assert path_is_free_m(env.occupancy, path, margin)
    nudged = planner.plan(start + 0.01, goal - 0.01, seed=123).path_m
    gap = np.linalg.norm(resample_path(nudged, 32) - resample_path(path, 32), axis=1)
    assert gap.mean() < 0.03  # the same route (RRT's routes differ by ~0.1-0.3 m here)


def test_narrow_clearance_keeps_the_route_off_the_corners_of_a_narrow_passage():
    # Paper map 1: every Cs -> Cg route squeezes through a one-cell gap between two blocks.
    occ = load_map(ROOT / "models" / "paper" / "maps" / "map_00.yaml")
    start, goal = np.array([-0.75, 0.75]), np.array([0.75, -0.75])
    # Blocked squares grown by a quarter cell, the map's border too (4 x 4 fine cells a cell).
    fine = np.pad(np.repeat(np.repeat(occ.blocked(), 4, axis=0), 4, axis=1), 1,
                  constant_values=True)
    rows, cols = fine.shape[0] - 2, fine.shape[1] - 2
    grown = np.zeros((rows, cols), dtype=bool)
    for dy in range(3):
        for dx in range(3):
            grown |= fine[dy:dy + rows, dx:dx + cols]
    grazes = {}
    for narrow in (False, True):
        cfg = ExpertConfig(teacher=Teacher.SHORTEST_CLEARANCE, clearance_m=0.06,
                           narrow_clearance=narrow)
        result = ExpertPlanner(occ, BlockingConfig(), cfg).plan(start, goal, seed=0)
        assert result.ok and path_is_free_m(occ, result.path_m)
        cells = occ.world_to_cell(result.path_m[1:-1]) * 4.0   # interior: not the endpoints
        grazes[narrow] = bool(segments_blocked(grown, cells[:-1], cells[1:]).any())
    assert grazes == {False: True, True: False}


def test_omplside_checker_is_conservative_wrt_exact_check():
    rng = np.random.default_rng(1)
    for _ in range(40):
        rows, cols = rng.integers(3, 10, 2)
        mask = rng.random((rows, cols)) < 0.25
        checker = CellWalkChecker(mask, 1.0, (0.0, 0.0))
        v = rng.uniform(0, 1, (300, 4)) * np.array([cols, rows, cols, rows])
        kind = rng.integers(0, 3, (300, 4))  # snap some coordinates to lines / half cells
        v = np.where(kind == 0, np.round(v), np.where(kind == 1, np.round(2 * v) / 2, v))
        exact = segments_blocked(mask, v[:, :2], v[:, 2:])
        mine = np.array([checker.segment_blocked(*row) for row in v])
        assert not (exact & ~mine).any()  # never accepts what the exact check rejects
        assert (exact == mine).mean() > 0.99
        clearly_free = checker.segments_clearly_free(v[:, :2], v[:, 2:])
        assert not (clearly_free & mine).any()  # its O(1) test agrees with its own walk


def test_clearly_free_segments_are_most_short_ones_in_open_space():
    mask = np.zeros((60, 60), dtype=bool)
    mask[20:40, 28:32] = True
    checker = CellWalkChecker(mask, 1.0, (0.0, 0.0))
    rng = np.random.default_rng(2)
    a = rng.uniform(0, 60, (2000, 2))
    b = a + rng.normal(0, 2, (2000, 2))
    clearly_free = checker.segments_clearly_free(a, b)
    exact = segments_blocked(mask, a, b)
    assert not (clearly_free & exact).any()
    assert clearly_free.mean() > 0.6


@pytest.mark.parametrize("kwargs", [dict(teacher="nope"), dict(time_limit_s=0.0),
                                    dict(clearance_m=-0.1), dict(max_iterations=0),
                                    dict(goal_bias=1.5), dict(bspline_steps=-1),
                                    dict(planner_range_m=float("nan"))])
def test_config_validation(kwargs):
    with pytest.raises(ValueError):
        ExpertConfig(**kwargs)


def test_teacher_accepts_its_string_value():
    assert ExpertConfig(teacher="rrt_connect").teacher is Teacher.RRT_CONNECT


def test_concurrent_threads_get_the_same_paths_as_sequential(env, queries):
    import threading
    starts, goals = queries
    planner = ExpertPlanner(env.occupancy, config=CONFIGS[Teacher.RRT_PAPER])
    expected = [planner.plan(starts[k], goals[k], seed=k).path_m for k in range(4)]
    got = {}

    def work(k):
        got[k] = planner.plan(starts[k], goals[k], seed=k).path_m

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert all(np.array_equal(expected[k], got[k]) for k in range(4))
