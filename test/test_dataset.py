"""Dataset builder: filters, shard format, determinism, resume after kill -9, cancel, loader."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.dataset import (
    MANIFEST_NAME,
    DatasetConfig,
    DatasetError,
    build_dataset,
    load_dataset,
    manifest_hash,
    mode_filter,
    resample_keep_vertices,
    resample_path,
    shard_name,
)
from lstm_planner_core.environments import GOAL_REGION, START_REGION
from lstm_planner_core.expert import ExpertConfig, Teacher
from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.queries import QueryRegion, sample_queries

ROOT = Path(__file__).resolve().parents[1]
SMALL = DatasetConfig(pairs_per_map=24, workers=1, seed=3)


def _arrays(samples):
    return [(s.occupancy.grid, s.starts, s.goals, s.paths) for s in samples]


def _same(a, b):
    return len(a) == len(b) and all(
        all(np.array_equal(x, y) for x, y in zip(p, q)) for p, q in zip(_arrays(a), _arrays(b)))


# ---------------------------------------------------------------------- pure helpers

def test_mode_filter_keeps_the_most_common_node_count():
    counts = np.array([5, 33, 7, 33, 25, 33, 7, 41])
    assert mode_filter(counts).tolist() == [c == 33 for c in counts]
    assert mode_filter(counts).sum() / len(counts) == 3 / 8  # the kept fraction


def test_mode_filter_ties_go_to_the_smaller_count_and_empty_is_empty():
    assert mode_filter(np.array([17, 9, 17, 9, 25])).tolist() == [False, True, False, True,
                                                                  False]
    assert mode_filter(np.array([], dtype=int)).shape == (0,)


def test_resample_path_is_even_by_arc_length_with_exact_endpoints():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])  # length 3
    out = resample_path(path, 4)
    assert np.allclose(out, [[0, 0], [1, 0], [1, 1], [1, 2]])
    assert np.array_equal(out[0], path[0]) and np.array_equal(out[-1], path[-1])
    assert resample_path(np.array([[0.3, 0.4], [0.3, 0.4]]), 3).tolist() == [[0.3, 0.4]] * 3
    with pytest.raises(ValueError):
        resample_path(path, 1)


def test_resample_keep_vertices_keeps_corners_and_splits_the_longest_segments():
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]])     # segments of length 3 and 1
    out = resample_keep_vertices(path, 6)
    # 3 extra points all go to the long segment (3/1 > 1, 3/2 > 1, 3/3 = 1 ties to earlier).
    assert np.allclose(out, [[0, 0], [0.75, 0], [1.5, 0], [2.25, 0], [3, 0], [3, 1]])
    assert np.array_equal(out[[0, 4, 5]], path)        # the vertices themselves, exactly
    assert np.array_equal(resample_keep_vertices(path, 3), path)
    # More vertices than nodes: arc length, as resample_path.
    assert np.array_equal(resample_keep_vertices(path, 2), resample_path(path, 2))
    assert resample_keep_vertices(np.array([[0.3, 0.4]]), 3).tolist() == [[0.3, 0.4]] * 3
    with pytest.raises(ValueError):
        resample_keep_vertices(path, 1)


def test_vertex_filter_keeps_the_paths_through_a_narrow_gap_that_arc_length_loses(tmp_path):
    # Paper map 1: every Cs -> Cg route bends through a one-cell gap between two blocks.
    occ = load_map(ROOT / "models" / "paper" / "maps" / "map_00.yaml")
    kept = {}
    for node_filter in ("resample", "vertices"):
        cfg = DatasetConfig(pairs_per_map=20, node_filter=node_filter, resample_nodes=12,
                            workers=1, expert=ExpertConfig(teacher=Teacher.SHORTEST_CLEARANCE,
                                                           clearance_m=0.06))
        summary = build_dataset(tmp_path / node_filter, cfg, maps=[occ],
                                show_progress_bar=False)
        (sample,) = load_dataset(tmp_path / node_filter)
        assert all(path_is_free_m(occ, p.astype(np.float64)) for p in sample.paths)
        kept[node_filter] = summary.paths_kept
    assert kept["vertices"] == 20       # the expert's own polylines: all free
    assert kept["resample"] <= 10       # corners cut: most collide and are dropped


@pytest.mark.parametrize("kwargs", [dict(pairs_per_map=0), dict(pair_sampling="x"),
                                    dict(node_filter="median"), dict(resample_nodes=1),
                                    dict(workers=-1), dict(expert="rrt")])
def test_config_validation(kwargs):
    with pytest.raises(ValueError):
        DatasetConfig(**kwargs)


# ---------------------------------------------------------------------- building

@pytest.fixture(scope="module")
def small_build(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "small"
    summary = build_dataset(out, SMALL, num_random_maps=2, show_progress_bar=False)
    return out, summary


def test_shards_hold_the_documented_format(small_build):
    out, summary = small_build
    assert summary.ok and not summary.cancelled and summary.maps == 2
    assert summary.paths_attempted == 48
    assert summary.kept_fraction == pytest.approx(summary.paths_kept / 48)
    for index in range(2):
        with np.load(out / shard_name(index)) as data:
            assert data["grid"].dtype == np.int8 and data["grid"].shape == (100, 100)
            assert data["resolution_m"].dtype == np.float64
            assert data["origin_xy_m"].dtype == np.float64 and data["origin_xy_m"].shape == (2,)
            assert data["obstacles"].dtype == np.float64 and data["obstacles"].shape[1] == 4
            assert len(data["obstacles"]) >= 1
            paths = data["paths"]
            assert paths.dtype == np.float32 and paths.ndim == 3 and paths.shape[2] == 2
            assert data["starts"].dtype == np.float32 and data["goals"].dtype == np.float32
            assert np.array_equal(data["starts"], paths[:, 0])
            assert np.array_equal(data["goals"], paths[:, -1])
            assert int(data["attempted"]) == 24 and int(data["map_seed"]) == 3 + index
            # the mode filter: kept paths are exactly those with the modal node count
            counts = data["node_counts"]
            assert len(paths) == mode_filter(counts).sum()
            assert paths.shape[1] == counts[mode_filter(counts)][0]
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert manifest["format_version"] == 1 and manifest["complete"]
    assert manifest["teacher"] == "rrt_paper" and manifest["map_seeds"] == [3, 4]
    assert manifest["counts"]["paths_kept"] == summary.paths_kept
    assert [e["file"] for e in manifest["shards"]] == [shard_name(0), shard_name(1)]


def test_loaded_paths_are_collision_free_and_on_the_map(small_build):
    out, _ = small_build
    samples = load_dataset(out, require_complete=True)
    assert len(samples) == 2
    for s in samples:
        assert s.occupancy.resolution_m == 0.02 and s.occupancy.origin_xy_m == (-1.0, -1.0)
        assert len(s.paths) > 0
        for path in s.paths:
            assert path_is_free_m(s.occupancy, path.astype(np.float64))
        assert (s.starts[:, 0] <= -0.5).all() and (s.starts[:, 1] >= 0.5).all()  # Cs
        assert (s.goals[:, 0] >= 0.5).all() and (s.goals[:, 1] <= -0.5).all()  # Cg
    assert len(manifest_hash(out)) == 64


def test_rebuild_is_a_noop_and_a_fresh_build_is_identical(small_build, tmp_path):
    out, summary = small_build
    before = manifest_hash(out)
    again = build_dataset(out, SMALL, num_random_maps=2, show_progress_bar=False)
    assert again.ok and again.paths_kept == summary.paths_kept
    assert manifest_hash(out) == before
    fresh = tmp_path / "fresh"
    build_dataset(fresh, SMALL, num_random_maps=2, show_progress_bar=False)
    assert _same(load_dataset(out), load_dataset(fresh))


def test_a_different_config_in_the_same_directory_is_refused(small_build):
    out, _ = small_build
    other = DatasetConfig(pairs_per_map=25, workers=1, seed=3)
    with pytest.raises(DatasetError, match="different dataset"):
        build_dataset(out, other, num_random_maps=2, show_progress_bar=False)


def test_two_workers_from_a_background_thread_give_the_same_data(small_build, tmp_path):
    """The pool path (spawn), as a ROS node would call it: from a non-main thread."""
    out, _ = small_build
    result = {}
    cfg = DatasetConfig(pairs_per_map=24, workers=2, seed=3)
    thread = threading.Thread(target=lambda: result.update(summary=build_dataset(
        tmp_path / "pool", cfg, num_random_maps=2, show_progress_bar=False)))
    thread.start()
    thread.join(timeout=120)
    assert result["summary"].ok
    assert _same(load_dataset(out), load_dataset(tmp_path / "pool"))


def test_given_maps_anywhere_sampling_and_resampling(tmp_path):
    grid = np.zeros((40, 60), dtype=np.int8)
    grid[10:30, 25:30] = 100
    occ = OccupancyMap(grid, 0.05, (2.0, 1.0))
    cfg = DatasetConfig(pairs_per_map=10, pair_sampling="anywhere", node_filter="resample",
                        resample_nodes=12, workers=1,
                        expert=ExpertConfig(teacher=Teacher.SHORTEST_CLEARANCE,
                                            clearance_m=0.1))
    summary = build_dataset(tmp_path / "given", cfg, maps=[occ], show_progress_bar=False)
    assert summary.ok and summary.paths_kept >= 8
    (sample,) = load_dataset(tmp_path / "given")
    assert sample.obstacles.shape == (0, 4) and sample.map_seed == -1
    assert sample.paths.shape[1:] == (12, 2)
    assert np.array_equal(sample.occupancy.grid, grid)
    for path in sample.paths:
        assert path_is_free_m(sample.occupancy, path.astype(np.float64))


def test_paper_sampling_needs_a_map_covering_cs_and_cg(tmp_path):
    occ = OccupancyMap(np.zeros((20, 20), dtype=np.int8), 0.05, (5.0, 5.0))
    with pytest.raises(DatasetError, match="Cs and Cg"):
        build_dataset(tmp_path / "x", SMALL, maps=[occ], show_progress_bar=False)


def test_mixed_sampling_draws_half_cs_to_cg_and_half_anywhere():
    occ = OccupancyMap(np.zeros((100, 100), dtype=np.int8), 0.02, (-1.0, -1.0))
    blocked = occ.blocked()
    starts, goals = sample_queries(occ, blocked, 41, QueryRegion.MIXED, np.random.default_rng(0),
                                   min_distance_m=0.2)
    assert starts.shape == goals.shape == (41, 2)
    def inside(box, points):
        return ((points[:, 0] >= box.x_min) & (points[:, 0] <= box.x_max)
                & (points[:, 1] >= box.y_min) & (points[:, 1] <= box.y_max))

    in_cs, in_cg = inside(START_REGION, starts), inside(GOAL_REGION, goals)
    assert all(in_cs[:20]) and all(in_cg[:20])                  # the first half: Cs -> Cg
    assert not all(in_cs[20:]) and not all(in_cg[20:])         # the rest: anywhere
    assert (np.linalg.norm(starts[20:] - goals[20:], axis=1) >= 0.2).all()


# ---------------------------------------------------------------------- interruption

def test_cancel_stops_cleanly_and_the_next_run_resumes(tmp_path):
    out = tmp_path / "cancel"
    seen = []
    summary = build_dataset(out, SMALL, num_random_maps=3, show_progress_bar=False,
                            progress=seen.append, should_cancel=lambda: bool(seen)
                            and seen[-1].maps_done >= 1)
    assert summary.cancelled and not summary.ok and summary.maps == 1
    assert not json.loads((out / MANIFEST_NAME).read_text())["complete"]
    first = (out / shard_name(0)).stat()
    resumed = build_dataset(out, SMALL, num_random_maps=3, show_progress_bar=False)
    assert resumed.ok and resumed.maps == 3
    assert (out / shard_name(0)).stat().st_mtime_ns == first.st_mtime_ns  # not redone


_KILL_SCRIPT = """
import sys
sys.path.insert(0, {src!r})
from lstm_planner_core.dataset import DatasetConfig, build_dataset
build_dataset({out!r}, DatasetConfig(pairs_per_map=40, workers=1, seed=7),
              num_random_maps=12, show_progress_bar=False)
"""


def test_resume_after_sigkill_redoes_nothing_and_corrupts_nothing(tmp_path):
    out = tmp_path / "killed"
    script = _KILL_SCRIPT.format(src=str(ROOT / "src" / "lstm_planner_core"), out=str(out))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len(list(out.glob("shard_*.npz"))) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, "the build ended before it could be killed"
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    done = {p.name: p.stat().st_mtime_ns for p in out.glob("shard_*.npz")}
    assert 2 <= len(done) < 12
    # A half-written temporary file from the killed process must not confuse the resume.
    (out / f".{shard_name(11)}.lstm-planner-tmp-99999-1").write_bytes(b"partial")
    # ... while a file of someone else's that merely looks temporary is left alone.
    (out / ".notes.tmp-1").write_bytes(b"not the builder's")
    progress = []
    cfg = DatasetConfig(pairs_per_map=40, workers=1, seed=7)
    summary = build_dataset(out, cfg, num_random_maps=12, show_progress_bar=False,
                            progress=progress.append)
    assert summary.ok and summary.maps == 12
    assert progress[0].maps_done >= len(done) - 1  # finished shards were not queued again
    for name, mtime in done.items():
        assert (out / name).stat().st_mtime_ns == mtime, f"{name} was redone"
    assert not list(out.glob(".*.lstm-planner-tmp-*"))
    assert (out / ".notes.tmp-1").read_bytes() == b"not the builder's"
    resumed = load_dataset(out, require_complete=True)
    reference = tmp_path / "reference"
    build_dataset(reference, cfg, num_random_maps=12, show_progress_bar=False)
    assert _same(resumed, load_dataset(reference))


def test_unrecorded_shard_is_adopted_and_corrupt_shard_is_rebuilt(small_build, tmp_path):
    out = tmp_path / "adopt"
    build_dataset(out, SMALL, num_random_maps=2, show_progress_bar=False)
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    manifest["shards"] = manifest["shards"][:1]  # as if killed before recording shard 1
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    adopted = (out / shard_name(1)).stat().st_mtime_ns
    (out / shard_name(0)).write_bytes(b"garbage")  # and shard 0 corrupted
    summary = build_dataset(out, SMALL, num_random_maps=2, show_progress_bar=False)
    assert summary.ok
    assert (out / shard_name(1)).stat().st_mtime_ns == adopted
    assert _same(load_dataset(out), load_dataset(small_build[0]))


# ---------------------------------------------------------------------- loader errors

def test_loader_reports_corrupt_or_mismatched_datasets(small_build, tmp_path):
    src, _ = small_build
    with pytest.raises(DatasetError, match="not a dataset"):
        load_dataset(tmp_path)
    bad = tmp_path / "bad"
    bad.mkdir()
    for name in (MANIFEST_NAME, shard_name(0), shard_name(1)):
        (bad / name).write_bytes((src / name).read_bytes())
    manifest = json.loads((bad / MANIFEST_NAME).read_text())
    (bad / MANIFEST_NAME).write_text(json.dumps(dict(manifest, format_version=99)))
    with pytest.raises(DatasetError, match="format_version"):
        load_dataset(bad)
    (bad / MANIFEST_NAME).write_text("{not json")
    with pytest.raises(DatasetError, match="corrupt"):
        load_dataset(bad)
    (bad / MANIFEST_NAME).write_text(json.dumps(manifest))
    with open(bad / shard_name(1), "ab") as f:
        f.write(b"x")
    with pytest.raises(DatasetError, match="sha256"):
        load_dataset(bad)
    (bad / shard_name(1)).unlink()
    with pytest.raises(DatasetError, match="missing"):
        load_dataset(bad)


def test_a_map_without_free_pairs_is_a_clear_error(tmp_path):
    occ = OccupancyMap(np.full((20, 20), 100, dtype=np.int8), 0.05, (0.0, 0.0))
    cfg = DatasetConfig(pairs_per_map=5, pair_sampling="anywhere", workers=1)
    with pytest.raises(DatasetError, match="free start/goal pairs"):
        build_dataset(tmp_path / "blocked", cfg, maps=[occ], show_progress_bar=False)
