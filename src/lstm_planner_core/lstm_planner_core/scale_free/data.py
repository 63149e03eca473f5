"""Training data of the scale-free network: family maps and the teacher's episodes on them.

Map ``i`` of family ``F`` is ``map_families.generate(F, seed + i, size, resolution_m)`` with the
side drawn log-uniformly from ``[min_size_cells, max_size_cells]`` (a generator seeded with
``(seed, family index, i)``); evaluation uses seeds from :data:`EVALUATION_SEED_BASE` on, which
training never reaches. Per map, ``goals_per_map`` goals each with ``starts_per_goal`` starts
are drawn with :func:`lstm_planner_core.queries.sample_queries` (``anywhere``, pairs), one
teacher field per goal (:mod:`.oracle`) labels the teacher's own recall from every start.

An :class:`EpisodeSet` holds episodes as flat float64 arrays with offsets; the maps' grids are
saved beside them (``.npz``) so a saved set loads without regenerating anything.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence, cast

import numpy as np
from tqdm import tqdm

from lstm_planner_core.map_families import family_names, generate
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.queries import QueryRegion, QuerySamplingError, sample_queries
from lstm_planner_core.scale_free.config import (
    DataConfig,
    NetworkConfig,
    ScaleFreeError,
    config_from_dict,
    config_to_dict,
)
from lstm_planner_core.scale_free.oracle import (
    Episode,
    TeacherOracle,
    octile_cells,
    teacher_episodes,
)

EVALUATION_SEED_BASE = 1_000_000
"""Evaluation maps have seeds from here on; training seeds stay below it."""
TEACHER_HORIZON_STEPS = 4.0
"""The teacher aims up to this many steps' worth of route cells ahead."""
DATA_FORMAT_VERSION = 1


def teacher_horizon(step_cells: float) -> int:
    """Route hops the teacher looks ahead for a step of ``step_cells``."""
    return max(2, int(math.ceil(TEACHER_HORIZON_STEPS * step_cells)))


def step_limit(starts_cell: np.ndarray, goals_cell: np.ndarray, step_cells: float,
               factor: float) -> np.ndarray:
    """int64 ``[N]``: the recall step limit, ``factor`` times the octile distance in steps
    (plus 2), proportional to the query rather than a fixed cap."""
    octile = octile_cells(starts_cell, goals_cell)
    return (np.ceil(factor * octile / step_cells) + 2).astype(np.int64)


@dataclass
class EpisodeSet:
    """Episodes over several maps.

    Attributes:
        map_index: int64 ``[E]`` map of each episode.
        goals_cell: float64 ``[E, 2]`` goal of each episode (cells).
        offsets: int64 ``[E + 1]``: episode ``e``'s steps are rows ``offsets[e]:offsets[e+1]``.
        nodes_cell, targets_cell, previous_cell: float64 ``[S, 2]`` per step (see
            :class:`.oracle.Episode`).
        aims_cell: float64 ``[S, 2]`` the point the network sees as its goal at each step: the
            episode's goal (None is that), or the coarse route's aim
            (:meth:`.coarse_route.CoarseRoutes.aims`) for a network that follows the route.
    """

    map_index: np.ndarray
    goals_cell: np.ndarray
    offsets: np.ndarray
    nodes_cell: np.ndarray
    targets_cell: np.ndarray
    previous_cell: np.ndarray
    aims_cell: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.aims_cell is None:
            self.aims_cell = np.repeat(np.asarray(self.goals_cell, np.float64).reshape(-1, 2),
                                       np.diff(self.offsets), axis=0)

    @property
    def aims(self) -> np.ndarray:
        """:attr:`aims_cell`, float64 ``[S, 2]`` (never None once built)."""
        return cast(np.ndarray, self.aims_cell)

    @classmethod
    def empty(cls) -> "EpisodeSet":
        z = np.zeros((0, 2))
        return cls(np.zeros(0, np.int64), z, np.zeros(1, np.int64), z, z.copy(), z.copy())

    @classmethod
    def of(cls, items: Sequence[tuple[int, np.ndarray, Episode]]) -> "EpisodeSet":
        """A set of (map index, goal ``[2]``, episode) triples."""
        if not items:
            return cls.empty()
        lengths = [len(e.nodes_cell) for _, _, e in items]
        return cls(np.array([m for m, _, _ in items], dtype=np.int64),
                   np.array([g for _, g, _ in items], dtype=np.float64).reshape(-1, 2),
                   np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
                   np.concatenate([e.nodes_cell for _, _, e in items]),
                   np.concatenate([e.targets_cell for _, _, e in items]),
                   np.concatenate([e.previous_cell for _, _, e in items]))

    def __len__(self) -> int:
        return int(self.map_index.shape[0])

    @property
    def steps(self) -> int:
        """Steps over all episodes."""
        return int(self.offsets[-1])

    @property
    def lengths(self) -> np.ndarray:
        """int64 ``[E]`` steps per episode."""
        return np.diff(self.offsets)

    def joined(self, other: "EpisodeSet") -> "EpisodeSet":
        """Both sets' episodes (this one's first)."""
        return EpisodeSet(np.concatenate([self.map_index, other.map_index]),
                          np.concatenate([self.goals_cell, other.goals_cell]),
                          np.concatenate([self.offsets, other.offsets[1:] + self.offsets[-1]]),
                          np.concatenate([self.nodes_cell, other.nodes_cell]),
                          np.concatenate([self.targets_cell, other.targets_cell]),
                          np.concatenate([self.previous_cell, other.previous_cell]),
                          np.concatenate([self.aims, other.aims]))

    def arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """The set as named arrays (for ``.npz`` files and checkpoints)."""
        return {prefix + k: getattr(self, k) for k in
                ("map_index", "goals_cell", "offsets", "nodes_cell", "targets_cell",
                 "previous_cell", "aims_cell")}

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str = "") -> "EpisodeSet":
        """The set of :meth:`arrays` (sets written before aims existed aim at their goals)."""
        aims = arrays.get(prefix + "aims_cell")
        a = {k: np.asarray(arrays[prefix + k]) for k in
             ("map_index", "goals_cell", "offsets", "nodes_cell", "targets_cell",
              "previous_cell")}
        return cls(a["map_index"], a["goals_cell"], a["offsets"], a["nodes_cell"],
                   a["targets_cell"], a["previous_cell"],
                   None if aims is None else np.asarray(aims))

    def with_aims(self, aims_cell: np.ndarray) -> "EpisodeSet":
        """The same episodes seeing ``aims_cell`` float64 ``[S, 2]`` as their goals."""
        aims = np.asarray(aims_cell, dtype=np.float64).reshape(-1, 2)
        if aims.shape[0] != self.steps:
            raise ScaleFreeError(f"{aims.shape[0]} aims for {self.steps} steps")
        return dataclasses.replace(self, aims_cell=aims)


@dataclass
class TrainingData:
    """The maps (``OccupancyMap``, with family names) and the teacher's episodes on them,
    recalled with steps of ``step_cells``."""

    config: DataConfig
    maps: list[OccupancyMap]
    families: list[str]
    episodes: EpisodeSet
    step_cells: float = 3.0


def family_maps(config: DataConfig, seed_base: int = 0, progress: bool = False
                ) -> tuple[list[OccupancyMap], list[str]]:
    """The maps of a data config (``seed_base`` shifts the map seeds: evaluation maps)."""
    maps, families = [], []
    work = [(f, i) for f in config.families for i in range(config.maps_per_family)]
    lo, hi = math.log(config.min_size_cells), math.log(config.max_size_cells)
    for family, i in tqdm(work, desc="maps", disable=not progress, leave=False):
        index = family_names().index(family)
        rng = np.random.default_rng([config.seed + seed_base, index, i])
        size = int(round(math.exp(rng.uniform(lo, hi))))
        size = min(max(size, config.min_size_cells), config.max_size_cells)
        resolution = config.resolution_m
        if config.max_resolution_m is not None:
            resolution = float(math.exp(rng.uniform(math.log(config.resolution_m),
                                                    math.log(config.max_resolution_m))))
        maps.append(generate(family, seed_base + config.seed + i, size, resolution))
        families.append(family)
    return maps, families


def build_training_data(config: DataConfig, network: NetworkConfig,
                        max_steps_factor: float = 3.0, progress: bool = True) -> TrainingData:
    """Maps and the teacher's episodes of a data config (deterministic)."""
    maps, families = family_maps(config, progress=progress)
    items: list[tuple[int, np.ndarray, Episode]] = []
    horizon = teacher_horizon(network.step_cells)
    for m, occupancy in enumerate(tqdm(maps, desc="teacher episodes", disable=not progress)):
        items.extend((m, g, e) for g, e in map_episodes(
            occupancy, config, network.step_cells, horizon, max_steps_factor,
            np.random.default_rng([config.seed, 7, m])))
    return TrainingData(config, maps, families, EpisodeSet.of(items), network.step_cells)


def map_episodes(occupancy: OccupancyMap, config: DataConfig, step_cells: float, horizon: int,
                 max_steps_factor: float, rng: np.random.Generator
                 ) -> list[tuple[np.ndarray, Episode]]:
    """(goal cell ``[2]``, episode) of the teacher's recalls on one map."""
    oracle = TeacherOracle(occupancy, clearance_m=config.clearance_m,
                           clearance_penalty=config.clearance_penalty)
    g, s = config.goals_per_map, config.starts_per_goal
    try:
        starts_m, goals_m = sample_queries(occupancy, oracle.blocked, g * s,
                                           QueryRegion.ANYWHERE, rng,
                                           min_distance_m=config.min_distance_m)
    except QuerySamplingError:          # a small map with few far-apart free pairs: skip it
        return []
    starts = occupancy.world_to_cell(starts_m)
    goals = occupancy.world_to_cell(goals_m)
    out = []
    for k in range(g):
        goal = goals[k * s]
        field = oracle.field(goal)
        group = starts[k * s:(k + 1) * s]
        limits = step_limit(group, np.repeat(goal[None], len(group), 0), step_cells,
                            max_steps_factor)
        for episode in teacher_episodes(field, group, step_cells, horizon, limits):
            if episode is not None:
                out.append((goal, episode))
    return out


def save_training_data(data: TrainingData, path: str | Path) -> Path:
    """Write maps and episodes to one ``.npz`` (compressed)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    shapes = np.array([m.grid.shape for m in data.maps], dtype=np.int64)
    grids = np.concatenate([m.grid.ravel() for m in data.maps])
    meta = {"format_version": DATA_FORMAT_VERSION, "config": config_to_dict(data.config),
            "step_cells": data.step_cells}
    arrays: dict[str, Any] = {
        "meta": np.array(repr(meta)), "shapes": shapes, "grids": grids,
        "resolutions": np.array([m.resolution_m for m in data.maps]),
        "families": np.array(data.families), **data.episodes.arrays("ep_")}
    np.savez_compressed(out, **arrays)
    return out


def load_training_data(path: str | Path) -> TrainingData:
    """Read a file written by :func:`save_training_data`.

    Raises:
        ScaleFreeError: not such a file, or another format version.
    """
    try:
        with np.load(Path(path), allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
        import ast
        meta = ast.literal_eval(str(arrays["meta"]))
    except (KeyError, ValueError, SyntaxError) as exc:
        raise ScaleFreeError(f"{path} is not a scale-free training set: {exc}") from exc
    if meta.get("format_version") != DATA_FORMAT_VERSION:
        raise ScaleFreeError(f"{path}: format version {meta.get('format_version')}, expected "
                             f"{DATA_FORMAT_VERSION}")
    maps, start = [], 0
    for (rows, cols), res in zip(arrays["shapes"].tolist(), arrays["resolutions"].tolist()):
        grid = arrays["grids"][start:start + rows * cols].reshape(rows, cols)
        maps.append(OccupancyMap(grid, res))
        start += rows * cols
    return TrainingData(config_from_dict(DataConfig, meta["config"]), maps,
                        [str(f) for f in arrays["families"]],
                        EpisodeSet.from_arrays(arrays, "ep_"), float(meta.get("step_cells", 3.0)))
