"""The coarse route: the block graph on hand-made grids, the routes' aims and step limits, and a
recall that follows the route through a door the goal's straight line misses."""

import dataclasses

import numpy as np
import pytest
from test_scale_free_recall import SMALL, straight_to_goal_net, tiny_data  # noqa: F401

from lstm_planner_core.collision import polyline_blocked
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.scale_free.augment import transformed_episodes
from lstm_planner_core.scale_free.coarse_route import BlockGraph, CoarseRoutes, RouteConfig
from lstm_planner_core.scale_free.config import DataConfig, ScaleFreeError, TrainConfig
from lstm_planner_core.scale_free.data import EpisodeSet
from lstm_planner_core.scale_free.oracle import TeacherOracle, teacher_episodes
from lstm_planner_core.scale_free.recall import ScaleFreeRecaller
from lstm_planner_core.scale_free.train import batch_tensors, load_checkpoint, route_aims, train
from lstm_planner_core.scale_free.views import PyramidBank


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
    # the entry is half a cell past the portal, into the second component, either way
    np.testing.assert_allclose(graph.entry(np.array([0, 3, 1, 0]), np.array([3, 0, 0, 2])),
                               [[2.5, 2.5], [1.5, 1.5], [1.5, 1.0], [1.0, 2.5]])
    np.testing.assert_allclose(graph.entry(np.array([1]), np.array([2])), [[1.5, 2.5]])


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


def test_at_a_corner_of_a_one_cell_corridor_the_node_steers_for_the_portal_it_sees():
    # an L of one-cell corridor: along row 1 to column 3, then down column 3 to the goal
    blocked = np.ones((6, 6), dtype=bool)
    blocked[1, 0:4] = False
    blocked[1:6, 3] = False
    graph = BlockGraph(blocked, 2)
    goal = np.array([[3.5, 5.5]])
    routes = CoarseRoutes(graph, np.array([[0.5, 1.5]]), goal, RouteConfig())
    # from the start the next component's entry is in sight, the one after it is not
    np.testing.assert_allclose(routes.aims(np.array([0]), np.array([[0.5, 1.5]])), [[2.5, 1.5]])
    # before the corner the entry past it (3.5, 2.5) is behind the wall: the aim is the
    # portal on the component's own side, which the node sees
    node = np.array([[2.2, 1.3]])
    aim = routes.aims(np.array([0]), node)
    np.testing.assert_allclose(aim, [[3.5, 2.0]])
    assert not polyline_blocked(blocked, np.concatenate([node, aim])).any()
    # round the corner the goal is in sight
    np.testing.assert_allclose(routes.aims(np.array([0]), np.array([[3.5, 2.6]])), goal)


def test_in_a_block_whose_component_bends_the_node_steers_along_the_components_own_way():
    # two 4 x 4 blocks: the left one's free cells are a U (row 0 and columns 0 and 3 down to
    # row 2), the right one is open; the U's right arm touches it in rows 0-2
    blocked = np.zeros((4, 8), dtype=bool)
    blocked[1:3, 1:3] = True
    blocked[3, 0:4] = True
    graph = BlockGraph(blocked, 4)
    assert graph.nodes == 2
    np.testing.assert_allclose(graph.portal(np.array([0]), np.array([1])), [[4.0, 1.5]])
    # from the bottom of the left arm to the cell beside the portal, round the U
    np.testing.assert_allclose(graph.inner_way(np.array([0.5, 2.5]), np.array([4.0, 1.5])),
                               [[0.5, 1.5], [0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [3.5, 0.5],
                                [3.5, 1.5]])
    assert graph.inner_way(np.array([3.5, 1.5]), np.array([4.0, 1.5])).shape == (0, 2)
    goal = np.array([[6.5, 3.5]])
    routes = CoarseRoutes(graph, np.array([[0.5, 2.5]]), goal, RouteConfig(block_cells=4))
    # the portal, the entry and the goal are all behind the U's middle: the aim is the
    # farthest cell centre the node sees on the way round, the top of its own arm
    node = np.array([[0.5, 2.5]])
    aim = routes.aims(np.array([0]), node)
    np.testing.assert_allclose(aim, [[0.5, 0.5]])
    assert not polyline_blocked(blocked, np.concatenate([node, aim])).any()
    # from the top of the U the goal is in sight
    np.testing.assert_allclose(routes.aims(np.array([0]), np.array([[2.5, 0.5]])), goal)


def test_a_side_with_two_openings_has_its_portal_in_one_of_them_not_on_the_wall():
    blocked = np.zeros((8, 16), dtype=bool)
    blocked[1:7, 8] = True               # the right block's first column, open in rows 0 and 7
    graph = BlockGraph(blocked, 8)
    assert graph.nodes == 2 and len(graph.edges) == 1
    portal = graph.portal(np.array([0]), np.array([1]))[0]
    # the touching pairs' mean (8, 4) is on the wall; the portal is one of the two openings
    assert any(np.allclose(portal, p) for p in ([8.0, 0.5], [8.0, 7.5]))
    # a side open along its whole length keeps the mean, its middle
    open_graph = BlockGraph(np.zeros((8, 16), dtype=bool), 8)
    np.testing.assert_allclose(open_graph.portal(np.array([0]), np.array([1])), [[8.0, 4.0]])


def narrow_and_wide_doors() -> OccupancyMap:
    """40 x 40 cells at 0.05 m: a wall along column 20 with a one-cell door in row 10 and a
    wide door in rows 28-35."""
    grid = np.zeros((40, 40), dtype=np.int8)
    grid[:, 20] = 100
    grid[10, 20] = 0
    grid[28:36, 20] = 0
    return OccupancyMap(grid, 0.05)


def route_centres(routes: CoarseRoutes, start: np.ndarray) -> np.ndarray:
    """float64 [K, 2]: the centres of the components query 0's route passes from ``start``
    (fails on a cycle)."""
    graph, here, seen = routes.graph, int(routes.graph.node_of(start)[0]), []
    while here != routes.goal_nodes[0]:
        assert here not in seen
        seen.append(here)
        here = int(routes.next_node[0, here])
    return graph.centres[seen + [here]]


def test_routes_that_follow_the_teacher_take_its_door_not_the_shortest_one():
    occupancy = narrow_and_wide_doors()
    # a steep clearance penalty: the narrow door costs the teacher more than the detour
    oracle = TeacherOracle(occupancy, clearance_penalty=30.0)
    start, goal = np.array([[5.5, 4.5]]), np.array([[35.5, 8.5]])    # not in sight
    graph = BlockGraph(oracle.blocked, 4)
    routes = CoarseRoutes(graph, start, goal, RouteConfig())
    # where each route first passes the wall (column 20): the row of its first node beyond it
    beyond = route_centres(routes, start)
    assert beyond[beyond[:, 0] > 20.0][0, 1] < 14.0    # geometric: the narrow door (row 10)
    field = oracle.field(goal[0])
    length = routes.length_cell.copy()
    routes.follow_teacher(np.array([0]), field.cost, field.next_cell)
    beyond = route_centres(routes, start)
    assert beyond[beyond[:, 0] > 20.0][0, 1] > 26.0    # the teacher's: the wide door
    np.testing.assert_array_equal(routes.length_cell, length)   # the limits stay geometric
    with pytest.raises(ScaleFreeError):
        routes.follow_teacher(np.array([0]), field.cost[:10], field.next_cell)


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


def wall_episodes() -> tuple[OccupancyMap, EpisodeSet]:
    """A 30 x 30 map walled along column 15 (open below row 24) and the
    teacher's episodes from the left to the right of the wall."""
    grid = np.zeros((30, 30), dtype=np.int8)
    grid[0:24, 15] = 100
    occupancy = OccupancyMap(grid, 0.05)
    goal = np.array([25.5, 5.5])
    field = TeacherOracle(occupancy).field(goal)
    starts = np.array([[5.5, 5.5], [8.5, 2.5]])
    runs = teacher_episodes(field, starts, 3.0, 12, np.array([80, 80]))
    return occupancy, EpisodeSet.of([(0, goal, e) for e in runs if e is not None])


def test_route_aims_replace_the_goal_behind_the_wall_and_move_with_the_symmetries():
    occupancy, episodes = wall_episodes()
    blocked = occupancy.blocked()
    np.testing.assert_array_equal(episodes.aims, np.repeat(episodes.goals_cell,
                                                           episodes.lengths, axis=0))
    routed = route_aims(episodes, [occupancy], DataConfig())
    first = routed.offsets[:-1]
    # at the start the goal is behind the wall: the aim is a portal on the way round it
    assert not np.allclose(routed.aims[first], episodes.goals_cell)
    assert (routed.aims[first][:, 1] > 5.5).all()
    # the aims survive a round trip through arrays (checkpoints, .npz files)
    again = EpisodeSet.from_arrays(routed.arrays())
    np.testing.assert_array_equal(again.aims, routed.aims)
    # under a symmetry the aims move with the map, as the nodes do
    mirror = 1                                   # SYMMETRIES[1]: mirror in x
    moved = transformed_episodes(routed, np.arange(len(routed)), np.full(len(routed), mirror),
                                 [blocked.shape])
    np.testing.assert_allclose(moved.aims[:, 0], blocked.shape[1] - routed.aims[:, 0])
    # the network is shown the aim: the first step's goal direction points at it
    bank = PyramidBank([blocked], SMALL.pool_factors, SMALL.view_cells)
    batch = batch_tensors(bank, routed, np.array([0]), 3.0)
    aim = routed.aims[0] - routed.nodes_cell[0]
    np.testing.assert_allclose(batch["scalars"][0, 0, :2].numpy(),
                               aim / np.linalg.norm(aim), atol=1e-6)


def test_training_along_the_route_is_deterministic_and_differs_from_plain(
        tiny_data, tmp_path):  # noqa: F811  (the fixture of test_scale_free_recall)
    config = TrainConfig(epochs=1, dagger_from_epoch=0, dagger_queries_per_map=2,
                         batch_episodes=4, coarse_route=True)
    a = train(tiny_data, SMALL, config, tmp_path / "a", progress=False)
    b = train(tiny_data, SMALL, config, tmp_path / "b", progress=False)
    plain = train(tiny_data, SMALL, dataclasses.replace(config, coarse_route=False),
                  tmp_path / "c", progress=False)
    assert a["loss"] == b["loss"] and a["loss"] != plain["loss"]
    state = load_checkpoint(tmp_path / "a" / "last.pt")
    assert state["train_config"]["coarse_route"] is True
    assert "aims_cell" in state["dagger"]
