"""ROS domain ids for test sessions: each one held exclusively, all inside 1..101.

DDS maps a domain id to UDP ports; ids 0..101 are the ones that are safe for every participant
count on Linux (higher ids run into the ephemeral port range). Two test sessions (or a test
session and a demo) on one machine must never share an id, or their nodes discover each other.

An id is *held* by an exclusive ``fcntl.flock`` lock on ``<LOCK_DIR>/<id>.lock``. The lock
lives as long as the open file: the kernel drops it when the holder exits, however it exits,
so a killed session never leaks an id. :func:`acquire_domain` tries the ids in 1..101 from a
pid-derived offset and returns the first it can lock; ``scripts/with_env.sh`` takes its ids
under the same files (with flock(1)), so a demo and a test session avoid each other too.
Id 0 (ROS's default, where a user's own nodes live) is never handed out.
"""

from __future__ import annotations

import fcntl
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

FIRST_ID = 1
LAST_ID = 101
# Fixed, not $TMPDIR: DDS domains are machine-wide, so every session must see the same files.
LOCK_DIR = Path("/tmp") / "lstm_planner_ros_domains"


class NoFreeDomain(RuntimeError):
    """Every domain id in FIRST_ID..LAST_ID is held by another session."""


@dataclass
class DomainLease:
    """One held domain id; the id is free again once :meth:`release` runs or the process ends.

    Attributes:
        domain_id: the ROS_DOMAIN_ID this lease holds (FIRST_ID..LAST_ID).
        lock_path: the lock file.
    """

    domain_id: int
    lock_path: Path
    _fd: int | None = field(default=None, repr=False)

    @property
    def held(self) -> bool:
        """Whether the lock is still held by this lease."""
        return self._fd is not None

    def release(self) -> None:
        """Give the id back (closing the file drops the lock); idempotent."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def lock_dir() -> Path:
    """The shared lock directory, created world-writable and sticky (like /tmp itself) so
    that sessions of every user on the machine see each other's ids."""
    try:
        LOCK_DIR.mkdir(mode=0o777, exist_ok=True)
        if LOCK_DIR.stat().st_uid == os.getuid():
            os.chmod(LOCK_DIR, 0o1777)
    except OSError as exc:
        raise NoFreeDomain(f"cannot use the domain lock directory {LOCK_DIR}: {exc}") from exc
    return LOCK_DIR


def _try_lock(path: Path) -> int | None:
    """An fd holding an exclusive lock on ``path``, or None when someone else holds it."""
    try:
        # Read-only is enough for flock, and works on a lock file another user created.
        fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def candidate_ids(offset: int) -> list[int]:
    """Every id of FIRST_ID..LAST_ID once, starting at ``offset`` (wrapped into the range)."""
    count = LAST_ID - FIRST_ID + 1
    return [FIRST_ID + (offset + k) % count for k in range(count)]


def acquire_domain(offset: int | None = None) -> DomainLease:
    """Hold the first free domain id, trying them from ``offset`` (default: the pid).

    Raises:
        NoFreeDomain: all ids are held.
    """
    directory = lock_dir()
    for domain_id in candidate_ids(os.getpid() if offset is None else offset):
        path = directory / f"{domain_id}.lock"
        fd = _try_lock(path)
        if fd is not None:
            return DomainLease(domain_id, path, fd)
    raise NoFreeDomain(f"every ROS domain id in {FIRST_ID}..{LAST_ID} is held (lock files "
                       f"in {directory}); stop another test session or demo")
