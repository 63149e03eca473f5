"""Built-environment map families: rooms with doors, corridors, warehouses and mazes.

Each ``draw_*`` function takes a seeded generator, the grid shape ``(rows, cols)``, the
resolution (metres per cell) and its frozen config, and returns a boolean ``[rows, cols]`` mask
of blocked cells. Lengths in the configs are metres, drawn per map from ``(min, max)`` ranges and
turned into whole cells (at least one), then clamped so that even a 32-cell map holds several
features. :mod:`map_families` keeps the largest 4-connected free region of the result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lstm_planner_core.map_family_tools import (
    MapFamilyError,
    check_probability,
    check_range,
    expand_runs,
    grid_edges,
    log_uniform,
    metres_to_cells,
    near,
    partition,
    positive_range,
    random_boxes,
    random_spanning_tree,
    ranges,
    rect_mask,
)
from lstm_planner_core.validate import require_int

Range = tuple[float, float]


@dataclass(frozen=True)
class RoomsConfig:
    """Rooms in a jittered grid, walls between them, doors along a random spanning tree.

    Attributes:
        room_side_m: the map's mean room side is drawn log-uniformly from this range (m).
        wall_thickness_m: wall thickness range (m; at least one cell).
        door_width_m: door width range (m; at least one cell, at most a third of its wall).
        extra_door_probability: range of the chance that a wall off the tree gets a door too.
        open_wall_probability: range of the chance that a wall off the tree is left out (halls).
        furniture_fraction: range of the share of the map covered by furniture boxes.
    """

    room_side_m: Range = (0.3, 8.0)
    wall_thickness_m: Range = (0.05, 0.3)
    door_width_m: Range = (0.05, 1.5)
    extra_door_probability: Range = (0.0, 0.3)
    open_wall_probability: Range = (0.0, 0.15)
    furniture_fraction: Range = (0.0, 0.06)

    def __post_init__(self) -> None:
        check_range("room_side_m", self.room_side_m, low=1e-3)
        check_range("wall_thickness_m", self.wall_thickness_m)
        check_range("door_width_m", self.door_width_m)
        check_range("extra_door_probability", self.extra_door_probability, high=1.0)
        check_range("open_wall_probability", self.open_wall_probability, high=1.0)
        check_range("furniture_fraction", self.furniture_fraction, high=0.5)


def draw_rooms(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
               config: RoomsConfig) -> np.ndarray:
    """Blocked mask of a floor of rooms with doors (see :class:`RoomsConfig`)."""
    rows, cols = shape
    side = float(np.clip(log_uniform(rng, config.room_side_m) / resolution_m, 4.0,
                         min(rows, cols) / 2.0))
    wall = metres_to_cells(rng.uniform(*config.wall_thickness_m), resolution_m, 1, side / 4)
    xs = partition(cols - wall, side, rng)
    ys = partition(rows - wall, side, rng)
    nx, ny = xs.size - 1, ys.size - 1
    walls = rect_mask(shape, np.zeros(xs.size), xs, np.full(xs.size, rows), xs + wall)
    walls |= rect_mask(shape, ys, np.zeros(ys.size), ys + wall, np.full(ys.size, cols))
    a, b, horizontal = grid_edges(nx, ny)
    tree = random_spanning_tree(nx * ny, a, b, rng)
    ai, aj = a % nx, a // nx
    # The wall between the two rooms of an edge: at xs[ai + 1] (horizontal neighbours) or
    # ys[aj + 1] (vertical ones); the segment runs along the shared side.
    across = np.where(horizontal, xs[np.minimum(ai + 1, nx)], ys[np.minimum(aj + 1, ny)])
    seg0 = np.where(horizontal, ys[aj] + wall, xs[ai] + wall)
    seg1 = np.where(horizontal, ys[np.minimum(aj + 1, ny)], xs[np.minimum(ai + 1, nx)])
    length = np.maximum(seg1 - seg0, 1)
    p_open = rng.uniform(*config.open_wall_probability)
    p_door = rng.uniform(*config.extra_door_probability)
    draw = rng.random(a.size)
    open_all = ~tree & (draw < p_open)
    door = tree | (~open_all & (draw < p_open + p_door * (1.0 - p_open)))
    width = np.clip(np.round(rng.uniform(*config.door_width_m, size=a.size) / resolution_m),
                    1, np.maximum(1, length // 3)).astype(np.int64)
    width = np.where(open_all, length, width)
    start = seg0 + (rng.random(a.size) * (length - width + 1)).astype(np.int64)
    start = np.where(open_all, seg0, start)
    keep = door | open_all
    h, s, w, c = horizontal[keep], start[keep], width[keep], across[keep]
    openings = rect_mask(shape, np.where(h, s, c), np.where(h, c, s),
                         np.where(h, s + w, c + wall), np.where(h, c + wall, s + w))
    blocked = walls & ~openings
    fraction = rng.uniform(*config.furniture_fraction)
    if fraction > 0.0:
        furniture = random_boxes(rng, shape, fraction, side * 0.1, side * 0.35)
        blocked |= furniture & ~near(openings, 2)
    return blocked


@dataclass(frozen=True)
class CorridorsConfig:
    """A network of corridors (a spanning tree of a jittered street grid, plus loops), with
    side rooms opening onto them; everything else is solid.

    Attributes:
        spacing_m: range of the mean distance between parallel corridors (m).
        corridor_width_m: corridor width range (m; at least one cell).
        wall_thickness_m: wall between a side room and its corridor (m).
        loop_probability: range of the chance that a grid edge off the tree is a corridor too.
        room_probability: range of the chance that a block between corridors holds a room.
    """

    spacing_m: Range = (0.6, 15.0)
    corridor_width_m: Range = (0.05, 2.5)
    wall_thickness_m: Range = (0.05, 0.3)
    loop_probability: Range = (0.0, 0.4)
    room_probability: Range = (0.0, 0.8)

    def __post_init__(self) -> None:
        check_range("spacing_m", self.spacing_m, low=1e-3)
        check_range("corridor_width_m", self.corridor_width_m)
        check_range("wall_thickness_m", self.wall_thickness_m)
        check_range("loop_probability", self.loop_probability, high=1.0)
        check_range("room_probability", self.room_probability, high=1.0)


def draw_corridors(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
                   config: CorridorsConfig) -> np.ndarray:
    """Blocked mask of a corridor network with side rooms (see :class:`CorridorsConfig`)."""
    rows, cols = shape
    spacing = float(np.clip(log_uniform(rng, config.spacing_m) / resolution_m, 8.0,
                            min(rows, cols) / 2.0))
    width = metres_to_cells(log_uniform(rng, positive_range(config.corridor_width_m)),
                            resolution_m, 1, spacing / 3)
    wall = metres_to_cells(rng.uniform(*config.wall_thickness_m), resolution_m, 1, spacing / 8)
    xs = partition(cols - width, spacing, rng)
    ys = partition(rows - width, spacing, rng)
    nx, ny = xs.size, ys.size
    a, b, horizontal = grid_edges(nx, ny)
    carved = random_spanning_tree(nx * ny, a, b, rng)
    carved |= rng.random(a.size) < rng.uniform(*config.loop_probability)
    ai, aj = a % nx, a // nx
    bi, bj = b % nx, b // nx
    w = np.clip(np.round(width * rng.uniform(0.6, 1.4, a.size)), 1, None).astype(np.int64)
    free = rect_mask(shape, ys[aj][carved], xs[ai][carved], (ys[bj] + w)[carved],
                     (xs[bi] + w)[carved])
    # Side rooms: one per block (between two corridor lines each way), inset by a wall, with a
    # door strip through that wall onto a carved corridor on one of its sides.
    bx: np.ndarray
    by: np.ndarray
    bx, by = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1))
    bx, by = bx.ravel(), by.ravel()
    lo_c, hi_c = xs[bx] + width + wall, xs[bx + 1] - wall
    lo_r, hi_r = ys[by] + width + wall, ys[by + 1] - wall
    shrink = rng.uniform(0.0, 0.3, size=(4, bx.size))
    c0 = lo_c + (shrink[0] * (hi_c - lo_c) / 2).astype(np.int64)
    c1 = hi_c - (shrink[1] * (hi_c - lo_c) / 2).astype(np.int64)
    r0 = lo_r + (shrink[2] * (hi_r - lo_r) / 2).astype(np.int64)
    r1 = hi_r - (shrink[3] * (hi_r - lo_r) / 2).astype(np.int64)
    h_index = by * (nx - 1) + bx          # horizontal edge (bx, by) - (bx + 1, by)
    v_index = ny * (nx - 1) + by * nx + bx  # vertical edge (bx, by) - (bx, by + 1)
    sides = np.stack([carved[h_index], carved[v_index], carved[h_index + nx - 1],
                      carved[v_index + 1]], axis=1)
    side = np.argmax(sides * rng.random(sides.shape), axis=1)
    has_room = ((c1 > c0) & (r1 > r0) & sides.any(axis=1)
                & (rng.random(bx.size) < rng.uniform(*config.room_probability)))
    door = np.clip(np.round(rng.uniform(0.8, 1.2, bx.size) * width), 1, None).astype(np.int64)
    along_c = c0 + (rng.random(bx.size) * np.maximum(c1 - c0 - door + 1, 1)).astype(np.int64)
    along_r = r0 + (rng.random(bx.size) * np.maximum(r1 - r0 - door + 1, 1)).astype(np.int64)
    # Door strips: bottom (0), left (1), top (2), right (3) of the room, reaching the corridor.
    d_r0 = np.select([side == 0, side == 2], [ys[by], r1], along_r)
    d_r1 = np.select([side == 0, side == 2], [r0, ys[by + 1] + 1], along_r + door)
    d_c0 = np.select([side == 1, side == 3], [xs[bx], c1], along_c)
    d_c1 = np.select([side == 1, side == 3], [c0, xs[bx + 1] + 1], along_c + door)
    sel = has_room
    free |= rect_mask(shape, r0[sel], c0[sel], r1[sel], c1[sel])
    free |= rect_mask(shape, d_r0[sel], d_c0[sel], d_r1[sel], d_c1[sel])
    return ~free


@dataclass(frozen=True)
class WarehouseConfig:
    """Rows of storage racks separated by aisles, cross aisles between rack runs, open staging
    margins with pallets, an outer wall; racks run along x or y.

    Attributes:
        scale: range of one factor (log-uniform) applied to every length below and to the
            pallets: 1 is a real warehouse; small factors give benchmark-like grids whose racks
            are a few cells deep.
        rack_depth_m: depth of one rack row (a back-to-back double rack), m.
        aisle_width_m: width of the aisles between rack rows, m.
        rack_length_m: length of one run of racks between cross aisles, m.
        cross_aisle_m: width of the cross aisles, m.
        open_margin: range of the share of each side left as open floor (staging areas).
        missing_rack_probability: chance that a rack run is absent.
        pallet_fraction: range of the share of open margins covered by pallets.
    """

    scale: Range = (0.04, 1.0)
    rack_depth_m: Range = (0.9, 2.4)
    aisle_width_m: Range = (1.2, 3.5)
    rack_length_m: Range = (5.0, 30.0)
    cross_aisle_m: Range = (1.5, 4.0)
    open_margin: Range = (0.0, 0.25)
    missing_rack_probability: float = 0.05
    pallet_fraction: Range = (0.0, 0.15)

    def __post_init__(self) -> None:
        check_range("scale", self.scale, low=1e-3)
        check_range("rack_depth_m", self.rack_depth_m, low=1e-3)
        check_range("aisle_width_m", self.aisle_width_m, low=1e-3)
        check_range("rack_length_m", self.rack_length_m, low=1e-3)
        check_range("cross_aisle_m", self.cross_aisle_m, low=1e-3)
        check_range("open_margin", self.open_margin, high=0.4)
        check_probability("missing_rack_probability", self.missing_rack_probability)
        check_range("pallet_fraction", self.pallet_fraction, high=0.5)


def draw_warehouse(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
                   config: WarehouseConfig) -> np.ndarray:
    """Blocked mask of a warehouse of racks and aisles (see :class:`WarehouseConfig`)."""
    if rng.random() < 0.5:
        return _warehouse_rows(rng, shape[::-1], resolution_m, config).T.copy()
    return _warehouse_rows(rng, shape, resolution_m, config)


def _warehouse_rows(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
                    config: WarehouseConfig) -> np.ndarray:
    """A warehouse whose racks run along the columns (x)."""
    rows, cols = shape
    small = min(rows, cols)
    wall = max(1, small // 100)
    cell_m = resolution_m / log_uniform(rng, config.scale)   # metres per cell, scaled
    depth = metres_to_cells(log_uniform(rng, config.rack_depth_m), cell_m, 1, small / 8)
    aisle = metres_to_cells(log_uniform(rng, config.aisle_width_m), cell_m, 1, small / 6)
    run = metres_to_cells(log_uniform(rng, config.rack_length_m), cell_m, 2, cols / 2)
    cross = metres_to_cells(log_uniform(rng, config.cross_aisle_m), cell_m, 1, small / 6)
    margin = rng.uniform(*config.open_margin, size=4) * np.array([rows, rows, cols, cols])
    margin = np.maximum(margin.astype(np.int64), [aisle, aisle, cross, cross]) + wall
    top, bottom, left, right = rows - margin[0], margin[1], margin[2], cols - margin[3]
    row_starts = np.arange(bottom, max(bottom, top - depth) + 1, depth + aisle)
    col_starts = np.arange(left, max(left, right - 1), run + cross)
    r0, c0 = (g.ravel() for g in np.meshgrid(row_starts, col_starts, indexing="ij"))
    present = rng.random(r0.size) >= config.missing_rack_probability
    r0, c0 = r0[present], c0[present]
    blocked = rect_mask(shape, r0, c0, np.minimum(r0 + depth, top), np.minimum(c0 + run, right))
    racks_zone = np.zeros(shape, dtype=bool)
    racks_zone[bottom:top, left:right] = True
    fraction = rng.uniform(*config.pallet_fraction)
    if fraction > 0.0:
        pallet = max(1.0, 1.2 / cell_m)
        pallets = random_boxes(rng, shape, fraction, pallet * 0.5, pallet * 1.5)
        blocked |= pallets & ~near(racks_zone, aisle)
    blocked[:wall, :] = blocked[-wall:, :] = True
    blocked[:, :wall] = blocked[:, -wall:] = True
    return blocked


@dataclass(frozen=True)
class MazeConfig:
    """A grid maze: corridors of one width per map, walls of one thickness, a spanning tree of
    the corridor grid (Kruskal's random tree or recursive division), optional loops and open
    chambers.

    Attributes:
        corridor_width_m: the map's corridor width is drawn log-uniformly from this range (m).
        wall_thickness_m: wall thickness range (m; at least one cell).
        loop_probability: range of the chance that a closed wall between corridors is opened.
        styles: which spanning trees to draw from: ``kruskal`` (many short dead ends) and
            ``division`` (recursive division: long straight walls, with chambers).
        kruskal_max_nodes: above this many corridor nodes the map uses ``division``
            (Kruskal's tree costs a sort of every wall).
        chamber_probability: chance that recursive division leaves a small region undivided.
    """

    corridor_width_m: Range = (0.05, 1.5)
    wall_thickness_m: Range = (0.05, 0.3)
    loop_probability: Range = (0.0, 0.1)
    styles: tuple[str, ...] = ("kruskal", "division")
    kruskal_max_nodes: int = 40_000
    chamber_probability: float = 0.15

    def __post_init__(self) -> None:
        check_range("corridor_width_m", self.corridor_width_m, low=1e-3)
        check_range("wall_thickness_m", self.wall_thickness_m)
        check_range("loop_probability", self.loop_probability, high=1.0)
        if not self.styles or any(s not in ("kruskal", "division") for s in self.styles):
            raise MapFamilyError(f"styles must be a non-empty subset of ('kruskal', 'division'), "
                             f"got {self.styles!r}")
        require_int(self.kruskal_max_nodes, "kruskal_max_nodes", MapFamilyError)
        check_probability("chamber_probability", self.chamber_probability)


def draw_maze(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
              config: MazeConfig) -> np.ndarray:
    """Blocked mask of a grid maze (see :class:`MazeConfig`)."""
    rows, cols = shape
    small = min(rows, cols)
    width = metres_to_cells(log_uniform(rng, config.corridor_width_m), resolution_m, 1,
                            small / 6)
    wall = metres_to_cells(rng.uniform(*config.wall_thickness_m), resolution_m, 1,
                           max(1, width))
    pitch = width + wall
    nx, ny = (cols - wall) // pitch, (rows - wall) // pitch
    style = config.styles[int(rng.integers(len(config.styles)))]
    a, b, horizontal = grid_edges(nx, ny)
    if style == "kruskal" and nx * ny <= config.kruskal_max_nodes:
        carved = random_spanning_tree(nx * ny, a, b, rng)
    else:
        carved = ~_division_walls(rng, nx, ny, config.chamber_probability)
    carved |= rng.random(a.size) < rng.uniform(*config.loop_probability)
    # The maze at node level (odd indices: corridor nodes, even: walls), expanded to cells.
    coarse = np.zeros((2 * ny + 1, 2 * nx + 1), dtype=bool)
    coarse[1::2, 1::2] = True
    n_h = ny * (nx - 1)
    coarse[1::2, 2:-1:2] = carved[:n_h].reshape(ny, nx - 1)
    coarse[2:-1:2, 1::2] = carved[n_h:].reshape(ny - 1, nx)
    row_runs = np.where(np.arange(2 * ny + 1) % 2 == 1, width, wall)
    col_runs = np.where(np.arange(2 * nx + 1) % 2 == 1, width, wall)
    row_runs[-1] += rows - row_runs.sum()
    col_runs[-1] += cols - col_runs.sum()
    return ~expand_runs(coarse, row_runs, col_runs)


def _division_walls(rng: np.random.Generator, nx: int, ny: int,
                    chamber_probability: float) -> np.ndarray:
    """Boolean ``[edges]`` of :func:`grid_edges`: the walls of a recursive-division maze.

    All regions of one depth are split at once: a wall across the longer side of each region
    (random position) with one random gap; small regions may stay open chambers.
    """
    n_h = ny * (nx - 1)
    closed = np.zeros(n_h + nx * (ny - 1), dtype=bool)
    regions = np.array([[0, 0, nx, ny]], dtype=np.int64)
    while regions.size:
        i0, j0, i1, j1 = regions.T
        w, h = i1 - i0, j1 - j0
        chamber = (w * h <= 6) & (rng.random(w.size) < chamber_probability)
        split = ((w >= 2) | (h >= 2)) & ~chamber
        i0, j0, i1, j1, w, h = (v[split] for v in (i0, j0, i1, j1, w, h))
        vertical = (w > h) | ((w == h) & (rng.random(w.size) < 0.5))
        span = np.where(vertical, w, h)
        cut = (rng.random(w.size) * (span - 1)).astype(np.int64)   # wall after node cut
        across = np.where(vertical, h, w)
        gap = (rng.random(w.size) * across).astype(np.int64)
        # Walls: for a vertical wall, horizontal edges (i0 + cut, j) for j in [j0, j1) != gap.
        offsets = ranges(across)
        owner = np.repeat(np.arange(w.size), across)
        keep = offsets != gap[owner]
        owner, offsets = owner[keep], offsets[keep]
        v = vertical[owner]
        edge = np.where(v, (j0[owner] + offsets) * (nx - 1) + i0[owner] + cut[owner],
                        n_h + (j0[owner] + cut[owner]) * nx + i0[owner] + offsets)
        closed[edge] = True
        mid_i = np.where(vertical, i0 + cut + 1, i1)
        mid_j = np.where(vertical, j1, j0 + cut + 1)
        first = np.stack([i0, j0, mid_i, mid_j], axis=1)
        second = np.stack([np.where(vertical, mid_i, i0), np.where(vertical, j0, mid_j),
                           i1, j1], axis=1)
        regions = np.concatenate([first, second])
    return closed
