"""What a BuildDataset goal may ask for: a dataset *name* inside one data root, bounded work.

Any process on the DDS domain can send the dataset builder a goal, so a goal never names a
path. :func:`dataset_dir` turns a relative dataset name into a directory under the node's data
root and refuses everything that could reach outside it: absolute paths, ``..``, ``~``, hidden
or odd components (only ``[A-Za-z0-9._-]``, not starting with a dot), and a symlink anywhere
below the root (even one pointing back inside). :class:`BuilderLimits` caps the work a goal
may start: workers at the machine's cores, maps and pairs per map at parameters.

No rclpy in here; the node declares the parameters and calls these.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from lstm_planner_core.validate import require_int
from lstm_planner_ros.errors import LstmPlannerRosError

# One path component of a dataset name.
_COMPONENT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")
# Most components in a dataset name ("a/b/c" has 3).
MAX_NAME_DEPTH = 4
DEFAULT_MAX_RANDOM_MAPS = 10_000
DEFAULT_MAX_PAIRS_PER_MAP = 10_000


class DatasetGoalError(LstmPlannerRosError, ValueError):
    """A goal the builder refuses (a name outside the data root, too much work)."""


def default_data_root() -> Path:
    """``$XDG_DATA_HOME/lstm_planner/datasets`` (``~/.local/share/...`` by default)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "lstm_planner" / "datasets"


def prepare_data_root(path: str | os.PathLike | None) -> Path:
    """The data root as an absolute, symlink-free directory, created (mode 0700) if missing.

    Args:
        path: the configured root; empty or None means :func:`default_data_root`.

    Raises:
        DatasetGoalError: it cannot be created, or exists and is not a directory.
    """
    text = str(path).strip() if path is not None else ""
    root = Path(text).expanduser() if text else default_data_root()
    try:
        root.mkdir(mode=0o700, parents=True, exist_ok=True)
        resolved = root.resolve(strict=True)
    except OSError as exc:
        raise DatasetGoalError(f"cannot create the data root {root}: "
                               f"{exc.strerror or exc}") from exc
    if not resolved.is_dir():
        raise DatasetGoalError(f"the data root {root} is not a directory")
    return resolved


def check_dataset_name(name: str) -> tuple[str, ...]:
    """The components of a valid dataset name (``paper_v8``, ``runs/2026/a``).

    Raises:
        DatasetGoalError: empty, absolute, ``..``/``.``/``~``, a hidden or odd component,
            backslashes or NUL, or more than :data:`MAX_NAME_DEPTH` components.
    """
    text = name.strip()
    if not text:
        raise DatasetGoalError("dataset_name is empty: name a dataset inside the data root "
                               "(e.g. 'paper_v8')")
    if text.startswith(("/", "~")) or "\\" in text or "\0" in text:
        raise DatasetGoalError(f"dataset_name {name!r} must be a relative name inside the "
                               "data root, not a path")
    parts = tuple(text.split("/"))
    for part in parts:
        if part in ("", ".", ".."):
            raise DatasetGoalError(f"dataset_name {name!r} may not hold empty, '.' or '..' "
                                   "parts (it must stay inside the data root)")
        if not _COMPONENT.match(part):
            raise DatasetGoalError(f"dataset_name part {part!r} must be letters, digits, '.', "
                                   "'_' or '-', not starting with '.' (at most 128)")
    if len(parts) > MAX_NAME_DEPTH:
        raise DatasetGoalError(f"dataset_name {name!r} has more than {MAX_NAME_DEPTH} parts")
    return parts


def dataset_dir(root: Path, name: str) -> Path:
    """The directory of dataset ``name`` under the prepared ``root`` (not created).

    Raises:
        DatasetGoalError: see :func:`check_dataset_name`; also a symlink, or a file that is
            not a directory, anywhere on the way below the root.
    """
    parts = check_dataset_name(name)
    current = root
    for part in parts:
        current = current / part
        if current.is_symlink():
            raise DatasetGoalError(f"dataset_name {name!r}: {current} is a symlink; the "
                                   "builder follows none below its data root")
        if current.exists() and not current.is_dir():
            raise DatasetGoalError(f"dataset_name {name!r}: {current} exists and is not a "
                                   "directory")
    if os.path.commonpath([str(root), str(current.resolve())]) != str(root):
        raise DatasetGoalError(f"dataset_name {name!r} leads outside the data root")
    return current


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class BuilderLimits:
    """The most work one goal may start.

    Attributes:
        max_workers: worker processes at most (goals asking for more get this many).
        max_random_maps: ``num_random_maps`` at most (larger goals are refused).
        max_pairs_per_map: ``pairs_per_map`` at most (larger goals are refused).
    """

    max_workers: int
    max_random_maps: int = DEFAULT_MAX_RANDOM_MAPS
    max_pairs_per_map: int = DEFAULT_MAX_PAIRS_PER_MAP

    def __post_init__(self) -> None:
        for name in ("max_workers", "max_random_maps", "max_pairs_per_map"):
            require_int(getattr(self, name), name, ValueError)

    def check_counts(self, num_random_maps: int, pairs_per_map: int) -> None:
        """Refuse a goal asking for more maps or pairs than allowed.

        Raises:
            DatasetGoalError: too many maps or pairs per map.
        """
        if num_random_maps > self.max_random_maps:
            raise DatasetGoalError(f"num_random_maps {num_random_maps} is more than "
                                   f"max_random_maps {self.max_random_maps}")
        if pairs_per_map > self.max_pairs_per_map:
            raise DatasetGoalError(f"pairs_per_map {pairs_per_map} is more than "
                                   f"max_pairs_per_map {self.max_pairs_per_map}")

    def workers(self, requested: int) -> int:
        """The workers a goal gets: ``requested`` (0: all allowed), at most ``max_workers``."""
        return self.max_workers if requested <= 0 else min(int(requested), self.max_workers)
