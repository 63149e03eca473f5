"""Procedural generators of the map families robots and benchmarks meet.

``generate(family, seed, size_cells, resolution_m)`` returns an :class:`OccupancyMap` (int8,
-1 unknown, 0 free, 100 occupied, row 0 at the smallest y as in REP 103 / nav_msgs), the same
map for the same arguments. Families (:func:`family_names`):

- ``rooms``: a floor of rooms with doors; ``corridors``: corridor networks with side rooms;
  ``warehouse``: racks and aisles; ``maze``: grid mazes of several corridor widths
  (:mod:`map_families_built`);
- ``clutter``: random cells, boxes and blobs; ``city``: street grids and buildings; ``cave``:
  game-like open regions of thresholded smooth noise (:mod:`map_families_open`);
- ``slam``: a building as a SLAM map shows it: thin noisy walls, unknown outside the explored
  area (:mod:`map_families_slam`).

Every map has one 4-connected free region (the planner's connectivity): free cells outside the
largest region become occupied (unknown in ``slam`` maps, where nothing beyond was seen), so any
two free cells are joined by a free path. A draw whose region holds less than
:data:`MIN_FREE_FRACTION` of the map is drawn again from the next sub-seed. Feature sizes are
metres (each family's config), so the resolution changes how many cells a room or aisle spans;
they are clamped so that even a 32-cell map holds several features.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass
from typing import Any, Callable, Union, cast

import numpy as np

from lstm_planner_core.map_families_built import (
    CorridorsConfig,
    MazeConfig,
    RoomsConfig,
    WarehouseConfig,
    draw_corridors,
    draw_maze,
    draw_rooms,
    draw_warehouse,
)
from lstm_planner_core.map_families_open import (
    CaveConfig,
    CityConfig,
    ClutterConfig,
    draw_cave,
    draw_city,
    draw_clutter,
)
from lstm_planner_core.map_families_slam import SlamConfig, draw_slam
from lstm_planner_core.map_family_tools import MapFamilyError, largest_component
from lstm_planner_core.occupancy_map import OccupancyMap

__all__ = ["CaveConfig", "CityConfig", "ClutterConfig", "CorridorsConfig", "FamilyConfig",
           "MapFamilyError", "MazeConfig", "RoomsConfig", "SlamConfig", "WarehouseConfig",
           "config_summary", "default_config", "describe_family", "family_names", "generate"]

FREE = 0
OCCUPIED = 100
MIN_SIZE_CELLS = 32
MAX_SIZE_CELLS = 4096
MIN_FREE_FRACTION = 0.1
"""A map's connected free region must hold at least this share of its cells."""
MAX_ATTEMPTS = 20

FamilyConfig = Union[RoomsConfig, CorridorsConfig, WarehouseConfig, MazeConfig, ClutterConfig,
                     CityConfig, CaveConfig, SlamConfig]


@dataclass(frozen=True)
class _Family:
    """One family: its config type, its drawing function and a one-line description.

    ``stray_value`` is what free cells outside the largest region become; ``None`` where the
    drawing function already leaves a single region (its result is used as drawn).
    """

    config_type: type
    draw: Callable[..., np.ndarray]
    stray_value: int | None
    description: str


_FAMILIES: dict[str, _Family] = {
    "rooms": _Family(RoomsConfig, draw_rooms, OCCUPIED, "rooms with doors in a jittered grid"),
    "corridors": _Family(CorridorsConfig, draw_corridors, OCCUPIED,
                         "corridor networks with side rooms"),
    "warehouse": _Family(WarehouseConfig, draw_warehouse, OCCUPIED,
                         "storage racks, aisles and cross aisles, open staging areas"),
    "maze": _Family(MazeConfig, draw_maze, OCCUPIED, "grid mazes of several corridor widths"),
    "clutter": _Family(ClutterConfig, draw_clutter, OCCUPIED,
                       "random cells, boxes and blobs"),
    "city": _Family(CityConfig, draw_city, OCCUPIED, "street grids, city blocks, parks"),
    "cave": _Family(CaveConfig, draw_cave, OCCUPIED,
                    "caves and game-like open regions of thresholded smooth noise"),
    "slam": _Family(SlamConfig, draw_slam, None,
                    "buildings as a SLAM map shows them: thin noisy walls, unknown outside"),
}


def family_names() -> tuple[str, ...]:
    """The names of every map family, in a fixed order."""
    return tuple(_FAMILIES)


def describe_family(family: str) -> str:
    """A one-line description of a family."""
    return _family(family).description


def default_config(family: str) -> FamilyConfig:
    """The default config of a family."""
    return _family(family).config_type()


def generate(family: str, seed: int, size_cells: int | tuple[int, int], resolution_m: float,
             config: FamilyConfig | None = None,
             origin_xy_m: tuple[float, float] = (0.0, 0.0),
             frame_id: str = "map") -> OccupancyMap:
    """A seeded map of a family.

    Args:
        family: one of :func:`family_names`.
        seed: any integer >= 0; the same arguments always give the same map.
        size_cells: cells per side, or ``(width_cells, height_cells)``; each in
            ``MIN_SIZE_CELLS..MAX_SIZE_CELLS``.
        resolution_m: metres per cell (the families are tuned for 0.02-0.1).
        config: the family's config (default: :func:`default_config`).
        origin_xy_m: world position of the corner of cell (0, 0), metres.
        frame_id: the map's frame.

    Raises:
        MapFamilyError: an unknown family, a bad size, resolution, seed or config, or no map
            with a large enough connected free region after :data:`MAX_ATTEMPTS` draws.
    """
    spec = _family(family)
    config = spec.config_type() if config is None else config
    if not isinstance(config, spec.config_type):
        raise MapFamilyError(f"family {family!r} takes a {spec.config_type.__name__}, "
                             f"got {type(config).__name__}")
    width, height = _size(size_cells)
    resolution = float(resolution_m)
    if not np.isfinite(resolution) or resolution <= 0.0:
        raise MapFamilyError(f"resolution_m must be finite and > 0, got {resolution_m!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise MapFamilyError(f"seed must be an integer >= 0, got {seed!r}")
    family_key = zlib.crc32(family.encode("utf-8"))
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([int(seed), family_key, attempt])
        drawn = spec.draw(rng, (height, width), resolution, config)
        grid = _finish(drawn, spec.stray_value)
        if np.count_nonzero(grid == FREE) >= MIN_FREE_FRACTION * width * height:
            return OccupancyMap(grid, resolution, origin_xy_m, frame_id)
    raise MapFamilyError(f"no {family} map with a connected free region of at least "
                         f"{MIN_FREE_FRACTION:.0%} of {width}x{height} cells in {MAX_ATTEMPTS} "
                         f"draws (seed {seed}); try another config or size")


def config_summary(config: Any) -> dict[str, Any]:
    """A JSON-ready dict of a config (nested configs as dicts)."""
    return asdict(config)


def _family(name: str) -> _Family:
    try:
        return _FAMILIES[name]
    except KeyError:
        raise MapFamilyError(f"unknown map family {name!r}; expected one of "
                             f"{', '.join(_FAMILIES)}") from None


def _size(size_cells: int | tuple[int, int]) -> tuple[int, int]:
    """``(width, height)`` of a size argument, validated."""
    sides = ((size_cells, size_cells) if np.isscalar(size_cells)
             else tuple(cast(tuple[int, int], size_cells)))
    if len(sides) != 2:
        raise MapFamilyError(f"size_cells must be N or (width, height), got {size_cells!r}")
    out = []
    for side in sides:
        if isinstance(side, bool) or not isinstance(side, (int, np.integer)):
            raise MapFamilyError(f"size_cells must hold whole numbers, got {size_cells!r}")
        if not MIN_SIZE_CELLS <= side <= MAX_SIZE_CELLS:
            raise MapFamilyError(f"each side must be {MIN_SIZE_CELLS}..{MAX_SIZE_CELLS} cells, "
                                 f"got {size_cells!r}")
        out.append(int(side))
    return out[0], out[1]


def _finish(drawn: np.ndarray, stray_value: int | None) -> np.ndarray:
    """int8 grid of a drawing (a blocked mask or a -1/0/100 grid) with one free region."""
    if drawn.dtype == bool:
        grid = np.where(drawn, np.int8(OCCUPIED), np.int8(FREE))
    else:
        grid = drawn.astype(np.int8, copy=False)
    if stray_value is not None:
        free = grid == FREE
        grid[free & ~largest_component(free)] = stray_value
    return grid
