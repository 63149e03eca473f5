"""The complete search: exact answers on tiny hand-made grids, A* against jump point search,
the C kernel against the pure-Python reference, and the MovingAI scenarios' optimal lengths."""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core import native
from lstm_planner_core.collision import polyline_blocked
from lstm_planner_core.grid_search import GridSearch, SearchMethod, SearchStatus
from lstm_planner_core.movingai import read_map, read_scenario
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.planner import LearnedPlanner, PlannerConfig
from lstm_planner_core.planner_types import PathSource, PlanStatus

from reference_check import ReferenceGrid

BENCHMARKS = Path(__file__).resolve().parents[2] / "shared" / "benchmarks" / "movingai"
SQRT2 = math.sqrt(2.0)
needs_native = pytest.mark.skipif(not native.available(), reason="no C compiler")


def length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def grid(rows: list[str]) -> np.ndarray:
    """A blocked mask from text rows, the first row at the top (largest row index)."""
    return np.array([[c == "#" for c in r] for r in reversed(rows)], dtype=bool)


def centre(col: int, row: int) -> np.ndarray:
    return np.array([col + 0.5, row + 0.5])


class StraightLine:
    """A network that proposes the straight line (the planner's auto mode skips it here)."""

    attempts = 1

    def propose(self, context, starts_m, goals_m, attempt=0):
        return [np.stack([s, g]) for s, g in zip(starts_m, goals_m)]


SEARCHES = [pytest.param(True, SearchMethod.JUMP_POINT, marks=needs_native, id="c-jps"),
            pytest.param(True, SearchMethod.ASTAR, marks=needs_native, id="c-astar"),
            pytest.param(False, SearchMethod.ASTAR, id="python")]


@pytest.mark.parametrize("use_native,method", SEARCHES)
def test_exact_answers_on_tiny_grids(use_native: bool, method: SearchMethod) -> None:
    def solve(mask: np.ndarray, a: np.ndarray, b: np.ndarray):
        return GridSearch(mask, use_native=use_native, method=method).plan(a, b, 1.0)

    # Open 5 x 5: the straight line, exactly.
    open_ = solve(np.zeros((5, 5), bool), centre(0, 0), centre(4, 4))
    assert open_.status == SearchStatus.FOUND
    assert np.array_equal(open_.path_cell, [centre(0, 0), centre(4, 4)])
    # A wall in the middle: round one of its ends.
    wall = grid([".....",
                 "..#..",
                 "..#..",
                 "..#..",
                 "....."])
    found = solve(wall, centre(0, 2), centre(4, 2))
    assert found.status == SearchStatus.FOUND
    assert not polyline_blocked(wall, found.path_cell).any()
    assert ReferenceGrid(wall).path_free(found.path_cell)
    assert length(found.path_cell) <= 2 * SQRT2 + 4 + 1e-9    # the 8-connected optimum
    # Over or under the wall (both shortest): centre -> next to the wall's end, pulled tight.
    assert length(found.path_cell) == pytest.approx(2 * math.sqrt(5.0) + 2)
    # Two cells touching only at a corner do not connect: a diagonal gap is closed.
    corner = grid(["..#..",
                   "..#..",
                   "...##",
                   "##...",
                   "....."])
    closed = solve(corner, centre(0, 4), centre(4, 0))
    assert closed.status == SearchStatus.FOUND              # round through the bottom-right
    split = grid([".#...",
                  "#....",
                  "....."])
    none = solve(split, centre(0, 2), centre(4, 0))
    assert none.status == SearchStatus.NO_PATH and none.path_cell.shape == (0, 2)
    assert none.expanded == 0                               # the components decided
    # From a point anywhere in the start cell to one anywhere in the goal cell.
    off = solve(np.zeros((3, 3), bool), np.array([0.1, 0.9]), np.array([2.7, 0.2]))
    assert np.array_equal(off.path_cell, [[0.1, 0.9], [2.7, 0.2]])


@needs_native
def test_a_diagonal_past_a_blocked_corner_is_never_taken() -> None:
    # Free cells (1, 2) and (2, 1) meet only at a corner of two blocked ones: go round.
    mask = grid(["....",
                 "..#.",
                 ".#..",
                 "...."])
    found = GridSearch(mask).plan(centre(1, 2), centre(2, 1), 1.0)
    assert found.status == SearchStatus.FOUND
    assert not polyline_blocked(mask, found.path_cell).any()
    assert ReferenceGrid(mask).path_free(found.path_cell)
    assert length(found.path_cell) > SQRT2 + 1e-6


def random_mask(rng: np.random.Generator, rows: int, cols: int, density: float) -> np.ndarray:
    return rng.random((rows, cols)) < density


@needs_native
def test_jump_points_give_the_same_lengths_as_astar_and_python() -> None:
    rng = np.random.default_rng(3)
    for trial in range(12):
        mask = random_mask(rng, int(rng.integers(8, 40)), int(rng.integers(8, 40)),
                           float(rng.uniform(0.05, 0.4)))
        free = np.argwhere(~mask)
        if len(free) < 2:
            continue
        searches = [GridSearch(mask, method=SearchMethod.JUMP_POINT),
                    GridSearch(mask, method=SearchMethod.ASTAR),
                    GridSearch(mask, use_native=False)]
        lib = native.library()
        for _ in range(15):
            (r0, c0), (r1, c1) = free[rng.integers(0, len(free), 2)]
            a, b = centre(c0, r0), centre(c1, r1)
            results = [s.plan(a, b, 5.0) for s in searches]
            statuses = {r.status for r in results}
            assert len(statuses) == 1, (trial, a, b)
            # Raw (unpulled) costs: the same optimal 8-connected length.
            costs = []
            for method in (SearchMethod.JUMP_POINT, SearchMethod.ASTAR):
                s = searches[0] if method == SearchMethod.JUMP_POINT else searches[1]
                n = lib.lp_search_cells(s._handle, c0, r0, c1, r1, 5.0, int(method))
                if n <= 0:
                    costs.append(math.nan)
                    continue
                ptr = ctypes.cast(lib.lp_search_path(s._handle), ctypes.POINTER(ctypes.c_int32))
                cells = np.ctypeslib.as_array(ptr, shape=(n,)).copy()
                w = mask.shape[1] + 2
                xy = np.stack([cells % w, cells // w], axis=1).astype(float)
                costs.append(length(xy))
            if results[0].status == SearchStatus.FOUND:
                assert costs[0] == pytest.approx(costs[1], abs=1e-6)
                for r in results:
                    assert not polyline_blocked(mask, r.path_cell).any()
                    assert ReferenceGrid(mask).path_free(r.path_cell)
                    assert np.array_equal(r.path_cell[0], a) and np.array_equal(r.path_cell[-1], b)
                    assert length(r.path_cell) <= costs[1] + 1e-6
            else:
                assert math.isnan(costs[0]) and math.isnan(costs[1])


@needs_native
def test_found_exactly_when_connected() -> None:
    """Completeness: NO_PATH only between free regions that no free path joins (checked by
    flood fill over the exact rule's 4-connectivity, written here apart from the search)."""
    rng = np.random.default_rng(5)
    for _ in range(8):
        mask = random_mask(rng, 30, 30, 0.42)
        free = np.argwhere(~mask)
        search = GridSearch(mask)
        for _ in range(20):
            (r0, c0), (r1, c1) = free[rng.integers(0, len(free), 2)]
            seen = {(r0, c0)}
            todo = [(r0, c0)]
            while todo:
                r, c = todo.pop()
                for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                    if 0 <= rr < 30 and 0 <= cc < 30 and not mask[rr, cc] \
                            and (rr, cc) not in seen:
                        seen.add((rr, cc))
                        todo.append((rr, cc))
            found = search.plan(centre(c0, r0), centre(c1, r1), 5.0)
            assert (found.status == SearchStatus.FOUND) == ((r1, c1) in seen)


def benchmark_maps() -> list[Path]:
    return sorted(BENCHMARKS.glob("*.map")) if BENCHMARKS.is_dir() else []


@needs_native
@pytest.mark.skipif(not benchmark_maps(), reason="../shared/benchmarks not present")
@pytest.mark.parametrize("name", ["maze-128-128-2", "den520d", "warehouse-10-20-10-2-2",
                                  "room-64-64-16"])
def test_scenario_optimal_lengths_are_met(name: str) -> None:
    occ = read_map(BENCHMARKS / f"{name}.map")
    scen = next(BENCHMARKS.glob(f"{name}*.scen"))
    queries = read_scenario(scen, occ)
    search = GridSearch(occ.blocked())
    lib = native.library()
    picks = np.linspace(0, len(queries) - 1, 60).astype(int)
    for i in picks:
        s, g = occ.world_to_cell(queries.starts_m[i]), occ.world_to_cell(queries.goals_m[i])
        found = search.plan(s, g, 5.0)
        assert found.status == SearchStatus.FOUND
        n = lib.lp_search_cells(search._handle, int(s[0]), int(s[1]), int(g[0]), int(g[1]),
                                5.0, int(SearchMethod.JUMP_POINT))
        assert n > 0
        optimal_cells = queries.optimal_m[i] / occ.resolution_m
        pulled = length(found.path_cell)
        assert pulled <= optimal_cells + 1e-3
        assert pulled >= optimal_cells / 1.0824 - 1e-3     # any-angle is at most ~7.6% shorter


@pytest.mark.skipif(not benchmark_maps(), reason="../shared/benchmarks not present")
@pytest.mark.parametrize("name,start,goal", [
    ("maze-128-128-2", (1.5250, 0.6250), (3.5250, 1.8250)),
    ("orz900d", (28.6750, 10.4250), (53.8750, 11.1750)),
    ("brc202d", (2.5250, 21.2750), (11.1750, 9.0750)),
    ("den520d", (6.0750, 10.0250), (9.1250, 7.9250)),
])
def test_queries_that_got_no_valid_path_are_answered(name: str, start, goal) -> None:
    """Solvable queries through 1- and 2-cell passages that RRT-Connect could not solve."""
    occ = read_map(BENCHMARKS / f"{name}.map")
    planner = LearnedPlanner(StraightLine(), PlannerConfig())
    result = planner.plan(occ, start, goal)
    assert result.status == PlanStatus.SUCCESS, result.message
    assert result.source in (PathSource.SEARCH, PathSource.DIRECT)
    assert not polyline_blocked(occ.blocked(), occ.world_to_cell(result.path_m)).any()
    assert ReferenceGrid.of_map(occ).path_free(result.path_m)
    again = planner.plan(occ, start, goal)
    assert np.array_equal(again.path_m, result.path_m)


def test_memory_is_released_with_the_search() -> None:
    import gc
    import weakref
    search = GridSearch(np.zeros((300, 300), bool))
    ref = weakref.ref(search)
    del search
    gc.collect()
    assert ref() is None


def test_planner_on_a_map_with_origin_and_resolution() -> None:
    mask = np.zeros((40, 60), dtype=np.int8)
    mask[5:40, 30] = 100
    occ = OccupancyMap(mask, 0.1, (-3.0, 2.0))
    planner = LearnedPlanner(StraightLine(), PlannerConfig())
    result = planner.plan(occ, (-2.5, 3.0), (2.5, 3.0))
    assert result.ok and result.source == PathSource.SEARCH
    assert not polyline_blocked(occ.blocked(), occ.world_to_cell(result.path_m)).any()
    assert ReferenceGrid.of_map(occ).path_free(result.path_m)
    assert np.array_equal(result.path_m[0], (-2.5, 3.0))
    assert isinstance(planner, LearnedPlanner)


def test_the_public_api_plans_a_map_file(tmp_path: Path) -> None:
    from lstm_planner_core import (
        LearnedPlanner as Planner,
        PlannerConfig as Config,
        PlanResult,
        PlanStatus as Status,
        load_map,
        save_map,
    )
    grid = np.zeros((30, 30), dtype=np.int8)
    grid[0:25, 15] = 100
    save_map(OccupancyMap(grid, 0.1), tmp_path / "m.yaml")
    result = Planner(StraightLine(), Config()).plan(load_map(tmp_path / "m.yaml"), (0.5, 0.5),
                                                    (2.5, 0.5))
    assert isinstance(result, PlanResult) and result.status == Status.SUCCESS
    assert result.path_m[:, 1].max() > 2.5                      # over the wall's free end


@pytest.mark.parametrize("mode", ["auto", "always", "off"])
def test_planner_properties_on_random_maps_and_points(mode: str) -> None:
    """Random maps, resolutions, origins and points (a third on grid lines and corners), one
    by one and batched: every SUCCESS path is free by the exact check and ends exactly at the
    query; NO_VALID_PATH only between cells that no free path joins (flood fill apart)."""
    from scipy import ndimage
    rng = np.random.default_rng({"auto": 1, "always": 2, "off": 3}[mode])
    for _ in range(40):
        rows, cols = (int(v) for v in rng.integers(3, 30, 2))
        grid = np.where(rng.random((rows, cols)) < rng.uniform(0.0, 0.5), 100, 0)
        occ = OccupancyMap(grid.astype(np.int8), float(rng.choice([0.05, 0.37])),
                           (float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5))))
        planner = LearnedPlanner(StraightLine(), PlannerConfig(network_mode=mode))
        blocked = occ.blocked()
        labels, _ = ndimage.label(~blocked)
        for q in range(10):
            cells = rng.uniform(0, [cols, rows], (2, 2))
            if q % 3 == 0:
                cells = np.round(cells * 2) / 2
            pts = occ.cell_to_world(cells)
            result = (planner.plan(occ, pts[0], pts[1]) if q % 2
                      else planner.plan_batch(occ, pts[:1], pts[1:])[0])
            if result.ok:
                assert not polyline_blocked(blocked, occ.world_to_cell(result.path_m)).any()
                assert ReferenceGrid.of_map(occ).path_free(result.path_m)
                assert np.array_equal(result.path_m[0], pts[0])
                assert np.array_equal(result.path_m[-1], pts[1])
            elif result.status == PlanStatus.NO_VALID_PATH:
                (c0, r0), (c1, r1) = np.floor(cells).astype(int)
                assert labels[r0, c0] == 0 or labels[r0, c0] != labels[r1, c1]
