"""The node-count filters: every kept path of a shard gets the same node count T.

``mode`` keeps the paths whose node count is the most common one (the paper's filter),
``resample`` resamples by arc length, ``vertices`` keeps every expert vertex and spreads the
extra nodes over the longest segments; stored paths that collide after rounding to float32 are
dropped (:func:`_free_rows`).
"""

from __future__ import annotations

import numpy as np

from lstm_planner_core.collision import segments_blocked
from lstm_planner_core.dataset.config import DatasetConfig
from lstm_planner_core.occupancy_map import OccupancyMap


def mode_filter(node_counts: np.ndarray) -> np.ndarray:
    """The paper's filter: bool ``[M]``, True where the node count equals the mode.

    A tie between counts goes to the smaller count (shorter sequences). Empty in, empty out.
    """
    counts = np.asarray(node_counts, dtype=np.int64).reshape(-1)
    if counts.size == 0:
        return np.zeros(0, dtype=bool)
    values, freq = np.unique(counts, return_counts=True)  # values ascending
    return counts == values[int(np.argmax(freq))]


def resample_path(path_m: np.ndarray, nodes: int) -> np.ndarray:
    """float64 ``[nodes, 2]``: points evenly spaced by arc length along a polyline ``[T, 2]``.

    The first and last points are the path's own endpoints, exactly. A path of zero length
    gives ``nodes`` copies of its start.
    """
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 0:
        raise ValueError("cannot resample an empty path")
    if nodes < 2:
        raise ValueError(f"nodes must be >= 2, got {nodes}")
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0.0:
        return np.repeat(path[:1], nodes, axis=0)
    targets = np.linspace(0.0, arc[-1], nodes)
    out = np.stack([np.interp(targets, arc, path[:, 0]), np.interp(targets, arc, path[:, 1])],
                   axis=1)
    out[0], out[-1] = path[0], path[-1]
    return out


def resample_keep_vertices(path_m: np.ndarray, nodes: int) -> np.ndarray:
    """float64 ``[nodes, 2]``: the same polyline as ``path_m`` ``[V, 2]`` with ``nodes`` points.

    With ``V <= nodes`` every vertex is kept and the ``nodes - V`` extra points split the
    segments: each extra point goes to the segment whose pieces are currently longest (ties to
    the earlier segment), and a segment cut into ``k`` pieces gets ``k - 1`` evenly spaced
    interior points. The result traces exactly the input polyline. With ``V > nodes`` the path
    cannot keep its corners and is resampled by arc length (:func:`resample_path`).
    """
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    if path.shape[0] == 0:
        raise ValueError("cannot resample an empty path")
    if nodes < 2:
        raise ValueError(f"nodes must be >= 2, got {nodes}")
    if path.shape[0] == 1:
        return np.repeat(path, nodes, axis=0)
    if path.shape[0] > nodes:
        return resample_path(path, nodes)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    pieces = np.ones(len(seg), dtype=np.int64)
    for _ in range(nodes - path.shape[0]):
        pieces[int(np.argmax(seg / pieces))] += 1
    out = [path[:1]]
    for i, k in enumerate(pieces):
        t = np.arange(1, k + 1, dtype=np.float64)[:, None] / k
        out.append(path[i] + t * (path[i + 1] - path[i]))
        out[-1][-1] = path[i + 1]          # the vertex itself, exactly
    return np.concatenate(out, axis=0)



def _filter_paths(solved: list[np.ndarray], node_counts: np.ndarray,
                  cfg: DatasetConfig) -> np.ndarray:
    """float32 ``[N, T, 2]`` paths after the node filter (N may be 0)."""
    if cfg.node_filter == "mode":
        keep = mode_filter(node_counts)
        kept = [p for p, k in zip(solved, keep) if k]
        nodes = int(node_counts[keep][0]) if kept else 0
    else:
        resample = resample_path if cfg.node_filter == "resample" else resample_keep_vertices
        kept = [resample(p, cfg.resample_nodes) for p in solved]
        nodes = cfg.resample_nodes
    if not kept:
        return np.zeros((0, nodes, 2), dtype=np.float32)
    return np.stack(kept).astype(np.float32)


def _free_rows(occupancy: OccupancyMap, blocked: np.ndarray, paths: np.ndarray) -> np.ndarray:
    """bool ``[N]``: which float32 paths ``[N, T, 2]`` are collision-free by the exact check."""
    n, t = paths.shape[:2]
    if n == 0 or t < 2:
        return np.ones(n, dtype=bool)
    cells = occupancy.world_to_cell(paths.astype(np.float64))
    hit = segments_blocked(blocked, cells[:, :-1].reshape(-1, 2), cells[:, 1:].reshape(-1, 2))
    return np.asarray(~hit.reshape(n, t - 1).any(axis=1))

