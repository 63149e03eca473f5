"""A coarse route for the recall to follow: the map's block graph and its cost-to-go per goal.

The map is cut into ``block_cells x block_cells`` blocks, and each block's free cells into
their 4-connected components (a block split by a wall holds two components). Those components
are the graph's nodes; two components in side-by-side blocks are joined when free cells of
each touch across the blocks' shared side. The edge's *portal* is the mean of the touching
pairs' midpoints (or, where that mean falls on a wall between two openings of the side, the
touching pair nearest it), its cost the distance from one component's centre through the
portal to the other's. The graph is exact about connectivity (a 4-connected free path exists
between two cells iff their components are joined), so a query whose goal is reachable always
has a route; it is coarse about length (about one node per block, so ``block_cells ** 2``
times fewer nodes than the map has cells).

One Dijkstra from the goal's component gives every component's cost-to-go and its next
component; :meth:`CoarseRoutes.aims` turns that into the point each query's recall steers for:
the farthest of the next ``horizon`` portal *entries* (half a cell past each portal, into the
next component, so a node that reaches one has crossed; the goal last) that the node sees over
a free straight segment. When it sees none (its component bends, so the next portal is behind a
wall of its own block), the aim is the farthest cell centre it sees on the component's own
shortest way to that portal, else the portal itself. The recall network does the rest: it steps
in the map's own cells towards that point, so the route only has to say which door, not how to
pass it.
All coordinates are continuous cell coordinates ``(col, row)``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from lstm_planner_core.collision import segments_blocked
from lstm_planner_core.scale_free.config import ScaleFreeError
from lstm_planner_core.validate import require_finite, require_int


@dataclass(frozen=True)
class RouteConfig:
    """How the coarse route is built and followed.

    Attributes:
        block_cells: side of a block (map cells); doubled while the map would hold more than
            ``max_blocks`` blocks (:meth:`block_for`).
        horizon: portals ahead of the node that may be its aim (the goal is always one).
        limit_factor: the recall's step limit is this times the route's length from the start
            (in steps), and never below the octile-distance limit.
        max_blocks: the most blocks of one map's graph.
    """

    block_cells: int = 2
    horizon: int = 8
    limit_factor: float = 2.0
    max_blocks: int = 1 << 20

    def __post_init__(self) -> None:
        require_int(self.block_cells, "block_cells", ScaleFreeError)
        require_int(self.horizon, "horizon", ScaleFreeError)
        require_finite(self.limit_factor, "limit_factor", ScaleFreeError, above=0.0)
        object.__setattr__(self, "limit_factor", float(self.limit_factor))
        require_int(self.max_blocks, "max_blocks", ScaleFreeError)

    def block_for(self, shape: tuple[int, int]) -> int:
        """The block side for a map of ``shape = (rows, cols)`` cells."""
        rows, cols = shape
        f = self.block_cells
        while math.ceil(rows / f) * math.ceil(cols / f) > self.max_blocks:
            f *= 2
        return f


class BlockGraph:
    """The block-component graph of one blocked mask bool ``[rows, cols]``."""

    def __init__(self, blocked: np.ndarray, block_cells: int) -> None:
        mask = np.asarray(blocked, dtype=bool)
        if mask.ndim != 2 or mask.size == 0:
            raise ScaleFreeError(f"a block graph needs a 2-D mask, got shape {mask.shape}")
        self.blocked = mask
        self.block_cells = f = int(block_cells)
        rows, cols = mask.shape
        hr, wc = -(-rows // f), -(-cols // f)
        free = np.zeros((hr * f, wc * f), dtype=bool)
        free[:rows, :cols] = ~mask
        # [blocks, f, f]: label each block on its own (the structure joins no two blocks)
        cubes = free.reshape(hr, f, wc, f).transpose(0, 2, 1, 3).reshape(hr * wc, f, f)
        cross = np.zeros((3, 3, 3), dtype=bool)
        cross[1] = ndimage.generate_binary_structure(2, 1)
        cube_labels, n = ndimage.label(cubes, structure=cross)
        labels = (cube_labels.reshape(hr, wc, f, f).transpose(0, 2, 1, 3)
                  .reshape(hr * f, wc * f)[:rows, :cols].astype(np.int64) - 1)
        self.labels = labels                       # int64 [rows, cols], -1 blocked
        self.nodes = int(n)
        r_idx, c_idx = np.nonzero(labels >= 0)
        lab = labels[r_idx, c_idx]
        count = np.bincount(lab, minlength=n).astype(np.float64)
        self.centres = np.stack([np.bincount(lab, c_idx + 0.5, n) / np.maximum(count, 1),
                                 np.bincount(lab, r_idx + 0.5, n) / np.maximum(count, 1)], 1)
        pairs, mids, ahead = [], [], []
        # side-by-side free cells in different blocks, along columns then along rows; `ahead`
        # is half a cell across the boundary, from the pair's first cell to its second
        for axis in (1, 0):
            a = labels[:, :-1] if axis == 1 else labels[:-1, :]
            b = labels[:, 1:] if axis == 1 else labels[1:, :]
            rr, cc = np.nonzero((a >= 0) & (b >= 0) & (a != b))
            pairs.append(np.stack([a[rr, cc], b[rr, cc]], 1))
            mid_c = cc + (1.0 if axis == 1 else 0.5)
            mid_r = rr + (0.5 if axis == 1 else 1.0)
            mids.append(np.stack([mid_c, mid_r], 1))
            ahead.append(np.tile([0.5, 0.0] if axis == 1 else [0.0, 0.5], (rr.size, 1)))
        # diagonal neighbours across a block corner whose four cells are all free
        corner_r = np.arange(f - 1, rows - 1, f)
        corner_c = np.arange(f - 1, cols - 1, f)
        if corner_r.size and corner_c.size:
            grid_r, grid_c = np.meshgrid(corner_r, corner_c, indexing="ij")
            rr, cc = grid_r.ravel(), grid_c.ravel()
            quad = (labels[rr, cc] >= 0) & (labels[rr + 1, cc] >= 0) \
                & (labels[rr, cc + 1] >= 0) & (labels[rr + 1, cc + 1] >= 0)
            rr, cc = rr[quad], cc[quad]
            corner = np.stack([cc + 1.0, rr + 1.0], 1)
            pairs += [np.stack([labels[rr, cc], labels[rr + 1, cc + 1]], 1),
                      np.stack([labels[rr, cc + 1], labels[rr + 1, cc]], 1)]
            mids += [corner, corner]
            ahead += [np.tile([0.5, 0.5], (rr.size, 1)), np.tile([-0.5, 0.5], (rr.size, 1))]
        pair = np.concatenate(pairs).reshape(-1, 2)
        mid = np.concatenate(mids).reshape(-1, 2)
        across = np.concatenate(ahead).reshape(-1, 2)
        across = np.where((pair[:, 0] > pair[:, 1])[:, None], -across, across)
        pair = np.sort(pair, axis=1)
        keys, inverse = np.unique(pair[:, 0] * n + pair[:, 1], return_inverse=True)
        inverse = inverse.reshape(-1)
        e = keys.size
        hits = np.bincount(inverse, minlength=e).astype(np.float64)
        mean = np.stack([np.bincount(inverse, mid[:, 0], e), np.bincount(inverse, mid[:, 1], e)],
                        1) / np.maximum(hits, 1)[:, None]
        # A side with two openings has its mean on the wall between them: there the portal is
        # the touching pair nearest the mean. The mean stands where it lies on an opening
        # (within half a cell of a touching pair's midpoint along the shared side).
        gap = np.linalg.norm(mid - mean[inverse], axis=1)
        order = np.lexsort((gap, inverse))
        first = order[np.searchsorted(inverse[order], np.arange(e))]
        on_opening = gap[first] <= 0.5 + 1e-9
        portal = np.where(on_opening[:, None], mean, mid[first])
        self._across = across[first]                # float64 [E, 2]: from ea's side to eb's
        ea, eb = keys // n, keys % n
        cost = (np.linalg.norm(self.centres[ea] - portal, axis=1)
                + np.linalg.norm(portal - self.centres[eb], axis=1))
        self.edges = np.stack([ea, eb], 1)          # int64 [E, 2]
        self.portals = portal                       # float64 [E, 2]
        self.matrix = sparse.coo_matrix((np.maximum(cost, 1e-6), (ea, eb)),
                                        shape=(n, n)).tocsr()
        # the portal of edge (a, b) either way, for the route's lookups
        self._edge_keys = np.concatenate([ea * n + eb, eb * n + ea])
        self._edge_rows = np.concatenate([np.arange(e), np.arange(e)])
        order = np.argsort(self._edge_keys)
        self._edge_keys, self._edge_rows = self._edge_keys[order], self._edge_rows[order]

    def node_of(self, points_cell: np.ndarray) -> np.ndarray:
        """int64 ``[N]``: the component of each point's cell ``[N, 2]`` (-1: blocked or off the
        map)."""
        pts = np.asarray(points_cell, dtype=np.float64).reshape(-1, 2)
        safe = np.where(np.isfinite(pts), pts, -1.0)
        col = np.floor(safe[:, 0]).astype(np.int64)
        row = np.floor(safe[:, 1]).astype(np.int64)
        rows, cols = self.labels.shape
        inside = (col >= 0) & (row >= 0) & (col < cols) & (row < rows)
        out = self.labels[np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)]
        return np.where(inside, out, -1)

    def inner_way(self, node_cell: np.ndarray, point_cell: np.ndarray) -> np.ndarray:
        """float64 ``[T, 2]``: the cell centres of a shortest 4-connected way inside the
        component of ``node_cell`` ``[2]``, from the cell after the node's own to the
        component's cell nearest ``point_cell`` ``[2]`` (a portal on the component's side);
        empty when the node's cell is that cell or blocked. A component lies in one block, so
        the way has fewer than ``block_cells ** 2`` cells."""
        col, row = (int(math.floor(v)) for v in node_cell)
        rows, cols = self.labels.shape
        if not (0 <= row < rows and 0 <= col < cols) or self.labels[row, col] < 0:
            return np.zeros((0, 2))
        comp, f = self.labels[row, col], self.block_cells
        r0, c0 = row - row % f, col - col % f
        cells = [(r, c) for r in range(r0, min(r0 + f, rows)) for c in range(c0, min(c0 + f, cols))
                 if self.labels[r, c] == comp]
        members = set(cells)
        centre = np.asarray(cells, dtype=np.float64)[:, ::-1] + 0.5
        target = cells[int(np.argmin(np.linalg.norm(centre - np.asarray(point_cell), axis=1)))]
        back: dict[tuple[int, int], tuple[int, int] | None] = {(row, col): None}
        todo = deque([(row, col)])
        while todo and target not in back:
            r, c = todo.popleft()
            for nxt in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if nxt in members and nxt not in back:
                    back[nxt] = (r, c)
                    todo.append(nxt)
        way: list[tuple[int, int]] = []
        at: tuple[int, int] | None = target
        while at is not None and at != (row, col):
            way.append(at)
            at = back.get(at)
        return np.asarray(way[::-1], dtype=np.float64).reshape(-1, 2)[:, ::-1] + 0.5

    def _lookup(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(int64 ``[N]`` the edge row of each pair ``a[i], b[i]``, either way round; bool
        ``[N]`` the pair is an edge: where it is not, the row is meaningless)."""
        keys = np.asarray(a, np.int64) * self.nodes + np.asarray(b, np.int64)
        if self._edge_keys.size == 0:
            return np.zeros(keys.shape, np.int64), np.zeros(keys.shape, bool)
        at = np.clip(np.searchsorted(self._edge_keys, keys), 0, self._edge_keys.size - 1)
        return self._edge_rows[at], self._edge_keys[at] == keys

    def joined(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """bool ``[N]``: components ``a[i]`` and ``b[i]`` share an edge."""
        return self._lookup(a, b)[1]

    def portal(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """float64 ``[N, 2]``: the portal between joined components ``a[i]`` and ``b[i]``."""
        return self.portals[self._lookup(a, b)[0]]

    def entry(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """float64 ``[N, 2]``: the point half a cell past the portal from ``a[i]`` into
        ``b[i]`` (a free point of ``b[i]``'s cells): a node that reaches it has crossed."""
        rows = self._lookup(a, b)[0]
        sign = np.where(self.edges[rows, 0] == np.asarray(a, np.int64), 1.0, -1.0)
        return self.portals[rows] + sign[:, None] * self._across[rows]


class CoarseRoutes:
    """The routes of N queries on one :class:`BlockGraph`: one Dijkstra per distinct goal."""

    def __init__(self, graph: BlockGraph, starts_cell: np.ndarray, goals_cell: np.ndarray,
                 config: RouteConfig) -> None:
        """Routes from starts ``[N, 2]`` to goals ``[N, 2]`` (cells)."""
        self.graph = graph
        self.config = config
        self.goals = np.asarray(goals_cell, dtype=np.float64).reshape(-1, 2)
        starts = np.asarray(starts_cell, dtype=np.float64).reshape(-1, 2)
        q, n = self.goals.shape[0], graph.nodes
        self.goal_nodes = graph.node_of(self.goals)
        start_nodes = graph.node_of(starts)
        self.next_node = np.tile(np.arange(n, dtype=np.int32), (q, 1))   # int32 [N, nodes]
        self.routed = np.zeros((q, n), dtype=bool)                         # a route exists
        self.length_cell = np.full(q, np.inf)                              # from each start
        sources, where = np.unique(self.goal_nodes, return_inverse=True)
        where = where.reshape(-1)
        for s, source in enumerate(sources.tolist()):
            if source < 0:
                continue
            dist, pred = csgraph.dijkstra(graph.matrix, directed=False, indices=source,
                                          return_predecessors=True)
            mine = np.flatnonzero(where == s)
            self.next_node[mine] = np.where(pred >= 0, pred, np.arange(n)).astype(np.int32)
            self.routed[mine] = np.isfinite(dist)
            ok = start_nodes[mine] >= 0
            near = np.linalg.norm(starts[mine] - graph.centres[np.maximum(start_nodes[mine], 0)],
                                  axis=1)
            self.length_cell[mine] = np.where(ok, dist[np.maximum(start_nodes[mine], 0)] + near,
                                              np.inf)

    def follow_teacher(self, queries: np.ndarray, cost_cell: np.ndarray,
                       next_cell: np.ndarray) -> None:
        """Route queries ``queries`` (one goal) as a cell-level teacher would: each component
        leads to the component of the teacher's next cell from its own cheapest cell.

        ``cost_cell`` float64 ``[rows * cols]`` is the teacher's cost-to-go (inf: no way),
        ``next_cell`` int ``[rows * cols]`` its next cell (row-major). Costs fall strictly
        along the teacher's steps, so the table has no cycle and ends at the goal's
        component; the teacher's steps (8-connected, a diagonal only through four free
        cells) always cross a graph edge, and a component whose step would not keeps its
        geometric next. A network trained to steer for these aims sees aims that agree with
        the teacher's labels (the geometric route may pick another door than the teacher's
        clearance-weighted one); :attr:`length_cell` stays the geometric route's.
        """
        g = self.graph
        labels = g.labels.ravel()
        cost = np.asarray(cost_cell, dtype=np.float64).reshape(-1)
        nxt = np.asarray(next_cell, dtype=np.int64).reshape(-1)
        if cost.size != labels.size or nxt.size != labels.size:
            raise ScaleFreeError(f"teacher tables of {cost.size} and {nxt.size} cells for a "
                                 f"map of {labels.size}")
        cells = np.flatnonzero(labels >= 0)
        order = cells[np.lexsort((cost[cells], labels[cells]))]
        rep = order[np.searchsorted(labels[order], np.arange(g.nodes))]   # cheapest cell
        there = labels[nxt[rep]]
        here = np.arange(g.nodes)
        reachable = np.isfinite(cost[rep])
        ok = reachable & (there >= 0) & ((there == here) | g.joined(here, np.maximum(there, 0)))
        q = np.asarray(queries, dtype=np.int64).reshape(-1)
        self.next_node[q] = np.where(ok, there, self.next_node[q]).astype(np.int32)
        self.routed[q] = reachable

    def step_limits(self, octile_limits: np.ndarray, step_cells: float) -> np.ndarray:
        """int64 ``[N]``: per query the larger of ``octile_limits`` and ``limit_factor`` times
        the route's length from the start, in steps."""
        by_route = np.where(np.isfinite(self.length_cell),
                            np.ceil(self.config.limit_factor * self.length_cell / step_cells)
                            + 2, 0)
        return np.maximum(np.asarray(octile_limits, np.int64), by_route.astype(np.int64))

    def aims(self, queries: np.ndarray, nodes_cell: np.ndarray) -> np.ndarray:
        """float64 ``[K, 2]``: the point each node of query ``queries[k]`` steers for (the
        goal itself when the node's component is the goal's, has no route, or is not free).

        The aim is the farthest point in sight among the entries of the next ``horizon``
        components and the goal. When none is in sight (a one-cell corridor turns at the
        portal, so the point past it is behind the corner, or the node's component bends
        inside its block) the node steers for the farthest cell centre in sight on the
        component's own way to the next portal (:meth:`BlockGraph.inner_way`), else for the
        portal itself, which lies on the component's own side.
        """
        q = np.asarray(queries, dtype=np.int64).reshape(-1)
        nodes = np.asarray(nodes_cell, dtype=np.float64).reshape(-1, 2)
        k = q.size
        goals = self.goals[q]
        current = self.graph.node_of(nodes)
        routed = (current >= 0) & self.routed[q, np.maximum(current, 0)]
        h = self.config.horizon
        # [K, h + 2, 2]: the next portal, then the entries, the goal last
        cands = np.repeat(goals[:, None, :], h + 2, axis=1)
        live = routed & (current != self.goal_nodes[q])
        here = np.maximum(current, 0)
        first = np.zeros(k, dtype=bool)              # the node has a next portal
        for j in range(h):
            there = self.next_node[q, here].astype(np.int64)
            step = live & (there != here)
            if j == 0:
                cands[step, 0] = self.graph.portal(here[step], there[step])
                first = step
            cands[step, j + 1] = self.graph.entry(here[step], there[step])
            live = step & (there != self.goal_nodes[q])
            here = np.where(step, there, here)
        starts = np.repeat(nodes, h + 2, axis=0)
        seen = ~segments_blocked(self.graph.blocked, starts,
                                 cands.reshape(-1, 2)).reshape(k, h + 2)
        last = h + 1 - np.argmax(seen[:, ::-1], axis=1)
        pick = np.where(seen.any(axis=1), last, 0)
        aim = cands[np.arange(k), pick]
        for i in np.flatnonzero(first & ~seen.any(axis=1)).tolist():
            way = self.graph.inner_way(nodes[i], cands[i, 0])
            if way.shape[0]:
                free = ~segments_blocked(self.graph.blocked,
                                         np.repeat(nodes[i:i + 1], way.shape[0], axis=0), way)
                if free.any():
                    aim[i] = way[way.shape[0] - 1 - int(np.argmax(free[::-1]))]
        return np.where(routed[:, None], aim, goals)
