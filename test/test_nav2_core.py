"""Core Nav2 helpers without ROS: start escape, costmaps as planning maps, replan decisions."""

from __future__ import annotations

import numpy as np
import pytest

from lstm_planner_core.collision import path_is_free_m, points_blocked, segments_blocked
from lstm_planner_core.costmap import (
    CostmapConfig,
    lethal_cells,
    obstacle_cells,
    planning_map_from_costmap,
)
from lstm_planner_core.occupancy_map import BlockingConfig, MapError, OccupancyMap
from lstm_planner_core.planner_types import PlanResult, PlanStatus
from lstm_planner_core.replanning import (
    ActivePath,
    ReplanConfig,
    ReplanDecision,
    ReplanPolicy,
    remaining_path,
)
from lstm_planner_core.start_escape import (
    EscapeConfig,
    EscapeStatus,
    find_escape,
    plan_with_escape,
)

RES = 0.02


def inflated_costmap() -> OccupancyMap:
    """[-1, 1]^2 m: a lethal block at the centre, an inscribed ring, decaying inflation."""
    rows = cols = 100
    yy, xx = np.mgrid[0:rows, 0:cols]
    # Chebyshev distance (cells) to the lethal block [45, 55) x [45, 55).
    d = np.maximum(np.maximum(45 - xx, xx - 54), np.maximum(45 - yy, yy - 54))
    grid = np.zeros((rows, cols), dtype=np.int8)
    grid[d <= 0] = 100
    grid[(d >= 1) & (d <= 3)] = 99
    ring = (d >= 4) & (d <= 10)
    grid[ring] = (98 * np.exp(-0.4 * (d[ring] - 3))).astype(np.int8)
    return OccupancyMap(grid, RES, (-1.0, -1.0), "map")


def test_costmap_blocks_from_the_blocking_cost_and_keeps_unknown():
    costmap = inflated_costmap().with_grid(inflated_costmap().grid.copy())
    grid = costmap.grid.copy()
    grid[0, 0] = -1
    costmap = costmap.with_grid(grid)
    plan_map = planning_map_from_costmap(costmap)
    blocked = plan_map.blocked(BlockingConfig())
    assert np.array_equal(blocked[1:, 1:], (costmap.grid >= 99)[1:, 1:])
    assert blocked[0, 0]   # unknown is an obstacle by default
    assert not plan_map.blocked(BlockingConfig(unknown_is_obstacle=False))[0, 0]
    lethal_only = planning_map_from_costmap(costmap, CostmapConfig(blocking_cost=100))
    assert lethal_only.blocked(BlockingConfig()).sum() == (costmap.grid == 100).sum() + 1
    assert np.array_equal(lethal_cells(costmap), costmap.grid == 100)
    with pytest.raises(MapError):
        CostmapConfig(blocking_cost=0)


def test_escape_from_inflation_is_short_ends_free_and_avoids_the_obstacle():
    costmap = inflated_costmap()
    occ = planning_map_from_costmap(costmap)
    blocked = occ.blocked(BlockingConfig())
    start = np.array([0.0, -0.125])   # in the inscribed ring below the block (row 43)
    assert points_blocked(blocked, occ.world_to_cell(start)[None])[0]
    escape = find_escape(occ, blocked, lethal_cells(costmap), start, EscapeConfig())
    assert escape.status == EscapeStatus.FOUND
    assert np.allclose(escape.path_m[0], start)
    end_cell = occ.world_to_cell(escape.path_m[-1])
    assert not points_blocked(blocked, end_cell[None])[0]
    assert not escape.through_obstacle
    # Straight down out of the ring: 2.5 cells to the first free cell centre, not more.
    assert escape.length_m == pytest.approx(np.linalg.norm(escape.path_m[-1] - start))
    assert escape.length_m <= 3.0 * RES
    cells = occ.world_to_cell(escape.path_m)
    assert not segments_blocked(lethal_cells(costmap), cells[:-1], cells[1:]).any()


def test_escape_from_inside_an_obstacle_and_its_limits():
    costmap = inflated_costmap()
    occ = planning_map_from_costmap(costmap)
    blocked = occ.blocked(BlockingConfig())
    inside = np.array([0.0, 0.0])
    escape = find_escape(occ, blocked, lethal_cells(costmap), inside, EscapeConfig())
    assert escape.found and escape.through_obstacle
    assert not points_blocked(blocked, occ.world_to_cell(escape.path_m[-1])[None])[0]
    near = find_escape(occ, blocked, lethal_cells(costmap), inside,
                       EscapeConfig(max_distance_m=0.05))
    assert near.status == EscapeStatus.NO_FREE_SPACE
    assert find_escape(occ, blocked, lethal_cells(costmap), np.array([0.5, 0.5]),
                       EscapeConfig()).status == EscapeStatus.NOT_NEEDED
    assert find_escape(occ, blocked, lethal_cells(costmap), np.array([5.0, 0.5]),
                       EscapeConfig()).status == EscapeStatus.OUTSIDE_MAP


def test_escape_on_a_map_leaves_through_the_inflation_not_through_the_wall():
    grid = np.zeros((60, 60), dtype=np.int8)
    grid[:, 30] = 100                        # a one-cell wall
    occ = OccupancyMap(grid, 0.05, (0.0, 0.0), "map")
    blocking = BlockingConfig(robot_radius_m=0.2)      # inflates 4 cells each side
    blocked = occ.blocked(blocking)
    start = np.array([31.2 * 0.05, 1.5])     # right of the wall, inside its inflation
    escape = find_escape(occ, blocked, obstacle_cells(occ, blocking), start, EscapeConfig())
    assert escape.found and not escape.through_obstacle
    assert escape.path_m[-1][0] > start[0]   # out to the right, not across the wall


def _learned_planner():
    """The real planner over an untrained tiny model (its repair makes the paths valid)."""
    from lstm_planner_core.planner import LearnedPlanner, NetworkProposer, PlannerConfig

    from lstm_fixtures import random_model
    config = PlannerConfig()
    return LearnedPlanner(NetworkProposer(random_model(), config), config)


def test_plan_with_escape_joins_escape_and_path_and_is_off_by_default():
    costmap = inflated_costmap()
    occ = planning_map_from_costmap(costmap)
    blocking = BlockingConfig()
    blocked = occ.blocked(blocking)
    planner = _learned_planner()

    def plan(start, goal) -> PlanResult:
        return planner.plan(occ, start, goal)
    start, goal = np.array([0.0, -0.125]), np.array([0.0, -0.8])
    off = plan_with_escape(plan, occ, blocked, lethal_cells(costmap), start, goal,
                           EscapeConfig())
    assert off.result.status == PlanStatus.START_OCCUPIED and off.escape is None
    on = plan_with_escape(plan, occ, blocked, lethal_cells(costmap), start, goal,
                          EscapeConfig(enabled=True))
    assert on.result.ok and on.escape is not None and on.escape.found
    path = on.result.path_m
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
    k = len(on.escape.path_m) - 1
    assert path_is_free_m(occ, path[k:], blocking)     # free after the escape
    assert "escape" in on.note


def test_replan_policy_checks_the_path_and_rate_limits():
    occ = OccupancyMap(np.zeros((100, 100), dtype=np.int8), RES, (-1.0, -1.0))
    path = np.array([[-0.5, 0.0], [0.5, 0.0]])
    active = ActivePath(np.array([0.5, 0.0]), path, "map")
    policy = ReplanPolicy(ReplanConfig(min_interval_s=1.0))
    blocked_free = occ.blocked()
    assert policy.decide(None, occ, blocked_free, 0.0).decision == ReplanDecision.NO_ACTIVE_PATH
    assert policy.decide(active, occ, blocked_free, 0.0).decision == ReplanDecision.STILL_FREE
    grid = np.zeros((100, 100), dtype=np.int8)
    grid[45:55, 48:52] = 100
    moved = occ.with_grid(grid)
    blocked = moved.blocked()
    assert policy.decide(active, moved, blocked, 10.0).decision == ReplanDecision.REPLAN
    policy.replanned(10.0)
    later = policy.decide(active, moved, blocked, 10.25)
    assert later.decision == ReplanDecision.DEFER and later.wait_s == pytest.approx(0.75)
    assert policy.decide(active, moved, blocked, 11.0).decision == ReplanDecision.REPLAN
    policy.config = ReplanConfig(enabled=False)
    assert policy.decide(active, moved, blocked, 20.0).decision == ReplanDecision.OFF
    other = ActivePath(active.goal_m, path, "odom")
    policy.config = ReplanConfig()
    assert policy.decide(other, moved, blocked, 20.0).decision == ReplanDecision.OTHER_FRAME


def test_only_the_path_ahead_of_the_robot_is_checked():
    path = np.array([[-0.8, 0.0], [0.0, 0.0], [0.0, 0.8]])
    ahead = remaining_path(path, np.array([-0.3, 0.1]))
    assert np.allclose(ahead, [[-0.3, 0.0], [0.0, 0.0], [0.0, 0.8]])
    assert np.allclose(remaining_path(path, None), path)
    grid = np.zeros((100, 100), dtype=np.int8)
    grid[45:55, 5:15] = 100                    # on the stretch already driven
    occ = OccupancyMap(grid, RES, (-1.0, -1.0))
    active = ActivePath(np.array([0.0, 0.8]), path, "map")
    policy = ReplanPolicy(ReplanConfig())
    assert policy.decide(active, occ, occ.blocked(), 0.0).decision == ReplanDecision.REPLAN
    assert policy.decide(active, occ, occ.blocked(), 0.0, np.array([-0.3, 0.1])).decision \
        == ReplanDecision.STILL_FREE


def test_escape_is_about_as_short_as_the_nearest_free_cell_centre():
    rng = np.random.default_rng(7)
    grid = np.zeros((80, 80), dtype=np.int8)
    for _ in range(12):                      # random blobs
        r, c, h, w = rng.integers(0, 70, 2).tolist() + rng.integers(3, 15, 2).tolist()
        grid[r:r + h, c:c + w] = 100
    occ = OccupancyMap(grid, 0.05, (0.0, 0.0), "map")
    blocked = occ.blocked(BlockingConfig())
    none = np.zeros_like(blocked)            # no obstacle penalty: pure distance
    free_rc = np.argwhere(~blocked)
    centres = occ.cell_to_world(free_rc[:, ::-1] + 0.5)
    starts = occ.cell_to_world(np.argwhere(blocked)[:, ::-1] + rng.uniform(0.05, 0.95,
                                                                           (blocked.sum(), 2)))
    for start in starts[rng.choice(len(starts), 40, replace=False)]:
        escape = find_escape(occ, blocked, none, start, EscapeConfig(max_distance_m=2.0))
        nearest = np.hypot(*(centres - start).T).min()
        assert escape.found
        assert escape.length_m <= 1.09 * nearest + 1e-9, (start, escape.length_m, nearest)
        assert not points_blocked(blocked, occ.world_to_cell(escape.path_m[-1])[None])[0]
