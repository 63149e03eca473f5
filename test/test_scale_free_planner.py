"""A scale-free recall model directory behind the planner: loaded by its checkpoint's format,
planned with the guarantee, and measured alone by the network-only evaluation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.network_only import evaluate_network_only
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.planner import LearnedPlanner, ModelLoadError, PlannerConfig
from lstm_planner_core.planner_types import PlanStatus
from lstm_planner_core.proposer import NetworkProposer
from lstm_planner_core.scale_free.attempts import (
    ATTEMPTS,
    SYMMETRIES,
    Attempt,
    GridSymmetry,
    SymmetricScaleFree,
)
from lstm_planner_core.scale_free.config import DataConfig, NetworkConfig, TrainConfig
from lstm_planner_core.scale_free.network import ScaleFreeRecallNet
from lstm_planner_core.scale_free.recall import ScaleFreeRecaller
from lstm_planner_core.scale_free.train import save_checkpoint

SMALL = NetworkConfig(view_cells=9, pool_factors=(1, 4), hidden_size=16, feature_size=24,
                      conv_channels=8)
# 40 x 40 cells at 0.05 m with a wall x in [0.95, 1.05) m from the bottom to 1.5 m.
GRID = np.zeros((40, 40), dtype=np.int8)
GRID[0:30, 19:21] = 100
WALL = OccupancyMap(GRID, 0.05, (0.0, 0.0))
STARTS = np.array([[0.4, 0.4], [0.4, 1.8], [1.6, 0.3]])
GOALS = np.array([[1.6, 0.4], [1.6, 1.8], [0.3, 1.7]])


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    out = tmp_path_factory.mktemp("scale_free_model")
    save_checkpoint(out / "model.pt", ScaleFreeRecallNet(SMALL), DataConfig(), TrainConfig(),
                    epoch=0, metrics={})
    return out


def test_a_scale_free_directory_loads_as_its_own_proposer(model_dir: Path) -> None:
    planner = LearnedPlanner.from_model_dir(model_dir)
    assert isinstance(planner.proposer, SymmetricScaleFree)
    assert planner.proposer.attempts == 8 and planner.proposer.net.config == SMALL
    shipped = Path(__file__).resolve().parents[1] / "models" / "general"
    assert isinstance(LearnedPlanner.from_model_dir(shipped).proposer, NetworkProposer)


def test_the_guarantee_holds_with_an_untrained_scale_free_network(model_dir: Path) -> None:
    planner = LearnedPlanner.from_model_dir(model_dir, PlannerConfig(network_mode="always"))
    for result in planner.plan_batch(WALL, STARTS, GOALS):
        assert result.status == PlanStatus.SUCCESS
        assert path_is_free_m(WALL, result.path_m)


def test_the_network_only_evaluation_measures_a_scale_free_model(model_dir: Path) -> None:
    planner = LearnedPlanner.from_model_dir(model_dir)
    first = evaluate_network_only(planner, WALL, STARTS, GOALS, np.full(3, 1.0), attempts=1)
    again = evaluate_network_only(planner, WALL, STARTS, GOALS, np.full(3, 1.0), attempts=1)
    assert first.queries == 3 and 0 <= first.solved <= 3
    assert first == again


def test_a_corrupt_scale_free_checkpoint_is_a_model_load_error(model_dir: Path,
                                                               tmp_path: Path) -> None:
    payload = torch.load(model_dir / "model.pt", weights_only=True)
    payload["state_dict"] = {"encoder.layers.0.weight": torch.zeros(1)}
    torch.save(payload, tmp_path / "model.pt")
    with pytest.raises(ModelLoadError, match="cannot load the model"):
        LearnedPlanner.from_model_dir(tmp_path)


def test_the_eight_symmetries_map_grids_and_points_alike_and_invert() -> None:
    rng = np.random.default_rng(3)
    grid = rng.random((5, 7)) < 0.4
    cells = np.argwhere(grid)                       # (row, col) of every blocked cell
    centres = np.stack([cells[:, 1] + 0.5, cells[:, 0] + 0.5], axis=1)
    points = rng.uniform([0, 0], [7, 5], size=(20, 2))
    seen = set()
    for symmetry in SYMMETRIES:
        moved = symmetry.grid(grid)
        assert moved.sum() == grid.sum()
        mapped = symmetry.points(centres, grid.shape)
        assert moved[np.floor(mapped[:, 1]).astype(int), np.floor(mapped[:, 0]).astype(int)].all()
        back = symmetry.inverse_points(symmetry.points(points, grid.shape), grid.shape)
        np.testing.assert_allclose(back, points, atol=1e-12)
        seen.add(moved.tobytes() + bytes(moved.shape))
    assert len(seen) == 8
    assert GridSymmetry().points(points, grid.shape).tolist() == points.tolist()


def test_the_first_attempt_is_the_plain_recall_and_every_symmetry_maps_back() -> None:
    """A network that steps straight at the goal is equivariant: under every symmetry its path
    mapped back is the first attempt's (which is the plain recall), up to rounding; recalled
    from the goal, it is the same straight line, start first."""
    from test_scale_free_recall import straight_to_goal_net

    recaller = ScaleFreeRecaller(straight_to_goal_net(SMALL))
    proposer = SymmetricScaleFree(recaller)
    context = LearnedPlanner(proposer).map_context(WALL)
    plain, reached = recaller.recall_m(WALL, STARTS, GOALS)
    assert reached.all()
    first = proposer.propose(context, STARTS, GOALS, attempt=0)
    for a, b in zip(plain, first):
        np.testing.assert_array_equal(a, b)
    assert [a.reverse for a in ATTEMPTS] == [False, True] * 4
    assert ATTEMPTS[0] == Attempt(GridSymmetry(), False)
    for k in range(1, 8):
        for a, b in zip(first, proposer.propose(context, STARTS, GOALS, attempt=k)):
            if not ATTEMPTS[k].reverse:
                np.testing.assert_allclose(b, a, atol=1e-9)
                continue
            np.testing.assert_array_equal(b[[0, -1]], a[[0, -1]])
            direction = (a[-1] - a[0]) / np.linalg.norm(a[-1] - a[0])
            off_line = np.cross(direction, b - a[0])
            np.testing.assert_allclose(off_line, 0.0, atol=1e-6)     # float32 steps
            assert (np.diff(b @ direction) > 0).all()      # start to goal, node by node


def test_a_recall_out_of_steps_proposes_nothing(model_dir: Path) -> None:
    planner = LearnedPlanner.from_model_dir(model_dir)
    proposer = planner.proposer
    proposer.recaller.max_steps_factor = 0.0        # two steps: short of every goal here
    paths = proposer.propose(planner.map_context(WALL), STARTS, GOALS)
    assert all(p.shape == (2, 2) and np.isnan(p).all() for p in paths)


def test_a_scale_free_checkpoint_of_another_format_version_is_refused_by_name(
        model_dir: Path, tmp_path: Path) -> None:
    payload = torch.load(model_dir / "model.pt", weights_only=True)
    payload["format_version"] = 99
    torch.save(payload, tmp_path / "model.pt")
    with pytest.raises(ModelLoadError, match="format version 99"):
        LearnedPlanner.from_model_dir(tmp_path)
