"""The dataset's settings, errors and typed results (build progress and summary, one shard)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lstm_planner_core.environments import EnvironmentConfig
from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.expert import ExpertConfig
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.queries import QUERY_REGIONS, QueryRegion
from lstm_planner_core.validate import require_finite, require_int

FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
PAIR_SAMPLINGS = QUERY_REGIONS
NODE_FILTERS = ("mode", "resample", "vertices")


class DatasetError(LstmPlannerError, ValueError):
    """A dataset directory that cannot be built into or loaded (mismatch, corruption)."""


@dataclass(frozen=True)
class DatasetConfig:
    """Settings of one dataset build.

    Attributes:
        pairs_per_map: start/goal pairs planned per map (> 0).
        expert: the expert planner's settings (teacher, time cap, clearance...).
        pair_sampling: ``paper`` (start in Cs, goal in Cg), ``anywhere`` (free points) or
            ``mixed`` (the first half of each map's pairs ``paper``, the rest ``anywhere``);
            the aliases ``cs_cg`` and ``free`` are stored as ``paper`` and ``anywhere``.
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
        require_int(self.pairs_per_map, "pairs_per_map", ValueError)
        try:  # the canonical name is stored (and hashed): an alias builds the same dataset
            region = QueryRegion.parse(self.pair_sampling)
        except ValueError:
            raise ValueError(f"pair_sampling must be one of {PAIR_SAMPLINGS}, "
                             f"got {self.pair_sampling!r}") from None
        object.__setattr__(self, "pair_sampling", region.value)
        if self.node_filter not in NODE_FILTERS:
            raise ValueError(f"node_filter must be one of {NODE_FILTERS}, "
                             f"got {self.node_filter!r}")
        require_int(self.resample_nodes, "resample_nodes", ValueError, minimum=2)
        require_int(self.workers, "workers", ValueError, minimum=0)
        require_finite(self.min_pair_distance_m, "min_pair_distance_m", ValueError, at_least=0.0)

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



def _json_default(value: Any) -> Any:
    if hasattr(value, "value"):  # enums
        return value.value
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot serialise {type(value).__name__}")

