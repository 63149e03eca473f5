"""SLAM-like maps: what a Nav2 map_server map of a real building looks like.

A building of one of the other families (at metric, robot-sized scales) is drawn inside an
unknown margin, optionally turned by a small angle (walls as staircases), and only part of it is
"explored": free cells of the explored region, the walls a scanner saw from there (thin: one to
a few cells) as occupied, and everything else unknown (-1). Scan noise follows: jagged walls,
wall cells missing (glass, returns lost), isolated speckles, unobserved patches in free space.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from scipy import ndimage

from lstm_planner_core.map_families_built import (
    CorridorsConfig,
    RoomsConfig,
    WarehouseConfig,
    draw_corridors,
    draw_rooms,
    draw_warehouse,
)
from lstm_planner_core.map_families_open import CaveConfig, draw_cave
from lstm_planner_core.map_family_tools import (
    MapFamilyError,
    check_probability,
    check_range,
    largest_component,
    near,
    smooth_noise,
)

Range = tuple[float, float]
SLAM_BASES = ("rooms", "corridors", "warehouse", "cave")


@dataclass(frozen=True)
class SlamConfig:
    """SLAM-like maps (see the module docstring).

    Attributes:
        bases: the families a building is drawn from, from :data:`SLAM_BASES`.
        rooms, corridors, warehouse, cave: the buildings' generators (robot-sized defaults).
        margin: range of the unknown margin around the building, as a share of each side.
        rotated_probability: chance that the building is turned by up to ``max_rotation_deg``.
        max_rotation_deg: the largest turn (degrees).
        complete_probability: chance that the whole building was explored.
        explored_fraction: range of the share of the building's free region that was explored
            otherwise (the explored part's edge is ragged, as where a scanner's range ended).
        wall_seen_cells: inclusive range of the seen walls' thickness (cells).
        wall_noise: range of the chance that a free cell next to a wall reads occupied.
        wall_dropout: range of the chance that a wall cell reads unknown.
        speckle_density: range of the share of free cells read as isolated obstacles.
        unknown_patches: range of the share of free cells left unobserved (small patches).
    """

    bases: tuple[str, ...] = SLAM_BASES
    rooms: RoomsConfig = RoomsConfig(room_side_m=(2.5, 7.0), wall_thickness_m=(0.05, 0.2),
                                     door_width_m=(0.7, 1.2), furniture_fraction=(0.0, 0.05))
    corridors: CorridorsConfig = CorridorsConfig(spacing_m=(4.0, 15.0),
                                                 corridor_width_m=(1.0, 2.5))
    warehouse: WarehouseConfig = WarehouseConfig(scale=(1.0, 1.0))
    cave: CaveConfig = CaveConfig(feature_m=(2.0, 12.0))
    margin: Range = (0.0, 0.15)
    rotated_probability: float = 0.4
    max_rotation_deg: float = 20.0
    complete_probability: float = 0.4
    explored_fraction: Range = (0.4, 0.95)
    wall_seen_cells: tuple[int, int] = (1, 3)
    wall_noise: Range = (0.0, 0.3)
    wall_dropout: Range = (0.0, 0.05)
    speckle_density: Range = (0.0, 0.002)
    unknown_patches: Range = (0.0, 0.03)

    def __post_init__(self) -> None:
        if not self.bases or any(b not in SLAM_BASES for b in self.bases):
            raise MapFamilyError(f"bases must be a non-empty subset of {SLAM_BASES}, "
                             f"got {self.bases!r}")
        check_range("margin", self.margin, high=0.3)
        check_probability("rotated_probability", self.rotated_probability)
        if not 0.0 <= self.max_rotation_deg <= 45.0:
            raise MapFamilyError(f"max_rotation_deg must be in [0, 45], "
                                 f"got {self.max_rotation_deg}")
        check_probability("complete_probability", self.complete_probability)
        check_range("explored_fraction", self.explored_fraction, low=0.05, high=1.0)
        check_range("wall_seen_cells", self.wall_seen_cells, low=1, high=10)
        check_range("wall_noise", self.wall_noise, high=1.0)
        check_range("wall_dropout", self.wall_dropout, high=1.0)
        check_range("speckle_density", self.speckle_density, high=0.1)
        check_range("unknown_patches", self.unknown_patches, high=0.3)


def draw_slam(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
              config: SlamConfig) -> np.ndarray:
    """int8 ``[rows, cols]`` grid (-1 / 0 / 100) of a SLAM-like map (see :class:`SlamConfig`)."""
    rows, cols = shape
    margin = (rng.uniform(*config.margin, size=2) * np.array([rows, cols])).astype(np.int64)
    inner = (rows - 2 * int(margin[0]), cols - 2 * int(margin[1]))
    base = config.bases[int(rng.integers(len(config.bases)))]
    draw: dict[str, tuple[Callable[..., np.ndarray], Any]] = {
        "rooms": (draw_rooms, config.rooms), "corridors": (draw_corridors, config.corridors),
        "warehouse": (draw_warehouse, config.warehouse), "cave": (draw_cave, config.cave)}
    function, base_config = draw[base]
    blocked = np.ones(shape, dtype=bool)
    blocked[margin[0]:margin[0] + inner[0], margin[1]:margin[1] + inner[1]] = function(
        rng, inner, resolution_m, base_config)
    if rng.random() < config.rotated_probability:
        angle = rng.uniform(-config.max_rotation_deg, config.max_rotation_deg)
        blocked = ndimage.rotate(blocked.view(np.uint8), angle, reshape=False, order=0,
                                 mode="constant", cval=1).astype(bool)
    # The explored cells; the parts cut off from the largest region go at the end, with the
    # walls seen only from them.
    explored = ~blocked
    fraction = rng.uniform(*config.explored_fraction)
    if rng.random() >= config.complete_probability and explored.any():
        field = smooth_noise(rng, shape, min(rows, cols) / 3.0)
        field += 0.25 * smooth_noise(rng, shape, max(4.0, min(rows, cols) / 40.0))
        inside = field[explored]
        explored &= field >= np.quantile(inside[:: max(1, inside.size // 200_000)],
                                         1.0 - fraction)
    low, high = (int(c) for c in config.wall_seen_cells)
    seen = near(explored, int(rng.integers(low, high + 1)))
    walls = blocked & seen
    grid = np.full(shape, -1, dtype=np.int8)
    grid[explored] = 0
    grid[walls] = 100
    noise = rng.random(shape, dtype=np.float32)
    jagged = explored & near(walls, 1) & (noise < rng.uniform(*config.wall_noise))
    grid[jagged] = 100
    grid[walls & (noise < rng.uniform(*config.wall_dropout))] = -1
    speckles = explored & (noise > 1.0 - rng.uniform(*config.speckle_density))
    grid[speckles] = 100
    patches = rng.uniform(*config.unknown_patches)
    if patches > 0.0:
        spots = smooth_noise(rng, shape, max(2.0, 0.3 / resolution_m))
        grid[explored & (spots > np.quantile(spots[:: max(1, spots.size // 200_000)],
                                            1.0 - patches))] = -1
    # Free bits cut off from the largest region (by the walls or the noise) were not seen
    # after all, nor were the walls seen only from them.
    free = grid == 0
    region = largest_component(free)
    grid[free & ~region] = -1
    grid[(grid == 100) & ~near(region, high + 1)] = -1
    return grid
