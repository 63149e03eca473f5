"""Vectorised drawing primitives shared by the map-family generators (map_families*.py).

Everything works on boolean masks ``[rows, cols]`` (True = blocked unless a function says
otherwise) and numpy index arrays; nothing loops over cells in Python. Rectangles are half-open
cell ranges ``rows [r0, r1) x cols [c0, c1)``, clipped to the mask.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import minimum_spanning_tree

from lstm_planner_core.errors import LstmPlannerError

FOUR_CONNECTED = ndimage.generate_binary_structure(2, 1)
"""The planner's neighbourhood: a free region is connected through edges, not corners."""


class MapFamilyError(LstmPlannerError, ValueError):
    """Raised for a bad generator request (family, size, resolution, config) or a failed map."""


def check_range(name: str, value: tuple[float, float], low: float = 0.0,
                high: float = float("inf")) -> None:
    """Raise :class:`MapFamilyError` unless ``low <= value[0] <= value[1] <= high`` (finite)."""
    try:
        a, b = float(value[0]), float(value[1])
    except (TypeError, ValueError, IndexError):
        raise MapFamilyError(f"{name} must be a (min, max) pair, got {value!r}") from None
    if len(value) != 2 or not (np.isfinite(a) and np.isfinite(b)) or not low <= a <= b <= high:
        raise MapFamilyError(f"{name} must be a finite (min, max) pair with "
                             f"{low} <= min <= max <= {high}, got {value!r}")


def check_probability(name: str, value: float) -> None:
    """Raise :class:`MapFamilyError` unless ``0 <= value <= 1``."""
    if not 0.0 <= float(value) <= 1.0:
        raise MapFamilyError(f"{name} must be in [0, 1], got {value!r}")


def log_uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    """One draw, uniform in log space between ``bounds`` (both > 0), e.g. a feature size."""
    low, high = float(bounds[0]), float(bounds[1])
    if low <= 0.0 or low == high:
        return float(rng.uniform(low, high)) if low != high else low
    return float(np.exp(rng.uniform(np.log(low), np.log(high))))


def metres_to_cells(length_m: float, resolution_m: float, low: int, high: float) -> int:
    """``length_m`` in whole cells, clamped to ``[low, max(low, high)]``."""
    return int(np.clip(round(length_m / resolution_m), low, max(low, high)))


def rect_mask(shape: tuple[int, int], r0: np.ndarray, c0: np.ndarray, r1: np.ndarray,
              c1: np.ndarray) -> np.ndarray:
    """Boolean ``shape`` mask covered by the union of many rectangles (clipped, empty ones ok).

    A few rectangles are painted by slicing; many by a 2-D difference array (+1/-1 at the
    corners, then two cumulative sums), in time linear in the cells plus the rectangles.
    """
    rows, cols = shape
    r0 = np.clip(np.asarray(r0, dtype=np.int64).ravel(), 0, rows)
    r1 = np.clip(np.asarray(r1, dtype=np.int64).ravel(), 0, rows)
    c0 = np.clip(np.asarray(c0, dtype=np.int64).ravel(), 0, cols)
    c1 = np.clip(np.asarray(c1, dtype=np.int64).ravel(), 0, cols)
    keep = (r1 > r0) & (c1 > c0)
    r0, r1, c0, c1 = r0[keep], r1[keep], c0[keep], c1[keep]
    if r0.size <= _SLICED_RECTS:
        mask = np.zeros(shape, dtype=bool)
        for a, b, c, d in zip(r0.tolist(), c0.tolist(), r1.tolist(), c1.tolist()):
            mask[a:c, b:d] = True
        return mask
    width = cols + 1
    diff: np.ndarray = np.zeros((rows + 1) * width, dtype=np.int16)  # bounded by the overlap
    np.add.at(diff, np.concatenate([r0 * width + c0, r1 * width + c1]), 1)
    np.add.at(diff, np.concatenate([r0 * width + c1, r1 * width + c0]), -1)
    diff = diff.reshape(rows + 1, width)
    np.cumsum(diff, axis=0, out=diff)
    np.cumsum(diff, axis=1, out=diff)
    return diff[:rows, :cols] > 0


_SLICED_RECTS = 3000
"""Up to this many rectangles, slicing (a Python step per rectangle) beats two full sums."""


def expand_runs(coarse: np.ndarray, row_runs: np.ndarray, col_runs: np.ndarray) -> np.ndarray:
    """Repeat coarse row ``i`` ``row_runs[i]`` times and column ``j`` ``col_runs[j]`` times."""
    return np.repeat(np.repeat(coarse, row_runs, axis=0), col_runs, axis=1)


def partition(length: int, mean: float, rng: np.random.Generator,
              jitter: float = 0.4) -> np.ndarray:
    """Cut ``[0, length)`` into pieces of about ``mean`` cells; return the cut positions.

    The result starts at 0 and ends at ``length``; pieces are ``mean * U(1 - j, 1 + j)`` long,
    and a last piece shorter than half the mean is merged into its neighbour.
    """
    mean = max(1.0, float(mean))
    count = int(length / mean) + 2
    sizes = mean * rng.uniform(1.0 - jitter, 1.0 + jitter, size=count)
    cuts = np.concatenate([[0.0], np.cumsum(sizes)])
    cuts = np.unique(np.round(cuts[cuts < length - 0.5 * mean]).astype(np.int64))
    return np.concatenate([cuts, [length]])


def random_boxes(rng: np.random.Generator, shape: tuple[int, int], fraction: float,
                 min_side: float, max_side: float) -> np.ndarray:
    """Random axis-aligned boxes (sides in cells) covering about ``fraction`` of the map."""
    rows, cols = shape
    min_side, max_side = max(1.0, min_side), max(1.0, max_side)
    mean_area = ((min_side + max_side) / 2.0) ** 2
    count = int(rng.poisson(fraction * rows * cols / mean_area))
    height = np.round(rng.uniform(min_side, max_side, count)).astype(np.int64)
    width = np.round(rng.uniform(min_side, max_side, count)).astype(np.int64)
    r0 = rng.integers(0, rows, count)
    c0 = rng.integers(0, cols, count)
    return rect_mask(shape, r0, c0, r0 + height, c0 + width)


def positive_range(bounds: tuple[float, float]) -> tuple[float, float]:
    """A range with a lower end above zero (for log-uniform draws)."""
    return (max(float(bounds[0]), 1e-3), max(float(bounds[1]), 1e-3))


def grid_edges(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges of an ``nx`` x ``ny`` node grid (node ``j * nx + i``): ``(a, b, horizontal)``.

    ``a`` is the left (or lower) node, ``b = a + 1`` (or ``a + nx``); ``horizontal`` says which.
    """
    idx = np.arange(nx * ny, dtype=np.int64).reshape(ny, nx)
    a = np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()])
    b = np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()])
    horizontal = np.zeros(a.size, dtype=bool)
    horizontal[:ny * (nx - 1)] = True
    return a, b, horizontal


def random_spanning_tree(n_nodes: int, a: np.ndarray, b: np.ndarray,
                         rng: np.random.Generator) -> np.ndarray:
    """Boolean ``[edges]``: a random spanning tree (forest) of the graph, as a random-weight MST.

    Edges ``a[k] - b[k]`` (``a < b``, no duplicates) get distinct random weights; scipy's
    Kruskal picks the tree. The edge set is recovered through the weights' ranks.
    """
    if a.size == 0:
        return np.zeros(0, dtype=bool)
    rank = rng.permutation(a.size)              # edge k weighs rank[k] + 1
    graph = coo_matrix((rank.astype(np.float64) + 1.0, (a, b)), shape=(n_nodes, n_nodes))
    tree = minimum_spanning_tree(graph.tocsr()).tocoo()
    edge_of_rank = np.empty(a.size, dtype=np.int64)
    edge_of_rank[rank] = np.arange(a.size)
    chosen = np.zeros(a.size, dtype=bool)
    chosen[edge_of_rank[np.rint(tree.data).astype(np.int64) - 1]] = True
    return chosen


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int],
                 feature_cells: float) -> np.ndarray:
    """float32 ``shape`` field of smooth noise (zero mean, unit-ish spread) of a feature size.

    Coarse white noise (two samples per feature) upsampled by separable Gaussian-weighted
    interpolation: two products with banded sparse matrices. Features under four cells:
    full-size white noise, Gaussian-filtered.
    """
    rows, cols = shape
    feature = max(1.0, float(feature_cells))
    if feature < 4.0:
        field = rng.standard_normal(shape, dtype=np.float32)
        field = ndimage.gaussian_filter(field, sigma=feature / 2.0, mode="wrap")
    else:
        step = feature / 2.0
        coarse = rng.standard_normal((int(rows / step) + 4, int(cols / step) + 4),
                                     dtype=np.float32)
        along_rows = _interp_matrix(rows, coarse.shape[0], step) @ coarse   # [rows, cc]
        field = np.ascontiguousarray(
            (_interp_matrix(cols, coarse.shape[1], step) @ along_rows.T).T)
    field = field.astype(np.float32, copy=False)
    sample = field.ravel()[:: max(1, field.size // 100_000)]  # statistics of a subsample
    field -= np.float32(sample.mean())
    spread = float(sample.std())
    if spread > 0.0:
        field *= np.float32(1.0 / spread)
    return field


def _interp_matrix(n_fine: int, n_coarse: int, step: float) -> csr_matrix:
    """Sparse ``[n_fine, n_coarse]`` Gaussian interpolation weights (rows sum to 1), float32."""
    fine = (np.arange(n_fine, dtype=np.float64) + 0.5) / step + 1.5
    base = np.floor(fine).astype(np.int64)
    cols = base[:, None] + np.arange(-3, 4)[None, :]
    weights = np.exp(-0.5 * ((fine[:, None] - cols) / 0.8) ** 2)
    weights[(cols < 0) | (cols >= n_coarse)] = 0.0
    weights /= weights.sum(axis=1, keepdims=True)
    cols = np.clip(cols, 0, n_coarse - 1)
    rows = np.repeat(np.arange(n_fine), cols.shape[1])
    return csr_matrix((weights.ravel().astype(np.float32), (rows, cols.ravel())),
                      shape=(n_fine, n_coarse))


def threshold_fraction(field: np.ndarray, fraction: float) -> np.ndarray:
    """Boolean mask of the ``fraction`` of cells with the highest field values."""
    if fraction <= 0.0:
        return np.zeros(field.shape, dtype=bool)
    sample = field.ravel()[:: max(1, field.size // 200_000)]
    return field > np.quantile(sample, 1.0 - fraction)


def largest_component(free: np.ndarray) -> np.ndarray:
    """Boolean mask of the largest 4-connected component of ``free`` (empty if none)."""
    labels, count = ndimage.label(free, structure=FOUR_CONNECTED)
    if count == 0:
        return np.zeros(free.shape, dtype=bool)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def near(mask: np.ndarray, reach_cells: int) -> np.ndarray:
    """Cells within ``reach_cells`` (Chebyshev) of a True cell of boolean ``mask``.

    A separable dilation by shifted ORs (one byte per cell, ``4 * reach`` passes): several
    times faster than a maximum filter for the short reaches used here.
    """
    if reach_cells > 16:
        return ndimage.maximum_filter(mask.view(np.uint8), size=2 * reach_cells + 1) > 0
    along_rows = mask.copy()
    for d in range(1, reach_cells + 1):
        along_rows[d:] |= mask[:-d]
        along_rows[:-d] |= mask[d:]
    out = along_rows.copy()
    for d in range(1, reach_cells + 1):
        out[:, d:] |= along_rows[:, :-d]
        out[:, :-d] |= along_rows[:, d:]
    return out


def connect_regions(free: np.ndarray, rng: np.random.Generator, min_cells: int,
                    half_width: int, max_tunnels: int = 64) -> np.ndarray:
    """``free`` with a straight tunnel from each region of >= ``min_cells`` cells to the largest.

    Each tunnel runs from a random cell of the region to the nearest of 4096 sampled cells of
    the largest region, as a square brush of side ``2 * half_width + 1`` (>= 3, so a slanted
    tunnel stays 4-connected); a tunnel may cross and join other regions on its way.
    """
    labels, count = ndimage.label(free, structure=FOUR_CONNECTED)
    if count <= 1:
        return free
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    main = int(np.argmax(sizes))
    others = np.flatnonzero(sizes >= max(1, min_cells))
    others = others[others != main]
    if others.size == 0:
        return free
    others = others[np.argsort(-sizes[others], kind="stable")][:max_tunnels]
    boxes = ndimage.find_objects(labels)
    starts = np.empty((others.size, 2), dtype=np.int64)
    for n, k in enumerate(others.tolist()):
        rows_box, cols_box = boxes[k - 1]
        rr, cc = np.nonzero(labels[rows_box, cols_box] == k)
        pick = int(rng.integers(rr.size))
        starts[n] = (rr[pick] + rows_box.start, cc[pick] + cols_box.start)
    cols = free.shape[1]
    main_cells = np.flatnonzero(labels.ravel() == main)
    sample = main_cells[rng.integers(0, main_cells.size, 4096)]
    sample_r, sample_c = np.divmod(sample, cols)
    d2 = ((starts[:, :1] - sample_r[None, :]) ** 2 + (starts[:, 1:] - sample_c[None, :]) ** 2)
    nearest = np.argmin(d2, axis=1)
    ends = np.stack([sample_r[nearest], sample_c[nearest]], axis=1)
    steps = np.abs(ends - starts).max(axis=1) + 1
    t = ranges(steps) / np.repeat(np.maximum(steps - 1, 1), steps)
    owner = np.repeat(np.arange(others.size), steps)
    r = np.rint(starts[owner, 0] + t * (ends[owner, 0] - starts[owner, 0])).astype(np.int64)
    c = np.rint(starts[owner, 1] + t * (ends[owner, 1] - starts[owner, 1])).astype(np.int64)
    h = max(1, int(half_width))
    return free | rect_mask(free.shape, r - h, c - h, r + h + 1, c + h + 1)


def ranges(lengths: np.ndarray) -> np.ndarray:
    """``concatenate([arange(n) for n in lengths])``, vectorised."""
    total = int(lengths.sum())
    starts = np.repeat(np.cumsum(lengths) - lengths, lengths)
    return np.arange(total, dtype=np.int64) - starts
