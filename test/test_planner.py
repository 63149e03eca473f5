"""The learned planner's promise on hand-made maps where the network must fail.

The network stage is injected through the proposal seam (a straight line through a wall, a path
into a closed room, garbage), and the real CAE + LSTM (a tiny untrained model) is exercised
end to end; the guarantee is the complete grid search (its own tests: test_grid_search.py).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.planner import (
    LearnedPlanner,
    MapContext,
    ModelLoadError,
    PlannerConfig,
    PlannerConfigError,
)
from lstm_planner_core.planner_types import PathSource, PlanResult, PlanStatus

from reference_check import ReferenceGrid, reference_path_free

RES = 0.02
ORIGIN = (-1.0, -1.0)
START = np.array([-0.7, -0.5])
GOAL = np.array([0.7, -0.5])
# The injected proposers are asked on every query (auto would skip a network on these small
# maps, where the search is cheaper than any recall).
FAST = PlannerConfig(network_mode="always", repair_time_budget_s=0.5)
# Just over the wall's top corners: a network path this close to the shortest one is kept.
OVER = np.array([[-0.11, 0.62], [0.11, 0.62]])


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
# Two nodes inside the closed room: the free segment between them makes the stretches into and
# out of the room separate, and neither can be repaired.
ROOM_VISIT = np.array([[0.46, 0.5], [0.54, 0.5]])


class StraightLine:
    """The network that always proposes the straight line start -> goal."""

    attempts = 1

    def __init__(self) -> None:
        self.calls: list[int] = []

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> list[np.ndarray]:
        self.calls.append(starts_m.shape[0])
        return [np.stack([s, 0.5 * (s + g), g]) for s, g in zip(starts_m, goals_m)]


class ViaPoints:
    """Proposes start -> fixed via points [K, 2] -> goal."""

    attempts = 1

    def __init__(self, via_m: np.ndarray) -> None:
        self.via = np.asarray(via_m, dtype=np.float64).reshape(-1, 2)

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> list[np.ndarray]:
        return [np.concatenate([s[None], self.via, g[None]]) for s, g in zip(starts_m, goals_m)]


class Garbage:
    """Proposes NaN, empty and wrongly shaped paths."""

    attempts = 1

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> list[object]:
        kinds = [np.full((5, 2), np.nan), np.zeros((0, 2)), "not a path", np.ones(3)]
        return [kinds[i % len(kinds)] for i in range(starts_m.shape[0])]


class ThirdTimeLucky:
    """Attempts 0 and 1: the straight line; attempt 2 and later: just over the wall's top."""

    attempts = 4

    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> list[np.ndarray]:
        self.calls.append((attempt, starts_m.shape[0]))
        if attempt >= 2:
            return [np.concatenate([s[None], OVER, g[None]]) for s, g in zip(starts_m, goals_m)]
        return [np.stack([s, 0.5 * (s + g), g]) for s, g in zip(starts_m, goals_m)]


class Raises:
    attempts = 1

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> list[np.ndarray]:
        raise RuntimeError("network exploded")


def assert_valid(result: PlanResult, occ: OccupancyMap, start: np.ndarray,
                 goal: np.ndarray, blocking: BlockingConfig = BlockingConfig()) -> None:
    assert result.status == PlanStatus.SUCCESS, result.message
    assert result.path_m.dtype == np.float64 and result.path_m.ndim == 2
    assert result.path_m.shape[0] >= 2 and result.path_m.shape[1] == 2
    assert np.array_equal(result.path_m[0], start) and np.array_equal(result.path_m[-1], goal)
    assert path_is_free_m(occ, result.path_m, blocking)
    assert reference_path_free(occ, result.path_m, blocking)      # exact, written apart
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


def test_a_batch_mixing_every_status_gets_the_single_query_verdicts() -> None:
    cases = [((-1.5, 0.0), (0.5, 0.5)), (START, GOAL), ((-0.5, 0.0), (0.5, 1.0)),
             ((0.0, -0.5), (0.5, 0.5)), ((-0.7, 0.8), (0.7, 0.8)), ((-0.5, 0.0), (-0.1, 0.0))]
    planner = LearnedPlanner(StraightLine(), FAST)
    occ = wall_map()
    batch = planner.plan_batch(occ, np.array([c[0] for c in cases]),
                               np.array([c[1] for c in cases]))
    single = [planner.plan(occ, s, g) for s, g in cases]
    assert [r.status for r in batch] == [r.status for r in single]
    assert [r.status for r in batch] == [
        PlanStatus.START_OUTSIDE_MAP, PlanStatus.SUCCESS, PlanStatus.GOAL_OUTSIDE_MAP,
        PlanStatus.START_OCCUPIED, PlanStatus.SUCCESS, PlanStatus.GOAL_OCCUPIED]
    for b, one in zip(batch, single):
        assert np.array_equal(b.path_m, one.path_m) and b.source == one.source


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
                   {"repair_time_budget_s": 0.0}, {"repair_time_budget_s": float("inf")},
                   {"network_mode": "sometimes"}, {"network_length_slack": -0.1},
                   {"map_cache_mb": 0},
                   {"device": "tpu"}, {"blocking": "tight"}, {"map_cache_size": 0},
                   {"recall_threads": 0}, {"recall_threads": True}):
        with pytest.raises(PlannerConfigError):
            PlannerConfig(**kwargs)
    assert PlannerConfig(device="cuda:1").device == "cuda:1"
    with pytest.raises(PlannerConfigError):
        LearnedPlanner(StraightLine(), config="fast")


# ------------------------------------------------------------------ network and repair off


def test_free_network_path_is_kept_and_pulled_tight() -> None:
    occ = wall_map()
    via = np.array([OVER[0], [0.0, 0.62], OVER[1]])     # the middle node is redundant
    result = LearnedPlanner(ViaPoints(via), FAST).plan(occ, START, GOAL)
    assert_valid(result, occ, START, GOAL)
    assert result.source == PathSource.NETWORK
    assert np.array_equal(result.path_m, np.array([START, OVER[0], OVER[1], GOAL]))
    kept = LearnedPlanner(ViaPoints(via), replace(FAST, shortcut_network=False)).plan(
        occ, START, GOAL)
    assert kept.source == PathSource.NETWORK and kept.path_m.shape == (5, 2)


def test_a_free_but_long_network_path_is_replaced_by_the_search() -> None:
    occ = wall_map()
    result = LearnedPlanner(ViaPoints(np.array([[0.0, 0.95]])), FAST).plan(occ, START, GOAL)
    assert_valid(result, occ, START, GOAL)
    assert result.source == PathSource.SEARCH
    network = np.array([START, [0.0, 0.95], GOAL])
    length = float(np.linalg.norm(np.diff(result.path_m, axis=0), axis=1).sum())
    assert length < 0.95 * float(np.linalg.norm(np.diff(network, axis=0), axis=1).sum())


def test_a_free_straight_line_is_the_answer_without_the_network() -> None:
    occ = wall_map()
    proposer = StraightLine()
    start, goal = np.array([-0.7, 0.8]), np.array([0.7, 0.8])  # above the wall
    result = LearnedPlanner(proposer, FAST).plan(occ, start, goal)
    assert_valid(result, occ, start, goal)
    assert result.source == PathSource.DIRECT and result.path_m.shape == (2, 2)
    assert proposer.calls == []


def test_auto_mode_skips_a_network_that_does_not_pay_and_says_why() -> None:
    proposer = StraightLine()
    planner = LearnedPlanner(proposer, replace(FAST, network_mode="auto"))
    occ = wall_map()
    policy = planner.network_policy(occ)
    assert not policy.use_network and "skipped" in policy.reason
    result = planner.plan(occ, START, GOAL)
    assert_valid(result, occ, START, GOAL)
    assert result.source == PathSource.SEARCH and proposer.calls == []
    assert planner.network_policy(wall_map()) is policy           # decided once per map
    off = LearnedPlanner(StraightLine(), replace(FAST, network_mode="off"))
    assert not off.network_policy(occ).use_network


def test_the_policy_prices_a_recall_step_at_the_proposers_own_cost() -> None:
    """A proposer that names its ``recall_step_cost`` (in search expansions) is priced at it:
    priced far above any search, the network is skipped unprobed; priced near zero, it is
    probed (the shipped networks' price lies between, where the search's own count decides)."""
    class Cheap(ViaPoints):
        recall_step_cost = 1e-6

    class Dear(ViaPoints):
        recall_step_cost = 1e9

    auto = replace(FAST, network_mode="auto")
    cheap = LearnedPlanner(Cheap(OVER), auto).network_policy(wall_map())
    dear = LearnedPlanner(Dear(OVER), auto).network_policy(wall_map())
    assert "less than a recall" in dear.reason and not dear.use_network
    assert dear.cost_ratio > 1e3
    assert "probe queries" in cheap.reason and cheap.probes > 0


def test_repair_off_returns_the_network_path() -> None:
    occ = wall_map()
    planner = LearnedPlanner(StraightLine(), PlannerConfig(repair=False))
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


# ------------------------------------------------------------- the guarantee: repair, fallback


def test_wall_the_network_never_saw_is_searched_round() -> None:
    occ = wall_map()
    result = LearnedPlanner(StraightLine(), FAST).plan(occ, START, GOAL)
    assert_valid(result, occ, START, GOAL)
    assert result.source == PathSource.SEARCH
    assert result.path_m[:, 1].max() >= 0.6  # it goes round the top of the wall
    # Pulled tight: the corners of the wall's top, nothing else in between.
    assert result.path_m.shape[0] == 4


def test_a_path_into_a_closed_room_is_replaced_by_the_search() -> None:
    occ = room_map()
    result = LearnedPlanner(ViaPoints(ROOM_VISIT), FAST).plan(occ, START, GOAL)
    assert_valid(result, occ, START, GOAL)
    assert result.source == PathSource.SEARCH


def test_unreachable_goal_is_no_valid_path_and_timeout_when_out_of_time() -> None:
    occ = room_map()
    result = LearnedPlanner(StraightLine(), FAST).plan(occ, START, ROOM_INSIDE)
    assert result.status == PlanStatus.NO_VALID_PATH and result.path_m.shape == (0, 2)
    assert "region" in result.message or "no path" in result.message
    starved = PlannerConfig(repair_time_budget_s=1e-9)
    result = LearnedPlanner(StraightLine(), starved).plan(wall_map(), START, GOAL)
    assert result.status == PlanStatus.TIMEOUT, result.message


@pytest.mark.parametrize("repair", [True, False])
def test_garbage_proposals_never_succeed_unchecked(repair: bool) -> None:
    occ = wall_map()
    starts = np.array([START, [-0.7, 0.8], [-0.5, -0.9], [0.3, 0.3]])
    goals = np.array([GOAL, [0.7, 0.8], [0.8, -0.2], [0.5, -0.8]])
    results = LearnedPlanner(Garbage(), FAST).plan_batch(occ, starts, goals,
                                                         allow_repair=repair)
    for start, goal, result in zip(starts, goals, results):
        if repair:
            assert_valid(result, occ, start, goal)
            assert result.source in (PathSource.SEARCH, PathSource.DIRECT)
        else:
            assert result.status == PlanStatus.NO_VALID_PATH


def test_slam_like_map_with_unknown_cells_and_robot_radius() -> None:
    rng = np.random.default_rng(7)
    grid = np.zeros((200, 384), dtype=np.int8)
    grid[:, :20] = -1                          # unexplored strip
    grid[0:150, 180:190] = 100                 # a wall with a gap at the top
    for _ in range(30):                        # clutter
        r, c = rng.integers(0, 195), rng.integers(20, 380)
        grid[r:r + 4, c:c + 4] = 100
    occ = OccupancyMap(grid, 0.05, (-7.3, 2.15))
    blocking = BlockingConfig(robot_radius_m=0.12)
    # This test is about validity, not speed: a search budget no machine runs out of, also for
    # the pure-Python search that test_native_off runs it with on a slow, loaded machine.
    config = PlannerConfig(blocking=blocking, repair_time_budget_s=60.0)
    start, goal = np.array([-5.0, 4.0]), np.array([10.0, 4.0])
    planner = LearnedPlanner(StraightLine(), config)
    result = planner.plan(occ, start, goal)
    assert_valid(result, occ, start, goal, blocking)
    assert result.source == PathSource.SEARCH
    assert not path_is_free_m(occ, np.stack([start, goal]), blocking)
    # Unknown cells are blocked by default: a start there is occupied.
    assert planner.plan(occ, np.array([-7.0, 4.0]), goal).status == PlanStatus.START_OCCUPIED


# --------------------------------------------------------------- determinism and batching


def test_deterministic_with_the_search() -> None:
    occ_wall, occ_room = wall_map(), room_map()
    first = LearnedPlanner(StraightLine(), FAST)
    a1 = first.plan(occ_wall, START, GOAL)
    b1 = LearnedPlanner(ViaPoints(ROOM_VISIT), FAST).plan(occ_room, START, GOAL)
    # Other queries in between must not change anything (the search reuses its workspace).
    first.plan(occ_wall, np.array([-0.5, -0.9]), np.array([0.8, -0.2]))
    a2 = first.plan(occ_wall, START, GOAL)
    a3 = LearnedPlanner(StraightLine(), FAST).plan(wall_map(), START, GOAL)  # fresh cache
    b2 = LearnedPlanner(ViaPoints(ROOM_VISIT), FAST).plan(room_map(), START, GOAL)
    assert a1.source == PathSource.SEARCH and b1.source == PathSource.SEARCH
    for x, y in ((a1, a2), (a1, a3), (b1, b2)):
        assert x.status == y.status and x.source == y.source
        assert np.array_equal(x.path_m, y.path_m)
    # A different query gets its own path.
    other = first.plan(occ_wall, START + np.array([0.0, 0.01]), GOAL)
    assert other.ok and not np.array_equal(other.path_m, a1.path_m)


def test_batch_equals_single() -> None:
    occ = wall_map()
    starts = np.array([START, [-0.7, 0.8], [np.nan, 0.0], [0.0, -0.5], [-0.5, -0.9],
                       [-1.2, 0.0]])
    goals = np.array([GOAL, [0.7, 0.8], GOAL, GOAL, [0.8, -0.2], GOAL])
    proposer = StraightLine()
    planner = LearnedPlanner(proposer, FAST)
    batch = planner.plan_batch(occ, starts, goals)
    # One network pass for the two valid queries whose straight line is blocked.
    assert proposer.calls == [2]
    singles = [planner.plan(occ, s, g) for s, g in zip(starts, goals)]
    assert [r.status for r in batch] == [PlanStatus.SUCCESS, PlanStatus.SUCCESS,
                                         PlanStatus.INVALID_INPUT, PlanStatus.START_OCCUPIED,
                                         PlanStatus.SUCCESS, PlanStatus.START_OUTSIDE_MAP]
    for b, s in zip(batch, singles):
        assert b.status == s.status and b.source == s.source
        assert np.array_equal(b.path_m, s.path_m)
        assert b.planning_time_s > 0.0
    assert planner.plan_batch(occ, np.zeros((0, 2)), np.zeros((0, 2))) == []


# ----------------------------------------------------------------- the real network stage


@pytest.fixture(scope="module", params=[0, 5], ids=["code-only", "local-view"])
def tiny_model_dir(tmp_path_factory: pytest.TempPathFactory, request) -> Path:
    """An untrained tiny CAE + LSTM saved as a model directory (seeded); without and with a
    local view (a 5 x 5 patch)."""
    import torch

    from lstm_planner_core.checkpoint import (
        MODEL_FILE,
        Provenance,
        cae_checkpoint_dict,
        lstm_checkpoint_dict,
        save_checkpoint,
    )
    from lstm_planner_core.networks import CAE, CAEConfig, PathLSTM, PathLSTMConfig
    torch.manual_seed(0)
    cae = CAE(CAEConfig())
    lstm = PathLSTM(PathLSTMConfig(code_hidden=16, path_hidden=16, hidden_size=24,
                                   output_mode="residual", init_range=0.05,
                                   patch_size=request.param, patch_hidden=8))
    out = tmp_path_factory.mktemp("model")
    # Plain-str provenance: Provenance.now() stores torch.__version__ (a TorchVersion object),
    # which torch.load(weights_only=True) rejects (reported to the checkpoint author).
    prov = Provenance(command="test", versions={"torch": str(torch.__version__)})
    save_checkpoint(lstm_checkpoint_dict(lstm, cae_checkpoint_dict(cae, provenance=prov),
                                         provenance=prov), out / MODEL_FILE)
    return out


def test_model_dir_errors(tmp_path: Path, tiny_model_dir: Path) -> None:
    with pytest.raises(ModelLoadError, match="not found"):
        LearnedPlanner.from_model_dir(tmp_path / "nowhere", FAST)
    with pytest.raises(ModelLoadError):
        LearnedPlanner.from_model_dir(tmp_path, FAST)  # a directory without model.pt
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    raw = (tiny_model_dir / "model.pt").read_bytes()
    (corrupt / "model.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelLoadError, match="corrupt|readable"):
        LearnedPlanner.from_model_dir(corrupt, FAST)


def test_real_network_end_to_end(tiny_model_dir: Path) -> None:
    occ = wall_map()
    planner = LearnedPlanner.from_model_dir(tiny_model_dir, FAST)
    starts = np.array([START, [-0.7, 0.8], [-0.5, -0.9], [0.3, 0.3], [-0.9, 0.9]])
    goals = np.array([GOAL, [0.7, 0.8], [0.8, -0.2], [0.5, -0.8], [0.9, -0.9]])
    batch = planner.plan_batch(occ, starts, goals)
    for start, goal, result in zip(starts, goals, batch):
        assert_valid(result, occ, start, goal)  # an untrained network, still always valid
    for (start, goal), b in zip(zip(starts, goals), batch):
        single = planner.plan(occ, start, goal)
        assert single.status == b.status and single.source == b.source
        assert np.array_equal(single.path_m, b.path_m)
    again = LearnedPlanner.from_model_dir(tiny_model_dir, FAST).plan(occ, START, GOAL)
    assert np.array_equal(again.path_m, batch[0].path_m)
    # Network only: the network's own path comes back, pinned to the query.
    raw = planner.plan(occ, START, GOAL, allow_repair=False)
    assert raw.path_m.shape[0] >= 2
    assert np.array_equal(raw.path_m[0], START) and np.array_equal(raw.path_m[-1], GOAL)
    assert (raw.status == PlanStatus.SUCCESS) == path_is_free_m(occ, raw.path_m)
    assert (raw.status == PlanStatus.SUCCESS) == reference_path_free(occ, raw.path_m)
    # The CAE code is computed once per map and kept in its context.
    assert "recall_contexts" in planner.map_context(occ).extras


def test_two_tier_checks_give_the_exact_verdict() -> None:
    """The fast tier never changes a verdict of the exact closed-square check, grazing cases
    (segments along grid lines, through corners, ending on edges) included."""
    from lstm_planner_core.collision import points_blocked, polyline_blocked
    rng = np.random.default_rng(11)
    grid = np.where(rng.random((40, 50)) < 0.08, 100, 0).astype(np.int8)
    occ = OccupancyMap(grid, 0.05, (-1.3, 0.7))
    ctx = LearnedPlanner(StraightLine(), FAST).map_context(occ)
    ref = ReferenceGrid.of_map(occ)
    for trial in range(400):
        n = int(rng.integers(2, 8))
        cells = rng.uniform(-0.5, 50.5, size=(n, 2))
        if trial % 2:  # snap to grid lines and corners, where grazing is decided
            cells = np.round(cells * rng.choice([1, 2], size=(n, 2))) / 2.0
        path_m = occ.cell_to_world(cells)
        exact = polyline_blocked(occ.blocked(), occ.world_to_cell(path_m))
        assert np.array_equal(ctx.segments_blocked(path_m), exact)
        # The reference may only be laxer where the world transform rounds a grid line.
        assert not (ref.segments_blocked(path_m[:-1].tolist(), path_m[1:].tolist())
                    & ~exact).any()
        assert np.array_equal(ctx.points_blocked(path_m),
                              points_blocked(occ.blocked(), occ.world_to_cell(path_m)))
        if not exact.any():
            short = ctx.pull(path_m)
            assert not polyline_blocked(occ.blocked(), occ.world_to_cell(short)).any()
            assert ref.path_free(short)


def test_the_network_path_ends_at_the_goal_without_a_step_back() -> None:
    # The shipped model on paper map 1: the node that comes within the tolerance is replaced by
    # the goal, so no kept node lies within it (a kept one could lie past the goal).
    root = Path(__file__).resolve().parents[1]
    occ = load_map(root / "models" / "paper" / "maps" / "map_00.yaml")
    planner = LearnedPlanner.from_model_dir(root / "models" / "paper", FAST)
    rng = np.random.default_rng(0)
    starts = rng.uniform([-1.0, 0.5], [-0.5, 1.0], (20, 2))
    goals = rng.uniform([0.5, -1.0], [1.0, -0.5], (20, 2))
    for result, goal in zip(planner.plan_batch(occ, starts, goals, allow_repair=False), goals):
        path = result.path_m
        assert np.array_equal(path[-1], goal)
        assert (np.linalg.norm(path[1:-1] - goal, axis=1) > FAST.goal_tolerance_m).all()


def test_batched_endpoint_pinning_equals_pinning_one_by_one():
    from lstm_planner_core.planner import _pin_endpoints, _pin_endpoints_many
    rng = np.random.default_rng(0)
    starts, goals = list(rng.uniform(0, 1, (6, 2))), list(rng.uniform(0, 1, (6, 2)))
    paths = [np.stack([s + 1e-12, rng.uniform(0, 1, 2), g - 1e-12]) for s, g in zip(starts,
                                                                                     goals)]
    paths[1][0] += 0.5                                   # start far: prepended
    paths[2][-1] = np.nan                                # NaN end: the goal appended
    paths[3] = paths[3][[0, 2]]                          # two nodes
    for batch in (paths, paths[:4] + [[[0.1, 0.2]], "junk"]):   # well-formed, then not
        got = _pin_endpoints_many(batch, starts[:len(batch)], goals[:len(batch)])
        for p, s, g, pinned in zip(batch, starts, goals, got):
            want = _pin_endpoints(p, s, g)
            assert np.array_equal(pinned, want, equal_nan=True)
            assert np.array_equal(pinned[0], s) and np.array_equal(pinned[-1], g)
    assert np.array_equal(paths[0][0], starts[0] + 1e-12)   # the proposals are not modified


def test_any_collision_per_path_in_one_reduction():
    from lstm_planner_core.planner import _any_per_path
    verdicts = [np.array([False]), np.array([False, True, False]), np.array([True]),
                np.zeros(5, bool), np.array([False, False, True])]
    assert _any_per_path(verdicts) == [bool(v.any()) for v in verdicts]
    assert _any_per_path([]) == []


def test_the_planner_asks_for_the_next_attempt_only_while_the_proposal_collides() -> None:
    occ = wall_map()
    starts = np.array([START, [-0.7, 0.8], START, [-0.7, 0.75]])
    goals = np.array([GOAL, [0.7, 0.8], GOAL, [0.7, 0.85]])   # the 2nd and 4th: free lines
    proposer = ThirdTimeLucky()
    results = LearnedPlanner(proposer, replace(FAST, network_mode="always")).plan_batch(
        occ, starts, goals, allow_repair=False)
    assert proposer.calls == [(0, 4), (1, 2), (2, 2)]    # the free queries are not asked again
    for start, goal, result in zip(starts, goals, results):
        assert_valid(result, occ, start, goal)
        assert result.source == PathSource.NETWORK
    assert np.array_equal(results[0].path_m, np.array([START, *OVER, GOAL]))
    assert results[1].path_m.shape == (2, 2)              # its own straight line, pulled
    # Fewer attempts than it takes: the search answers.
    proposer = ThirdTimeLucky()
    config = replace(FAST, network_attempts=2)
    result = LearnedPlanner(proposer, config).plan(occ, START, GOAL)
    assert proposer.calls == [(0, 1), (1, 1)]
    assert_valid(result, occ, START, GOAL)
    assert result.source == PathSource.SEARCH
    # A proposer that makes one proposal is never asked for a second.
    line = StraightLine()
    LearnedPlanner(line, FAST).plan(occ, START, GOAL)
    assert line.calls == [1]


def test_the_final_check_rejects_what_an_earlier_stage_got_wrong(monkeypatch) -> None:
    """Faults injected after the proposal's check (a pulling that cuts through the wall, a
    search that returns the straight line): the last check must catch both."""
    from lstm_planner_core.grid_search import GridSearch, SearchResult, SearchStatus
    from lstm_planner_core.map_context import MapContext as Context
    occ = wall_map()
    planner = LearnedPlanner(ViaPoints(OVER), FAST)
    monkeypatch.setattr(Context, "pull", lambda self, path: path[[0, -1]])
    result = planner.plan(occ, START, GOAL)
    assert result.status == PlanStatus.NO_VALID_PATH and "final" in result.message
    monkeypatch.undo()

    def straight(self, start_cell, goal_cell, time_limit_s):
        return SearchResult(SearchStatus.FOUND, np.stack([start_cell, goal_cell]), 1)
    monkeypatch.setattr(GridSearch, "plan", straight)
    monkeypatch.setattr(GridSearch, "plan_many", lambda self, a, b, t: [
        straight(self, p, q, t) for p, q in zip(a, b)])
    planner = LearnedPlanner(StraightLine(), replace(FAST, network_mode="off"))
    for result in [planner.plan(occ, START, GOAL),
                   *planner.plan_batch(occ, np.array([START, START]), np.array([GOAL, GOAL]))]:
        assert result.status == PlanStatus.NO_VALID_PATH and "final" in result.message


def test_the_policy_probe_is_drawn_from_the_map_it_decides_for() -> None:
    """The planner's one seeded draw: the policy's probe queries, seeded by the map's content
    digest (per map, not per query: every query on a map shares its policy). The same content
    gives the same probe in a fresh planner; another map gets its own; each probe query is one
    that reaches the network (its straight line blocked, both ends in the largest region)."""
    from lstm_planner_core.network_policy import PROBES, probe_queries
    grid = np.array(wall_map().grid)
    grid[10:20, 70:80] = 100                      # a block the wall map lacks
    other = OccupancyMap(grid, RES, ORIGIN)
    probes = []
    for occ in (wall_map(), wall_map(), other):
        ctx = LearnedPlanner(StraightLine(), FAST).map_context(occ)
        starts, goals = probe_queries(ctx, PROBES)
        assert starts.shape == goals.shape == (PROBES, 2)
        labels = ctx.search.labels
        largest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
        for s, g in zip(starts, goals):
            assert ctx.segments_blocked(np.stack([s, g])).tolist() == [True]
            assert not ReferenceGrid.of_map(occ).path_free(np.stack([s, g]))
            for p in (s, g):
                col, row = np.floor(occ.world_to_cell(p)).astype(int)
                assert labels[row, col] == largest
        probes.append(np.concatenate([starts, goals]))
    assert np.array_equal(probes[0], probes[1])
    assert not np.array_equal(probes[0], probes[2])
