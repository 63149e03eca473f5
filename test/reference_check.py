"""An independent reference of the collision rule, for the tests: exact rational arithmetic.

The rule under test (``lstm_planner_core.collision``): a segment collides when it shares a
point with the *closed* square of a blocked cell, or with any cell outside the grid. This module
decides that rule a second way, written apart from the product and sharing none of its code
(the product walks grid-line crossings in floating point, samples the cells between them and
snaps to grid lines within a tolerance; this sweeps columns with :class:`fractions.Fraction`):

- every float is converted to the rational it stores, exactly, and the world -> cell transform
  ``(x - origin) / resolution`` is done in rationals, so a segment through a cell corner passes
  through it exactly, with no tolerance;
- a segment touches the closed column strip ``[i, i + 1]`` for every ``i`` with
  ``i <= u_max`` and ``i + 1 >= u_min``; inside that strip it is a sub-segment whose ``v`` range
  ``[lo, hi]`` meets the closed rows ``j`` with ``j <= hi`` and ``j + 1 >= lo``. Those (i, j)
  are exactly the closed squares the segment shares a point with.

The only product type used is the map itself (its grid, resolution, origin and blocked mask).
It is slow (pure Python rationals), so a cheap, conservative float pre-test frees segments whose
bounding box, widened by a whole cell, holds no blocked cell and lies inside the grid.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from fractions import Fraction

import numpy as np

from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap


class ReferenceGrid:
    """A blocked mask (bool ``[rows, cols]``, row = y) placed in the world by a resolution and
    an origin; decides the closed-square rule exactly."""

    def __init__(self, blocked: np.ndarray, resolution_m: float = 1.0,
                 origin_xy_m: Sequence[float] = (0.0, 0.0)) -> None:
        mask = np.asarray(blocked, dtype=bool)
        if mask.ndim != 2:
            raise ValueError(f"blocked must be 2-D, got shape {mask.shape}")
        self.blocked = mask
        self.rows, self.cols = mask.shape
        self.res = Fraction(float(resolution_m))
        self.ox = Fraction(float(origin_xy_m[0]))
        self.oy = Fraction(float(origin_xy_m[1]))
        self._res_f = float(resolution_m)
        self._origin_f = (float(origin_xy_m[0]), float(origin_xy_m[1]))
        # Summed-area table for the float pre-test.
        table = np.zeros((self.rows + 1, self.cols + 1), dtype=np.int64)
        table[1:, 1:] = mask.astype(np.int64).cumsum(axis=0).cumsum(axis=1)
        self._sat = table

    @classmethod
    def of_map(cls, occupancy: OccupancyMap,
               blocking: BlockingConfig = BlockingConfig()) -> ReferenceGrid:
        return cls(occupancy.blocked(blocking), occupancy.resolution_m, occupancy.origin_xy_m)

    # ------------------------------------------------------------------------ queries

    def segment_blocked(self, p0: Sequence[float], p1: Sequence[float]) -> bool:
        """Whether the world segment p0 -> p1 (metres) touches a blocked or outside cell."""
        coords = [float(v) for v in (*p0, *p1)]
        if not all(math.isfinite(v) for v in coords):
            return True
        if self._clearly_free(*coords):
            return False
        u0, v0 = self._to_cell(coords[0], coords[1])
        u1, v1 = self._to_cell(coords[2], coords[3])
        return self._sweep(u0, v0, u1, v1)

    def point_blocked(self, p: Sequence[float]) -> bool:
        return self.segment_blocked(p, p)

    def path_free(self, path_m: np.ndarray) -> bool:
        """Whether a world polyline ``[T, 2]`` (T >= 1) touches no blocked or outside cell."""
        path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
        if path.shape[0] == 0:
            return False
        if path.shape[0] == 1:
            return not self.point_blocked(path[0])
        return not any(self.segment_blocked(a, b)
                       for a, b in zip(path[:-1].tolist(), path[1:].tolist()))

    def segments_blocked(self, starts_m: Iterable, ends_m: Iterable) -> np.ndarray:
        return np.array([self.segment_blocked(a, b) for a, b in zip(starts_m, ends_m)],
                        dtype=bool)

    # ----------------------------------------------------------------------- internals

    def _to_cell(self, x: float, y: float) -> tuple[Fraction, Fraction]:
        return (Fraction(x) - self.ox) / self.res, (Fraction(y) - self.oy) / self.res

    def _clearly_free(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Float pre-test, conservative by a whole cell: no blocked cell anywhere near the
        segment's bounding box, and the box well inside the grid."""
        ox, oy = self._origin_f
        res = self._res_f
        us = ((x0 - ox) / res, (x1 - ox) / res)
        vs = ((y0 - oy) / res, (y1 - oy) / res)
        c0, c1 = math.floor(min(us)) - 1, math.floor(max(us)) + 1
        r0, r1 = math.floor(min(vs)) - 1, math.floor(max(vs)) + 1
        if c0 < 1 or r0 < 1 or c1 > self.cols - 2 or r1 > self.rows - 2:
            return False            # near the border: the exact sweep decides
        t = self._sat
        count = t[r1 + 1, c1 + 1] - t[r0, c1 + 1] - t[r1 + 1, c0] + t[r0, c0]
        return int(count) == 0

    def _sweep(self, u0: Fraction, v0: Fraction, u1: Fraction, v1: Fraction) -> bool:
        u_lo, u_hi = min(u0, u1), max(u0, u1)
        # Columns whose closed strip [i, i + 1] meets [u_lo, u_hi]: ceil(u_lo) - 1 .. floor(u_hi).
        first, last = math.ceil(u_lo) - 1, math.floor(u_hi)
        if first < 0 or last >= self.cols:
            return True
        for i in range(first, last + 1):
            a, b = max(Fraction(i), u_lo), min(Fraction(i + 1), u_hi)
            if u0 == u1:
                lo, hi = min(v0, v1), max(v0, v1)
            else:
                slope = (v1 - v0) / (u1 - u0)
                va, vb = v0 + (a - u0) * slope, v0 + (b - u0) * slope
                lo, hi = min(va, vb), max(va, vb)
            row_first, row_last = math.ceil(lo) - 1, math.floor(hi)
            if row_first < 0 or row_last >= self.rows:
                return True
            if self.blocked[row_first:row_last + 1, i].any():
                return True
        return False


def reference_path_free(occupancy: OccupancyMap, path_m: np.ndarray,
                        blocking: BlockingConfig = BlockingConfig()) -> bool:
    """Whether a world polyline is free of ``occupancy``'s blocked cells, by the reference."""
    return ReferenceGrid.of_map(occupancy, blocking).path_free(path_m)
