"""The learned planner's promise on hand-made maps where the network must fail.

The network stage is injected through the proposal seam (a straight line through a wall, a path
into a closed room, garbage), and the real CAE + LSTM (a tiny untrained model) is exercised
end to end; repair and fallback use real OMPL through the expert module.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.planner import (LearnedPlanner, MapContext, ModelLoadError,
                                       PlannerConfig, PlannerConfigError)
from lstm_planner_core.planner_types import PathSource, PlanResult, PlanStatus

RES = 0.02
ORIGIN = (-1.0, -1.0)
START = np.array([-0.7, -0.5])
GOAL = np.array([0.7, -0.5])
FAST = PlannerConfig(repair_time_budget_s=0.2, fallback_time_budget_s=0.5)


def paper_grid() -> np.ndarray:
    return np.zeros((100, 100), dtype=np.int8)


def wall_map() -> OccupancyMap:
    """A vertical wall x in [-0.1, 0.1) m from the bottom up to y = 0.6 m; gap above it."""
    grid = paper_grid()
    grid[0:80, 45:55] = 100
    return OccupancyMap(grid, RES, ORIGIN)


def room_map() -> OccupancyMap:
    """The wall map plus a closed room (free inside) around (0.5, 0.5)."""
    grid = np.array(wall_map().grid)
    grid[65:85, 65:85] = 100
    grid[70:80, 70:80] = 0
    return OccupancyMap(grid, RES, ORIGIN)


ROOM_INSIDE = np.array([0.5, 0.5])


class StraightLine:
    """The network that always proposes the straight line start -> goal."""

    def __init__(self) -> None:
        self.calls: list[int] = []

    def propose(self, context: MapContext, starts_m: np.ndarray,
                goals_m: np.ndarray) -> list[np.ndarray]:
        self.calls.append(starts_m.shape[0])
        return [np.stack([s, 0.5 * (s + g), g]) for s, g in zip(starts_m, goals_m)]


class ViaPoint:
    """Proposes start -> a fixed via point -> goal."""

    def __init__(self, via_m: np.ndarray) -> None:
        self.via = np.asarray(via_m, dtype=np.float64)

    def propose(self, context: MapContext, starts_m: np.ndarray,
                goals_m: np.ndarray) -> list[np.ndarray]:
        return [np.stack([s, self.via, g]) for s, g in zip(starts_m, goals_m)]


class Garbage:
    """Proposes NaN, empty and wrongly shaped paths."""

    def propose(self, context: MapContext, starts_m: np.ndarray,
                goals_m: np.ndarray) -> list[object]:
        kinds = [np.full((5, 2), np.nan), np.zeros((0, 2)), "not a path", np.ones(3)]
        return [kinds[i % len(kinds)] for i in range(starts_m.shape[0])]


class Raises:
    def propose(self, context: MapContext, starts_m: np.ndarray,
                goals_m: np.ndarray) -> list[np.ndarray]:
        raise RuntimeError("network exploded")


def assert_valid(result: PlanResult, occ: OccupancyMap, start: np.ndarray,
                 goal: np.ndarray, blocking: BlockingConfig = BlockingConfig()) -> None:
    assert result.status == PlanStatus.SUCCESS, result.message
    assert result.path_m.dtype == np.float64 and result.path_m.ndim == 2
    assert result.path_m.shape[0] >= 2 and result.path_m.shape[1] == 2
    assert np.array_equal(result.path_m[0], start) and np.array_equal(result.path_m[-1], goal)
    assert path_is_free_m(occ, result.path_m, blocking)
    assert result.planning_time_s > 0.0 and result.message == ""


# ------------------------------------------------------------------------ validation


@pytest.mark.parametrize("start,goal,status", [
    ((np.nan, 0.0), (0.5, 0.5), PlanStatus.INVALID_INPUT),
    ((0.0, 0.0), (np.inf, 0.5), PlanStatus.INVALID_INPUT),
    ((0.0, 0.0, 0.0), (0.5, 0.5), PlanStatus.INVALID_INPUT),
    ("here", (0.5, 0.5), PlanStatus.INVALID_INPUT),
    (None, (0.5, 0.5), PlanStatus.INVALID_INPUT),
    ((-1.5, 0.0), (0.5, 0.5), PlanStatus.START_OUTSIDE_MAP),
    ((-0.5, 0.0), (0.5, 1.0), PlanStatus.GOAL_OUTSIDE_MAP),   # y_max is outside (half-open)
    ((0.0, -0.5), (0.5, 0.5), PlanStatus.START_OCCUPIED),
    ((-0.5, 0.0), (-0.1, 0.0), PlanStatus.GOAL_OCCUPIED),     # on the wall's edge: touches it
])
def test_error_statuses(start: object, goal: object, status: PlanStatus) -> None:
    proposer = StraightLine()
    planner = LearnedPlanner(proposer, FAST)
    result = planner.plan(wall_map(), start, goal)
    assert result.status == status, result.message
    assert result.path_m.shape == (0, 2) and result.source is None and result.message
    assert proposer.calls == []  # rejected before the network runs


def test_invalid_maps() -> None:
    planner = LearnedPlanner(StraightLine(), FAST)
    assert planner.plan(None, START, GOAL).status == PlanStatus.INVALID_MAP
    assert planner.plan(np.zeros((10, 10)), START, GOAL).status == PlanStatus.INVALID_MAP
    full = OccupancyMap(np.full((20, 20), 100, dtype=np.int8), 0.1, (-1.0, -1.0))
    result = planner.plan(full, START, GOAL)
    assert result.status == PlanStatus.INVALID_MAP and "blocked" in result.message
    unknown = OccupancyMap(np.full((20, 20), -1, dtype=np.int8), 0.1, (-1.0, -1.0))
    assert planner.plan(unknown, START, GOAL).status == PlanStatus.INVALID_MAP
    batch = planner.plan_batch(None, np.zeros((3, 2)), np.zeros((3, 2)))
    assert [r.status for r in batch] == [PlanStatus.INVALID_MAP] * 3


def test_no_exception_escapes() -> None:
    result = LearnedPlanner(Raises(), FAST).plan(wall_map(), START, GOAL)
    assert result.status == PlanStatus.UNKNOWN and "network exploded" in result.message
    bad = LearnedPlanner(StraightLine(), FAST).plan_batch(wall_map(), np.zeros((2, 3)),
                                                          np.zeros((2, 3)))
    assert [r.status for r in bad] == [PlanStatus.INVALID_INPUT] * 2


def test_config_is_validated() -> None:
    for kwargs in ({"goal_tolerance_m": 0.0}, {"goal_tolerance_m": float("nan")},
                   {"max_recall_steps": 0}, {"max_recall_steps": 2.5},
                   {"repair_time_budget_s": 0.0}, {"fallback_time_budget_s": float("inf")},
                   {"device": "tpu"}, {"blocking": "tight"}, {"map_cache_size": 0}):
        with pytest.raises(PlannerConfigError):
            PlannerConfig(**kwargs)
    assert PlannerConfig(device="cuda:1").device == "cuda:1"
    with pytest.raises(PlannerConfigError):
        LearnedPlanner(StraightLine(), config="fast")


# ------------------------------------------------------------------ network and repair off


def test_free_network_path_is_kept() -> None:
    occ = wall_map()
    start, goal = np.array([-0.7, 0.8]), np.array([0.7, 0.8])  # above the wall
    result = LearnedPlanner(StraightLine(), FAST).plan(occ, start, goal)
    assert_valid(result, occ, start, goal)
    assert result.source == PathSource.NETWORK
    assert result.path_m.shape == (2, 2)  # the midpoint was shortcut away


def test_repair_off_returns_the_network_path() -> None:
    occ = wall_map()
    planner = LearnedPlanner(StraightLine(), PlannerConfig(repair=False, shortcut=False))
    result = planner.plan(occ, START, GOAL)
    assert result.status == PlanStatus.NO_VALID_PATH and result.source is None
    assert np.array_equal(result.path_m, np.stack([START, 0.5 * (START + GOAL), GOAL]))
    ok = planner.plan(occ, np.array([-0.7, 0.8]), np.array([0.7, 0.8]))
    assert ok.status == PlanStatus.SUCCESS and ok.source == PathSource.NETWORK
    # allow_repair overrides the config per call.
    assert LearnedPlanner(StraightLine(), FAST).plan(
        occ, START, GOAL, allow_repair=False).status == PlanStatus.NO_VALID_PATH


def test_map_context_is_cached_by_content() -> None:
    planner = LearnedPlanner(StraightLine(), FAST)
    occ = wall_map()
    ctx = planner.map_context(occ)
    assert planner.map_context(occ) is ctx
    assert planner.map_context(wall_map()) is ctx  # same content, another object
    assert planner.map_context(room_map()) is not ctx
    assert ctx.image.shape == (100, 100) and np.array_equal(ctx.image, ctx.blocked)
