"""Batched greedy recall of the scale-free network on one map, in cells and in metres.

From each start the network steps until the node is within one step of the goal (the goal is
then joined), or a step limit proportional to the query (``max_steps_factor`` times the octile
distance in steps, :func:`.data.step_limit`; never a fixed cap) runs out. A query whose latest
step collides (the exact rule) stops there when ``stop_on_collision`` is on: its path is
already unusable. The same loop serves DAgger: a ``teacher`` hook labels every visited node
and may take over a share of the steps.

:class:`ScaleFreeRecaller` is the metres-in, metres-out face: ``recall_m`` for an
:class:`OccupancyMap`, and ``propose`` with the :class:`lstm_planner_core.proposer.PathProposer`
signature (``attempts = 1``) for the planner's :class:`MapContext`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch

from lstm_planner_core.collision import segments_blocked
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.scale_free.coarse_route import BlockGraph, CoarseRoutes, RouteConfig
from lstm_planner_core.scale_free.data import step_limit
from lstm_planner_core.scale_free.network import ScaleFreeRecallNet
from lstm_planner_core.scale_free.views import PyramidBank, scalar_features

_TURNS = np.deg2rad(np.array([a for k in range(1, 13) for a in (15.0 * k, -15.0 * k)]))
# (share of the move's length, turns tried at it): the full-length move straight on is the one
# that collided, shorter ones may go straight on
_FAN = ((1.0, _TURNS), (2.0 / 3.0, np.concatenate([[0.0], _TURNS])),
        (1.0 / 3.0, np.concatenate([[0.0], _TURNS])))
_GRID_DIRECTIONS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]
                            + [[c, d] for c in (0.5 ** 0.5, -(0.5 ** 0.5))
                               for d in (0.5 ** 0.5, -(0.5 ** 0.5))])


def free_moves(blocked: np.ndarray, nodes_cell: np.ndarray,
               moves_cell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The network's moves ``[K, 2]`` (cells) from ``nodes`` ``[K, 2]``, each replaced by the
    closest collision-free move of a fan around it when it collides (the exact rule).

    The fan turns the move by 15-180 degrees either way, at its full length and at 2/3 and 1/3
    of it, and adds the eight grid directions at those lengths; the candidate nearest the
    network's end point is kept. This is the recall's action mask: the network sees the cells
    it steps over, and a step into a wall is never a move it may take.

    Returns:
        (moves float64 ``[K, 2]``, bool ``[K]`` a free move exists).
    """
    nodes = np.asarray(nodes_cell, dtype=np.float64).reshape(-1, 2)
    moves = np.asarray(moves_cell, dtype=np.float64).reshape(-1, 2).copy()
    hit = segments_blocked(blocked, nodes, nodes + moves)
    ok = ~hit
    rows = np.flatnonzero(hit)
    if rows.size == 0:
        return moves, ok
    base = moves[rows]
    length = np.maximum(np.linalg.norm(base, axis=1), 1e-9)
    angle = np.arctan2(base[:, 1], base[:, 0])
    cands = []
    for scale, turns in _FAN:
        turned = angle[:, None] + turns[None, :]
        radius = (length * scale)[:, None, None]                # [H, 1, 1]
        cands.append(radius * np.stack([np.cos(turned), np.sin(turned)], axis=-1))
        # the eight grid directions too: a corridor one cell wide is only free along its axis
        cands.append(radius * _GRID_DIRECTIONS[None])
    cand = np.concatenate(cands, axis=1)                         # [H, M, 2]
    h, m = cand.shape[:2]
    free = ~segments_blocked(blocked, np.repeat(nodes[rows], m, axis=0),
                             (nodes[rows][:, None, :] + cand).reshape(-1, 2)).reshape(h, m)
    cost = np.where(free, np.linalg.norm(cand - base[:, None, :], axis=-1), np.inf)
    best = np.argmin(cost, axis=1)
    found = np.isfinite(cost[np.arange(h), best])
    moves[rows[found]] = cand[np.arange(h), best][found]
    ok[rows[found]] = True
    return moves, ok


Guide = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(rows ``[K]``, nodes ``[K, 2]``) -> the point ``[K, 2]`` (cells) each query steers for."""

Teacher = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(rows ``[K]``, nodes ``[K, 2]``) -> (teacher steps ``[K, 2]`` cells, valid ``[K]``)."""


@dataclass(frozen=True)
class RecallBatch:
    """Recalled paths in cells.

    Attributes:
        paths_cell: per query float64 ``[T_i, 2]``, start first (goal last when reached).
        reached: bool ``[N]``: the goal was joined.
        labels_cell: per query float64 ``[T_i - 1, 2]`` the teacher's step at each node
            (only with a teacher; else empty).
        executed_cell: per query float64 ``[T_i - 1, 2]`` the step taken at each node.
        aims_cell: per query float64 ``[T_i - 1, 2]`` the point the network saw as its goal
            at each node (the goal itself without a guide).
    """

    paths_cell: list[np.ndarray]
    reached: np.ndarray
    labels_cell: list[np.ndarray]
    executed_cell: list[np.ndarray]
    aims_cell: list[np.ndarray]


@torch.no_grad()
def recall_cells(net: ScaleFreeRecallNet, bank: PyramidBank, map_index: int,
                 blocked: np.ndarray, starts_cell: np.ndarray, goals_cell: np.ndarray,
                 max_steps: np.ndarray, stop_on_collision: bool = True,
                 teacher: Teacher | None = None, teacher_share: float = 0.0,
                 rng: np.random.Generator | None = None,
                 free_steps: bool = False, guide: Guide | None = None) -> RecallBatch:
    """Recall from every start ``[N, 2]`` to its goal ``[N, 2]`` (cells of map ``map_index``
    of ``bank``, whose blocked mask is ``blocked``), at most ``max_steps[i]`` steps each.

    With ``free_steps`` every move passes :func:`free_moves` (a colliding move is turned or
    shortened to the nearest free one; none free ends the query) and the goal is joined only
    when the joining segment is free. With a ``guide`` the network sees, instead of the goal,
    the point the guide names for each node (:meth:`.coarse_route.CoarseRoutes.aims`); the
    goal is still the one joined."""
    starts = np.asarray(starts_cell, dtype=np.float64).reshape(-1, 2)
    goals = np.asarray(goals_cell, dtype=np.float64).reshape(-1, 2)
    n = starts.shape[0]
    step = net.config.step_cells
    limits = np.asarray(max_steps, dtype=np.int64).reshape(n)
    nodes = starts.copy()
    previous = np.zeros((n, 2))
    paths: list[list[np.ndarray]] = [[s.copy()] for s in starts]
    labels: list[list[np.ndarray]] = [[] for _ in range(n)]
    executed: list[list[np.ndarray]] = [[] for _ in range(n)]
    seen: list[list[np.ndarray]] = [[] for _ in range(n)]
    reached = np.zeros(n, dtype=bool)
    active = np.ones(n, dtype=bool)
    layers, hidden = net.config.lstm_layers, net.config.hidden_size
    h = torch.zeros(layers, n, hidden)
    c = torch.zeros(layers, n, hidden)
    t = 0
    while True:
        close = active & (np.linalg.norm(goals - nodes, axis=1) <= step)
        if free_steps and close.any():
            near = np.flatnonzero(close)
            close[near[segments_blocked(blocked, nodes[near], goals[near])]] = False
        for i in np.flatnonzero(close).tolist():
            paths[i].append(goals[i].copy())
        reached |= close
        active &= ~close & (t < limits)
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        aims = goals[rows] if guide is None else guide(rows, nodes[rows])
        views = bank.views(np.full(rows.size, map_index), nodes[rows], aims)
        scalars = scalar_features(nodes[rows], aims)
        out, (h_new, c_new) = net.step(torch.from_numpy(views), torch.from_numpy(scalars),
                                       torch.from_numpy((previous[rows] / step)
                                                        .astype(np.float32)),
                                       (h[:, rows], c[:, rows]))
        h[:, rows], c[:, rows] = h_new, c_new
        move = out.numpy().astype(np.float64) * step
        if teacher is not None:
            label, valid = teacher(rows, nodes[rows])
            take = (rng.random(rows.size) < teacher_share) if rng is not None \
                else np.zeros(rows.size, dtype=bool)
            move = np.where((take & valid)[:, None], label, move)
            active[rows[~valid]] = False            # no label: the node left the free space
            for j, i in enumerate(rows[valid].tolist()):
                labels[i].append(label[valid][j])
            move, rows, aims = move[valid], rows[valid], aims[valid]
        if free_steps:
            move, free = free_moves(blocked, nodes[rows], move)
            hit = ~free
        elif stop_on_collision:
            hit = segments_blocked(blocked, nodes[rows], nodes[rows] + move)
        else:
            hit = np.zeros(rows.size, dtype=bool)
        new = nodes[rows] + move
        for j, i in enumerate(rows.tolist()):
            executed[i].append(move[j])
            seen[i].append(aims[j])
            paths[i].append(new[j])
        nodes[rows] = new
        previous[rows] = move
        active[rows[hit]] = False
        t += 1
    def arrays(per_query: list[list[np.ndarray]]) -> list[np.ndarray]:
        return [np.array(x, dtype=np.float64).reshape(-1, 2) for x in per_query]

    return RecallBatch(arrays(paths), reached, arrays(labels), arrays(executed), arrays(seen))


class ScaleFreeRecaller:
    """Recall in world metres with a trained :class:`ScaleFreeRecallNet` (``free_steps``:
    the network's own :attr:`NetworkConfig.free_steps` unless given; ``route``: follow the
    map's coarse route, :mod:`.coarse_route`, or steer for the goal alone when None)."""

    attempts = 1
    _EXTRAS_KEY = "scale_free_bank"
    _ROUTE_ENTRIES = 1 << 25
    """Routes held at once, in (query, graph node) entries: queries are recalled in chunks of
    at most this many entries (a 1 M-node graph: 32 queries, ~160 MB)."""

    def __init__(self, net: ScaleFreeRecallNet, max_steps_factor: float = 3.0,
                 stop_on_collision: bool = False, free_steps: bool | None = None,
                 route: RouteConfig | None = None) -> None:
        self.net = net.eval()
        self.free_steps = net.config.free_steps if free_steps is None else bool(free_steps)
        self.max_steps_factor = float(max_steps_factor)
        self.stop_on_collision = stop_on_collision
        self.route = route

    def bank(self, blocked: np.ndarray) -> PyramidBank:
        """The pyramid of one map's blocked mask ``[rows, cols]``."""
        return PyramidBank([blocked], self.net.config.pool_factors, self.net.config.view_cells)

    def graph(self, blocked: np.ndarray) -> BlockGraph | None:
        """The block graph of one map's blocked mask ``[rows, cols]`` (None without a
        route)."""
        if self.route is None:
            return None
        return BlockGraph(blocked, self.route.block_for(np.shape(blocked)))

    def recall(self, blocked: np.ndarray, bank: PyramidBank, starts_cell: np.ndarray,
               goals_cell: np.ndarray, graph: BlockGraph | None = None) -> RecallBatch:
        """:func:`recall_cells` of starts ``[N, 2]`` to goals ``[N, 2]`` (cells of the map
        ``blocked`` whose pyramid is ``bank`` and, with a route, whose block graph is
        ``graph``: built here when not given) with this recaller's step limit, collision rule
        and route. With a route the step limit is the larger of the octile one and
        :attr:`RouteConfig.limit_factor` times the route's length."""
        starts = np.asarray(starts_cell, dtype=np.float64).reshape(-1, 2)
        goals = np.asarray(goals_cell, dtype=np.float64).reshape(-1, 2)
        step = self.net.config.step_cells
        limits = step_limit(starts, goals, step, self.max_steps_factor)
        if self.route is None:
            return recall_cells(self.net, bank, 0, blocked, starts, goals, limits,
                                stop_on_collision=self.stop_on_collision,
                                free_steps=self.free_steps)
        if graph is None:
            graph = BlockGraph(blocked, self.route.block_for(np.shape(blocked)))
        chunk = max(1, self._ROUTE_ENTRIES // max(graph.nodes, 1))
        parts = []
        for lo in range(0, starts.shape[0], chunk):
            part = slice(lo, lo + chunk)
            routes = CoarseRoutes(graph, starts[part], goals[part], self.route)
            parts.append(recall_cells(self.net, bank, 0, blocked, starts[part], goals[part],
                                      routes.step_limits(limits[part], step),
                                      stop_on_collision=self.stop_on_collision,
                                      free_steps=self.free_steps, guide=routes.aims))
        return RecallBatch([p for b in parts for p in b.paths_cell],
                           np.concatenate([b.reached for b in parts]) if parts
                           else np.zeros(0, dtype=bool),
                           [x for b in parts for x in b.labels_cell],
                           [x for b in parts for x in b.executed_cell],
                           [x for b in parts for x in b.aims_cell])

    def recall_m(self, occupancy: OccupancyMap, starts_m: np.ndarray, goals_m: np.ndarray,
                 blocking: BlockingConfig = BlockingConfig(),
                 bank: PyramidBank | None = None, graph: BlockGraph | None = None
                 ) -> tuple[list[np.ndarray], np.ndarray]:
        """Paths float64 ``[T_i, 2]`` (world metres, start first, the goal last when
        reached) from starts ``[N, 2]`` to goals ``[N, 2]`` (metres), and bool ``[N]``
        reached."""
        blocked = occupancy.blocked(blocking)
        bank = self.bank(blocked) if bank is None else bank
        starts = occupancy.world_to_cell(np.asarray(starts_m, np.float64).reshape(-1, 2))
        goals = occupancy.world_to_cell(np.asarray(goals_m, np.float64).reshape(-1, 2))
        batch = self.recall(blocked, bank, starts, goals, graph)
        paths = []
        for i, p in enumerate(batch.paths_cell):
            world = occupancy.cell_to_world(p)
            world[0] = starts_m[i]
            if batch.reached[i]:
                world[-1] = goals_m[i]
            paths.append(world)
        return paths, batch.reached

    def propose(self, context, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> Sequence[np.ndarray]:
        """:class:`PathProposer`'s call on a planner's ``MapContext``: one path per query
        (world metres; the pyramid and block graph are kept in ``context.extras``)."""
        entry = context.extras.get(self._EXTRAS_KEY)
        if entry is None:
            entry = (self.bank(context.blocked), self.graph(context.blocked))
            context.extras[self._EXTRAS_KEY] = entry
        paths, _ = self.recall_m(context.occupancy, np.asarray(starts_m), np.asarray(goals_m),
                                 context.blocking, *entry)
        return paths
