"""Dataset builder and loader: expert paths on many maps, one shard per map, resumable.

Building (the paper's training-data phase): for every map, ``pairs_per_map`` start/goal pairs
(``paper``: start in Cs, goal in Cg; ``anywhere``: any free points), one expert query per pair
(:mod:`lstm_planner_core.expert`), then a node-count filter so that all kept paths of a shard
have the same node count T: ``mode`` keeps the paths whose node count equals the most common
one (the paper's filter; a tie goes to the smaller count), ``resample`` resamples every path by
arc length to ``resample_nodes`` nodes, and ``vertices`` keeps every vertex of the expert's path
and spreads the remaining nodes over its longest segments (the same polyline, so it stays
collision-free however tight its corners are; arc-length resampling cuts corners, and on maps
with narrow passages most of its paths then collide and are dropped). Every stored path is
re-checked after rounding to float32 with the exact segment check, and dropped if it collides.

Maps are processed in parallel (a process pool with the spawn start method; ``workers=1`` runs
in the calling process; ``backend=BuildBackend("ray")``: one Ray task per map, see
:mod:`lstm_planner_core.dataset_ray`). Each map's shard is written atomically (temporary
file + os.replace, reproducible bytes), then recorded in ``manifest.json`` (also written
atomically). A build that is interrupted
(Ctrl-C, ``should_cancel``, or kill -9) resumes when run again with the same arguments and
output directory: recorded shards are kept (their sha256 is verified), a shard written but not
yet recorded is adopted after verification, and only missing maps are built. Shards are
deterministic: the same configuration gives the same bytes whatever the number of workers and
however often the build was interrupted (the npz members carry a fixed timestamp).

The builder never deletes or replaces a file it did not create: a ``shard_NNNNN.npz`` that the
manifest does not record and that is not a shard of this build, or any symlink in place of the
manifest or a shard, stops the build with a :class:`DatasetError` and is left untouched. Its
temporary files are named ``.<file>.lstm-planner-tmp-<pid>-<thread>``; only such files left by
a killed build are removed.

Worker processes die with the builder, whatever kills it: on Linux each sets a parent-death
signal (``PR_SET_PDEATHSIG``, SIGKILL) as it starts, and everywhere a watcher thread exits the
worker once its parent process is gone.

Directory layout::

    manifest.json        format_version, config (+ config_hash), teacher, seeds, counts,
                         complete flag, and one entry per finished shard
    shard_00000.npz      one per map, index = map index

Shard format (``numpy.load``; all arrays, world metres, REP 103 map frame):

    grid          int8    [H, W]     occupancy (-1 unknown, 0..100), row 0 = smallest y
    resolution_m  float64 []         cell size (m)
    origin_xy_m   float64 [2]        world (x, y) of the corner of cell (0, 0)
    obstacles     float64 [K, 4]     rectangles (x_min, y_min, x_max, y_max); K = 0 when unknown
    obstacle_groups int64 [K]        optional: shape index of each rectangle (multi-box shapes
                                     of the varied generator; absent = one shape per box)
    starts        float32 [N, 2]     start of each kept path (= paths[:, 0])
    goals         float32 [N, 2]     goal of each kept path (= paths[:, -1])
    paths         float32 [N, T, 2]  kept paths, start first, goal last, same T within a shard
    attempted     int64   []         number of start/goal pairs planned for this map
    map_seed      int64   []         generator seed of the map (-1 for given maps)
    map_index     int64   []         index of the map in the build
    node_counts   int32   [M]        node count of every solved path before filtering
    config_hash   str     []         the manifest's config_hash (guards against mixing builds)
    format_version int64  []

See docs/DATASET_FORMAT.md for the same description with the manifest's fields.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import hashlib
import json
import multiprocessing
import os
import queue
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from lstm_planner_core.collision import points_blocked, segments_blocked
from lstm_planner_core.dataset_ray import BuildBackend
from lstm_planner_core.environments import (GOAL_REGION, START_REGION, Box, Environment,
                                            EnvironmentConfig, generate_environment)
from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.expert import ExpertConfig, ExpertPlanner
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.shard_io import npz_bytes

FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
PAIR_SAMPLINGS = ("paper", "anywhere", "mixed")
NODE_FILTERS = ("mode", "resample", "vertices")
# Progress messages from workers are sent every this many pairs.
_PROGRESS_EVERY = 25
# Draws of candidate points per needed free point before a map is declared unusable.
_SAMPLING_TRIES = 50
# This builder's temporary files: ".<final name><marker><pid>-<thread id>".
_TMP_MARKER = ".lstm-planner-tmp-"
_STALE_TMP = re.compile(r"^\.(manifest\.json|shard_\d{5,}\.npz)\.lstm-planner-tmp-\d+-\d+$")
# prctl(2) option: the signal a process gets when the thread that created it exits.
_PR_SET_PDEATHSIG = 1


class DatasetError(LstmPlannerError, ValueError):
    """A dataset directory that cannot be built into or loaded (mismatch, corruption)."""


@dataclass(frozen=True)
class DatasetConfig:
    """Settings of one dataset build.

    Attributes:
        pairs_per_map: start/goal pairs planned per map (> 0).
        expert: the expert planner's settings (teacher, time cap, clearance...).
        pair_sampling: ``paper`` (start in Cs, goal in Cg), ``anywhere`` (free points) or
            ``mixed`` (the first half of each map's pairs ``paper``, the rest ``anywhere``).
        node_filter: ``mode`` (keep the modal node count), ``resample`` (arc length) or
            ``vertices`` (every expert vertex kept, extra nodes on the longest segments).
        resample_nodes: node count T of ``resample`` and ``vertices`` (>= 2).
        seed: seeds the random maps (map i has seed ``seed + i``) and all pair sampling.
        workers: worker processes; 0 = ``os.cpu_count()``, 1 = in the calling process.
        environment: the random map generator's settings.
        blocking: how occupancy values become obstacles for planning and checking.
        min_pair_distance_m: ``anywhere`` pairs closer than this are redrawn (m, >= 0).
    """

    pairs_per_map: int = 100
    expert: ExpertConfig = ExpertConfig()
    pair_sampling: str = "paper"
    node_filter: str = "mode"
    resample_nodes: int = 32
    seed: int = 0
    workers: int = 0
    environment: EnvironmentConfig = EnvironmentConfig()
    blocking: BlockingConfig = BlockingConfig()
    min_pair_distance_m: float = 0.2

    def __post_init__(self) -> None:
        if not isinstance(self.expert, ExpertConfig):
            raise ValueError(f"expert must be an ExpertConfig, got {type(self.expert).__name__}")
        if self.pairs_per_map <= 0:
            raise ValueError(f"pairs_per_map must be > 0, got {self.pairs_per_map}")
        if self.pair_sampling not in PAIR_SAMPLINGS:
            raise ValueError(f"pair_sampling must be one of {PAIR_SAMPLINGS}, "
                             f"got {self.pair_sampling!r}")
        if self.node_filter not in NODE_FILTERS:
            raise ValueError(f"node_filter must be one of {NODE_FILTERS}, "
                             f"got {self.node_filter!r}")
        if self.resample_nodes < 2:
            raise ValueError(f"resample_nodes must be >= 2, got {self.resample_nodes}")
        if self.workers < 0:
            raise ValueError(f"workers must be >= 0, got {self.workers}")
        if not np.isfinite(self.min_pair_distance_m) or self.min_pair_distance_m < 0.0:
            raise ValueError("min_pair_distance_m must be finite and >= 0")

    def to_json(self) -> dict:
        """The configuration as plain JSON values (enums as their values)."""
        return json.loads(json.dumps(dataclasses.asdict(self), default=_json_default))


@dataclass(frozen=True)
class BuildProgress:
    """Progress of a build, passed to the ``progress`` callback.

    Attributes:
        maps_done: maps whose shard is finished (including ones from an earlier run).
        maps_total: maps in the build.
        paths_done: start/goal pairs planned so far (finished maps count in full).
        paths_per_second: planning rate of this run (pairs/s, all workers).
        eta_s: estimated seconds to completion (inf while unknown).
    """

    maps_done: int
    maps_total: int
    paths_done: int
    paths_per_second: float
    eta_s: float


@dataclass(frozen=True)
class BuildSummary:
    """Outcome of :func:`build_dataset`.

    Attributes:
        ok: the dataset is complete.
        cancelled: the build stopped early (cancel or Ctrl-C); rerun to resume.
        maps: maps with a finished shard.
        paths_attempted: pairs planned over the finished shards.
        paths_kept: paths stored over the finished shards.
        kept_fraction: paths_kept / paths_attempted (0 when nothing was attempted).
        output_dir: the dataset directory.
        message: a one-line human-readable account.
    """

    ok: bool
    cancelled: bool
    maps: int
    paths_attempted: int
    paths_kept: int
    kept_fraction: float
    output_dir: Path
    message: str


@dataclass(frozen=True, eq=False)
class MapSamples:
    """One shard: a map and its kept paths.

    Attributes:
        occupancy: the map.
        obstacles: float64 ``[K, 4]`` rectangles (x_min, y_min, x_max, y_max), m; K may be 0.
        starts: float32 ``[N, 2]`` start points (m).
        goals: float32 ``[N, 2]`` goal points (m).
        paths: float32 ``[N, T, 2]`` paths (m), start first and goal last.
        map_seed: the map's generator seed (-1 for given maps).
        attempted: pairs planned on this map.
        obstacle_groups: shape index of each obstacle box (empty: one shape per box).
    """

    occupancy: OccupancyMap
    obstacles: np.ndarray
    starts: np.ndarray
    goals: np.ndarray
    paths: np.ndarray
    map_seed: int = -1
    attempted: int = 0
    obstacle_groups: tuple[int, ...] = ()


# ---------------------------------------------------------------------- pure helpers

def mode_filter(node_counts: np.ndarray) -> np.ndarray:
    """The paper's filter: bool ``[M]``, True where the node count equals the mode.

    A tie between counts goes to the smaller count (shorter sequences). Empty in, empty out.
    """
    counts = np.asarray(node_counts, dtype=np.int64).reshape(-1)
    if counts.size == 0:
        return np.zeros(0, dtype=bool)
    values, freq = np.unique(counts, return_counts=True)  # values ascending
    return counts == values[int(np.argmax(freq))]


def resample_path(path_m: np.ndarray, nodes: int) -> np.ndarray:
    """float64 ``[nodes, 2]``: points evenly spaced by arc length along a polyline ``[T, 2]``.

    The first and last points are the path's own endpoints, exactly. A path of zero length
    gives ``nodes`` copies of its start.
    """
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 0:
        raise ValueError("cannot resample an empty path")
    if nodes < 2:
        raise ValueError(f"nodes must be >= 2, got {nodes}")
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0.0:
        return np.repeat(path[:1], nodes, axis=0)
    targets = np.linspace(0.0, arc[-1], nodes)
    out = np.stack([np.interp(targets, arc, path[:, 0]), np.interp(targets, arc, path[:, 1])],
                   axis=1)
    out[0], out[-1] = path[0], path[-1]
    return out


def resample_keep_vertices(path_m: np.ndarray, nodes: int) -> np.ndarray:
    """float64 ``[nodes, 2]``: the same polyline as ``path_m`` ``[V, 2]`` with ``nodes`` points.

    With ``V <= nodes`` every vertex is kept and the ``nodes - V`` extra points split the
    segments: each extra point goes to the segment whose pieces are currently longest (ties to
    the earlier segment), and a segment cut into ``k`` pieces gets ``k - 1`` evenly spaced
    interior points. The result traces exactly the input polyline. With ``V > nodes`` the path
    cannot keep its corners and is resampled by arc length (:func:`resample_path`).
    """
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 0:
        raise ValueError("cannot resample an empty path")
    if nodes < 2:
        raise ValueError(f"nodes must be >= 2, got {nodes}")
    if path.shape[0] == 1:
        return np.repeat(path, nodes, axis=0)
    if path.shape[0] > nodes:
        return resample_path(path, nodes)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    pieces = np.ones(len(seg), dtype=np.int64)
    for _ in range(nodes - path.shape[0]):
        pieces[int(np.argmax(seg / pieces))] += 1
    out = [path[:1]]
    for i, k in enumerate(pieces):
        t = np.arange(1, k + 1, dtype=np.float64)[:, None] / k
        out.append(path[i] + t * (path[i + 1] - path[i]))
        out[-1][-1] = path[i + 1]          # the vertex itself, exactly
    return np.concatenate(out, axis=0)


def sample_pairs(occupancy: OccupancyMap, blocked: np.ndarray, count: int, sampling: str,
                 rng: np.random.Generator, min_distance_m: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``count`` start/goal pairs (float64 ``[count, 2]`` each, m) with free endpoints.

    ``paper`` draws starts in Cs and goals in Cg (the map must cover them); ``anywhere`` draws
    both anywhere in the map and redraws pairs closer than ``min_distance_m``; ``mixed``: the
    first ``count // 2`` pairs ``paper``, the rest ``anywhere``.

    Raises:
        DatasetError: the regions do not lie in the map, or too few free points were found.
    """
    if sampling == "mixed":
        half = count // 2
        paper = sample_pairs(occupancy, blocked, half, "paper", rng)
        anywhere = sample_pairs(occupancy, blocked, count - half, "anywhere", rng,
                                min_distance_m)
        return np.concatenate([paper[0], anywhere[0]]), np.concatenate([paper[1], anywhere[1]])
    x_min, x_max, y_min, y_max = occupancy.extent_m
    extent = Box(x_min, y_min, x_max, y_max)
    if sampling == "paper":
        for region in (START_REGION, GOAL_REGION):
            if not (region.x_min >= x_min and region.x_max <= x_max
                    and region.y_min >= y_min and region.y_max <= y_max):
                raise DatasetError("paper pair sampling needs a map covering Cs and Cg "
                                   f"(the paper's [-1, 1]^2 m workspace); this map spans "
                                   f"x {x_min:g}..{x_max:g}, y {y_min:g}..{y_max:g} m")
        regions = (START_REGION, GOAL_REGION)
    else:
        regions = (extent, extent)
    starts = np.zeros((0, 2))
    goals = np.zeros((0, 2))
    for _ in range(_SAMPLING_TRIES):
        need = count - len(starts)
        if need <= 0:
            break
        n = 2 * need + 8
        s, g = regions[0].sample(rng, n), regions[1].sample(rng, n)
        ok = ~(points_blocked(blocked, occupancy.world_to_cell(s))
               | points_blocked(blocked, occupancy.world_to_cell(g)))
        if sampling == "anywhere":
            ok &= np.linalg.norm(s - g, axis=1) >= min_distance_m
        starts = np.concatenate([starts, s[ok]])[:count]
        goals = np.concatenate([goals, g[ok]])[:count]
    if len(starts) < count:
        raise DatasetError(f"found only {len(starts)} of {count} free start/goal pairs "
                           "(is the map mostly blocked?)")
    return starts, goals


def _json_default(value: Any) -> Any:
    if hasattr(value, "value"):  # enums
        return value.value
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot serialise {type(value).__name__}")


def _sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_atomic(path: Path, write: Callable[[Any], None], binary: bool) -> None:
    """Write a file through a temporary sibling, fsync, then os.replace (atomic on POSIX)."""
    tmp = path.with_name(f".{path.name}{_TMP_MARKER}{os.getpid()}-{threading.get_ident()}")
    try:
        with open(tmp, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def manifest_hash(path: str | os.PathLike) -> str:
    """sha256 (hex) of a dataset's manifest.json (``path`` = the directory or the file)."""
    p = Path(path)
    if p.is_dir():
        p = p / MANIFEST_NAME
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise DatasetError(f"cannot read dataset manifest {p}: {exc.strerror or exc}") from exc


# ---------------------------------------------------------------------- one shard (worker)

@dataclass(frozen=True)
class _ShardTask:
    """Everything a worker needs to build one shard (picklable)."""

    index: int
    map_seed: int
    grid: np.ndarray | None  # None: generate the random map from map_seed
    resolution_m: float
    origin_xy_m: tuple[float, float]
    obstacles: np.ndarray
    config: DatasetConfig
    config_hash: str
    output_dir: str
    obstacle_groups: tuple[int, ...] = ()


# Set in each worker process by _init_worker (spawn pool) or by the in-process path.
_WORKER_STATE: dict[str, Any] = {}


def _die_with_parent(parent: int) -> None:
    """Make this process die when ``parent`` does (whatever kills it); exit now if it has.

    On Linux the kernel sends SIGKILL at the parent's death (PR_SET_PDEATHSIG). The check of
    ``getppid()`` after setting it closes the race with a parent that died before.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watcher thread below still ends an orphan
    if os.getppid() != parent:
        os._exit(1)


def _init_worker(progress_queue: Any, cancel_event: Any, parent: int) -> None:
    """Pool initializer: die with the builder process ``parent`` (kill -9 included), keep
    Ctrl-C for the parent, and remember the shared queue and event."""
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a worker process's own main thread
    _WORKER_STATE.update(queue=progress_queue, cancel=cancel_event, parent=parent)

    def watch_parent() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)  # orphaned: finished shards are on disk, the rest is redone on resume

    threading.Thread(target=watch_parent, name="parent-watch", daemon=True).start()


def _should_stop() -> bool:
    cancel = _WORKER_STATE.get("cancel")
    if cancel is not None and cancel.is_set():
        return True
    parent = _WORKER_STATE.get("parent")
    return parent is not None and os.getppid() != parent  # the builder died (kill -9)


def _report(index: int, pairs_done: int) -> None:
    q = _WORKER_STATE.get("queue")
    if q is not None:
        q.put((index, pairs_done))


def _task_map(task: _ShardTask) -> tuple[OccupancyMap, np.ndarray, tuple[int, ...]]:
    if task.grid is not None:
        return (OccupancyMap(task.grid, task.resolution_m, task.origin_xy_m),
                np.asarray(task.obstacles, dtype=np.float64).reshape(-1, 4),
                task.obstacle_groups)
    env = generate_environment(task.map_seed, task.config.environment)
    return env.occupancy, _boxes_array(env.obstacles), env.groups


def _boxes_array(boxes: Sequence[Box]) -> np.ndarray:
    return np.array([[b.x_min, b.y_min, b.x_max, b.y_max] for b in boxes],
                    dtype=np.float64).reshape(-1, 4)


def _pair_seed(config_seed: int, map_index: int, pair_index: int) -> int:
    digest = hashlib.blake2b(f"{config_seed}/{map_index}/{pair_index}".encode(), digest_size=8)
    return int.from_bytes(digest.digest(), "little") >> 1


def _build_shard(task: _ShardTask) -> dict | None:
    """Plan, filter and write one map's shard; the manifest entry, or None if stopped."""
    shard = _shard_arrays(task)
    return None if shard is None else write_shard(task, shard)


def _shard_arrays(task: _ShardTask, report: Callable[[int, int], None] | None = None,
                  should_stop: Callable[[], bool] | None = None
                  ) -> dict[str, np.ndarray] | None:
    """Plan and filter one map's paths: the shard's arrays, or None if stopped.

    ``report(index, pairs_done)`` and ``should_stop()`` default to this process's worker state
    (the pool's queue and cancel event); other backends pass their own.
    """
    report = report or _report
    should_stop = should_stop or _should_stop
    cfg = task.config
    occupancy, obstacles, groups = _task_map(task)
    blocked = occupancy.blocked(cfg.blocking)
    rng = np.random.default_rng([cfg.seed, task.index])
    starts, goals = sample_pairs(occupancy, blocked, cfg.pairs_per_map, cfg.pair_sampling, rng,
                                 cfg.min_pair_distance_m)
    expert = ExpertPlanner(occupancy, cfg.blocking, cfg.expert)
    solved: list[np.ndarray] = []
    for k in range(cfg.pairs_per_map):
        if should_stop():
            return None
        result = expert.plan(starts[k], goals[k], seed=_pair_seed(cfg.seed, task.index, k))
        if result.ok:
            solved.append(result.path_m)
        if (k + 1) % _PROGRESS_EVERY == 0 or k + 1 == cfg.pairs_per_map:
            report(task.index, k + 1)
    node_counts = np.array([len(p) for p in solved], dtype=np.int32)
    paths = _filter_paths(solved, node_counts, cfg)
    paths = paths[_free_rows(occupancy, blocked, paths)]
    shard = {
        "grid": occupancy.grid, "resolution_m": np.float64(occupancy.resolution_m),
        "origin_xy_m": np.asarray(occupancy.origin_xy_m, dtype=np.float64),
        "obstacles": obstacles, "starts": paths[:, 0].copy(), "goals": paths[:, -1].copy(),
        "paths": paths, "attempted": np.int64(cfg.pairs_per_map),
        "map_seed": np.int64(task.map_seed), "map_index": np.int64(task.index),
        "node_counts": node_counts, "config_hash": np.str_(task.config_hash),
        "format_version": np.int64(FORMAT_VERSION),
    }
    if groups:  # only multi-box shapes; plain shards stay as they were
        shard["obstacle_groups"] = np.asarray(groups, dtype=np.int64)
    return shard


def write_shard(task: _ShardTask, shard: dict[str, np.ndarray]) -> dict:
    """Write a shard's arrays atomically (reproducible bytes); its manifest entry."""
    path = Path(task.output_dir) / shard_name(task.index)
    data = npz_bytes(shard)
    _write_atomic(path, lambda f: f.write(data), binary=True)
    return _shard_entry(path, task.index, task.map_seed, int(shard["attempted"]),
                        shard["paths"].shape)


def _filter_paths(solved: list[np.ndarray], node_counts: np.ndarray,
                  cfg: DatasetConfig) -> np.ndarray:
    """float32 ``[N, T, 2]`` paths after the node filter (N may be 0)."""
    if cfg.node_filter == "mode":
        keep = mode_filter(node_counts)
        kept = [p for p, k in zip(solved, keep) if k]
        nodes = int(node_counts[keep][0]) if kept else 0
    else:
        resample = resample_path if cfg.node_filter == "resample" else resample_keep_vertices
        kept = [resample(p, cfg.resample_nodes) for p in solved]
        nodes = cfg.resample_nodes
    if not kept:
        return np.zeros((0, nodes, 2), dtype=np.float32)
    return np.stack(kept).astype(np.float32)


def _free_rows(occupancy: OccupancyMap, blocked: np.ndarray, paths: np.ndarray) -> np.ndarray:
    """bool ``[N]``: which float32 paths ``[N, T, 2]`` are collision-free by the exact check."""
    n, t = paths.shape[:2]
    if n == 0 or t < 2:
        return np.ones(n, dtype=bool)
    cells = occupancy.world_to_cell(paths.astype(np.float64))
    hit = segments_blocked(blocked, cells[:, :-1].reshape(-1, 2), cells[:, 1:].reshape(-1, 2))
    return ~hit.reshape(n, t - 1).any(axis=1)


def shard_name(index: int) -> str:
    """File name of the shard of map ``index``."""
    return f"shard_{index:05d}.npz"


def _shard_entry(path: Path, index: int, map_seed: int, attempted: int,
                 paths_shape: tuple[int, ...]) -> dict:
    return {"index": index, "file": path.name, "map_seed": int(map_seed),
            "attempted": int(attempted), "kept": int(paths_shape[0]),
            "nodes": int(paths_shape[1]), "sha256": _sha256_file(path)}


# ---------------------------------------------------------------------- the build

def _tasks(output_dir: Path, config: DatasetConfig, num_random_maps: int,
           maps: Sequence[OccupancyMap | Environment] | None) -> tuple[list[_ShardTask], dict]:
    """The shard tasks and the source description (hashed into the config hash)."""
    if maps is not None and num_random_maps:
        raise ValueError("give either num_random_maps or maps, not both")
    if maps is None:
        if num_random_maps <= 0:
            raise ValueError(f"num_random_maps must be > 0 without maps, got {num_random_maps}")
        source = {"kind": "random", "count": int(num_random_maps)}
        items: list[tuple[int, np.ndarray | None, float, tuple, np.ndarray, tuple]] = [
            (config.seed + i, None, config.environment.resolution_m, (-1.0, -1.0),
             np.zeros((0, 4)), ()) for i in range(num_random_maps)]
    else:
        if len(maps) == 0:
            raise ValueError("maps is empty")
        items, digests = [], []
        for m in maps:
            occ = m.occupancy if isinstance(m, Environment) else m
            if not isinstance(occ, OccupancyMap):
                raise ValueError(f"maps must hold OccupancyMap or Environment, got "
                                 f"{type(m).__name__}")
            obstacles = (_boxes_array(m.obstacles) if isinstance(m, Environment)
                         else np.zeros((0, 4)))
            seed = int(m.seed) if isinstance(m, Environment) else -1
            groups = m.groups if isinstance(m, Environment) else ()
            items.append((seed, occ.grid, occ.resolution_m, occ.origin_xy_m, obstacles, groups))
            digests.append(hashlib.sha256(occ.grid.tobytes() + np.asarray(
                [*occ.grid.shape, occ.resolution_m, *occ.origin_xy_m]).tobytes()
                + obstacles.tobytes() + np.asarray(groups, dtype=np.int64).tobytes()
                ).hexdigest())
        source = {"kind": "given", "count": len(maps),
                  "maps_sha256": hashlib.sha256("".join(digests).encode()).hexdigest()}
    fingerprint = {"format_version": FORMAT_VERSION, "config": config.to_json(),
                   "source": source}
    fingerprint["config"].pop("workers")  # does not change the data
    # The generator's own fingerprint: the paper generator hashes as before its variety options.
    fingerprint["config"]["environment"] = config.environment.fingerprint()
    config_hash = hashlib.sha256(json.dumps(fingerprint, sort_keys=True).encode()).hexdigest()
    tasks = [_ShardTask(i, seed, grid, res, tuple(origin), obstacles, config, config_hash,
                        str(output_dir), tuple(groups))
             for i, (seed, grid, res, origin, obstacles, groups) in enumerate(items)]
    return tasks, {"source": source, "config_hash": config_hash}


def _read_manifest(path: Path) -> dict:
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path} is corrupt (not valid JSON: {exc})") from exc
    if not isinstance(manifest, dict) or "format_version" not in manifest:
        raise DatasetError(f"{path} is not a dataset manifest")
    if manifest["format_version"] != FORMAT_VERSION:
        raise DatasetError(f"{path} has format_version {manifest['format_version']}; this "
                           f"version reads {FORMAT_VERSION}")
    for key in ("config_hash", "shards"):
        if key not in manifest:
            raise DatasetError(f"{path} lacks the field '{key}'")
    return manifest


class _Build:
    """State of one running build: manifest, progress, cancellation."""

    def __init__(self, output_dir: Path, config: DatasetConfig, tasks: list[_ShardTask],
                 meta: dict, progress: Callable[[BuildProgress], None] | None,
                 show_progress_bar: bool) -> None:
        self.output_dir = output_dir
        self.config = config
        self.tasks = tasks
        self.meta = meta
        self.progress = progress
        self.entries: dict[int, dict] = {}
        self.partial: dict[int, int] = {}
        self.t0 = time.perf_counter()
        self.pairs_this_run = 0
        self.show_progress_bar = show_progress_bar
        self.bar: Any = None

    @property
    def manifest_path(self) -> Path:
        return self.output_dir / MANIFEST_NAME

    def load_existing(self) -> None:
        """Keep verified shards of an earlier run of the same build; adopt unrecorded ones."""
        recorded: dict[int, dict] = {}
        if self.manifest_path.is_symlink():
            raise DatasetError(f"{self.manifest_path} is a symlink; the builder writes only "
                               "files of its own (left untouched)")
        if self.manifest_path.exists():
            manifest = _read_manifest(self.manifest_path)
            if manifest["config_hash"] != self.meta["config_hash"]:
                raise DatasetError(f"{self.output_dir} holds a different dataset (other "
                                   "settings or maps); use another output directory")
            recorded = {int(e["index"]): e for e in manifest["shards"]}
        for task in self.tasks:
            path = self.output_dir / shard_name(task.index)
            if path.is_symlink():
                raise DatasetError(f"{path} is a symlink; the builder writes only files of its "
                                   "own (left untouched)")
            if not path.exists():
                continue
            entry = recorded.get(task.index)
            if entry is not None and _sha256_file(path) == entry.get("sha256"):
                self.entries[task.index] = entry
                continue
            adopted = _verify_shard(path, task)
            if adopted is not None:
                self.entries[task.index] = adopted
            elif entry is None:  # neither recorded nor ours: someone else's file
                raise DatasetError(f"{path} is not a shard of this build and was left "
                                   "untouched; move it away or use another output directory")
            # else: the manifest records it as ours but it is damaged; it is rebuilt
        for stale in self.output_dir.iterdir():
            if _STALE_TMP.match(stale.name) and stale.is_file() and not stale.is_symlink():
                stale.unlink(missing_ok=True)  # a temporary file of a killed build

    def start_bar(self) -> None:
        """Show the tqdm bar (pairs planned, rate, ETA), counting shards already done."""
        if self.show_progress_bar:
            from tqdm import tqdm
            self.bar = tqdm(total=len(self.tasks) * self.config.pairs_per_map, unit="path",
                            desc="dataset", smoothing=0.1, dynamic_ncols=True,
                            initial=len(self.entries) * self.config.pairs_per_map)
            self.bar.set_postfix(maps=f"{len(self.entries)}/{len(self.tasks)}")

    def write_manifest(self, complete: bool) -> None:
        entries = [self.entries[i] for i in sorted(self.entries)]
        attempted = sum(e["attempted"] for e in entries)
        kept = sum(e["kept"] for e in entries)
        manifest = {
            "format_version": FORMAT_VERSION,
            "complete": complete,
            "teacher": self.config.expert.teacher.value,
            "seed": self.config.seed,
            "map_source": self.meta["source"],
            "maps_total": len(self.tasks),
            "map_seeds": [t.map_seed for t in self.tasks],
            "counts": {"maps_done": len(entries), "paths_attempted": attempted,
                       "paths_kept": kept,
                       "kept_fraction": kept / attempted if attempted else 0.0},
            "config": self.config.to_json(),
            "config_hash": self.meta["config_hash"],
            "shards": entries,
        }
        text = json.dumps(manifest, indent=1, sort_keys=False) + "\n"
        _write_atomic(self.manifest_path, lambda f: f.write(text), binary=False)

    def on_pairs(self, index: int, pairs_done: int) -> None:
        delta = pairs_done - self.partial.get(index, 0)
        self.partial[index] = pairs_done
        self.pairs_this_run += delta
        if self.bar is not None and delta > 0:
            self.bar.update(delta)
        self.emit()

    def on_shard(self, entry: dict) -> None:
        index = int(entry["index"])
        delta = self.config.pairs_per_map - self.partial.pop(index, 0)
        self.pairs_this_run += delta
        self.entries[index] = entry
        self.write_manifest(complete=False)
        if self.bar is not None:
            self.bar.update(delta)
            self.bar.set_postfix(maps=f"{len(self.entries)}/{len(self.tasks)}")
        self.emit()

    def emit(self) -> None:
        if self.progress is None:
            return
        total = len(self.tasks) * self.config.pairs_per_map
        done = len(self.entries) * self.config.pairs_per_map + sum(self.partial.values())
        elapsed = time.perf_counter() - self.t0
        rate = self.pairs_this_run / elapsed if elapsed > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else float("inf")
        self.progress(BuildProgress(len(self.entries), len(self.tasks), done, rate, eta))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def summary(self, cancelled: bool) -> BuildSummary:
        attempted = sum(e["attempted"] for e in self.entries.values())
        kept = sum(e["kept"] for e in self.entries.values())
        fraction = kept / attempted if attempted else 0.0
        ok = len(self.entries) == len(self.tasks)
        if ok:
            message = (f"{len(self.entries)} maps, {kept} of {attempted} paths kept "
                       f"({100 * fraction:.1f}%) in {self.output_dir}")
        else:
            message = (f"stopped after {len(self.entries)} of {len(self.tasks)} maps; run the "
                       "same command again to resume")
        return BuildSummary(ok, cancelled, len(self.entries), attempted, kept, fraction,
                            self.output_dir, message)


def _verify_shard(path: Path, task: _ShardTask) -> dict | None:
    """The manifest entry of a finished but unrecorded shard, or None if it is not one."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if (int(data["map_index"]) != task.index
                    or str(data["config_hash"]) != task.config_hash
                    or int(data["format_version"]) != FORMAT_VERSION):
                return None
            shape = data["paths"].shape
            attempted = int(data["attempted"])
    except (OSError, ValueError, KeyError, EOFError):
        return None
    return _shard_entry(path, task.index, task.map_seed, attempted, shape)


def build_dataset(output_dir: str | os.PathLike, config: DatasetConfig,
                  num_random_maps: int = 0,
                  maps: Sequence[OccupancyMap | Environment] | None = None,
                  progress: Callable[[BuildProgress], None] | None = None,
                  should_cancel: Callable[[], bool] | None = None,
                  show_progress_bar: bool = True,
                  backend: BuildBackend | None = None) -> BuildSummary:
    """Build (or resume) a dataset in ``output_dir``; see the module docstring.

    Args:
        output_dir: the dataset directory (created if missing).
        config: the build's settings.
        num_random_maps: build on this many random maps (seeds ``config.seed + i``) ...
        maps: ... or on these maps (an :class:`Environment` also keeps its obstacles and seed).
        progress: called with a :class:`BuildProgress` as work finishes.
        should_cancel: polled a few times a second; True stops the build cleanly.
        show_progress_bar: draw a tqdm bar (rate and ETA) on stderr.
        backend: where the maps are planned: the local process pool (default) or Ray
            (:mod:`lstm_planner_core.dataset_ray`); both write the same bytes.

    Returns:
        A :class:`BuildSummary`. Ctrl-C (in the main thread) also stops cleanly and returns
        a cancelled summary. No signal handler is installed in the calling process.

    Raises:
        ValueError / DatasetError: bad arguments, or the directory holds another dataset.
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks, meta = _tasks(out, config, num_random_maps, maps)
    build = _Build(out, config, tasks, meta, progress, show_progress_bar)
    try:
        build.load_existing()
        build.write_manifest(complete=False)
        build.start_bar()
        pending = [t for t in tasks if t.index not in build.entries]
        cancelled = False
        if pending:
            workers = config.workers or os.cpu_count() or 1
            runner = _run_in_process if workers == 1 else _run_pool
            if backend is not None and backend.kind == "ray":
                from lstm_planner_core.dataset_ray import run_ray
                runner = functools.partial(run_ray, backend)
            cancelled = runner(build, pending, min(workers, len(pending)),
                               should_cancel or (lambda: False))
        summary = build.summary(cancelled)
        build.write_manifest(complete=summary.ok)
        return summary
    finally:
        build.close()


def _run_in_process(build: _Build, pending: list[_ShardTask], workers: int,
                    should_cancel: Callable[[], bool]) -> bool:
    """Build the shards one after another here; True if cancelled."""

    class _Flag:
        def is_set(self) -> bool:
            return should_cancel()

    class _Direct:
        def put(self, item: tuple[int, int]) -> None:
            build.on_pairs(*item)

    saved = dict(_WORKER_STATE)
    _WORKER_STATE.clear()
    _WORKER_STATE.update(queue=_Direct(), cancel=_Flag())
    try:
        for task in pending:
            entry = _build_shard(task)
            if entry is None:
                return True
            build.on_shard(entry)
        return False
    except KeyboardInterrupt:
        return True
    finally:
        _WORKER_STATE.clear()
        _WORKER_STATE.update(saved)


def _run_pool(build: _Build, pending: list[_ShardTask], workers: int,
              should_cancel: Callable[[], bool]) -> bool:
    """Build the shards in a spawn process pool; True if cancelled."""
    ctx = multiprocessing.get_context("spawn")
    progress_queue = ctx.Queue()
    cancel_event = ctx.Event()
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                  initializer=_init_worker,
                                  initargs=(progress_queue, cancel_event, os.getpid()))
    cancelled = False
    finished = False
    try:
        futures = {pool.submit(_build_shard, t) for t in pending}
        while futures:
            done, futures = cf.wait(futures, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            _drain(progress_queue, build)
            for future in done:
                entry = future.result()
                if entry is not None:
                    build.on_shard(entry)
            if should_cancel():
                cancelled = True
                break
        finished = not cancelled
    except KeyboardInterrupt:
        cancelled = True
    except cf.process.BrokenProcessPool as exc:
        raise DatasetError("a worker process died (killed or out of memory?); finished shards "
                           "are kept, run the build again to resume") from exc
    finally:
        if not finished:  # cancelled, interrupted or failed: stop the running maps too
            cancel_event.set()
        pool.shutdown(wait=True, cancel_futures=True)
        _drain(progress_queue, build)
        progress_queue.close()
    return cancelled


def _drain(progress_queue: Any, build: _Build) -> None:
    while True:
        try:
            item = progress_queue.get_nowait()
        except (queue.Empty, OSError, ValueError):
            return
        if item[0] not in build.entries:
            build.on_pairs(*item)


# ---------------------------------------------------------------------- loading

def load_dataset(path: str | os.PathLike, require_complete: bool = False
                 ) -> list[MapSamples]:
    """Load every recorded shard of a dataset directory, in map order.

    Args:
        path: the dataset directory (or its manifest.json).
        require_complete: raise unless the build finished.

    Raises:
        DatasetError: missing/corrupt/mismatched manifest or shard (sha256, format, hash).
    """
    root = Path(path)
    if root.name == MANIFEST_NAME:
        root = root.parent
    manifest_file = root / MANIFEST_NAME
    if not manifest_file.exists():
        raise DatasetError(f"{root} is not a dataset (no {MANIFEST_NAME})")
    manifest = _read_manifest(manifest_file)
    if require_complete and not manifest.get("complete", False):
        raise DatasetError(f"dataset {root} is incomplete; rerun its build to finish it")
    samples = []
    for entry in sorted(manifest["shards"], key=lambda e: int(e["index"])):
        shard = root / str(entry.get("file", ""))
        if not shard.is_file():
            raise DatasetError(f"shard {shard} listed in the manifest is missing")
        if _sha256_file(shard) != entry.get("sha256"):
            raise DatasetError(f"shard {shard} does not match the manifest's sha256 (corrupt "
                               "or from another build)")
        samples.append(_load_shard(shard, manifest["config_hash"]))
    return samples


def _load_shard(path: Path, config_hash: str) -> MapSamples:
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["config_hash"]) != config_hash:
                raise DatasetError(f"shard {path} belongs to another build")
            paths = data["paths"].astype(np.float32)
            if paths.ndim != 3 or paths.shape[2] != 2:
                raise DatasetError(f"shard {path}: paths must be [N, T, 2], got {paths.shape}")
            occ = OccupancyMap(data["grid"], float(data["resolution_m"]),
                               tuple(float(v) for v in data["origin_xy_m"]))
            groups = (tuple(int(g) for g in data["obstacle_groups"])
                      if "obstacle_groups" in data.files else ())
            return MapSamples(occ, data["obstacles"].astype(np.float64),
                              data["starts"].astype(np.float32),
                              data["goals"].astype(np.float32), paths,
                              int(data["map_seed"]), int(data["attempted"]), groups)
    except (OSError, KeyError, EOFError) as exc:
        raise DatasetError(f"cannot read shard {path}: {exc}") from exc
    except ValueError as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"cannot read shard {path}: {exc}") from exc
