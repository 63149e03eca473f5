"""More than one proposal per query: recall again from the goal, or on the map mirrored.

The scale-free network is not equivariant to the grid's symmetries, so the same query recalled
on the mirrored or transposed map (start and goal alike, the path mapped back) is a different
proposal, and often a free one where the first collided. Nor is it symmetric in time: recalled
from the goal to the start (the path then reversed), a query meets other dead ends than from
the start, so :data:`ATTEMPTS` alternates the two directions over the first four symmetries.
The planner asks attempt ``k`` only for the queries whose earlier proposals collided
(:mod:`lstm_planner_core.planner`), as it does for the paper's network
(:mod:`lstm_planner_core.symmetric_recall`).

The eight symmetries act on a grid of ``rows x cols`` cells and on continuous cell coordinates
``(x, y)`` (``x`` along columns): an optional transpose (``(x, y) -> (y, x)``, the grid
``[cols, rows]``), then optional mirrors (``x -> width - x``, ``y -> height - y`` of the
transposed grid). The closed-square collision rule is invariant under all of them, so a path
free on the transformed map is free on the map.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Iterator, Sequence

import numpy as np
import torch

from lstm_planner_core.scale_free.coarse_route import BlockGraph, RouteConfig
from lstm_planner_core.scale_free.recall import ScaleFreeRecaller
from lstm_planner_core.scale_free.views import PyramidBank


@dataclass(frozen=True)
class GridSymmetry:
    """One of the eight symmetries of a grid (transpose first, then the mirrors)."""

    transpose: bool = False
    mirror_x: bool = False
    mirror_y: bool = False

    def grid(self, grid: np.ndarray) -> np.ndarray:
        """The transformed ``[rows, cols]`` array (contiguous)."""
        out = grid.T if self.transpose else grid
        if self.mirror_x:
            out = out[:, ::-1]
        if self.mirror_y:
            out = out[::-1, :]
        return np.ascontiguousarray(out)

    def points(self, points_cell: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """Cell coordinates ``[..., 2]`` on the ``shape = (rows, cols)`` grid, transformed."""
        p = np.asarray(points_cell, dtype=np.float64)
        rows, cols = shape
        if self.transpose:
            p = p[..., ::-1]
            rows, cols = cols, rows
        x, y = p[..., 0], p[..., 1]
        return np.stack([cols - x if self.mirror_x else x, rows - y if self.mirror_y else y],
                        axis=-1)

    def inverse_points(self, points_cell: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """The inverse of :meth:`points` (``shape`` is the untransformed grid's)."""
        rows, cols = shape
        if self.transpose:
            rows, cols = cols, rows
        p = np.asarray(points_cell, dtype=np.float64)
        x, y = p[..., 0], p[..., 1]
        p = np.stack([cols - x if self.mirror_x else x, rows - y if self.mirror_y else y],
                     axis=-1)
        return p[..., ::-1].copy() if self.transpose else p


# Identity first; then the mirrors, the half turn, and the transposed four.
SYMMETRIES: tuple[GridSymmetry, ...] = tuple(
    GridSymmetry(t, mx, my) for t in (False, True) for mx, my in
    ((False, False), (True, False), (False, True), (True, True)))


@dataclass(frozen=True)
class Attempt:
    """One proposal of a query: recall on the map under ``symmetry``, from the goal to the
    start when ``reverse`` (the path is then reversed)."""

    symmetry: GridSymmetry
    reverse: bool = False


ATTEMPTS: tuple[Attempt, ...] = tuple(
    Attempt(SYMMETRIES[k], reverse) for k in range(4) for reverse in (False, True))
"""The planner's attempts in order: the plain recall, the same query from the goal, then both
directions on the map mirrored in x, in y, and turned half way."""
MAX_ATTEMPTS = len(ATTEMPTS)


@contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    """torch's intra-op threads set to ``n`` for the block, then restored: a recall step is a
    few small convolutions, and idle OpenMP workers spinning on a busy machine made it up to 40x
    slower with 2 threads than with 1."""
    before = torch.get_num_threads()
    if before != n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if before != n:
            torch.set_num_threads(before)


class SymmetricScaleFree:
    """A :class:`lstm_planner_core.proposer.PathProposer` of the scale-free network with
    ``attempts`` proposals per query: attempt ``k`` is :data:`ATTEMPTS` ``[k]`` (each
    transformed map's pyramid kept in the map context), on one torch thread."""

    _EXTRAS_KEY = "scale_free_symmetric"
    recall_step_cost = 5000.0
    """One recalled node in search expansions, for the planner's network policy: a step of the
    view encoder and LSTM in torch takes 1-2 ms for one query on one thread of a 2-core x86
    CPU, about 50x the shipped networks' compiled recall step (30-40 us, 100 expansions)."""

    def __init__(self, recaller: ScaleFreeRecaller, attempts: int = MAX_ATTEMPTS) -> None:
        if not 1 <= int(attempts) <= MAX_ATTEMPTS:
            raise ValueError(f"attempts must be in 1..{MAX_ATTEMPTS}, got {attempts}")
        self.recaller = recaller
        self.attempts = int(attempts)

    @property
    def net(self) -> Any:
        return self.recaller.net

    @property
    def coarse_route(self) -> RouteConfig | None:
        """The route the recall follows (None: it steers for the goal alone)."""
        return self.recaller.route

    def _transformed(self, context: Any, symmetry: GridSymmetry
                     ) -> tuple[np.ndarray, PyramidBank, BlockGraph | None]:
        cache = context.extras.setdefault(self._EXTRAS_KEY, {})
        entry = cache.get(symmetry)
        if entry is None:
            blocked = symmetry.grid(np.asarray(context.blocked))
            entry = (blocked, self.recaller.bank(blocked), self.recaller.graph(blocked))
            cache[symmetry] = entry
        return entry

    def propose(self, context: Any, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> Sequence[np.ndarray]:
        """One path per query (world metres, start first, goal last); a recall that runs out of
        steps before the goal proposes NaN (the planner's check refuses it)."""
        if not 0 <= attempt < self.attempts:
            raise ValueError(f"attempt must be in 0..{self.attempts - 1}, got {attempt}")
        symmetry, reverse = ATTEMPTS[attempt].symmetry, ATTEMPTS[attempt].reverse
        occupancy = context.occupancy
        shape = (occupancy.height_cells, occupancy.width_cells)
        starts_m = np.asarray(starts_m, dtype=np.float64).reshape(-1, 2)
        goals_m = np.asarray(goals_m, dtype=np.float64).reshape(-1, 2)
        blocked, bank, graph = self._transformed(context, symmetry)
        starts = symmetry.points(occupancy.world_to_cell(starts_m), shape)
        goals = symmetry.points(occupancy.world_to_cell(goals_m), shape)
        if reverse:
            starts, goals = goals, starts
        with _torch_threads(1):
            batch = self.recaller.recall(blocked, bank, starts, goals, graph)
        paths = []
        for i, cells in enumerate(batch.paths_cell):
            if not batch.reached[i]:
                # Out of steps short of the goal: no proposal (the planner would otherwise join
                # the last node to the goal and count that straight line as the network's).
                paths.append(np.full((2, 2), np.nan))
                continue
            world = occupancy.cell_to_world(symmetry.inverse_points(cells, shape))
            if reverse:
                world = world[::-1].copy()
            world[0], world[-1] = starts_m[i], goals_m[i]
            paths.append(world)
        return paths


__all__ = ["ATTEMPTS", "Attempt", "GridSymmetry", "MAX_ATTEMPTS", "SYMMETRIES",
           "SymmetricScaleFree"]
