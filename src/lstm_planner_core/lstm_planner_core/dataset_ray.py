"""Dataset building on Ray: one Ray task per map, every shard written by the driver.

``build_dataset(..., backend=BuildBackend("ray"))`` (CLI ``lstm-planner dataset build --backend
ray [--address ADDR]``) plans the maps as Ray tasks instead of the local process pool:

- one task per map (``plan_shard``): it generates or receives the map, samples the pairs and
  runs the expert planner, exactly as a pool worker does (the same function,
  ``dataset.shards._shard_arrays``), and returns the shard's arrays; it writes nothing, so a
  worker needs no access to the output directory and a killed worker leaves nothing behind;
- the driver (the process that called ``build_dataset``) writes each shard once, atomically
  (temporary file, fsync, ``os.replace``), with reproducible bytes
  (:func:`lstm_planner_core.shard_io.npz_bytes`), and is the only writer of the manifest; a
  shard already recorded is never written again, so a task that Ray re-runs cannot duplicate;
- a task whose worker process dies (killed, node lost) is re-run by Ray up to
  ``max_retries`` times; the shard is deterministic, so the retry gives the same bytes;
- progress: each task reports pairs planned to a small actor (no CPU reserved) that the driver
  polls a few times a second for the progress bar, its ETA and the ``progress`` callback;
- cancel (``should_cancel``, Ctrl-C): the tasks in flight are cancelled; finished shards stay,
  and the next run resumes exactly as with the pool (the resume logic is the builder's, not
  this module's).

Without an address a local Ray instance is started for the build, sized to the build's
``workers`` (0 = all cores), and shut down after it; with one (``auto``, ``HOST:6379`` of a
``ray start --head``, or ``ray://HOST:10001``) the driver joins that cluster and every node's
CPUs plan maps. A Ray session the caller already opened (``ray.init`` before the build) is used
as it is and left open. Every node needs the same lstm_planner_core and its dependencies
installed (the same venv), since the tasks run this package's code.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

if TYPE_CHECKING:
    from lstm_planner_core.dataset.build import _Build
    from lstm_planner_core.dataset.shards import _ShardTask

BACKENDS = ("local", "ray")
# How often the driver collects finished tasks and progress, and checks for a cancel (s).
_POLL_S = 0.2
# The shortest time between two progress reports of one Ray task.
REPORT_PERIOD_S = 0.5


@dataclass(frozen=True)
class BuildBackend:
    """Where a dataset build plans its maps.

    Attributes:
        kind: ``local`` (the process pool, the default) or ``ray``.
        address: ray only: the cluster to join (``auto``, ``HOST:PORT``, ``ray://HOST:PORT``);
            empty = start a local Ray instance for the build.
        num_cpus: ray, local instance only: CPUs it offers (0 = the build's ``workers``, or
            every core when that is 0 too).
        max_retries: ray only: times a map is re-run when its worker process dies (>= 0).
    """

    kind: str = "local"
    address: str = ""
    num_cpus: int = 0
    max_retries: int = 3

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.kind!r}")
        if self.address and self.kind != "ray":
            raise ValueError("an address needs the ray backend")
        if self.num_cpus < 0:
            raise ValueError(f"num_cpus must be >= 0, got {self.num_cpus}")
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {self.max_retries}")


class _ProgressBoard:
    """Ray actor: the latest pairs-planned count of each running map, until the driver takes
    them."""

    def __init__(self) -> None:
        self._pairs: dict[int, int] = {}

    def report(self, index: int, pairs_done: int) -> None:
        self._pairs[index] = pairs_done

    def take(self) -> dict[int, int]:
        taken, self._pairs = self._pairs, {}
        return taken


def plan_shard(task: _ShardTask, board: Any) -> dict[str, np.ndarray] | None:
    """Ray task: one map's shard arrays (``dataset.shards._shard_arrays``), progress to
    ``board``: the first report at once, then at most every :data:`REPORT_PERIOD_S`, and the
    last one (each report is a remote call that costs the cores the workers plan on)."""
    from lstm_planner_core.dataset.shards import _shard_arrays
    last = [-REPORT_PERIOD_S]

    def report(index: int, pairs_done: int) -> None:
        now = time.monotonic()
        if now - last[0] >= REPORT_PERIOD_S or pairs_done == task.config.pairs_per_map:
            last[0] = now
            board.report.remote(index, pairs_done)

    return _shard_arrays(task, report=report, should_stop=lambda: False)


def run_ray(backend: BuildBackend, build: _Build, pending: list[_ShardTask], workers: int,
            should_cancel: Callable[[], bool]) -> bool:
    """Build the pending shards as Ray tasks (a runner of ``build_dataset``); True if
    cancelled.

    ``workers``: CPUs of a local instance when ``backend.num_cpus`` is 0 (the builder passes
    its worker count, at most the pending maps).

    Raises:
        DatasetError: Ray is not installed, the cluster cannot be reached, or a map's worker
            died more than ``max_retries`` times.
    """
    from lstm_planner_core.dataset import DatasetError
    try:
        import ray
    except ImportError as exc:
        raise DatasetError("the ray backend needs Ray: pip install -r requirements-ray.txt "
                           "(or pip install ray)") from exc
    started = _connect(ray, backend, backend.num_cpus or workers)
    try:
        return _drive(ray, backend, build, pending, should_cancel)
    finally:
        if started:
            ray.shutdown()


def _connect(ray: Any, backend: BuildBackend, num_cpus: int) -> bool:
    """Open a Ray session unless one is open; whether this call opened it."""
    from lstm_planner_core.dataset import DatasetError
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no prompt, nothing sent home
    common = {"logging_level": logging.WARNING, "log_to_driver": False}
    try:
        if backend.address:
            ray.init(address=backend.address, **common)
        else:  # "local": never join a cluster by accident (RAY_ADDRESS, a running head)
            ray.init(address="local", num_cpus=max(1, num_cpus), include_dashboard=False,
                     **common)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = backend.address or "a local instance"
        raise DatasetError(f"cannot start or reach Ray ({where}): {exc}") from exc
    return True


def _drive(ray: Any, backend: BuildBackend, build: _Build, pending: list[_ShardTask],
           should_cancel: Callable[[], bool]) -> bool:
    """Submit one task per map, write the shards as they come back; True if cancelled."""
    from lstm_planner_core.dataset import DatasetError, write_shard
    board = ray.remote(num_cpus=0)(_ProgressBoard).remote()
    remote = ray.remote(num_cpus=1, max_retries=backend.max_retries)(plan_shard)
    in_flight = {remote.remote(task, board): task for task in pending}
    cancelled = False
    try:
        while in_flight:
            done, _ = ray.wait(list(in_flight), num_returns=len(in_flight), timeout=_POLL_S)
            for index, pairs_done in ray.get(board.take.remote()).items():
                if index not in build.entries:
                    build.on_pairs(index, pairs_done)
            for ref in done:
                task = in_flight.pop(ref)
                shard = ray.get(ref)
                if shard is not None and task.index not in build.entries:
                    build.on_shard(write_shard(task, shard))
            if should_cancel():
                cancelled = True
                break
    except KeyboardInterrupt:
        cancelled = True
    except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
            ray.exceptions.RaySystemError) as exc:
        raise DatasetError(f"a Ray worker died {backend.max_retries + 1} times on one map "
                           "(killed or out of memory?); finished shards are kept, run the "
                           "build again to resume") from exc
    finally:
        for ref in in_flight:  # cancelled, interrupted or failed: stop the maps still running
            ray.cancel(ref)
        ray.kill(board)
    return cancelled


__all__ = ["BACKENDS", "BuildBackend", "plan_shard", "run_ray"]
