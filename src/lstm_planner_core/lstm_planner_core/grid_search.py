"""The planner's complete, deterministic search on the blocked grid, with string pulling.

A* over the centres of 8-connected free cells; a diagonal move needs both cells beside it free,
so every move is free under the exact closed-square rule of :mod:`lstm_planner_core.collision`
(a diagonal between two centres passes through the corner the four cells share). A continuous
free path crosses from cell to cell through shared edges or fully free corners, so the search
finds a path exactly when one exists: NO_PATH is a proof, not a give-up. The path is a shortest
8-connected one (octile heuristic, admissible and consistent); it is then reduced to the
centres where it turns and pulled tight (from each kept point, on to the next point while the
straight segment to it stays free under a conservative cell walk).

Connected components of the free cells (4-connectivity, the rule's own) are labelled once per
map, so a query between two components is answered NO_PATH without a search.

The C kernel (``native/grid_search.c``) holds a per-map workspace that every query reuses; the
pure-Python version here is the reference and the fallback where no C compiler is found: plain
A* with the kernel's costs and tie-breaking rule, where the kernel runs jump point search by
default (A* on request). Both find grid paths of the optimal cost, but among equal-cost grid
paths they may pick different ones, whose pulled lengths differ slightly (and the network
policy, which counts expansions, may then decide differently); the Python one is much slower.
Neither is thread-safe on one instance: :class:`GridSearch` serialises its queries with a lock.

All coordinates here are continuous *cell* coordinates ``(col, row)``.
"""

from __future__ import annotations

import ctypes
import enum
import heapq
import math
import threading
import time
import weakref
from dataclasses import dataclass
from typing import cast

import numpy as np
from scipy import ndimage

from lstm_planner_core import native
from lstm_planner_core.cell_walk import CellWalkChecker, pull_indices

_SQRT2 = float(np.float32(math.sqrt(2.0)))
# lp_search_* return codes.
_NO_PATH, _TIMEOUT, _ERROR = 0, -1, -2


class SearchMethod(enum.IntEnum):
    """How the C kernel searches (the same path lengths; the Python fallback is A*)."""

    ASTAR = 0
    JUMP_POINT = 1


class SearchStatus(enum.Enum):
    """Outcome of one grid search."""

    FOUND = "found"
    NO_PATH = "no_path"
    TIMEOUT = "timeout"


@dataclass(frozen=True)
class SearchResult:
    """One search's answer.

    Attributes:
        status: FOUND, NO_PATH (proven: start and goal are not connected) or TIMEOUT.
        path_cell: float64 ``[T, 2]`` pulled path in cell coordinates, the query's start first
            and goal last (T >= 2); ``[0, 2]`` unless FOUND.
        expanded: cells the search expanded (0 when the components decided).
    """

    status: SearchStatus
    path_cell: np.ndarray
    expanded: int


def _empty() -> np.ndarray:
    return np.zeros((0, 2))


class GridSearch:
    """The complete search of one blocked mask (bool ``[rows, cols]``, True = blocked)."""

    def __init__(self, blocked: np.ndarray, use_native: bool = True,
                 method: SearchMethod = SearchMethod.JUMP_POINT) -> None:
        mask = np.ascontiguousarray(blocked, dtype=bool)
        if mask.ndim != 2 or mask.size == 0:
            raise ValueError(f"blocked must be a non-empty 2-D mask, got shape {mask.shape}")
        self.rows, self.cols = mask.shape
        self.method = SearchMethod(method)
        self._lock = threading.Lock()
        labels, _ = ndimage.label(~mask)          # 4-connectivity: the rule's connectivity
        self._labels = labels.astype(np.int32, copy=False)
        # Exactly one of the kernel (_lib, _handle) and the Python search (_python) is set.
        self._lib: ctypes.CDLL | None = None
        self._handle: int | None = None
        self._python: _PythonSearch | None = None
        if use_native:
            try:
                self._lib = native.library()
            except native.NativeUnavailable:
                self._lib = None
        if self._lib is not None:
            handle = self._lib.lp_search_new(mask.view(np.uint8).ctypes.data, self.rows,
                                             self.cols)
            if not handle:
                raise MemoryError(f"cannot allocate the search workspace of a "
                                  f"{self.rows}x{self.cols} map")
            self._handle = int(handle)
            self._finalizer = weakref.finalize(self, self._lib.lp_search_free, self._handle)
        else:
            self._python = _PythonSearch(mask)

    @property
    def native(self) -> bool:
        """Whether the C kernel serves this instance."""
        return self._handle is not None

    @property
    def labels(self) -> np.ndarray:
        """int32 ``[rows, cols]`` free-region labels (4-connected; 0 = blocked)."""
        return self._labels

    @property
    def nbytes(self) -> int:
        """Approximate memory held (bytes): labels and the search workspace."""
        padded = (self.rows + 2) * (self.cols + 2)
        return int(self._labels.nbytes + 17 * padded)

    def connected(self, a_cell: np.ndarray, b_cell: np.ndarray) -> bool:
        """Whether the free cells holding points ``a`` and ``b`` are connected."""
        ca, ra = int(math.floor(a_cell[0])), int(math.floor(a_cell[1]))
        cb, rb = int(math.floor(b_cell[0])), int(math.floor(b_cell[1]))
        la, lb = self._labels[ra, ca], self._labels[rb, cb]
        return bool(la != 0 and la == lb)

    def plan(self, start_cell: np.ndarray, goal_cell: np.ndarray,
             time_limit_s: float) -> SearchResult:
        """Shortest 8-connected path between the cells of two free points, pulled tight.

        Args:
            start_cell: (col, row) of the start, inside the grid, in a free cell.
            goal_cell: (col, row) of the goal, likewise.
            time_limit_s: wall time for the search; TIMEOUT past it.
        """
        sx, sy = float(start_cell[0]), float(start_cell[1])
        gx, gy = float(goal_cell[0]), float(goal_cell[1])
        if not self.connected(start_cell, goal_cell):
            return SearchResult(SearchStatus.NO_PATH, _empty(), 0)
        with self._lock:
            if self._python is not None:
                return self._python.plan(sx, sy, gx, gy, time_limit_s)
            lib = cast(ctypes.CDLL, self._lib)
            n = lib.lp_search_plan(self._handle, sx, sy, gx, gy, time_limit_s,
                                   int(self.method))
            expanded = int(lib.lp_search_expanded(self._handle))
            if n > 0:
                ptr = ctypes.cast(lib.lp_search_points(self._handle),
                                  ctypes.POINTER(ctypes.c_double))
                points = np.ctypeslib.as_array(ptr, shape=(n, 2)).copy()
                return SearchResult(SearchStatus.FOUND, points, expanded)
        if n == _TIMEOUT:
            return SearchResult(SearchStatus.TIMEOUT, _empty(), expanded)
        if n == _ERROR:
            raise MemoryError("the grid search ran out of memory")
        return SearchResult(SearchStatus.NO_PATH, _empty(), expanded)

    def plan_many(self, starts_cell: np.ndarray, goals_cell: np.ndarray,
                  time_limit_s: float) -> list[SearchResult]:
        """:meth:`plan` of every query ``[N, 2] -> [N, 2]`` (each with its own time limit), in
        one call of the C kernel: the same results as one by one."""
        a = np.ascontiguousarray(starts_cell, dtype=np.float64).reshape(-1, 2)
        b = np.ascontiguousarray(goals_cell, dtype=np.float64).reshape(-1, 2)
        n = a.shape[0]
        if self._handle is None or n == 0:
            return [self.plan(p, q, time_limit_s) for p, q in zip(a, b)]
        ia, ib = np.floor(a).astype(np.intp), np.floor(b).astype(np.intp)
        la = self._labels[ia[:, 1], ia[:, 0]]
        lb = self._labels[ib[:, 1], ib[:, 0]]
        rows = np.flatnonzero((la != 0) & (la == lb))
        results = [SearchResult(SearchStatus.NO_PATH, _empty(), 0)] * n
        if rows.size == 0:
            return results
        sa, sb = np.ascontiguousarray(a[rows]), np.ascontiguousarray(b[rows])
        counts = np.empty(rows.size, dtype=np.int64)
        expanded = np.empty(rows.size, dtype=np.int64)
        lib = cast(ctypes.CDLL, self._lib)
        with self._lock:
            total = lib.lp_search_plan_many(self._handle, rows.size, sa.ctypes.data,
                                            sb.ctypes.data, time_limit_s, int(self.method),
                                            counts.ctypes.data, expanded.ctypes.data)
            if total == _ERROR:
                raise MemoryError("the grid search ran out of memory")
            points = np.zeros((0, 2))
            if total > 0:
                ptr = ctypes.cast(lib.lp_search_batch_points(self._handle),
                                  ctypes.POINTER(ctypes.c_double))
                points = np.ctypeslib.as_array(ptr, shape=(total, 2)).copy()
        offset = 0
        for i, m, e in zip(rows.tolist(), counts.tolist(), expanded.tolist()):
            if m > 0:
                results[i] = SearchResult(SearchStatus.FOUND, points[offset:offset + m], e)
                offset += m
            else:
                status = SearchStatus.TIMEOUT if m == _TIMEOUT else SearchStatus.NO_PATH
                results[i] = SearchResult(status, _empty(), e)
        return results

    def pull(self, points_cell: np.ndarray) -> np.ndarray:
        """Indices of the points kept by string pulling of a free polyline ``[T, 2]``."""
        pts = np.ascontiguousarray(points_cell, dtype=np.float64).reshape(-1, 2)
        with self._lock:
            if self._python is not None:
                return self._python.pull(pts)
            keep = np.empty(pts.shape[0], dtype=np.int64)
            m = cast(ctypes.CDLL, self._lib).lp_search_pull(self._handle, pts.shape[0],
                                                            pts.ctypes.data, keep.ctypes.data)
            return keep[:m]

    def segment_blocked(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """The pulling's conservative check of one segment (cell coordinates; a point when
        both ends are equal)."""
        if self._python is not None:
            return self._python.segment_blocked(x0, y0, x1, y1)
        with self._lock:
            return bool(cast(ctypes.CDLL, self._lib).lp_search_segment_blocked(
                self._handle, x0, y0, x1, y1))

    def segments_blocked(self, starts_cell: np.ndarray, ends_cell: np.ndarray) -> np.ndarray:
        """Bool ``[N]``: the pulling's conservative check of segments ``[N, 2] -> [N, 2]``."""
        a = np.ascontiguousarray(starts_cell, dtype=np.float64).reshape(-1, 2)
        b = np.ascontiguousarray(ends_cell, dtype=np.float64).reshape(-1, 2)
        if self._python is not None:
            return np.array([self._python.segment_blocked(*p, *q)
                             for p, q in zip(a.tolist(), b.tolist())], dtype=bool)
        out = np.empty(a.shape[0], dtype=np.uint8)
        with self._lock:
            cast(ctypes.CDLL, self._lib).lp_search_segments_blocked(
                self._handle, a.shape[0], a.ctypes.data, b.ctypes.data, out.ctypes.data)
        return out.view(bool)


class _PythonSearch:
    """The pure-Python search: A* with the C kernel's tie-breaking and float32 costs."""

    def __init__(self, blocked: np.ndarray) -> None:
        rows, cols = blocked.shape
        self.rows, self.cols, self.stride = rows, cols, cols + 2
        padded = np.zeros((rows + 2, cols + 2), dtype=bool)
        padded[1:-1, 1:-1] = ~blocked
        self.free = padded.ravel().tolist()
        self._walk = CellWalkChecker(blocked, 1.0, (0.0, 0.0))

    def segment_blocked(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """The conservative cell walk (:class:`CellWalkChecker`, the same rule as the C
        kernel's walk: cells within 1e-6 cells of the segment count as touched)."""
        return self._walk.segment_blocked(x0, y0, x1, y1)

    def pull(self, pts: np.ndarray) -> np.ndarray:
        return np.array(pull_indices(self._walk, pts.tolist()), dtype=np.int64)

    def _astar(self, sc: int, sr: int, gc: int, gr: int,
               time_limit_s: float) -> tuple[list[int] | None, int, bool]:
        """(cells of the path or None, expanded, timed out)."""
        w = self.stride
        f32 = np.float32
        start, goal = (sr + 1) * w + sc + 1, (gr + 1) * w + gc + 1
        steps = (1, -1, w, -w, w + 1, w - 1, -w + 1, -w - 1)
        step_x = (1, -1, 0, 0, 1, -1, 1, -1)
        step_y = (0, 0, 1, -1, 1, 1, -1, -1)
        sides = ((1, w), (-1, w), (1, -w), (-1, -w))

        def octile(x: int, y: int) -> float:
            dx, dy = abs(x - gc), abs(y - gr)
            lo, hi = min(dx, dy), max(dx, dy)
            return float(f32(hi - lo) + f32(_SQRT2) * f32(lo))

        g: dict[int, float] = {start: 0.0}
        parent: dict[int, int] = {start: -1}
        closed: set[int] = set()
        # Heap entries (f, -g, insertion count, node): the C heap's order (f, then larger g);
        # among full ties the C heap's order is its own, the count here is deterministic too.
        heap = [(octile(sc, sr), -0.0, 0, start)]
        count, expanded = 1, 0
        deadline = time.perf_counter() + time_limit_s
        free = self.free
        while heap:
            _, neg_g, _, u = heapq.heappop(heap)
            gu = -neg_g
            if u in closed or gu > g[u]:
                continue
            closed.add(u)
            if u == goal:
                cells = []
                v = goal
                while v != -1:
                    cells.append(v)
                    v = parent[v]
                return cells[::-1], expanded, False
            expanded += 1
            if expanded % 1024 == 1 and time.perf_counter() > deadline:
                return None, expanded, True
            ux, uy = u % w, u // w
            for k in range(8):
                v = u + steps[k]
                if not free[v] or v in closed:
                    continue
                if k >= 4 and not (free[u + sides[k - 4][0]] and free[u + sides[k - 4][1]]):
                    continue
                gv = float(f32(gu) + f32(1.0 if k < 4 else _SQRT2))
                if v in g and gv >= g[v]:
                    continue
                g[v] = gv
                parent[v] = u
                fv = float(f32(gv) + f32(octile(ux + step_x[k] - 1, uy + step_y[k] - 1)))
                heapq.heappush(heap, (fv, -gv, count, v))
                count += 1
        return None, expanded, False

    def plan(self, sx: float, sy: float, gx: float, gy: float,
             time_limit_s: float) -> SearchResult:
        cells, expanded, timed_out = self._astar(math.floor(sx), math.floor(sy), math.floor(gx),
                                                 math.floor(gy), time_limit_s)
        if cells is None:
            status = SearchStatus.TIMEOUT if timed_out else SearchStatus.NO_PATH
            return SearchResult(status, _empty(), expanded)
        w = self.stride
        pts = [(sx, sy)]
        for i, c in enumerate(cells):
            if 0 < i < len(cells) - 1 and c - cells[i - 1] == cells[i + 1] - c:
                continue
            pts.append((c % w - 1 + 0.5, c // w - 1 + 0.5))
        pts.append((gx, gy))
        arr = np.array(pts, dtype=np.float64)
        return SearchResult(SearchStatus.FOUND, arr[self.pull(arr)], expanded)
