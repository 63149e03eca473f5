"""The conservative cell walk: segment and point checks one at a time in pure Python (OMPL's
validity callbacks call them thousands of times per query), in batches through
``native/cell_walk.c`` where the native library is available (the same verdicts).

Conservative with respect to :func:`lstm_planner_core.collision.segments_blocked`: a segment
is blocked when any cell it touches (closed squares) or any cell within
:data:`CHECK_TOLERANCE_CELL` of it is blocked or outside the grid, so a motion it accepts the
exact check accepts too. The expert's OMPL validators are thin adapters around it.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any, Sequence

import numpy as np
from scipy import ndimage

from lstm_planner_core import native

# Cells within this distance (cell units) of a segment count as touched.
CHECK_TOLERANCE_CELL = 1e-6


class CellWalkChecker:
    """Segment and point checks against a blocked mask: one at a time in pure Python (OMPL's
    callbacks), in batches through ``native/cell_walk.c`` (the same verdicts) where the native
    library is available (:mod:`lstm_planner_core.native`).

    Conservative with respect to :func:`collision.segments_blocked`: a segment is blocked when
    any cell it touches (closed squares) or any cell within ``CHECK_TOLERANCE_CELL`` of it is
    blocked or outside the grid. It walks the cells the segment crosses (Amanatides-Woo) and,
    at every crossing that passes within the tolerance of a grid corner, checks the four cells
    around that corner. A segment whose midpoint has more clearance than its half length is
    accepted in O(1) from a precomputed clearance table. The one-at-a-time checks work on flat
    Python lists (no numpy per call: the callbacks are called thousands of times per query).
    """

    def __init__(self, blocked: np.ndarray, resolution_m: float,
                 origin_xy_m: tuple[float, float]) -> None:
        rows, cols = blocked.shape
        self.cols = cols
        self.rows = rows
        self.res = float(resolution_m)
        self.ox = float(origin_xy_m[0])
        self.oy = float(origin_xy_m[1])
        # Cells padded by one blocked ring, so that outside counts as blocked without bounds
        # checks: cell (c, r) is entry (r + 1) * (cols + 2) + (c + 1).
        padded = np.ones((rows + 2, cols + 2), dtype=bool)
        padded[1:-1, 1:-1] = blocked
        self.stride = cols + 2
        self.cell = padded.ravel().tolist()
        # Corner (i, j) (i in 0..cols, j in 0..rows) is blocked when any of its 4 cells is.
        corner = padded[:-1, :-1] | padded[:-1, 1:] | padded[1:, :-1] | padded[1:, 1:]
        self.corner_stride = cols + 1
        self.corner = corner.ravel().tolist()
        # Lower bound (cells) on the distance from any point of a cell to any blocked square:
        # centre distance to the nearest blocked centre minus sqrt(2).
        centre_dist = ndimage.distance_transform_edt(~padded)
        self._clear_table = np.maximum(centre_dist - math.sqrt(2.0) - 1e-6, 0.0)
        self.clear = self._clear_table.ravel().tolist()
        self._native = _NativeGrid.create(padded, corner, self._clear_table, rows, cols)

    def segments_blocked_batch(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Bool ``[N]``: :meth:`segment_blocked` of each finite segment ``[N, 2] -> [N, 2]``
        (cell coords): one native call where the native library is available; else the
        vectorised clearance test frees what it can and Python walks the rest."""
        a = np.ascontiguousarray(starts, dtype=np.float64).reshape(-1, 2)
        b = np.ascontiguousarray(ends, dtype=np.float64).reshape(-1, 2)
        if self._native is not None:
            return self._native.segments_blocked(a, b)
        hit = np.zeros(a.shape[0], dtype=bool)
        unsure = np.flatnonzero(~self.segments_clearly_free(a, b))
        hit[unsure] = [self.segment_blocked(*p, *q)
                       for p, q in zip(a[unsure].tolist(), b[unsure].tolist())]
        return hit

    def points_blocked_batch(self, points: np.ndarray) -> np.ndarray:
        """Bool ``[N]``: :meth:`point_blocked` of each point ``[N, 2]`` (cell coords)."""
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        if self._native is not None:
            return self._native.points_blocked(p)
        hit = np.zeros(p.shape[0], dtype=bool)
        unsure = np.flatnonzero(~self.segments_clearly_free(p, p))  # a point: length 0
        hit[unsure] = [self.point_blocked(x, y) for x, y in p[unsure].tolist()]
        return hit

    def segments_clearly_free(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Bool ``[N]``: the O(1) test of :meth:`segment_blocked`, vectorised over segments
        ``[N, 2] -> [N, 2]`` (cell coords). True proves a segment free; False decides nothing
        (ask :meth:`segment_blocked`)."""
        a = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
        mid = 0.5 * (a + b)
        half = 0.5 * np.hypot(*(b - a).T)
        inside = ((mid[:, 0] >= 0.0) & (mid[:, 0] < self.cols) & (mid[:, 1] >= 0.0)
                  & (mid[:, 1] < self.rows))
        cx = np.where(inside, mid[:, 0], 0.0).astype(np.intp)
        cy = np.where(inside, mid[:, 1], 0.0).astype(np.intp)
        return inside & (half < self._clear_table[cy + 1, cx + 1])

    def point_blocked(self, cx: float, cy: float) -> bool:
        """Whether a cell within the tolerance of the point (cell coords) is blocked."""
        tol = CHECK_TOLERANCE_CELL
        if not (0.0 <= cx <= self.cols and 0.0 <= cy <= self.rows):
            return True
        fx, fy = math.floor(cx), math.floor(cy)
        if tol < cx - fx < 1.0 - tol and tol < cy - fy < 1.0 - tol:  # the common case
            return self.cell[(fy + 1) * self.stride + fx + 1]
        stride, cell = self.stride, self.cell
        for iy in range(math.floor(cy - tol), math.floor(cy + tol) + 1):
            for ix in range(math.floor(cx - tol), math.floor(cx + tol) + 1):
                if cell[(iy + 1) * stride + ix + 1]:
                    return True
        return False

    def state_valid(self, state: Any) -> bool:
        """OMPL state validity callback (must return a Python bool)."""
        return not self.point_blocked((state[0] - self.ox) / self.res,
                                      (state[1] - self.oy) / self.res)

    def motion_valid(self, s1: Any, s2: Any) -> bool:
        """OMPL motion validity: the segment between two states is free."""
        ox, oy, res = self.ox, self.oy, self.res
        return not self.segment_blocked((s1[0] - ox) / res, (s1[1] - oy) / res,
                                        (s2[0] - ox) / res, (s2[1] - oy) / res)

    def segment_blocked(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Whether the segment (cell coords) comes within the tolerance of a blocked cell."""
        # The end first: most rejected RRT extensions end inside an obstacle.
        if self.point_blocked(x1, y1) or self.point_blocked(x0, y0):
            return True
        dx, dy = x1 - x0, y1 - y0
        mx, my = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        half = 0.5 * math.sqrt(dx * dx + dy * dy)
        stride = self.stride
        if half < self.clear[(int(my) + 1) * stride + int(mx) + 1]:
            return False
        tol = CHECK_TOLERANCE_CELL
        cell, corner, cstride = self.cell, self.corner, self.corner_stride
        ix, iy = math.floor(x0), math.floor(y0)
        inf = math.inf
        if dx > 0.0:
            step_x, t_dx, t_x = 1, 1.0 / dx, (ix + 1 - x0) / dx
        elif dx < 0.0:
            step_x, t_dx, t_x = -1, -1.0 / dx, (ix - x0) / dx
        else:
            step_x, t_dx, t_x = 0, inf, inf
        if dy > 0.0:
            step_y, t_dy, t_y = 1, 1.0 / dy, (iy + 1 - y0) / dy
        elif dy < 0.0:
            step_y, t_dy, t_y = -1, -1.0 / dy, (iy - y0) / dy
        else:
            step_y, t_dy, t_y = 0, inf, inf
        while True:
            if t_x <= t_y:
                if t_x > 1.0:
                    return False
                # Crossing the vertical line at x = ix (+1 when moving right).
                line_x = ix + 1 if step_x > 0 else ix
                y = y0 + t_x * dy
                ry = round(y)
                if abs(y - ry) <= tol and corner[ry * cstride + line_x]:
                    return True
                ix += step_x
                t_x += t_dx
            else:
                if t_y > 1.0:
                    return False
                line_y = iy + 1 if step_y > 0 else iy
                x = x0 + t_y * dx
                rx = round(x)
                if abs(x - rx) <= tol and corner[line_y * cstride + rx]:
                    return True
                iy += step_y
                t_y += t_dy
            if cell[(iy + 1) * stride + ix + 1]:
                return True


def pull_indices(checker: CellWalkChecker, points_cell: Sequence[Sequence[float]]) -> list[int]:
    """Indices of the vertices greedy string pulling keeps of a free polyline (cell coords):
    from each kept vertex, go on while the next vertex is still in straight view.

    The checker is conservative, so every kept segment is free by the exact check; the
    polyline's own segments are taken as they are (they are free by construction). The first
    and last vertex are always kept; an empty polyline keeps nothing.
    """
    if not len(points_cell):
        return []
    keep = [0]
    i = 0
    last = len(points_cell) - 1
    while i < last:
        j = i + 1
        x0, y0 = points_cell[i]
        while j < last and not checker.segment_blocked(x0, y0, *points_cell[j + 1]):
            j += 1
        keep.append(j)
        i = j
    return keep


class _NativeGrid:
    """The tables of a :class:`CellWalkChecker` for ``native/cell_walk.c`` (same verdicts)."""

    class Grid(ctypes.Structure):
        _fields_ = [("cols", ctypes.c_int64), ("rows", ctypes.c_int64),
                    ("stride", ctypes.c_int64), ("corner_stride", ctypes.c_int64),
                    ("tol", ctypes.c_double), ("cell", ctypes.c_void_p),
                    ("corner", ctypes.c_void_p), ("clear", ctypes.c_void_p)]

    def __init__(self, lib: ctypes.CDLL, padded: np.ndarray, corner: np.ndarray,
                 clear: np.ndarray, rows: int, cols: int) -> None:
        self._lib = lib
        # Kept as attributes: the structure holds raw pointers into them.
        self._cell = np.ascontiguousarray(padded, dtype=np.uint8)
        self._corner = np.ascontiguousarray(corner, dtype=np.uint8)
        self._clear = np.ascontiguousarray(clear, dtype=np.float64)
        self._grid = self.Grid(cols, rows, cols + 2, cols + 1, CHECK_TOLERANCE_CELL,
                               self._cell.ctypes.data, self._corner.ctypes.data,
                               self._clear.ctypes.data)
        self._address = ctypes.addressof(self._grid)

    @classmethod
    def create(cls, padded: np.ndarray, corner: np.ndarray, clear: np.ndarray, rows: int,
               cols: int) -> "_NativeGrid | None":
        """The native grid, or None where the native library is unavailable."""
        try:
            lib = native.library()
        except native.NativeUnavailable:
            return None
        return cls(lib, padded, corner, clear, rows, cols)

    def segments_blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        out = np.empty(a.shape[0], dtype=np.uint8)
        self._lib.lp_segments_blocked(self._address, a.shape[0], a.ctypes.data, b.ctypes.data,
                                      out.ctypes.data)
        return out.view(bool)

    def points_blocked(self, p: np.ndarray) -> np.ndarray:
        out = np.empty(p.shape[0], dtype=np.uint8)
        self._lib.lp_points_blocked(self._address, p.shape[0], p.ctypes.data, out.ctypes.data)
        return out.view(bool)
