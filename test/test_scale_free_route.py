"""The coarse route: the block graph on hand-made grids, the routes' aims and step limits, and a
recall that follows the route through a door the goal's straight line misses."""

import numpy as np
import pytest
from test_scale_free_recall import SMALL, straight_to_goal_net

from lstm_planner_core.collision import polyline_blocked
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.scale_free.coarse_route import BlockGraph, CoarseRoutes, RouteConfig
from lstm_planner_core.scale_free.config import ScaleFreeError
from lstm_planner_core.scale_free.recall import ScaleFreeRecaller


def two_rooms() -> np.ndarray:
    """bool [4, 8]: a wall along column 4, open only in row 3 (the door)."""
    blocked = np.zeros((4, 8), dtype=bool)
    blocked[0:3, 4] = True
    return blocked


def test_an_open_grid_has_one_node_per_block_joined_to_all_eight_neighbours():
    graph = BlockGraph(np.zeros((4, 4), dtype=bool), 2)
    assert graph.nodes == 4
    np.testing.assert_allclose(graph.centres, [[1.0, 1.0], [3.0, 1.0], [1.0, 3.0], [3.0, 3.0]])
    # two sides along x, two along y, two diagonals across the centre corner
    assert len(graph.edges) == 6
    np.testing.assert_allclose(graph.portal(np.array([0]), np.array([3])), [[2.0, 2.0]])
    np.testing.assert_allclose(graph.portal(np.array([1]), np.array([0])), [[2.0, 1.0]])


def test_a_block_split_by_a_wall_holds_two_components_that_are_not_joined():
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[:, 1] = True
    graph = BlockGraph(blocked, 4)
    assert graph.nodes == 2
    assert len(graph.edges) == 0
    left, right = graph.node_of(np.array([[0.5, 2.5], [3.5, 0.5]]))
    assert left != right
    assert graph.node_of(np.array([[1.5, 1.5]]))[0] == -1      # the wall
    assert graph.node_of(np.array([[-0.5, 1.5]]))[0] == -1     # off the map
    routes = CoarseRoutes(graph, np.array([[0.5, 2.5]]), np.array([[3.5, 0.5]]), RouteConfig())
    assert np.isinf(routes.length_cell[0])
    # no route: the network steers for the goal itself, and the octile limit stands
    np.testing.assert_allclose(routes.aims(np.array([0]), np.array([[0.5, 2.5]])), [[3.5, 0.5]])
    np.testing.assert_array_equal(routes.step_limits(np.array([7]), 3.0), [7])


def test_the_route_between_two_rooms_passes_the_door():
    graph = BlockGraph(two_rooms(), 2)
    start, goal = np.array([[1.5, 0.5]]), np.array([[6.5, 0.5]])
    routes = CoarseRoutes(graph, start, goal, RouteConfig(horizon=8))
    # the route goes down to row 3, through the door and up again: far longer than 5 cells
    assert routes.length_cell[0] > 8.0
    np.testing.assert_array_equal(routes.step_limits(np.array([1]), 1.0),
                                  [np.ceil(2.0 * routes.length_cell[0]) + 2])
    aim = routes.aims(np.array([0]), start)[0]
    # the goal is behind the wall: the aim is a portal the start sees, on the door's side
    assert not np.allclose(aim, goal[0])
    assert aim[1] > 1.0
    assert not polyline_blocked(two_rooms(), np.stack([start[0], aim])).any()
    # past the door the goal is in sight and is the aim itself
    np.testing.assert_allclose(routes.aims(np.array([0]), np.array([[5.5, 3.5]]))[0], goal[0])


def test_route_config_rejects_bad_values_and_doubles_the_block_on_big_maps():
    with pytest.raises(ScaleFreeError):
        RouteConfig(block_cells=0)
    with pytest.raises(ScaleFreeError):
        RouteConfig(limit_factor=0.0)
    config = RouteConfig(block_cells=2, max_blocks=100)
    assert config.block_for((20, 20)) == 2
    assert config.block_for((21, 20)) == 4
    assert config.block_for((80, 80)) == 8


def test_a_recall_that_follows_the_route_reaches_a_goal_behind_a_wall():
    grid = np.zeros((30, 30), dtype=np.int8)
    grid[0:24, 15] = 100                 # a wall along column 15, open below row 24
    occupancy = OccupancyMap(grid, 0.05)
    net = straight_to_goal_net(SMALL)
    starts_m = occupancy.cell_to_world(np.array([[5.5, 5.5]]))
    goals_m = occupancy.cell_to_world(np.array([[25.5, 5.5]]))
    plain = ScaleFreeRecaller(net, stop_on_collision=True)
    _, reached = plain.recall_m(occupancy, starts_m, goals_m)
    assert not reached[0]                 # straight at the goal: into the wall
    routed = ScaleFreeRecaller(net, stop_on_collision=True, route=RouteConfig())
    paths, reached = routed.recall_m(occupancy, starts_m, goals_m)
    assert reached[0]
    cells = occupancy.world_to_cell(paths[0])
    assert not polyline_blocked(occupancy.blocked(), cells).any()
    assert cells[:, 1].max() >= 24.0      # it went round the wall's end
    # the same recall again is the same path
    again, _ = routed.recall_m(occupancy, starts_m, goals_m)
    np.testing.assert_array_equal(again[0], paths[0])
