"""Dataset building on Ray: a real 2-node local Ray cluster against the process pool.

One cluster (two raylets with one CPU each, joined by address as a real cluster is) serves the
whole module; Ray's start-up costs several seconds.
"""

import json
import os
import signal
from pathlib import Path

import pytest
import ray
from ray.cluster_utils import Cluster

from lstm_planner_core.dataset import (
    MANIFEST_NAME,
    DatasetConfig,
    build_dataset,
    load_dataset,
    shard_name,
)
from lstm_planner_core.dataset_ray import BuildBackend

ROOT = Path(__file__).resolve().parents[1]
CONFIG = DatasetConfig(pairs_per_map=150, workers=2, seed=11)
MAPS = 4
_STORE_BYTES = 80 * 1024 * 1024


@pytest.fixture(scope="module")
def cluster():
    """A local Ray cluster of 2 nodes x 1 CPU; its workers import the sources under test."""
    patch = pytest.MonkeyPatch()
    src = str(ROOT / "src" / "lstm_planner_core")
    patch.setenv("PYTHONPATH", os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH"))
                                               if p))
    patch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    nodes = Cluster(initialize_head=True,
                    head_node_args={"num_cpus": 1, "object_store_memory": _STORE_BYTES,
                                    "include_dashboard": False})
    nodes.add_node(num_cpus=1, object_store_memory=_STORE_BYTES)
    nodes.wait_for_nodes()
    try:
        yield nodes
    finally:
        if ray.is_initialized():
            ray.shutdown()
        nodes.shutdown()
        patch.undo()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same dataset from the local process pool (the default backend)."""
    out = tmp_path_factory.mktemp("pool")
    summary = build_dataset(out, CONFIG, num_random_maps=MAPS, show_progress_bar=False)
    assert summary.ok and summary.paths_kept > 0
    return out


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def _ray(cluster) -> BuildBackend:
    return BuildBackend(kind="ray", address=cluster.address)


def test_two_ray_workers_build_the_pool_dataset_byte_for_byte(cluster, reference, tmp_path):
    progress = []
    summary = build_dataset(tmp_path / "ray", CONFIG, num_random_maps=MAPS,
                            show_progress_bar=False, backend=_ray(cluster),
                            progress=progress.append)
    assert summary.ok and summary.maps == MAPS
    assert _files(tmp_path / "ray") == _files(reference)
    assert progress[-1].maps_done == MAPS
    assert progress[-1].paths_done == MAPS * CONFIG.pairs_per_map
    assert any(p.paths_done % CONFIG.pairs_per_map for p in progress)  # per-pair progress
    assert not ray.is_initialized()  # the build disconnected from the cluster it joined


def _task_workers() -> list[int]:
    """PIDs of this cluster's Ray worker processes executing a plan_shard task (Ray sets their
    title; the cluster's environment names these sources)."""
    marker = str(ROOT / "src" / "lstm_planner_core").encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if not (entry / "cmdline").read_bytes().startswith(b"ray::plan_shard"):
                continue
            if marker in (entry / "environ").read_bytes():
                pids.append(int(entry.name))
        except OSError:
            continue
    return pids


def test_killing_a_ray_worker_mid_build_loses_duplicates_and_corrupts_nothing(
        cluster, reference, tmp_path):
    killed: list[int] = []

    def kill_one(progress) -> None:
        # At the first progress, SIGKILL a worker process planning a map (a worker titled
        # ray::plan_shard is part-way through one).
        if killed:
            return
        pids = _task_workers()
        if pids:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    out = tmp_path / "killed"
    summary = build_dataset(out, CONFIG, num_random_maps=MAPS, show_progress_bar=False,
                            backend=_ray(cluster), progress=kill_one)
    assert killed, "no Ray worker was running a map to kill"
    assert not Path(f"/proc/{killed[0]}").exists() or _is_zombie(killed[0])
    assert summary.ok and summary.maps == MAPS
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert sorted(e["index"] for e in manifest["shards"]) == list(range(MAPS))  # once each
    assert not list(out.glob(".*.tmp-*"))
    assert _files(out) == _files(reference)  # every shard: the same bytes as the pool's
    assert len(load_dataset(out, require_complete=True)) == MAPS  # sha256 verified


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return True


def test_a_cancelled_ray_build_resumes_on_the_pool_to_the_same_dataset(
        cluster, reference, tmp_path):
    out = tmp_path / "cancel"
    seen = []
    summary = build_dataset(out, CONFIG, num_random_maps=MAPS, show_progress_bar=False,
                            backend=_ray(cluster), progress=seen.append,
                            should_cancel=lambda: bool(seen) and seen[-1].maps_done >= 1)
    assert summary.cancelled and not summary.ok and 1 <= summary.maps < MAPS
    kept = {n: (out / n).stat().st_mtime_ns for n in (shard_name(i) for i in range(MAPS))
            if (out / n).exists()}
    assert len(kept) == summary.maps  # only recorded shards are on disk
    resumed = build_dataset(out, CONFIG, num_random_maps=MAPS, show_progress_bar=False)
    assert resumed.ok
    assert all((out / n).stat().st_mtime_ns == t for n, t in kept.items())  # not redone
    assert _files(out) == _files(reference)


def test_backend_settings_are_validated():
    with pytest.raises(ValueError, match="backend"):
        BuildBackend(kind="dask")
    with pytest.raises(ValueError, match="address"):
        BuildBackend(kind="local", address="head:6379")
    with pytest.raises(ValueError, match="max_retries"):
        BuildBackend(kind="ray", max_retries=-1)
