"""The planner's answers recorded bit for bit: the paper maps and 1000 queries on maps no model
saw (the map families and the varied generator, seeds from 1 000 000 on), with the shipped
general model under the default config, and the network's own paths (``network_mode: always``,
with and without repair) on both.

A change to any stage (the direct line, the network, its shortcut, the search, its pulling,
the checks) that changes one path's bytes, one status or one source fails here. A deliberate
change of the planner's answers updates the recorded digests, with the reason in the commit.
The maps' own digest is recorded apart, so a change of the generators is told from a change of
the planner. The default config skips the network on every one of these maps (decided from
the search's counted work alone), so those digests hold on any CPU; the network's own paths
are recorded as counts and sums (the recall kernel is compiled for the CPU). Every SUCCESS
path is also free by the exact rational reference (:mod:`reference_check`) and ends exactly at
its query. The queries are drawn here (uniform floats in free cells), not by the product's
samplers.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core import native
from lstm_planner_core.environments import environment_preset, generate_environment
from lstm_planner_core.map_families import family_names, generate
from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.planner import LearnedPlanner, PlannerConfig
from lstm_planner_core.planner_types import PlanResult

from plan_digest import plan_digest
from reference_check import ReferenceGrid

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "general"
PAPER_MAPS = sorted((ROOT / "models" / "paper" / "maps").glob("map_*.yaml"))
SEED = 1_000_000
# The bytes recorded are the C search's (the Python fallback may break exact ties otherwise).
pytestmark = pytest.mark.skipif(not native.available(), reason="no C compiler here")

# sha256 prefixes; see the module docstring for when they change.
RECORDED_UNSEEN_MAPS = "29cfd327a78e916d"
RECORDED_UNSEEN = "148483b1b16d99e4"
RECORDED_PAPER = "662d03ff2fb14025"
# The network's paths (counts and sums, see test_the_networks_paths_are_recorded).
RECORDED_NETWORK_ONLY = {"free": 114, "nodes": 5155, "length_m": 758.462}
RECORDED_NETWORK_SOURCE = 31


def unseen_maps() -> list[OccupancyMap]:
    """One map of each family (100 x 100 cells at 5 cm, as the network frame's paper maps),
    and two of the varied generator: 10 maps."""
    maps = [generate(family, SEED + k, 100, 0.05, origin_xy_m=(-2.5, -2.5))
            for k, family in enumerate(family_names())]
    maps += [generate_environment(SEED + 100 + k, environment_preset("varied")).occupancy
             for k in range(2)]
    return maps


def free_queries(occ: OccupancyMap, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` starts and goals (world metres ``[n, 2]``): uniform points of the map's extent
    that fall in free cells (arbitrary floats, as goals clicked in a viewer are)."""
    rng = np.random.default_rng(seed)
    origin = np.asarray(occ.origin_xy_m)
    size = np.array([occ.width_cells, occ.height_cells]) * occ.resolution_m
    points = rng.uniform(origin, origin + size, (16 * n, 2))
    cells = np.floor((points - origin) / occ.resolution_m).astype(int)
    cells = np.minimum(cells, [occ.width_cells - 1, occ.height_cells - 1])
    free = points[~occ.blocked()[cells[:, 1], cells[:, 0]]]
    if free.shape[0] < 2 * n:
        raise ValueError(f"too few free points drawn ({free.shape[0]} of {2 * n})")
    return free[:n], free[n:2 * n]




def map_digest(maps: list[OccupancyMap]) -> str:
    h = hashlib.sha256()
    for occ in maps:
        h.update(np.ascontiguousarray(occ.grid).tobytes())
        h.update(np.array([occ.resolution_m, *occ.origin_xy_m]).tobytes())
    return h.hexdigest()[:16]


@pytest.fixture(scope="module")
def unseen() -> list[OccupancyMap]:
    return unseen_maps()


def _plan(planner: LearnedPlanner, maps: list[OccupancyMap], n: int, seed0: int,
          allow_repair: bool | None = None) -> list[PlanResult]:
    results = []
    for k, occ in enumerate(maps):
        starts, goals = free_queries(occ, n, seed0 + k)
        batch = planner.plan_batch(occ, starts, goals, allow_repair=allow_repair)
        ref = ReferenceGrid.of_map(occ)
        for r, start, goal in zip(batch, starts, goals):
            if r.ok:
                assert ref.path_free(r.path_m), r.path_m.tolist()
                assert np.array_equal(r.path_m[0], start) and np.array_equal(r.path_m[-1], goal)
        results += batch
    return results


def test_the_unseen_maps_are_the_recorded_ones(unseen) -> None:
    assert map_digest(unseen) == RECORDED_UNSEEN_MAPS


def test_1000_unseen_queries_are_answered_as_recorded(unseen) -> None:
    planner = LearnedPlanner.from_model_dir(MODEL, PlannerConfig())
    results = _plan(planner, unseen, 100, SEED)
    assert len(results) == 1000 and sum(r.ok for r in results) >= 950
    # One by one: the same bytes as batched.
    for k in (0, 5):
        starts, goals = free_queries(unseen[k], 100, SEED + k)
        singles = [planner.plan(unseen[k], s, g) for s, g in zip(starts[:20], goals[:20])]
        assert plan_digest(singles) == plan_digest(results[100 * k:100 * k + 20])
    assert plan_digest(results) == RECORDED_UNSEEN


def test_the_paper_maps_are_answered_as_recorded() -> None:
    planner = LearnedPlanner.from_model_dir(MODEL, PlannerConfig())
    results = _plan(planner, [load_map(p) for p in PAPER_MAPS], 50, SEED + 1000)
    assert sum(r.ok for r in results) >= 450
    assert plan_digest(results) == RECORDED_PAPER


def test_the_networks_paths_are_recorded(unseen) -> None:
    """The network asked first everywhere (two attempts): its raw proposals (repair off) and
    the planner's use of them (pulled, certified or compared with the search). The recall
    kernel is compiled for the CPU (float32, vector width and multiply-add contraction vary),
    so these are recorded as counts and sums with a tolerance, not as bytes; a network that
    recalls anything else (a straight line, the wrong map, the wrong goal) is far outside it.
    Run to run on one machine the paths are identical (test_shipped_models.py)."""
    maps = [load_map(p) for p in PAPER_MAPS[:5]] + unseen[:5]
    config = PlannerConfig(network_mode="always", network_attempts=2)
    planner = LearnedPlanner.from_model_dir(MODEL, config)
    raw = _plan(planner, maps, 20, SEED + 2000, allow_repair=False)
    free = [r for r in raw if r.ok]
    nodes = sum(r.path_m.shape[0] for r in raw)
    length = sum(float(np.linalg.norm(np.diff(r.path_m, axis=0), axis=1).sum()) for r in raw)
    got = {"free": len(free), "nodes": nodes, "length_m": round(length, 3)}
    want = RECORDED_NETWORK_ONLY
    assert abs(got["free"] - want["free"]) <= 4, got
    assert abs(got["nodes"] - want["nodes"]) <= 0.03 * want["nodes"], got
    assert abs(got["length_m"] - want["length_m"]) <= 0.02 * want["length_m"], got
    results = _plan(planner, maps, 20, SEED + 2000)
    assert all(r.ok for r in results)
    network = [r for r in results if r.source.value == "network"]
    assert abs(len(network) - RECORDED_NETWORK_SOURCE) <= 4, len(network)
