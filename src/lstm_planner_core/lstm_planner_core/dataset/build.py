"""The build: resume, the manifest, progress, and where the maps are planned.

Maps are planned in a spawn process pool (``workers=1``: in the calling process; Ray: see
:mod:`lstm_planner_core.dataset_ray`). Finished shards are recorded in ``manifest.json`` as they
come; an interrupted build (Ctrl-C, ``should_cancel``, kill -9) resumes when run again with the
same arguments and output directory.
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import json
import multiprocessing
import os
import queue
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from lstm_planner_core.dataset.config import (
    FORMAT_VERSION,
    MANIFEST_NAME,
    BuildProgress,
    BuildSummary,
    DatasetConfig,
    DatasetError,
)
from lstm_planner_core.dataset.files import (
    _STALE_TMP,
    _read_manifest,
    _sha256_file,
    _write_atomic,
    shard_name,
)
from lstm_planner_core.dataset.shards import _build_shard, _ShardTask, _tasks, _verify_shard
from lstm_planner_core.dataset.workers import _WORKER_STATE, _init_worker
from lstm_planner_core.dataset_ray import BuildBackend
from lstm_planner_core.environments import Environment
from lstm_planner_core.occupancy_map import OccupancyMap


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

