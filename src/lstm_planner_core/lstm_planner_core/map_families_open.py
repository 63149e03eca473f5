"""Open map families: random clutter, city blocks and caves (game-like open regions).

Same contract as :mod:`map_families_built`: ``draw_*(rng, shape, resolution_m, config)``
returns a boolean ``[rows, cols]`` mask of blocked cells; lengths are metres drawn per map from
``(min, max)`` ranges, turned into whole cells and clamped to the map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from lstm_planner_core.map_families_built import RoomsConfig, draw_rooms
from lstm_planner_core.map_family_tools import (
    MapFamilyError,
    check_probability,
    check_range,
    connect_regions,
    log_uniform,
    metres_to_cells,
    positive_range,
    random_boxes,
    smooth_noise,
    threshold_fraction,
)

Range = tuple[float, float]


@dataclass(frozen=True)
class ClutterConfig:
    """Random clutter: single blocked cells, boxes and smooth blobs (rocks), mixed per map.

    Attributes:
        density: range of the share of the map blocked in all.
        box_side_m: range of box sides (m; at least one cell).
        blob_size_m: range of the blobs' feature size (m).
        border_wall_probability: chance that the map is closed by a one-cell border wall.
    """

    density: Range = (0.03, 0.33)
    box_side_m: Range = (0.05, 1.5)
    blob_size_m: Range = (0.1, 2.0)
    border_wall_probability: float = 0.5

    def __post_init__(self) -> None:
        check_range("density", self.density, high=0.4)
        check_range("box_side_m", self.box_side_m)
        check_range("blob_size_m", self.blob_size_m, low=1e-3)
        check_probability("border_wall_probability", self.border_wall_probability)


def draw_clutter(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
                 config: ClutterConfig) -> np.ndarray:
    """Blocked mask of random clutter (see :class:`ClutterConfig`)."""
    rows, cols = shape
    small = min(rows, cols)
    total = rng.uniform(*config.density)
    cells, boxes, blobs = total * rng.dirichlet([1.0, 1.0, 1.0])
    blocked = rng.random(shape, dtype=np.float32) < cells
    if boxes > 0.005:
        lo, hi = (min(s / resolution_m, small / 8) for s in positive_range(config.box_side_m))
        side = log_uniform(rng, (max(1.0, lo), max(1.0, hi)))
        blocked |= random_boxes(rng, shape, boxes, side * 0.5, side * 1.5)
    if blobs > 0.005:
        feature = float(np.clip(log_uniform(rng, config.blob_size_m) / resolution_m, 2.0,
                                small / 6))
        blocked |= threshold_fraction(smooth_noise(rng, shape, feature), blobs)
    if rng.random() < config.border_wall_probability:
        blocked[[0, -1], :] = True
        blocked[:, [0, -1]] = True
    return blocked


@dataclass(frozen=True)
class CityConfig:
    """City blocks: street grids in a few districts (each its own angle), bent by smooth
    noise, buildings between the streets, some parks and alleys.

    Attributes:
        block_side_m: range of the map's mean block side (m).
        street_width_m: range of the street width (m; at least one cell).
        districts: inclusive range of the number of districts (Voronoi regions of the map).
        rotated_probability: chance that a district's grid is turned by a random angle.
        warp: range of the street bending amplitude, in block sides.
        park_probability: range of the chance that a block is an open park.
        alley_probability: range of the chance that a block is split by a narrow alley.
    """

    block_side_m: Range = (0.4, 12.0)
    street_width_m: Range = (0.05, 3.0)
    districts: tuple[int, int] = (1, 3)
    rotated_probability: float = 0.5
    warp: Range = (0.0, 0.25)
    park_probability: Range = (0.0, 0.15)
    alley_probability: Range = (0.0, 0.5)

    def __post_init__(self) -> None:
        check_range("block_side_m", self.block_side_m, low=1e-3)
        check_range("street_width_m", self.street_width_m, low=1e-3)
        check_range("districts", self.districts, low=1, high=8)
        check_probability("rotated_probability", self.rotated_probability)
        check_range("warp", self.warp, high=1.0)
        check_range("park_probability", self.park_probability, high=1.0)
        check_range("alley_probability", self.alley_probability, high=1.0)


def draw_city(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
              config: CityConfig) -> np.ndarray:
    """Blocked mask of city blocks and streets (see :class:`CityConfig`)."""
    rows, cols = shape
    small = min(rows, cols)
    block = float(np.clip(log_uniform(rng, config.block_side_m) / resolution_m, 3.0,
                          small / 3.0))
    street = metres_to_cells(log_uniform(rng, config.street_width_m), resolution_m, 1,
                             block / 2)
    amplitude = rng.uniform(*config.warp) * block
    warp = None
    if amplitude >= 0.5:
        warp = (amplitude * smooth_noise(rng, shape, block * 3.0),
                amplitude * smooth_noise(rng, shape, block * 3.0))
    count = int(rng.integers(config.districts[0], config.districts[1] + 1))
    centres = rng.uniform(0.0, 1.0, size=(count, 2)) * np.array([rows, cols])
    owner, border = _districts(shape, centres, street)
    p_park = rng.uniform(*config.park_probability)
    p_alley = rng.uniform(*config.alley_probability)
    grids = [_StreetGrid.draw(rng, block, street, config.rotated_probability, p_park, p_alley,
                              warped=warp is not None) for _ in range(count)]
    free = np.empty(shape, dtype=bool)
    ys = np.arange(rows, dtype=np.float32)[:, None]
    xs = np.arange(cols, dtype=np.float32)[None, :]
    # Row chunks keep the temporaries in cache; the work per cell is a few float operations.
    y: np.ndarray       # float32 rows and columns, float64 where warped
    x: np.ndarray
    for r0 in range(0, rows, _CHUNK_ROWS):
        r1 = min(rows, r0 + _CHUNK_ROWS)
        y, x = ys[r0:r1], xs
        if warp is not None:
            y, x = y + warp[0][r0:r1], x + warp[1][r0:r1]
        chunk = border[r0:r1].copy()
        for k, grid in enumerate(grids):
            open_k = grid.open_cells(x, y)
            if count > 1:
                open_k &= owner[r0:r1] == k
            chunk |= open_k
        free[r0:r1] = chunk
    return ~free


_CHUNK_ROWS = 128


@dataclass(frozen=True)
class _StreetGrid:
    """One district's street grid, in units of its block pitch (u along x turned by the angle).

    A cell is open where its fractional ``u`` or ``v`` is below the street's share of the
    pitch, in a park block, or on the alley through an alley block (blocks picked by a hash of
    the block's indices).
    """

    au: float
    bu: float
    cu: float
    av: float
    bv: float
    cv: float
    street_u: float
    street_v: float
    alley_mid: float
    alley_half: float
    salt: int
    park_below: int
    alley_above: int

    @staticmethod
    def draw(rng: np.random.Generator, block: float, street: int, rotated_probability: float,
             p_park: float, p_alley: float, warped: bool) -> "_StreetGrid":
        angle = rng.uniform(0.0, np.pi) if rng.random() < rotated_probability else 0.0
        if angle or warped:
            # A slanted street one cell wide is a diagonal staircase: 8- but not 4-connected.
            street = max(street, 2)
        pitch_u = block * rng.uniform(0.7, 1.3) + street
        pitch_v = block * rng.uniform(0.7, 1.3) + street
        cos, sin = np.cos(angle), np.sin(angle)
        alley = max(1.0, street / 2.0)
        return _StreetGrid(cos / pitch_u, sin / pitch_u, rng.uniform(), -sin / pitch_v,
                           cos / pitch_v, rng.uniform(), street / pitch_u, street / pitch_v,
                           (street + (pitch_u - street) / 2.0) / pitch_u, alley / 2.0 / pitch_u,
                           int(rng.integers(1, 2**30)), int(p_park * 1024),
                           int((1.0 - p_alley) * 1024))

    def open_cells(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Boolean mask of the open cells at cell coordinates ``x`` (cols), ``y`` (rows)."""
        u = (self.au * x + self.bu * y + self.cu).astype(np.float32, copy=False)
        v = (self.av * x + self.bv * y + self.cv).astype(np.float32, copy=False)
        iu, iv = np.floor(u), np.floor(v)
        u -= iu
        v -= iv
        out = (u < self.street_u) | (v < self.street_v)
        key = (iu.astype(np.int32) * 73856093) ^ (iv.astype(np.int32) * 19349663)
        key ^= self.salt
        key &= 1023
        out |= key < self.park_below
        u -= self.alley_mid
        out |= (key >= self.alley_above) & (np.abs(u) < self.alley_half)
        return out


def _districts(shape: tuple[int, int], centres: np.ndarray,
               street: int) -> tuple[np.ndarray, np.ndarray]:
    """``(owner, border)``: each cell's nearest centre (int8), and the avenues between them.

    Large maps are computed on a 2x coarser grid (borders are avenues at least a few cells
    wide, so the steps do not show) and expanded.
    """
    rows, cols = shape
    if len(centres) == 1:
        return np.zeros(shape, dtype=np.int8), np.zeros(shape, dtype=bool)
    step = 1 if rows * cols <= 1_000_000 else 2
    y = (np.arange(0, rows, step, dtype=np.float32) + step / 2.0)[:, None]
    x = (np.arange(0, cols, step, dtype=np.float32) + step / 2.0)[None, :]
    first = np.hypot(y - np.float32(centres[0][0]), x - np.float32(centres[0][1]))
    second = np.full_like(first, np.inf)
    owner = np.zeros(first.shape, dtype=np.int8)
    for k, (cy, cx) in enumerate(centres[1:], start=1):
        dist = np.hypot(y - np.float32(cy), x - np.float32(cx))
        closer = dist < first
        np.copyto(second, np.where(closer, first, np.minimum(second, dist)))
        np.copyto(first, dist, where=closer)
        owner[closer] = k
    border = (second - first) < max(float(street), 1.5 * step)

    def expand(a: np.ndarray) -> np.ndarray:
        if step == 1:
            return a
        h, w = a.shape
        big = np.broadcast_to(a[:, None, :, None], (h, step, w, step)).reshape(h * step,
                                                                             w * step)
        return big[:rows, :cols]

    return expand(owner), expand(border)


@dataclass(frozen=True)
class CaveConfig:
    """Caves and game-like open regions: multi-octave smooth noise, thresholded, with
    cellular-automaton smoothing; some maps are winding ridge passages, some hold a built part
    (rooms and doors, as in a game level's keep) next to the open ground.

    Attributes:
        feature_m: range of the largest feature size (m).
        free_fraction: range of the share of the map that is free before the largest region
            is kept.
        octaves: number of noise octaves (each half the feature size of the previous).
        roughness: range of the amplitude ratio between octaves.
        ridge_probability: chance of a ridge map (free where the noise is near zero).
        smoothing_steps: inclusive range of majority-vote (3x3) smoothing steps.
        structure_probability: chance that a built part replaces some of the open ground.
        structure_share: range of the share of the map the built part covers.
        tunnels: whether separate open regions of at least ``MIN_TUNNEL_REGION`` of the map are
            joined to the largest by straight tunnels (else they are filled).
    """

    feature_m: Range = (0.5, 25.0)
    free_fraction: Range = (0.52, 0.72)
    octaves: int = 3
    roughness: Range = (0.25, 0.6)
    ridge_probability: float = 0.25
    smoothing_steps: tuple[int, int] = (0, 2)
    structure_probability: float = 0.25
    structure_share: Range = (0.2, 0.5)
    tunnels: bool = True

    def __post_init__(self) -> None:
        check_range("feature_m", self.feature_m, low=1e-3)
        check_range("free_fraction", self.free_fraction, low=0.05, high=0.95)
        if not 1 <= self.octaves <= 6:
            raise MapFamilyError(f"octaves must be in 1..6, got {self.octaves}")
        check_range("roughness", self.roughness, high=1.0)
        check_probability("ridge_probability", self.ridge_probability)
        check_range("smoothing_steps", self.smoothing_steps, high=8)
        check_probability("structure_probability", self.structure_probability)
        check_range("structure_share", self.structure_share, high=1.0)


def draw_cave(rng: np.random.Generator, shape: tuple[int, int], resolution_m: float,
              config: CaveConfig) -> np.ndarray:
    """Blocked mask of a cave or open game-like region (see :class:`CaveConfig`)."""
    small = min(shape)
    feature = float(np.clip(log_uniform(rng, config.feature_m) / resolution_m, 4.0,
                            small / 2.0))
    roughness = rng.uniform(*config.roughness)
    field = smooth_noise(rng, shape, feature)
    for octave in range(1, config.octaves):
        size = feature / 2.0 ** octave
        if size < 6.0:  # finer octaves barely show and cost the most (a full-size filter)
            break
        field += roughness ** octave * smooth_noise(rng, shape, size)
    fraction = rng.uniform(*config.free_fraction)
    if rng.random() < config.ridge_probability:
        np.abs(field, out=field)
        np.negative(field, out=field)
        fraction *= 0.7  # passages along the noise's zero lines: narrower than open ground
    free = threshold_fraction(field, fraction)
    low, high = (int(s) for s in config.smoothing_steps)
    for _ in range(int(rng.integers(low, high + 1))):
        free = ndimage.uniform_filter(free.astype(np.float32), size=3, mode="constant") > 0.5
    if rng.random() < config.structure_probability:
        side_m = feature * resolution_m
        building = draw_rooms(rng, shape, resolution_m,
                              RoomsConfig(room_side_m=(0.2 * side_m, 0.6 * side_m),
                                          furniture_fraction=(0.0, 0.0)))
        zone = threshold_fraction(smooth_noise(rng, shape, 2.0 * feature),
                                  rng.uniform(*config.structure_share))
        free = np.where(zone, ~building, free)
    free[[0, -1], :] = False
    free[:, [0, -1]] = False
    if config.tunnels:
        free = connect_regions(free, rng, int(MIN_TUNNEL_REGION * free.size),
                               half_width=max(1, round(feature / 16)))
        free[[0, -1], :] = False
        free[:, [0, -1]] = False
    return ~free


MIN_TUNNEL_REGION = 0.002
"""Cave regions smaller than this share of the map are filled rather than tunnelled to."""
