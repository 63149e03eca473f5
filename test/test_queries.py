"""The one start/goal sampler: regions and aliases, each protocol's draw order, errors."""

import hashlib

import numpy as np
import pytest

from lstm_planner_core.benchmark import BenchmarkConfig
from lstm_planner_core.collision import points_blocked
from lstm_planner_core.dataset import DatasetConfig
from lstm_planner_core.environments import GOAL_REGION, START_REGION, generate_environment
from lstm_planner_core.evaluate import anywhere_queries, random_queries
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.queries import QueryDraw, QueryRegion, QuerySamplingError, sample_queries


def _digest(*arrays: np.ndarray) -> str:
    d = hashlib.sha256()
    for a in arrays:
        d.update(np.ascontiguousarray(a).tobytes())
        d.update(str(a.shape).encode())
    return d.hexdigest()[:16]


def _inside(box, points):
    return ((points[:, 0] >= box.x_min) & (points[:, 0] <= box.x_max)
            & (points[:, 1] >= box.y_min) & (points[:, 1] <= box.y_max))


@pytest.fixture(scope="module")
def paper_map():
    occ = generate_environment(0).occupancy
    return occ, occ.blocked()


def test_region_names_and_aliases():
    assert QueryRegion.parse("cs_cg") is QueryRegion.PAPER
    assert QueryRegion.parse("free") is QueryRegion.ANYWHERE
    assert QueryRegion.parse("mixed") is QueryRegion.MIXED
    assert QueryRegion.parse(QueryRegion.ANYWHERE) is QueryRegion.ANYWHERE
    with pytest.raises(ValueError, match="cs_cg"):
        QueryRegion.parse("everywhere")


def test_configs_store_the_canonical_name():
    # An alias builds the same dataset (same config, so the same config hash and shards).
    assert DatasetConfig(pair_sampling="cs_cg") == DatasetConfig(pair_sampling="paper")
    assert DatasetConfig(pair_sampling="free").pair_sampling == "anywhere"
    assert BenchmarkConfig(pairs="cs_cg").pairs == "paper"
    assert BenchmarkConfig(pairs="free").pairs == "anywhere"
    with pytest.raises(ValueError, match="paper"):
        BenchmarkConfig(pairs="mixed")


@pytest.mark.parametrize("region, draw, min_distance_m, expected", [
    # The draws of the former dataset.sample_pairs, benchmark.sample_queries and
    # evaluate.random_queries on map seed 0, recorded before they became one sampler: the
    # same seed keeps giving the same queries and leaves the generator in the same state.
    ("paper", QueryDraw.PAIRS, 0.2, "d60bfbe1306541fd"),
    ("anywhere", QueryDraw.PAIRS, 0.2, "e98d4757d98274c6"),
    ("mixed", QueryDraw.PAIRS, 0.2, "0ca5f7d534b4b30b"),
    ("cs_cg", QueryDraw.ENDS, 0.0, "0de98e556535f9db"),
    ("free", QueryDraw.ENDS, 0.0, "63ae6504c430b242"),
])
def test_each_protocol_draws_as_recorded(paper_map, region, draw, min_distance_m, expected):
    occ, blocked = paper_map
    count = 37 if draw is QueryDraw.PAIRS else 29
    rng = np.random.default_rng([0, 0]) if draw is QueryDraw.PAIRS \
        else np.random.default_rng(0)
    pairs = sample_queries(occ, blocked, count, region, rng, draw=draw,
                           min_distance_m=min_distance_m)
    assert _digest(*pairs, rng.random(3)) == expected


def test_table3_queries_are_drawn_as_recorded():
    assert _digest(*random_queries(50, 0)) == "878e345c2302b7e0"
    starts, goals = random_queries(50, 0)
    rng = np.random.default_rng(0)
    assert np.array_equal(starts, START_REGION.sample(rng, 50))
    assert np.array_equal(goals, GOAL_REGION.sample(rng, 50))


def test_pairs_are_free_and_in_their_regions(paper_map):
    occ, blocked = paper_map
    starts, goals = sample_queries(occ, blocked, 60, "paper", np.random.default_rng(1))
    assert starts.shape == goals.shape == (60, 2) and starts.dtype == np.float64
    assert _inside(START_REGION, starts).all() and _inside(GOAL_REGION, goals).all()
    assert not points_blocked(blocked, occ.world_to_cell(starts)).any()
    assert not points_blocked(blocked, occ.world_to_cell(goals)).any()
    s, g = anywhere_queries(occ, 60, seed=1, min_distance_m=0.5)
    assert (np.linalg.norm(s - g, axis=1) >= 0.5).all()
    assert not points_blocked(blocked, occ.world_to_cell(s)).any()


def test_ends_draw_starts_first_then_goals(paper_map):
    occ, blocked = paper_map
    starts, goals = sample_queries(occ, blocked, 40, QueryRegion.PAPER,
                                   np.random.default_rng(2), draw=QueryDraw.ENDS)
    assert _inside(START_REGION, starts).all() and _inside(GOAL_REGION, goals).all()
    cells = np.floor(occ.world_to_cell(np.concatenate([starts, goals]))).astype(int)
    assert not blocked[cells[:, 1], cells[:, 0]].any()
    # The starts come first: the free ones among the first 4 * 40 draws from Cs.
    cand = START_REGION.sample(np.random.default_rng(2), 160)
    cells = np.floor(occ.world_to_cell(cand)).astype(int)
    assert np.array_equal(starts, cand[~blocked[cells[:, 1], cells[:, 0]]][:40])


def test_sampling_errors():
    far = OccupancyMap(np.zeros((20, 20), dtype=np.int8), 0.05, (5.0, 5.0))
    with pytest.raises(QuerySamplingError, match="Cs and Cg"):
        sample_queries(far, far.blocked(), 3, "paper", np.random.default_rng(0))
    wall = OccupancyMap(np.full((20, 20), 100, dtype=np.int8), 0.1, (-1.0, -1.0))
    for draw in (QueryDraw.PAIRS, QueryDraw.ENDS):
        with pytest.raises(QuerySamplingError):
            sample_queries(wall, wall.blocked(), 3, "anywhere", np.random.default_rng(0),
                           draw=draw)
    with pytest.raises(ValueError, match="map"):
        sample_queries(None, None, 3, "paper", np.random.default_rng(0), draw=QueryDraw.ENDS)
    with pytest.raises(ValueError, match="map"):
        sample_queries(None, None, 3, "anywhere", np.random.default_rng(0),
                       draw=QueryDraw.UNCHECKED)
