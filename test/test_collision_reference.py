"""Segments that graze blocked cells, through every check tier, against the exact reference.

Hand-made grids where a segment touches a blocked cell's closed square only at a corner, runs
along its edge, or passes diagonally between two blocked cells that meet at a corner; each case
under all 8 symmetries of the square and in both directions (a walk that steps x before y at a
corner sees a different cell in each). Every tier must call them blocked and the near misses
(the same segment moved 1/64 cell away) free: the numpy exact check, the Python and C cell
walks, the search's C walk, the planner's batched tiers, the network shortcut, the search's
string pulling, the planner itself and its final check. The reference
(:mod:`reference_check`, exact rationals, written apart) decides first, so a case whose
expectation is wrong fails there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from lstm_planner_core import native
from lstm_planner_core.cell_walk import CellWalkChecker
from lstm_planner_core.collision import points_blocked, segments_blocked
from lstm_planner_core.grid_search import GridSearch, SearchResult, SearchStatus
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.planner import LearnedPlanner, PlannerConfig
from lstm_planner_core.planner_types import PathSource, PlanStatus

from reference_check import ReferenceGrid

needs_native = pytest.mark.skipif(not native.available(), reason="no C compiler")
NEAR = 1.0 / 64.0          # a near miss: this far (cells) from the blocked square


@dataclass(frozen=True)
class Case:
    """A grid (bool ``[n, n]``), a grazing segment p0 -> p1 and a free detour p0 -> via -> p1
    (cell coordinates)."""

    name: str
    blocked: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    via: np.ndarray | None
    miss: np.ndarray          # shift of the segment that makes it a near miss


def _mask(n: int, cells: list[tuple[int, int]]) -> np.ndarray:
    mask = np.zeros((n, n), dtype=bool)
    for col, row in cells:
        mask[row, col] = True
    return mask


BASE = [
    # Through corner (2, 2), touching only the blocked cell (2, 2) there.
    Case("corner", _mask(4, [(2, 2)]), np.array([1.5, 2.5]), np.array([2.5, 1.5]),
         np.array([1.5, 1.5]), np.array([-NEAR, -NEAR])),
    # Along the grid line y = 1, above the blocked cell (1, 0).
    Case("edge", _mask(4, [(1, 0)]), np.array([0.5, 1.0]), np.array([3.5, 1.0]),
         np.array([2.0, 1.5]), np.array([0.0, NEAR])),
    # Diagonally between (1, 1) and (2, 2), which meet at corner (2, 2).
    Case("between", _mask(4, [(1, 1), (2, 2)]), np.array([1.5, 2.5]), np.array([2.5, 1.5]),
         None, None),
    # Slope 1/2 through corner (2, 2), touching the blocked cell (1, 2) there.
    Case("slope", _mask(8, [(1, 2)]), np.array([0.5, 1.25]), np.array([4.5, 3.25]),
         np.array([2.5, 1.5]), np.array([NEAR, -NEAR])),
]


def _transform(case: Case, k: int, reverse: bool) -> Case:
    """Symmetry ``k`` (0-7: flip u, flip v, swap) of a case; ``reverse`` swaps its ends."""
    n = case.blocked.shape[0]

    def point(p: np.ndarray | None) -> np.ndarray | None:
        if p is None:
            return None
        u, v = float(p[0]), float(p[1])
        u = n - u if k & 1 else u
        v = n - v if k & 2 else v
        return np.array([v, u] if k & 4 else [u, v])

    def shift(d: np.ndarray | None) -> np.ndarray | None:
        if d is None:
            return None
        u, v = -d[0] if k & 1 else d[0], -d[1] if k & 2 else d[1]
        return np.array([v, u] if k & 4 else [u, v])

    rows, cols = np.nonzero(case.blocked)
    cells = [np.floor(point(np.array([c + 0.5, r + 0.5]))).astype(int) for r, c in
             zip(rows, cols)]
    mask = _mask(n, [(int(c), int(r)) for c, r in cells])
    p0, p1 = point(case.p0), point(case.p1)
    if reverse:
        p0, p1 = p1, p0
    return Case(f"{case.name}-s{k}{'-rev' if reverse else ''}", mask, p0, p1, point(case.via),
                shift(case.miss))


CASES = [_transform(c, k, rev) for c in BASE for k in range(8) for rev in (False, True)]
IDS = [c.name for c in CASES]
# The same cells in world frames: one whose transform is exact in binary (corners stay
# corners), one where it rounds (a corner lands within ~1e-15 cells of its grid lines, which the
# product's tolerance must still count as touching).
FRAMES = [(1.0, (0.0, 0.0)), (0.25, (-2.0, 1.5)), (0.05, (-1.3, 0.7))]
FRAME_IDS = ["cells", "world", "rounded"]


def _occupancy(case: Case, frame: tuple[float, tuple[float, float]]) -> OccupancyMap:
    res, origin = frame
    return OccupancyMap(np.where(case.blocked, 100, 0).astype(np.int8), res, origin)


def _world(cells: np.ndarray, frame: tuple[float, tuple[float, float]]) -> np.ndarray:
    res, origin = frame
    return np.asarray(cells, dtype=np.float64) * res + np.asarray(origin)


def _seg(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.array([p0], dtype=np.float64), np.array([p1], dtype=np.float64)


# ------------------------------------------------------------ the reference and the exact rule


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_the_reference_and_the_exact_check_agree_on_grazing_cases(case: Case) -> None:
    ref = ReferenceGrid(case.blocked)
    assert ref.segment_blocked(case.p0, case.p1)                 # grazes: collides
    assert segments_blocked(case.blocked, *_seg(case.p0, case.p1)).tolist() == [True]
    if case.miss is not None:
        a, b = case.p0 + case.miss, case.p1 + case.miss
        assert not ref.segment_blocked(a, b)                     # 1/64 cell away: free
        assert segments_blocked(case.blocked, *_seg(a, b)).tolist() == [False]
    if case.via is not None:                                     # the detour is free
        assert ref.path_free(np.array([case.p0, case.via, case.p1]))
    for res, origin in FRAMES[1:2]:                              # the world frame, exactly
        world = ReferenceGrid(case.blocked, res, origin)
        assert world.segment_blocked(_world(case.p0, (res, origin)),
                                     _world(case.p1, (res, origin)))


def test_the_reference_on_points_and_the_grid_border() -> None:
    ref = ReferenceGrid(_mask(3, [(1, 1)]))
    assert [ref.point_blocked(p) for p in [(1.0, 1.0), (2.0, 1.5), (0.5, 0.5), (2.5, 2.5),
                                           (0.0, 1.5), (3.0, 1.5), (1.5, -0.1)]] == [
        True, True, False, False, True, True, True]      # corner, edge, free, free, borders
    assert ref.segment_blocked((0.5, 0.5), (0.5, 2.5)) is False
    assert ref.segment_blocked((0.5, 0.5), (np.nan, 2.5)) is True
    assert ref.segment_blocked((0.5, 0.5), (2.99, 0.5)) is False
    assert ref.segment_blocked((0.5, 0.5), (3.0, 0.5)) is True  # ends on the outer edge


@pytest.mark.parametrize("frame", [(1.0, (0.0, 0.0)), (0.05, (-1.3, 0.7))],
                         ids=["cells", "world"])
def test_the_reference_equals_the_exact_check_on_random_segments(frame) -> None:
    """General position: the same verdicts. On grid lines and corners (half-cell coordinates)
    the same where the world transform is exact; elsewhere the product's 1e-9 tolerance may
    only add collisions, never remove one."""
    res, origin = frame
    rng = np.random.default_rng(5)
    mask = rng.random((30, 40)) < 0.1
    ref = ReferenceGrid(mask, res, origin)
    cells0 = rng.uniform(-0.5, [40.5, 30.5], size=(1500, 2))
    cells1 = cells0 + rng.normal(scale=5.0, size=(1500, 2))
    snapped = np.arange(1500) % 2 == 1
    cells0[snapped] = np.round(cells0[snapped] * 2) / 2
    cells1[snapped] = np.round(cells1[snapped] * 2) / 2
    cells1[snapped & (np.arange(1500) % 10 == 1), 1] = cells0[snapped & (np.arange(1500) % 10
                                                                         == 1), 1]
    a, b = _world(cells0, frame), _world(cells1, frame)
    want = ref.segments_blocked(a.tolist(), b.tolist())
    got = segments_blocked(mask, (a - origin) / res, (b - origin) / res)
    assert 0.3 < want.mean() < 0.9
    assert np.array_equal(got[~snapped], want[~snapped])
    if res == 1.0:
        assert np.array_equal(got, want)
    else:
        assert not (want & ~got).any()


# ------------------------------------------------------------------------ every check tier


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_every_segment_tier_rejects_a_grazing_segment(case: Case) -> None:
    a, b = _seg(case.p0, case.p1)
    walk = CellWalkChecker(case.blocked, 1.0, (0.0, 0.0))
    python_search = GridSearch(case.blocked, use_native=False)
    verdicts = {
        "numpy exact": bool(segments_blocked(case.blocked, a, b)[0]),
        "python cell walk": walk.segment_blocked(*case.p0, *case.p1),
        "python search walk": python_search.segment_blocked(*case.p0, *case.p1),
        "python search batch": bool(python_search.segments_blocked(a, b)[0]),
    }
    if native.available():
        search = GridSearch(case.blocked)
        assert walk._native is not None and search.native
        verdicts.update({
            "C cell walk": bool(walk.segments_blocked_batch(a, b)[0]),
            "C search walk": search.segment_blocked(*case.p0, *case.p1),
            "C search batch": bool(search.segments_blocked(a, b)[0]),
        })
    assert all(verdicts.values()), verdicts
    if case.miss is not None:                    # and no tier blocks the near miss
        m0, m1 = case.p0 + case.miss, case.p1 + case.miss
        assert not segments_blocked(case.blocked, *_seg(m0, m1))[0]
        assert not walk.segment_blocked(*m0, *m1)
        assert not walk.segments_blocked_batch(*_seg(m0, m1))[0]
        assert not python_search.segment_blocked(*m0, *m1)
        if native.available():
            assert not GridSearch(case.blocked).segment_blocked(*m0, *m1)


@pytest.mark.parametrize("frame", FRAMES, ids=FRAME_IDS)
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_the_planners_batched_tiers_reject_a_grazing_segment(case: Case, frame) -> None:
    occ = _occupancy(case, frame)
    ctx = LearnedPlanner(_Propose([]), PlannerConfig(network_mode="off")).map_context(occ)
    line = _world(np.array([case.p0, case.p1]), frame)
    assert ctx.segments_blocked_many([line])[0].tolist() == [True]
    assert ctx.segments_blocked_many([line], exact=False)[0].tolist() == [True]
    assert ctx.segments_blocked(line).tolist() == [True]
    assert ctx.path_blocked(line)
    assert not ctx.points_blocked(line).any()            # the ends themselves are free
    assert not points_blocked(case.blocked, np.array([case.p0, case.p1])).any()
    if case.miss is not None:
        miss = _world(np.array([case.p0 + case.miss, case.p1 + case.miss]), frame)
        assert ctx.segments_blocked_many([miss])[0].tolist() == [False]
        assert not ctx.path_blocked(miss)


@pytest.mark.parametrize("case", [c for c in CASES if c.via is not None],
                         ids=[c.name for c in CASES if c.via is not None])
def test_the_shortcut_keeps_the_detour_round_a_grazed_corner(case: Case) -> None:
    """String pulling of the free detour p0 -> via -> p1 must not cut it to the grazing line:
    the planner's shortcut of network paths (native and Python) keeps the via point."""
    detour = np.array([case.p0, case.via, case.p1])
    for use_native in ([True, False] if native.available() else [False]):
        search = GridSearch(case.blocked, use_native=use_native)
        assert search.pull(detour).tolist() == [0, 1, 2], use_native
    for frame in FRAMES:
        occ = _occupancy(case, frame)
        ctx = LearnedPlanner(_Propose([]), PlannerConfig()).map_context(occ)
        pulled = ctx.pull(_world(detour, frame))
        assert np.array_equal(pulled, _world(detour, frame))
        assert ReferenceGrid.of_map(occ).path_free(pulled)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_the_searchs_own_pulling_goes_round_a_grazed_corner(case: Case) -> None:
    for use_native in ([True, False] if native.available() else [False]):
        found = GridSearch(case.blocked, use_native=use_native).plan(case.p0, case.p1, 1.0)
        assert found.status == SearchStatus.FOUND
        path = found.path_cell
        assert path.shape[0] >= 3, (use_native, path.tolist())     # not the grazing line
        assert np.array_equal(path[0], case.p0) and np.array_equal(path[-1], case.p1)
        assert ReferenceGrid(case.blocked).path_free(path), (use_native, path.tolist())


def test_the_searchs_pulled_paths_in_the_drawn_orientation() -> None:
    """Exact answers: round the free cell at the corner, and off the edge by the last cell."""
    corner, edge = BASE[0], BASE[1]
    for use_native in ([True, False] if native.available() else [False]):
        found = GridSearch(corner.blocked, use_native=use_native).plan(corner.p0, corner.p1, 1.0)
        assert found.path_cell.tolist() == [[1.5, 2.5], [1.5, 1.5], [2.5, 1.5]]
        found = GridSearch(edge.blocked, use_native=use_native).plan(edge.p0, edge.p1, 1.0)
        assert found.path_cell.tolist() == [[0.5, 1.0], [3.5, 1.5], [3.5, 1.0]]


# --------------------------------------------------------------------- the planner, end to end


class _Propose:
    """A network proposing fixed world paths (one per query, cycled)."""

    attempts = 1

    def __init__(self, paths: list[np.ndarray]) -> None:
        self.paths = paths

    def propose(self, context, starts_m, goals_m, attempt=0):
        return [self.paths[i % len(self.paths)] for i in range(len(starts_m))]


@pytest.mark.parametrize("frame", FRAMES, ids=FRAME_IDS)
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_the_planner_never_answers_a_grazing_line(case: Case, frame) -> None:
    _planner_never_answers_a_grazing_line(case, frame)


@pytest.mark.parametrize("case", CASES[::3], ids=IDS[::3])
def test_the_planner_never_answers_a_grazing_line_without_the_c_kernels(case: Case,
                                                                        monkeypatch) -> None:
    """The fallback where no C compiler is found: the Python search and walk, the numpy
    check alone."""
    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "_LIB_ERROR", "simulated: no compiler")
    assert not GridSearch(case.blocked).native
    for frame in FRAMES:
        _planner_never_answers_a_grazing_line(case, frame)


def _planner_never_answers_a_grazing_line(case: Case, frame) -> None:
    occ = _occupancy(case, frame)
    ref = ReferenceGrid.of_map(occ)
    start, goal = _world(case.p0, frame), _world(case.p1, frame)
    line = np.stack([start, 0.5 * (start + goal), goal])
    configs = {"off": PlannerConfig(network_mode="off"),
               "always": PlannerConfig(network_mode="always")}
    for name, config in configs.items():
        planner = LearnedPlanner(_Propose([line]), config)
        for result in (planner.plan(occ, start, goal),
                       planner.plan_batch(occ, start[None], goal[None])[0]):
            assert result.status == PlanStatus.SUCCESS, (name, result.message)
            assert result.source == PathSource.SEARCH, name   # neither direct nor network
            assert result.path_m.shape[0] >= 3
            assert ref.path_free(result.path_m), (name, result.path_m.tolist())
        # Network only: the grazing proposal is checked exactly and refused.
        raw = planner.plan(occ, start, goal, allow_repair=False)
        assert raw.status == PlanStatus.NO_VALID_PATH, name
    if case.via is not None:           # a free detour proposed: kept round the corner
        detour = _world(np.array([case.p0, case.via, case.p1]), frame)
        planner = LearnedPlanner(_Propose([detour]), configs["always"])
        for result in (planner.plan(occ, start, goal, allow_repair=False),
                       planner.plan(occ, start, goal)):
            assert result.ok and result.path_m.shape[0] >= 3
            assert ref.path_free(result.path_m), result.path_m.tolist()


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_the_final_check_rejects_a_grazing_path(case: Case, monkeypatch) -> None:
    """A search (fault injected) that answers the grazing straight line: the final check is
    the last tier left, and must turn it into NO_VALID_PATH, one query or a batch."""

    def straight(self, start_cell, goal_cell, time_limit_s):
        return SearchResult(SearchStatus.FOUND, np.stack([start_cell, goal_cell]), 1)

    monkeypatch.setattr(GridSearch, "plan", straight)
    monkeypatch.setattr(GridSearch, "plan_many", lambda self, a, b, t: [
        straight(self, p, q, t) for p, q in zip(a, b)])
    for frame in FRAMES[1:]:
        occ = _occupancy(case, frame)
        start, goal = _world(case.p0, frame), _world(case.p1, frame)
        planner = LearnedPlanner(_Propose([]), PlannerConfig(network_mode="off"))
        for result in (planner.plan(occ, start, goal),
                       *planner.plan_batch(occ, np.stack([start, start]),
                                           np.stack([goal, goal]))):
            assert result.status == PlanStatus.NO_VALID_PATH, result.path_m.tolist()
            assert "final" in result.message


@pytest.mark.parametrize("case", [c for c in CASES if c.miss is not None],
                         ids=[c.name for c in CASES if c.miss is not None])
def test_a_line_between_the_two_tolerances_gets_one_answer_single_or_batched(case) -> None:
    """1.2e-7 cells off the blocked square: free by the exact rule (tolerance 1e-9), blocked
    by the conservative walks (1e-6), which decide the direct line; one query and a batch must
    agree (both refuse the direct line and search)."""
    d = case.miss / np.abs(case.miss).max() * 2.0 ** -23
    p0, p1 = case.p0 + d, case.p1 + d
    assert not ReferenceGrid(case.blocked).segment_blocked(p0, p1)
    assert not segments_blocked(case.blocked, *_seg(p0, p1))[0]
    assert CellWalkChecker(case.blocked, 1.0, (0.0, 0.0)).segment_blocked(*p0, *p1)
    occ = _occupancy(case, FRAMES[0])
    planner = LearnedPlanner(_Propose([]), PlannerConfig(network_mode="off"))
    single = planner.plan(occ, p0, p1)
    batch = planner.plan_batch(occ, p0[None], p1[None])[0]
    assert single.source == batch.source == PathSource.SEARCH
    assert np.array_equal(single.path_m, batch.path_m)
    assert ReferenceGrid.of_map(occ).path_free(single.path_m)


def test_no_tier_frees_what_the_reference_blocks_near_corners() -> None:
    """Random segments through random grid corners, moved off them by 0 to 1e-5 cells to
    either side: wherever the reference (exact rationals) finds a touch, every tier must
    block; the exact check must also free what the reference frees, except within its 1e-9
    tolerance; the planner's tiered check is the exact check's verdict."""
    rng = np.random.default_rng(8)
    mask = rng.random((20, 20)) < 0.2
    n = 3000
    corner = rng.integers(1, 20, (n, 2)).astype(np.float64)
    angle = rng.uniform(0.0, 2 * np.pi, n)
    along = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    normal = np.stack([-along[:, 1], along[:, 0]], axis=1)
    offset = rng.choice([0.0, 1e-12, 1e-10, 1e-8, 1e-7, 1e-5], n) * rng.choice([-1, 1], n)
    half = rng.uniform(0.3, 6.0, n)[:, None]
    mid = corner + offset[:, None] * normal
    a, b = mid - half * along, mid + half * along
    ref = ReferenceGrid(mask).segments_blocked(a.tolist(), b.tolist())
    exact = segments_blocked(mask, a, b)
    walk = CellWalkChecker(mask, 1.0, (0.0, 0.0))
    tiers = {"numpy exact": exact,
             "python cell walk": np.array([walk.segment_blocked(*p, *q)
                                           for p, q in zip(a.tolist(), b.tolist())]),
             "python search walk": GridSearch(mask, use_native=False).segments_blocked(a, b)}
    if native.available():
        tiers["C cell walk"] = walk.segments_blocked_batch(a, b)
        tiers["C search walk"] = GridSearch(mask).segments_blocked(a, b)
    assert 0.3 < ref.mean() < 0.95
    for name, got in tiers.items():
        assert not (ref & ~got).any(), (name, np.flatnonzero(ref & ~got)[:5])
    far = np.abs(offset) >= 1e-8
    assert np.array_equal(exact[far], ref[far])
    occ = OccupancyMap(np.where(mask, 100, 0).astype(np.int8), 1.0, (0.0, 0.0))
    ctx = LearnedPlanner(_Propose([]), PlannerConfig()).map_context(occ)
    tiered = np.concatenate(ctx.segments_blocked_many([np.stack([p, q]) for p, q in zip(a, b)]))
    assert np.array_equal(tiered, exact)
