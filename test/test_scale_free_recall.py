"""The scale-free network end to end: the teacher's steps, recall, evaluation, training
(determinism, resume, overfitting one batch) and the `scale-free` commands."""

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from lstm_planner_core import cli
from lstm_planner_core.collision import path_is_free_m, segments_blocked
from lstm_planner_core.evaluate_families import reference_lengths
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.paths import length_m
from lstm_planner_core.scale_free.config import (
    DataConfig,
    NetworkConfig,
    ScaleFreeError,
    TrainConfig,
)
from lstm_planner_core.scale_free.data import (
    build_training_data,
    load_training_data,
    save_training_data,
    step_limit,
)
from lstm_planner_core.scale_free.evaluate import evaluate_map
from lstm_planner_core.scale_free.network import ScaleFreeRecallNet, straight_to_aim_net
from lstm_planner_core.scale_free.oracle import TeacherOracle, teacher_episodes
from lstm_planner_core.scale_free.recall import ScaleFreeRecaller, free_moves
from lstm_planner_core.scale_free.train import (
    batch_tensors,
    load_checkpoint,
    load_network,
    sequence_loss,
    train,
)
from lstm_planner_core.scale_free.views import PyramidBank

RES = 0.05
SMALL = NetworkConfig(view_cells=9, pool_factors=(1, 4), hidden_size=16, feature_size=24,
                      conv_channels=8)
TINY_DATA = DataConfig(families=("rooms", "maze"), maps_per_family=1, min_size_cells=32,
                       max_size_cells=40, goals_per_map=2, starts_per_goal=2)


def straight_to_goal_net(config: NetworkConfig = SMALL) -> ScaleFreeRecallNet:
    """A network whose step is exactly one full step towards the goal (hand-set weights)."""
    return straight_to_aim_net(config)


def wall_map() -> OccupancyMap:
    grid = np.zeros((40, 40), dtype=np.int8)
    grid[0:30, 20] = 100                  # a wall along column 20, open above row 30
    return OccupancyMap(grid, RES)


def test_the_teachers_step_on_an_empty_map_is_a_full_step_then_the_goal():
    occupancy = OccupancyMap(np.zeros((20, 20), dtype=np.int8), RES)
    field = TeacherOracle(occupancy).field(np.array([15.5, 2.5]))
    steps = field.steps(np.array([[2.5, 2.5], [14.0, 2.5], [15.2, 2.6]]), 3.0, 12)
    np.testing.assert_allclose(steps.displacement_cell, [[3.0, 0.0], [1.5, 0.0], [0.3, -0.1]],
                               atol=1e-12)
    np.testing.assert_array_equal(steps.reaches_goal, [False, True, True])
    assert steps.valid.all()


def test_the_teachers_own_recall_is_free_and_ends_on_the_goal():
    occupancy = wall_map()
    oracle = TeacherOracle(occupancy)
    goal = np.array([35.5, 5.5])
    field = oracle.field(goal)
    starts = np.array([[5.5, 5.5], [5.5, 35.5], [20.5, 5.5]])    # the last one is in the wall
    episodes = teacher_episodes(field, starts, 3.0, 12, np.array([60, 60, 60]))
    assert episodes[2] is None
    for start, episode in zip(starts[:2], episodes[:2]):
        path = np.concatenate([episode.nodes_cell, episode.nodes_cell[-1:]
                               + episode.targets_cell[-1:]])
        np.testing.assert_array_equal(path[0], start)
        np.testing.assert_allclose(path[-1], goal, atol=1e-12)
        path_m = occupancy.cell_to_world(path)
        assert path_is_free_m(occupancy, path_m)
        optimum = reference_lengths(occupancy, oracle.blocked, path_m[:1], path_m[-1:])[0]
        assert length_m(path_m) <= 1.15 * optimum
        # steps of at most 3 cells, full ones but at the wall's corner and the goal
        lengths = np.linalg.norm(episode.targets_cell, axis=1)
        assert (lengths <= 3.0 + 1e-9).all()
        assert np.mean(np.abs(lengths - 3.0) < 1e-9) >= 0.8


def test_recall_starts_at_the_start_ends_at_the_goal_and_steps_a_fixed_arc():
    occupancy = OccupancyMap(np.zeros((40, 40), dtype=np.int8), RES)
    recaller = ScaleFreeRecaller(straight_to_goal_net())
    starts = np.array([[0.125, 0.125], [0.125, 0.125]])
    goals = np.array([[0.125 + 29.5 * RES, 0.125], [1.9, 1.9]])
    paths, reached = recaller.recall_m(occupancy, starts, goals)
    assert reached.all()
    for path, start, goal in zip(paths, starts, goals):
        assert path.dtype == np.float64 and path.shape[1] == 2
        np.testing.assert_array_equal(path[0], start)
        np.testing.assert_array_equal(path[-1], goal)
        steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        np.testing.assert_allclose(steps[:-1], 3 * RES, rtol=1e-5)
        assert steps[-1] <= 3 * RES + 1e-9
    assert len(paths[0]) == 11          # 9 full steps of 3 cells, then the last 2.5 cells


def test_the_step_limit_is_proportional_to_the_query():
    limits = step_limit(np.zeros((2, 2)), np.array([[30.0, 0.0], [300.0, 300.0]]), 3.0, 3.0)
    np.testing.assert_array_equal(limits, [32, math.ceil(3 * 300 * math.sqrt(2) / 3) + 2])
    # a network that never gets there stops at its query's limit
    occupancy = OccupancyMap(np.zeros((40, 40), dtype=np.int8), RES)
    net = straight_to_goal_net()
    with torch.no_grad():
        net.head[2].weight.mul_(-1.0)    # walks away from the goal
    recaller = ScaleFreeRecaller(net, max_steps_factor=2.0)
    paths, reached = recaller.recall_m(occupancy, np.array([[1.0, 1.0]]),
                                       np.array([[1.5, 1.0]]))
    assert not reached[0] and len(paths[0]) == 1 + math.ceil(2 * 10 / 3) + 2


def test_free_moves_keep_a_free_move_and_turn_a_colliding_one_to_the_nearest_free_one():
    blocked = wall_map().blocked()
    nodes = np.array([[10.5, 5.5], [18.5, 5.5], [19.5, 5.5], [19.5, 5.5]])
    moves = np.array([[3.0, 0.0], [3.0, 0.0], [3.0, 0.0], [-3.0, 0.0]])
    out, ok = free_moves(blocked, nodes, moves)
    assert ok.all()
    np.testing.assert_array_equal(out[[0, 3]], moves[[0, 3]])     # free: unchanged
    assert not segments_blocked(blocked, nodes, nodes + out).any()
    # into the wall: the nearest free end point of the fan, never longer than the move
    np.testing.assert_allclose(out[1], [1.0, 0.0], atol=1e-12)    # a third of it, straight on
    assert np.linalg.norm(out[2]) <= 3.0 + 1e-12 and out[2][0] < 0.5
    # a node boxed in on every side has no free move
    boxed = np.ones((5, 5), dtype=bool)
    boxed[2, 2] = False
    _, ok = free_moves(boxed, np.array([[2.5, 2.5]]), np.array([[3.0, 0.0]]))
    assert not ok[0]


def test_free_steps_recall_rounds_a_corner_the_straight_line_cuts():
    occupancy = wall_map()
    cell = lambda c, r: [(c + 0.5) * RES, (r + 0.5) * RES]   # noqa: E731
    starts, goals = np.array([cell(18, 27)]), np.array([cell(24, 31)])
    plain = ScaleFreeRecaller(straight_to_goal_net(), stop_on_collision=True)
    free = ScaleFreeRecaller(straight_to_goal_net(), free_steps=True)
    assert not evaluate_map(plain, occupancy, starts, goals, "wall", "test").success
    paths, reached = free.recall_m(occupancy, starts, goals)
    assert reached[0] and path_is_free_m(occupancy, paths[0])
    np.testing.assert_array_equal(paths[0][[0, -1]], [starts[0], goals[0]])
    # the setting travels in the network's config: a recaller reads it from there
    net = straight_to_goal_net(dataclasses.replace(SMALL, free_steps=True))
    assert ScaleFreeRecaller(net).free_steps and not ScaleFreeRecaller(
        net, free_steps=False).free_steps


def test_evaluation_on_a_wall_map_has_the_hand_checked_answer():
    occupancy = wall_map()
    recaller = ScaleFreeRecaller(straight_to_goal_net(), stop_on_collision=True)
    cell = lambda c, r: [(c + 0.5) * RES, (r + 0.5) * RES]   # noqa: E731
    starts = np.array([cell(5, 5), cell(5, 5)])
    goals = np.array([cell(15, 35), cell(35, 5)])      # beside the wall; across it
    score = evaluate_map(recaller, occupancy, starts, goals, "wall", "test")
    assert score.success == 0.5 and score.queries == 2
    np.testing.assert_allclose(score.length_ratios, [1.0], rtol=1e-5)
    d = score.as_dict()
    assert d["length_ratio_median"] == pytest.approx(1.0, rel=1e-5)


def test_the_proposer_face_returns_world_paths_for_a_map_context():
    from lstm_planner_core.map_context import MapCache
    from lstm_planner_core.occupancy_map import BlockingConfig
    occupancy = OccupancyMap(np.zeros((40, 40), dtype=np.int8), RES)
    context = MapCache(2, 1 << 26).get(occupancy, BlockingConfig())
    recaller = ScaleFreeRecaller(straight_to_goal_net())
    starts, goals = np.array([[0.2, 0.2]]), np.array([[1.5, 1.7]])
    paths = recaller.propose(context, starts, goals, 0)
    assert "scale_free_bank" in context.extras
    np.testing.assert_array_equal(paths[0][[0, -1]], [starts[0], goals[0]])


@pytest.fixture(scope="module")
def tiny_data():
    return build_training_data(TINY_DATA, SMALL, progress=False)


def test_training_data_is_deterministic_and_round_trips(tiny_data, tmp_path):
    again = build_training_data(TINY_DATA, SMALL, progress=False)
    assert len(tiny_data.episodes) >= 4
    for k, v in tiny_data.episodes.arrays().items():
        np.testing.assert_array_equal(v, again.episodes.arrays()[k])
    loaded = load_training_data(save_training_data(tiny_data, tmp_path / "d.npz"))
    assert loaded.config == TINY_DATA and loaded.families == tiny_data.families
    for a, b in zip(loaded.maps, tiny_data.maps):
        np.testing.assert_array_equal(a.grid, b.grid)
    np.testing.assert_array_equal(loaded.episodes.nodes_cell, tiny_data.episodes.nodes_cell)
    (tmp_path / "bad.npz").write_bytes(b"not a file")
    with pytest.raises(ScaleFreeError):
        load_training_data(tmp_path / "bad.npz")


def test_one_batch_is_fitted(tiny_data):
    torch.manual_seed(0)
    net = ScaleFreeRecallNet(SMALL)
    bank = PyramidBank([m.blocked() for m in tiny_data.maps], SMALL.pool_factors,
                       SMALL.view_cells)
    batch = batch_tensors(bank, tiny_data.episodes, np.arange(4), SMALL.step_cells)
    assert batch["views"].dtype == torch.float32 and batch["mask"].shape[0] == 4
    optimiser = torch.optim.Adam(net.parameters(), lr=3e-3)
    with torch.no_grad():
        first = float(sequence_loss(net, batch))
    for _ in range(300):
        loss = sequence_loss(net, batch)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    with torch.no_grad():
        assert float(sequence_loss(net, batch)) < first / 20


def test_training_is_deterministic_resumable_and_self_describing(tiny_data, tmp_path):
    config = TrainConfig(epochs=2, dagger_from_epoch=1, batch_episodes=4,
                         dagger_queries_per_map=2)
    full = train(tiny_data, SMALL, config, tmp_path / "a", progress=False)
    train(tiny_data, SMALL, config, tmp_path / "b", progress=False, stop_after=0)
    resumed = train(tiny_data, SMALL, config, tmp_path / "b", progress=False,
                    resume=tmp_path / "b" / "last.pt")
    assert full == resumed
    a = load_checkpoint(tmp_path / "a" / "model.pt")
    b = load_checkpoint(tmp_path / "b" / "model.pt")
    assert a["format_version"] == 1 and a["network_config"]["pool_factors"] == [1, 4]
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k
    assert load_network(tmp_path / "a" / "model.pt").config == SMALL
    assert (tmp_path / "a" / "log.csv").read_text().count("\n") == 3
    with pytest.raises(ScaleFreeError):
        load_checkpoint(tmp_path / "a" / "log.csv")


def test_the_scale_free_commands_build_train_and_evaluate(tmp_path, capsys):
    data = tmp_path / "data.npz"
    small = ["--family", "rooms", "--maps-per-family", "1", "--min-size", "32",
             "--max-size", "36"]
    assert cli.main(["scale-free", "data", "--out", str(data), *small, "--no-progress"]) == 0
    assert cli.main(["scale-free", "train", "--data", str(data), "--out", str(tmp_path / "run"),
                     "--epochs", "1", "--hidden", "16", "--no-progress"]) == 0
    report = tmp_path / "eval.json"
    assert cli.main(["scale-free", "evaluate", "--model", str(tmp_path / "run" / "model.pt"),
                     "--families", *small, "--queries", "3", "--json", str(report),
                     "--no-progress"]) == 0
    figures = json.loads(report.read_text())
    assert set(figures["families"]["summary"]) == {"rooms"}
    assert 0.0 <= figures["families"]["summary"]["rooms"]["success_mean"] <= 1.0
    assert "rooms" in capsys.readouterr().out
    assert cli.main(["scale-free", "evaluate", "--model", str(tmp_path / "run" / "model.pt")]) \
        == cli.EXIT_USER_ERROR


def test_fine_tuning_starts_from_the_checkpoint_and_refuses_a_mismatch(tiny_data, tmp_path):
    config = TrainConfig(epochs=1, dagger_from_epoch=0, batch_episodes=4,
                         dagger_queries_per_map=2)
    train(tiny_data, SMALL, config, tmp_path / "a", progress=False)
    base = load_checkpoint(tmp_path / "a" / "last.pt")
    tuned = train(tiny_data, SMALL, config, tmp_path / "b", progress=False,
                  init=tmp_path / "a" / "last.pt")
    # the first run's DAgger episodes are kept and a new round is added
    assert tuned["episodes"] > len(tiny_data.episodes) + len(base["dagger"]["map_index"])
    # the recall's action mask is a setting, not a shape: a fine-tune may switch it on, and
    # its checkpoint then recalls with it
    masked = dataclasses.replace(SMALL, free_steps=True)
    train(tiny_data, masked, config, tmp_path / "m", progress=False,
          init=tmp_path / "a" / "model.pt")
    assert load_network(tmp_path / "m" / "model.pt").config.free_steps
    assert ScaleFreeRecaller(load_network(tmp_path / "m" / "model.pt")).free_steps
    with pytest.raises(ScaleFreeError, match="network shape"):
        train(tiny_data, dataclasses.replace(SMALL, hidden_size=8), config, tmp_path / "c",
              progress=False, init=tmp_path / "a" / "last.pt")
    with pytest.raises(ScaleFreeError, match="step"):
        train(tiny_data, dataclasses.replace(SMALL, step_cells=2.0), config, tmp_path / "d",
              progress=False)


def test_episodes_under_every_symmetry_stay_free_and_the_identity_is_the_episode(tiny_data):
    from lstm_planner_core.collision import polyline_blocked
    from lstm_planner_core.scale_free.attempts import SYMMETRIES
    from lstm_planner_core.scale_free.augment import symmetric_bank, transformed_episodes
    masks = [m.blocked() for m in tiny_data.maps]
    shapes = [b.shape for b in masks]
    episodes = tiny_data.episodes
    chosen = np.arange(len(episodes))
    same = transformed_episodes(episodes, chosen, np.zeros(len(episodes), int), shapes)
    for name in ("map_index", "goals_cell", "offsets", "nodes_cell", "targets_cell",
                 "previous_cell"):
        np.testing.assert_allclose(getattr(same, name), getattr(episodes, name), atol=1e-12)
    bank = symmetric_bank(masks, SMALL)
    assert len(bank.shapes) == 8 * len(masks)
    for s, symmetry in enumerate(SYMMETRIES):
        moved = transformed_episodes(episodes, chosen, np.full(len(episodes), s), shapes)
        for e in range(len(moved)):
            m = int(episodes.map_index[e])
            assert moved.map_index[e] == s * len(masks) + m
            assert bank.shapes[moved.map_index[e]] == symmetry.grid(masks[m]).shape
            rows = slice(moved.offsets[e], moved.offsets[e + 1])
            path = np.concatenate([moved.nodes_cell[rows],
                                   moved.nodes_cell[rows][-1:] + moved.targets_cell[rows][-1:]])
            assert not polyline_blocked(symmetry.grid(masks[m]), path).any()
            np.testing.assert_allclose(path[-1], moved.goals_cell[e], atol=1e-9)
            np.testing.assert_allclose(np.linalg.norm(moved.targets_cell[rows], axis=1),
                                       np.linalg.norm(episodes.targets_cell[rows], axis=1))


def test_training_under_the_symmetries_is_deterministic(tiny_data, tmp_path):
    config = TrainConfig(epochs=1, dagger_from_epoch=1, batch_episodes=4, symmetries=True)
    a = train(tiny_data, SMALL, config, tmp_path / "a", progress=False)
    b = train(tiny_data, SMALL, config, tmp_path / "b", progress=False)
    plain = train(tiny_data, SMALL, dataclasses.replace(config, symmetries=False),
                  tmp_path / "c", progress=False)
    assert a["loss"] == b["loss"] and a["loss"] != plain["loss"]
    assert load_checkpoint(tmp_path / "a" / "model.pt")["train_config"]["symmetries"] is True


def test_maps_of_several_resolutions_are_drawn_in_range_and_deterministically():
    from lstm_planner_core.scale_free.data import family_maps
    config = dataclasses.replace(TINY_DATA, maps_per_family=3, resolution_m=0.05,
                                 max_resolution_m=0.1)
    maps, _ = family_maps(config)
    resolutions = [m.resolution_m for m in maps]
    assert all(0.05 <= r <= 0.1 for r in resolutions)
    assert len(set(resolutions)) > 1
    assert [m.resolution_m for m in family_maps(config)[0]] == resolutions
    # without the range every map keeps the one resolution
    assert {m.resolution_m for m in family_maps(TINY_DATA)[0]} == {TINY_DATA.resolution_m}
    with pytest.raises(ScaleFreeError, match="max_resolution_m"):
        dataclasses.replace(TINY_DATA, max_resolution_m=0.01)


def test_the_straight_baseline_steps_one_full_step_for_its_aim_whatever_it_sees(tmp_path,
                                                                                tiny_data):
    net = straight_to_aim_net(SMALL)
    rng = np.random.default_rng(3)
    angles = rng.uniform(-np.pi, np.pi, 6)
    scalars = torch.zeros((6, 5))
    scalars[:, 0], scalars[:, 1] = torch.tensor(np.cos(angles)), torch.tensor(np.sin(angles))
    views = torch.tensor(rng.uniform(0, 1, (6, SMALL.view_channels, 9, 9)), dtype=torch.float32)
    with torch.no_grad():
        step, _ = net.step(views, scalars, torch.zeros((6, 2)), None)
    np.testing.assert_allclose(step.numpy(), scalars[:, :2].numpy(), atol=1e-6)
    # the evaluate command runs it in place of the checkpoint's network
    train(tiny_data, SMALL, TrainConfig(epochs=1, batch_episodes=4, dagger_from_epoch=9),
          tmp_path / "run", progress=False)
    report = tmp_path / "straight.json"
    assert cli.main(["scale-free", "evaluate", "--model", str(tmp_path / "run" / "model.pt"),
                     "--families", "--family", "rooms", "--maps-per-family", "1",
                     "--min-size", "32", "--max-size", "32", "--queries", "3",
                     "--baseline-straight", "--json", str(report), "--no-progress"]) == 0
    assert 0.0 <= json.loads(report.read_text())["families"]["summary"]["rooms"][
        "success_mean"] <= 1.0
