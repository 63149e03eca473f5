"""The one place that owns the transform between a map's world frame and the network frame.

The networks always see a ``NET_SIZE_CELLS`` x ``NET_SIZE_CELLS`` (100 x 100) image of a square
window in normalised coordinates ``[-1, 1]^2``. For a map of any size, resolution and origin:

- the window is the smallest square of whole map cells that holds the map, with the map centred
  in it (the left/bottom padding is ``(side - width) // 2`` cells) and the padding blocked;
- the window's ``side_cells`` map cells are resampled onto 100 network cells by max-pooling the
  blocked mask: network cell ``j`` covers window cells ``[j * side / 100, (j + 1) * side / 100)``
  and is blocked when *any* map cell overlapping it is blocked (or is padding), so no obstacle
  vanishes, for integer and non-integer ratios alike (and a small map is upsampled the same way);
- coordinates are normalised as ``net = (world - centre) / half_side``.

For the paper's maps ([-1, 1]^2 m at 0.02 m, 100 x 100 cells) the window is the map, the centre
is (0, 0) and ``half_side`` is 1 m, so the transform is the identity on coordinates, bit for bit,
and the image equals the blocked mask.

Arrays: world points are float64 ``[..., 2]`` (x, y) in metres; network points are float64
``[..., 2]`` in normalised units; images are float32 ``[rows (y), cols (x)]`` with row 0 at the
smallest y (the grid's convention), 1.0 = blocked and 0.0 = free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.validate import require_int

NET_SIZE_CELLS = 100
"""Edge length of the network's input image, in network cells."""


class FrameError(LstmPlannerError, ValueError):
    """Raised for a mask or point array that does not fit the frame."""


@dataclass(frozen=True)
class NetworkFrame:
    """The square window of one map geometry and its transform to the network frame.

    Build it with :meth:`for_map`; it depends only on the map's shape, resolution and origin.

    Attributes:
        map_shape_cells: ``(rows, cols)`` of the map grid.
        resolution_m: map cell edge (metres).
        origin_xy_m: world position of the corner of map cell (0, 0) (metres).
        side_cells: edge of the square window in map cells (``max(rows, cols)``).
        pad_cells: ``(x, y)`` padding cells before the map's first column / row in the window.
        centre_xy_m: world position of the window's centre (metres), network (0, 0).
        half_side_m: half the window's edge (metres), one network unit.
        net_size_cells: edge of the network image (100).
    """

    map_shape_cells: tuple[int, int]
    resolution_m: float
    origin_xy_m: tuple[float, float]
    side_cells: int
    pad_cells: tuple[int, int]
    centre_xy_m: tuple[float, float]
    half_side_m: float
    net_size_cells: int = NET_SIZE_CELLS

    @classmethod
    def for_map(cls, occupancy: OccupancyMap,
                net_size_cells: int = NET_SIZE_CELLS) -> "NetworkFrame":
        """The frame of ``occupancy``'s geometry (its values do not matter)."""
        rows, cols = occupancy.height_cells, occupancy.width_cells
        require_int(net_size_cells, "net_size_cells", FrameError)
        side = max(rows, cols)
        pad_x, pad_y = (side - cols) // 2, (side - rows) // 2
        res = occupancy.resolution_m
        x0, y0 = occupancy.origin_xy_m
        half_side = side * res / 2.0
        # Written as origin + offset so that the paper's map gives exactly (0.0, 0.0).
        centre = (x0 + (side / 2.0 - pad_x) * res, y0 + (side / 2.0 - pad_y) * res)
        return cls(map_shape_cells=(rows, cols), resolution_m=res, origin_xy_m=(x0, y0),
                   side_cells=side, pad_cells=(pad_x, pad_y),
                   centre_xy_m=(float(centre[0]), float(centre[1])),
                   half_side_m=float(half_side), net_size_cells=int(net_size_cells))

    @property
    def net_cell_m(self) -> float:
        """World edge length (metres) of one network cell."""
        return 2.0 * self.half_side_m / self.net_size_cells

    def world_to_net(self, xy_m: np.ndarray) -> np.ndarray:
        """Network coordinates ``[..., 2]`` of world points ``[..., 2]`` (metres)."""
        xy = _points(xy_m)
        return (xy - np.asarray(self.centre_xy_m)) / self.half_side_m

    def net_to_world(self, xy_net: np.ndarray) -> np.ndarray:
        """World points ``[..., 2]`` (metres) of network coordinates ``[..., 2]``."""
        xy = _points(xy_net)
        return xy * self.half_side_m + np.asarray(self.centre_xy_m)

    def length_to_net(self, length_m: float) -> float:
        """A world length (metres) in network units."""
        return float(length_m) / self.half_side_m

    def length_to_world(self, length_net: float) -> float:
        """A network-frame length in metres."""
        return float(length_net) * self.half_side_m

    def image(self, blocked: np.ndarray) -> np.ndarray:
        """The network's input image: float32 ``[100, 100]``, 1 = blocked, 0 = free.

        Args:
            blocked: bool ``[rows, cols]`` blocked mask of the map (``OccupancyMap.blocked``).

        A network cell is blocked when any map cell overlapping it is blocked or lies in the
        padding outside the map.
        """
        mask = np.asarray(blocked)
        if mask.shape != self.map_shape_cells:
            raise FrameError(f"blocked mask has shape {mask.shape}, the frame's map has "
                             f"{self.map_shape_cells}")
        rows, cols = self.map_shape_cells
        # Integral image of the map's blocked cells: sums over any cell rectangle in O(1).
        integral = np.zeros((rows + 1, cols + 1), dtype=np.int64)
        integral[1:, 1:] = np.cumsum(np.cumsum(mask.astype(np.int64), axis=0), axis=1)
        x_lo, x_hi, x_out = self._net_cell_ranges(self.pad_cells[0], cols)
        y_lo, y_hi, y_out = self._net_cell_ranges(self.pad_cells[1], rows)
        count = (integral[y_hi][:, x_hi] - integral[y_lo][:, x_hi]
                 - integral[y_hi][:, x_lo] + integral[y_lo][:, x_lo])
        hit = (count > 0) | y_out[:, None] | x_out[None, :]
        return hit.astype(np.float32)

    def _net_cell_ranges(self, pad: int, length: int
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per network cell along one axis: map-cell range ``[lo, hi)`` (clipped to the map)
        and whether the cell overlaps the padding."""
        j = np.arange(self.net_size_cells, dtype=np.int64)
        n, side = self.net_size_cells, self.side_cells
        lo = (j * side) // n - pad                  # window cell floor(j * side / n)
        hi = -((-(j + 1) * side) // n) - pad        # window cell ceil((j + 1) * side / n)
        outside = (lo < 0) | (hi > length)
        return np.clip(lo, 0, length), np.clip(hi, 0, length), outside


def _points(xy: np.ndarray) -> np.ndarray:
    """``xy`` as float64 ``[..., 2]``, or a clear error."""
    arr = np.asarray(xy, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise FrameError(f"points must have shape [..., 2], got {arr.shape}")
    return arr
