"""Limits on the maps the planner accepts: size, resolution and coordinate range.

Every edge that takes a map from outside (the planner node's ``map`` topic and ``plan_path``
requests, the dataset builder node, ``lstm-planner`` map files) checks it against one
:class:`MapLimits` *before* the grid is copied or decoded, so that a hostile or mistaken map
(100 M cells, a resolution of 1e-45 m, an origin at 1e300 m) is refused with a clear reason
instead of stalling the process, pinning gigabytes or collapsing the map's extent:

- ``max_map_cells``: width * height at most this many cells (default 4096 * 4096 = 16.8 M; a
  Nav2 bringup map has 0.15-1.7 M, and per-map work and memory grow with the cell count);
- ``min_resolution_m`` / ``max_resolution_m``: the cell edge in metres (default 1 mm to 1 km;
  below the minimum, a map's cells are too small for float coordinates to tell apart);
- ``max_abs_coordinate_m``: every corner of the map within this distance of the frame's
  origin on each axis (default 1e7 m), so world <-> cell transforms keep sub-cell precision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lstm_planner_core.occupancy_map import MapError, OccupancyMap
from lstm_planner_core.validate import require_finite, require_int

DEFAULT_MAX_MAP_CELLS = 4096 * 4096
DEFAULT_MIN_RESOLUTION_M = 1e-3
DEFAULT_MAX_RESOLUTION_M = 1e3
DEFAULT_MAX_ABS_COORDINATE_M = 1e7


class MapLimitError(MapError):
    """A map outside the configured :class:`MapLimits` (too large, too fine, too far out)."""


@dataclass(frozen=True)
class MapLimits:
    """What maps are accepted.

    Attributes:
        max_map_cells: most cells (width * height) a map may have (>= 1).
        min_resolution_m: smallest cell edge in metres (> 0).
        max_resolution_m: largest cell edge in metres (>= min_resolution_m).
        max_abs_coordinate_m: largest |x| or |y| of any map corner in metres (> 0).
    """

    max_map_cells: int = DEFAULT_MAX_MAP_CELLS
    min_resolution_m: float = DEFAULT_MIN_RESOLUTION_M
    max_resolution_m: float = DEFAULT_MAX_RESOLUTION_M
    max_abs_coordinate_m: float = DEFAULT_MAX_ABS_COORDINATE_M

    def __post_init__(self) -> None:
        require_int(self.max_map_cells, "max_map_cells", ValueError)
        for name in ("min_resolution_m", "max_resolution_m", "max_abs_coordinate_m"):
            require_finite(getattr(self, name), name, ValueError, above=0.0)
        if self.max_resolution_m < self.min_resolution_m:
            raise ValueError(f"max_resolution_m {self.max_resolution_m} is below "
                             f"min_resolution_m {self.min_resolution_m}")

    def check_size(self, width_cells: int, height_cells: int) -> None:
        """Refuse a map of more than ``max_map_cells`` cells (checked before any decoding).

        Raises:
            MapLimitError: too many cells (or a negative dimension).
        """
        width, height = int(width_cells), int(height_cells)
        if width < 0 or height < 0:
            raise MapLimitError(f"map dimensions must be >= 0, got {width}x{height}")
        cells = width * height
        if cells > self.max_map_cells:
            raise MapLimitError(
                f"map is {width}x{height} = {cells:,} cells, more than max_map_cells "
                f"{self.max_map_cells:,}; downsample it or raise max_map_cells")

    def check_geometry(self, width_cells: int, height_cells: int, resolution_m: float,
                       origin_xy_m: tuple[float, float]) -> None:
        """Refuse a map whose resolution or extent is outside the limits.

        Raises:
            MapLimitError: resolution not finite or outside [min, max], origin not finite, or
                a corner farther out than ``max_abs_coordinate_m``.
        """
        resolution = float(resolution_m)
        if not math.isfinite(resolution) or not (
                self.min_resolution_m <= resolution <= self.max_resolution_m):
            raise MapLimitError(
                f"map resolution {resolution:g} m/cell is outside the accepted "
                f"{self.min_resolution_m:g}..{self.max_resolution_m:g} m/cell")
        ox, oy = float(origin_xy_m[0]), float(origin_xy_m[1])
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise MapLimitError(f"map origin must be finite, got ({ox}, {oy})")
        far = max(abs(ox), abs(oy), abs(ox + int(width_cells) * resolution),
                  abs(oy + int(height_cells) * resolution))
        if far > self.max_abs_coordinate_m:
            raise MapLimitError(
                f"map reaches {far:g} m from its frame's origin, farther than "
                f"{self.max_abs_coordinate_m:g} m (coordinates that large lose sub-cell "
                "precision)")

    def check(self, width_cells: int, height_cells: int, resolution_m: float,
              origin_xy_m: tuple[float, float]) -> None:
        """:meth:`check_size` then :meth:`check_geometry`.

        Raises:
            MapLimitError: the first limit the map breaks.
        """
        self.check_size(width_cells, height_cells)
        self.check_geometry(width_cells, height_cells, resolution_m, origin_xy_m)

    def check_map(self, occupancy: OccupancyMap) -> OccupancyMap:
        """Check a built map; returns it unchanged.

        Raises:
            MapLimitError: see :meth:`check`.
        """
        self.check(occupancy.width_cells, occupancy.height_cells, occupancy.resolution_m,
                   occupancy.origin_xy_m)
        return occupancy
