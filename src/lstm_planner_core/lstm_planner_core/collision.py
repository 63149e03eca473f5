"""Exact collision checking of points, segments and polylines against a blocked-cell mask.

The rule (one for every case, corner grazing included): a point or segment touches every cell
whose *closed* square contains one of its points. A segment is free only if every cell it
touches is free and inside the grid; so a segment that passes exactly through a grid corner
touches all four cells around it, and one that runs exactly along a grid line touches the cells
on both sides (within a tolerance of 1e-9 cells). This is conservative (a robot grazing an
obstacle's corner collides), exact (no sampling gaps), and vectorised over many segments at
once.

All inputs here are in continuous *cell* coordinates ``(col, row)``; use
:meth:`OccupancyMap.world_to_cell` first, or the ``*_m`` helpers that take world metres.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap

# Segments are processed in chunks so that memory stays bounded for very many long segments.
_CHUNK_CROSSINGS = 100_000
# A coordinate this close (cells) to a grid line counts as on it, so that floating-point error
# in a computed crossing never moves a corner crossing off its corner.
_LINE_TOLERANCE = 1e-9


def _snap_to_lines(v: np.ndarray) -> np.ndarray:
    """Move coordinates within ``_LINE_TOLERANCE`` cells of a grid line onto it."""
    r = np.round(v)
    return np.where(np.abs(v - r) <= _LINE_TOLERANCE, r, v)


def _closed_cells_blocked(blocked: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Whether any cell whose closed square contains each point is blocked or outside.

    Args:
        blocked: bool ``[rows, cols]``.
        pts: float ``[..., 2]`` cell coordinates (col, row); NaN marks padding (never blocked).

    Returns:
        bool ``[...]``.
    """
    shape = pts.shape[:-1]
    flat = pts.reshape(-1, 2)
    pad = np.isnan(flat[:, 0])
    x = _snap_to_lines(np.where(pad, 0.5, flat[:, 0]))
    y = _snap_to_lines(np.where(pad, 0.5, flat[:, 1]))
    fx = np.floor(x).astype(np.intp)
    fy = np.floor(y).astype(np.intp)
    hit = _cell_blocked(blocked, fx, fy)
    # A coordinate exactly on a grid line also belongs to the cell on its other side.
    on_x = np.flatnonzero(x == fx)
    on_y = np.flatnonzero(y == fy)
    hit[on_x] |= _cell_blocked(blocked, fx[on_x] - 1, fy[on_x])
    hit[on_y] |= _cell_blocked(blocked, fx[on_y], fy[on_y] - 1)
    corner = np.intersect1d(on_x, on_y, assume_unique=True)
    hit[corner] |= _cell_blocked(blocked, fx[corner] - 1, fy[corner] - 1)
    return (hit & ~pad).reshape(shape)


def _cell_blocked(blocked: np.ndarray, cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """Bool: whether integer cells (cx, cy) are blocked or outside the grid."""
    rows, cols = blocked.shape
    inside = (cx >= 0) & (cx < cols) & (cy >= 0) & (cy < rows)
    return ~inside | blocked[np.clip(cy, 0, rows - 1), np.clip(cx, 0, cols - 1)]


def points_blocked(blocked: np.ndarray, pts_cell: np.ndarray) -> np.ndarray:
    """Bool ``[N]``: whether each point ``[N, 2]`` (cell coords) touches a blocked cell.

    Non-finite points and points outside the grid count as blocked.
    """
    pts = np.asarray(pts_cell, dtype=np.float64).reshape(-1, 2)
    bad = ~cast(np.ndarray, np.isfinite(pts).all(axis=1))     # an array: reduced over an axis
    safe = np.where(bad[:, None], 0.5, pts)
    return _closed_cells_blocked(blocked, safe) | bad


def segments_blocked(blocked: np.ndarray, starts_cell: np.ndarray,
                     ends_cell: np.ndarray) -> np.ndarray:
    """Bool ``[N]``: whether each segment ``starts[i] -> ends[i]`` touches a blocked cell.

    Args:
        blocked: bool ``[rows, cols]`` blocked mask (cells outside it count as blocked).
        starts_cell: float ``[N, 2]`` segment starts in cell coordinates (col, row).
        ends_cell: float ``[N, 2]`` segment ends in cell coordinates.

    Returns:
        bool ``[N]``; a segment with a non-finite end is blocked.
    """
    p0 = np.asarray(starts_cell, dtype=np.float64).reshape(-1, 2)
    p1 = np.asarray(ends_cell, dtype=np.float64).reshape(-1, 2)
    if p0.shape != p1.shape:
        raise ValueError(f"starts and ends differ in shape: {p0.shape} vs {p1.shape}")
    n = p0.shape[0]
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    bad = ~(np.isfinite(p0).all(axis=1) & np.isfinite(p1).all(axis=1))
    out[bad] = True
    good = np.flatnonzero(~bad)
    if good.size == 0:
        return out
    p0g, p1g = p0[good], p1[good]
    rows, cols = blocked.shape
    # Clip to a band around the grid: anything beyond it is outside (blocked) anyway, and the
    # clipping keeps the number of grid-line crossings bounded.
    lo = np.array([-2.0, -2.0])
    hi = np.array([cols + 2.0, rows + 2.0])
    far = ((p0g < lo) | (p0g > hi) | (p1g < lo) | (p1g > hi)).any(axis=1)
    out[good[far]] = True
    keep = ~far
    good, p0g, p1g = good[keep], p0g[keep], p1g[keep]
    if good.size == 0:
        return out
    lengths = (np.abs(np.floor(p1g) - np.floor(p0g)).sum(axis=1) + 2).astype(np.int64)
    order = np.argsort(lengths, kind="stable")
    start = 0
    while start < order.size:
        k = int(lengths[order[min(order.size - 1, start)]])
        # Grow the chunk while the padded work (chunk size x its longest segment) stays small.
        stop = start + 1
        while stop < order.size:
            k_next = int(lengths[order[stop]])
            if (stop + 1 - start) * k_next > _CHUNK_CROSSINGS:
                break
            k = k_next
            stop += 1
        idx = order[start:stop]
        out[good[idx]] = _segments_blocked_chunk(blocked, p0g[idx], p1g[idx], k)
        start = stop
    return out


def _segments_blocked_chunk(blocked: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                            max_crossings: int) -> np.ndarray:
    """Exact check of segments ``[M, 2] -> [M, 2]`` with at most ``max_crossings`` crossings."""
    d = p1 - p0
    m = p0.shape[0]
    ts = [np.zeros((m, 1)), np.ones((m, 1))]
    steps = np.arange(max_crossings, dtype=np.float64)[None, :]
    for axis in (0, 1):
        a0, a1, da = p0[:, axis:axis + 1], p1[:, axis:axis + 1], d[:, axis:axis + 1]
        first = np.ceil(np.minimum(a0, a1))
        last = np.floor(np.maximum(a0, a1))
        lines = first + steps
        valid = (lines <= last) & (da != 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (lines - a0) / da
        ts.append(np.where(valid, t, np.nan))
    t_all = np.sort(np.concatenate(ts, axis=1), axis=1)  # NaNs sort last
    t_all = np.clip(t_all, 0.0, 1.0)
    t_mid = 0.5 * (t_all[:, :-1] + t_all[:, 1:])
    samples = np.concatenate([t_all, t_mid], axis=1)
    pts = p0[:, None, :] + samples[..., None] * d[:, None, :]
    return cast(np.ndarray, _closed_cells_blocked(blocked, pts).any(axis=1))


def polyline_blocked(blocked: np.ndarray, path_cell: np.ndarray) -> np.ndarray:
    """Bool ``[T - 1]``: whether each segment of a polyline ``[T, 2]`` (cell coords) collides.

    A single-point path gives one entry for that point.
    """
    path = np.asarray(path_cell, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 1:
        return points_blocked(blocked, path)
    return segments_blocked(blocked, path[:-1], path[1:])


def path_is_free_m(occupancy: OccupancyMap, path_m: np.ndarray,
                   config: BlockingConfig = BlockingConfig()) -> bool:
    """Whether a world polyline ``[T, 2]`` (metres) touches no blocked cell of ``occupancy``."""
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 0:
        return False
    mask = occupancy.blocked(config)
    return not bool(polyline_blocked(mask, occupancy.world_to_cell(path)).any())


def segments_blocked_m(occupancy: OccupancyMap, starts_m: np.ndarray, ends_m: np.ndarray,
                       config: BlockingConfig = BlockingConfig()) -> np.ndarray:
    """Bool ``[N]``: :func:`segments_blocked` for world segments ``[N, 2] -> [N, 2]`` (m)."""
    mask = occupancy.blocked(config)
    return segments_blocked(mask, occupancy.world_to_cell(starts_m),
                            occupancy.world_to_cell(ends_m))
