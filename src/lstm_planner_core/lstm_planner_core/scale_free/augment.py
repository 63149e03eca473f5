"""Training under the grid's eight symmetries: every episode is also an episode of its map
mirrored or transposed.

The network is not equivariant (its convolutions and its LSTM see a fixed orientation), so a
network trained on one orientation recalls a query well in one orientation and worse in the
others (the planner's attempts exploit that, :mod:`.attempts`). Drawing each training episode
under a random symmetry shows it eight orientations of every map at no teacher cost: the
teacher's step transforms with the map, as the closed-square collision rule does.

The bank holds every map under every symmetry: map ``m`` of ``M`` under symmetry ``s`` is
index ``s * M + m`` (``s = 0`` is the identity, so index ``m`` is the map itself).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from lstm_planner_core.scale_free.attempts import SYMMETRIES
from lstm_planner_core.scale_free.config import NetworkConfig
from lstm_planner_core.scale_free.data import EpisodeSet
from lstm_planner_core.scale_free.views import PyramidBank


def symmetric_bank(blocked_masks: Sequence[np.ndarray], network: NetworkConfig) -> PyramidBank:
    """The pyramids of every mask bool ``[rows, cols]`` under every symmetry (index
    ``s * len(masks) + m``)."""
    return PyramidBank([s.grid(np.asarray(m)) for s in SYMMETRIES for m in blocked_masks],
                       network.pool_factors, network.view_cells)


def transformed_episodes(episodes: EpisodeSet, chosen: np.ndarray, symmetry: np.ndarray,
                         shapes: Sequence[tuple[int, int]]) -> EpisodeSet:
    """Episodes ``chosen`` ``[B]`` of ``episodes``, episode ``chosen[i]`` under
    :data:`.attempts.SYMMETRIES` ``[symmetry[i]]``: nodes, goals and aims moved, steps (the
    teacher's and the previous) turned with the map, map index ``s * M + m`` of
    :func:`symmetric_bank` (``shapes``: ``(rows, cols)`` of the ``M`` untransformed maps)."""
    n_maps = len(shapes)
    map_index, goals, offsets = [], [], [0]
    nodes, targets, previous, aims = [], [], [], []
    for e, s in zip(np.asarray(chosen).tolist(), np.asarray(symmetry).tolist()):
        sym, m = SYMMETRIES[s], int(episodes.map_index[e])
        shape = shapes[m]
        rows = slice(int(episodes.offsets[e]), int(episodes.offsets[e + 1]))
        p = episodes.nodes_cell[rows]
        moved = sym.points(p, shape)
        map_index.append(s * n_maps + m)
        goals.append(sym.points(episodes.goals_cell[e], shape))
        nodes.append(moved)
        targets.append(sym.points(p + episodes.targets_cell[rows], shape) - moved)
        previous.append(sym.points(p + episodes.previous_cell[rows], shape) - moved)
        aims.append(sym.points(episodes.aims[rows], shape))
        offsets.append(offsets[-1] + moved.shape[0])
    return EpisodeSet(np.asarray(map_index, dtype=np.int64),
                      np.asarray(goals, dtype=np.float64).reshape(-1, 2),
                      np.asarray(offsets, dtype=np.int64),
                      np.concatenate(nodes), np.concatenate(targets), np.concatenate(previous),
                      np.concatenate(aims))


__all__ = ["symmetric_bank", "transformed_episodes"]
