"""Worker processes: their lifetime (they die with the builder) and their shared state.

On Linux each worker sets a parent-death signal (``PR_SET_PDEATHSIG``, SIGKILL) as it starts,
and everywhere a watcher thread exits the worker once its parent process is gone. The pool's
progress queue and cancel event live in :data:`_WORKER_STATE` (set by :func:`_init_worker` in
a spawn worker, or by the in-process path of :mod:`lstm_planner_core.dataset.build`).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any

# prctl(2) option: the signal a process gets when the thread that created it exits.
_PR_SET_PDEATHSIG = 1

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

