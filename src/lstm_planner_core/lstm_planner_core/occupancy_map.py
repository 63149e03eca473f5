"""The core map type: an int8 occupancy grid with resolution and origin (REP 103, no ROS).

Conventions follow nav_msgs/OccupancyGrid: ``grid[row, col]`` with rows along +y and columns
along +x, row 0 at the origin; values are -1 (unknown) or 0..100 (occupancy probability in
percent). World coordinates are metres in the map frame; cell coordinates are continuous,
cell ``(col, row)`` spans ``[col, col + 1) x [row, row + 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lstm_planner_core.errors import LstmPlannerError

UNKNOWN = -1
DEFAULT_OCCUPIED_THRESHOLD = 65


class MapError(LstmPlannerError, ValueError):
    """Raised for a map that cannot be used (bad shape, resolution, origin or values)."""


@dataclass(frozen=True)
class BlockingConfig:
    """How occupancy values become blocked cells.

    Attributes:
        occupied_threshold: a cell with value >= this (0..100) is blocked.
        unknown_is_obstacle: whether unknown (-1) cells are blocked.
        robot_radius_m: obstacles are inflated by this radius (metres, >= 0).
    """

    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD
    unknown_is_obstacle: bool = True
    robot_radius_m: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.occupied_threshold <= 100:
            raise MapError(f"occupied_threshold must be in 0..100, got {self.occupied_threshold}")
        if not np.isfinite(self.robot_radius_m) or self.robot_radius_m < 0.0:
            raise MapError(f"robot_radius_m must be finite and >= 0, got {self.robot_radius_m}")


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """An occupancy grid in a world frame.

    Attributes:
        grid: int8 array ``[rows (y), cols (x)]``, -1 unknown, 0..100 occupancy.
        resolution_m: cell edge length in metres (> 0).
        origin_xy_m: world position (x, y) of the corner of cell (0, 0), metres.
        frame_id: the frame the map lives in (``map`` by default).
    """

    grid: np.ndarray
    resolution_m: float
    origin_xy_m: tuple[float, float] = (0.0, 0.0)
    frame_id: str = "map"
    _blocked_cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        grid = np.asarray(self.grid)
        if grid.ndim != 2 or grid.shape[0] == 0 or grid.shape[1] == 0:
            raise MapError(f"grid must be a non-empty 2-D array, got shape {grid.shape}")
        if grid.dtype != np.int8:
            if not np.issubdtype(grid.dtype, np.integer):
                raise MapError(f"grid must hold integers, got dtype {grid.dtype}")
            grid = grid.astype(np.int8)
        if grid.min() < -1 or grid.max() > 100:
            raise MapError("grid values must be -1 (unknown) or 0..100")
        resolution = float(self.resolution_m)
        if not np.isfinite(resolution) or resolution <= 0.0:
            raise MapError(f"resolution_m must be finite and > 0, got {self.resolution_m}")
        origin = (float(self.origin_xy_m[0]), float(self.origin_xy_m[1]))
        if not all(np.isfinite(origin)):
            raise MapError(f"origin must be finite, got {self.origin_xy_m}")
        grid = np.ascontiguousarray(grid)
        grid.setflags(write=False)
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "resolution_m", resolution)
        object.__setattr__(self, "origin_xy_m", origin)

    @property
    def height_cells(self) -> int:
        """Number of rows (y)."""
        return int(self.grid.shape[0])

    @property
    def width_cells(self) -> int:
        """Number of columns (x)."""
        return int(self.grid.shape[1])

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """World bounds ``(x_min, x_max, y_min, y_max)`` in metres."""
        x0, y0 = self.origin_xy_m
        return (x0, x0 + self.width_cells * self.resolution_m,
                y0, y0 + self.height_cells * self.resolution_m)

    def world_to_cell(self, xy_m: np.ndarray) -> np.ndarray:
        """Continuous cell coordinates ``[..., 2]`` (col, row) of world points ``[..., 2]`` (m).

        Points too far out for float64 cells come back as +-inf, which every check treats as
        outside the map (so no overflow warning: that is the expected answer)."""
        xy = np.asarray(xy_m, dtype=np.float64)
        with np.errstate(over="ignore"):
            return (xy - np.asarray(self.origin_xy_m)) / self.resolution_m

    def cell_to_world(self, cell_xy: np.ndarray) -> np.ndarray:
        """World points ``[..., 2]`` (m) of continuous cell coordinates ``[..., 2]`` (col, row).

        Integer indices give the cell corner; add 0.5 for the cell centre.
        """
        cells = np.asarray(cell_xy, dtype=np.float64)
        return cells * self.resolution_m + np.asarray(self.origin_xy_m)

    def contains(self, xy_m: np.ndarray) -> np.ndarray:
        """Boolean ``[...]``: whether each world point ``[..., 2]`` lies inside the map."""
        cells = self.world_to_cell(xy_m)
        with np.errstate(invalid="ignore"):
            return ((cells[..., 0] >= 0) & (cells[..., 0] < self.width_cells)
                    & (cells[..., 1] >= 0) & (cells[..., 1] < self.height_cells))

    def blocked(self, config: BlockingConfig = BlockingConfig()) -> np.ndarray:
        """Boolean ``[rows, cols]`` mask of blocked cells under ``config`` (cached, read-only).

        A cell is blocked when its value >= the occupied threshold, or it is unknown and unknown
        is an obstacle; blocked cells are then inflated by the robot radius (every cell whose
        centre is within the radius of a blocked cell's centre becomes blocked).
        """
        key = (config.occupied_threshold, config.unknown_is_obstacle, config.robot_radius_m)
        cached = self._blocked_cache.get(key)
        if cached is not None:
            return cached
        mask = self.grid >= config.occupied_threshold
        if config.unknown_is_obstacle:
            mask = mask | (self.grid == UNKNOWN)
        radius_cells = config.robot_radius_m / self.resolution_m
        if radius_cells > 0.0:
            mask = inflate(mask, radius_cells)
        mask = np.ascontiguousarray(mask)
        mask.setflags(write=False)
        self._blocked_cache[key] = mask
        return mask

    def with_grid(self, grid: np.ndarray) -> "OccupancyMap":
        """A copy of this map with another grid of any shape (same resolution, origin, frame)."""
        return OccupancyMap(grid, self.resolution_m, self.origin_xy_m, self.frame_id)


def inflate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Dilate a boolean mask ``[rows, cols]`` by a disc of ``radius_cells`` (centre distance)."""
    reach = int(np.floor(radius_cells))
    if reach <= 0:
        return mask.copy()
    out = mask.copy()
    rows, cols = mask.shape
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            if (dx == 0 and dy == 0) or dx * dx + dy * dy > radius_cells * radius_cells:
                continue
            src = mask[max(0, -dy):rows - max(0, dy), max(0, -dx):cols - max(0, dx)]
            out[max(0, dy):rows - max(0, -dy), max(0, dx):cols - max(0, -dx)] |= src
    return out
