"""Open map families: random clutter, city blocks and caves (game-like open regions).

Same contract as :mod:`map_families_built`: ``draw_*(rng, shape, resolution_m, config)``
returns a boolean ``[rows, cols]`` mask of blocked cells; lengths are metres drawn per map from
``(min, max)`` ranges, turned into whole cells and clamped to the map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from lstm_planner_core.map_families_built import _boxes, _positive
from lstm_planner_core.map_family_tools import (check_probability, check_range, log_uniform,
                                                metres_to_cells, smooth_noise,
                                                threshold_fraction)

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
        lo, hi = (min(s / resolution_m, small / 8) for s in _positive(config.box_side_m))
        side = log_uniform(rng, (max(1.0, lo), max(1.0, hi)))
        blocked |= _boxes(rng, shape, boxes, side * 0.5, side * 1.5)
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
    y = np.arange(rows, dtype=np.float32)[:, None]
    x = np.arange(cols, dtype=np.float32)[None, :]
    amplitude = rng.uniform(*config.warp) * block
    if amplitude >= 0.5:
        y = y + amplitude * smooth_noise(rng, shape, block * 3.0)
        x = x + amplitude * smooth_noise(rng, shape, block * 3.0)
    count = int(rng.integers(config.districts[0], config.districts[1] + 1))
    centres = rng.uniform(0.0, 1.0, size=(count, 2)) * np.array([rows, cols])
    p_park = rng.uniform(*config.park_probability)
    p_alley = rng.uniform(*config.alley_probability)
    free = np.zeros(shape, dtype=bool)
    if count == 1:
        owner = np.zeros(shape, dtype=np.int8)
    else:
        dist = np.stack([(y - cy) ** 2 + (x - cx) ** 2 for cy, cx in centres])
        order = np.sort(dist, axis=0)
        owner = np.argmin(dist, axis=0).astype(np.int8)
        # District borders are avenues: the cells about as near to two centres.
        free |= (np.sqrt(order[1]) - np.sqrt(order[0])) < street
    for k in range(count):
        angle = rng.uniform(0.0, np.pi) if rng.random() < config.rotated_probability else 0.0
        pitch_u = block * rng.uniform(0.7, 1.3) + street
        pitch_v = block * rng.uniform(0.7, 1.3) + street
        u = np.cos(angle) * x + np.sin(angle) * y + rng.uniform(0.0, pitch_u)
        v = np.cos(angle) * y - np.sin(angle) * x + rng.uniform(0.0, pitch_v)
        fu, fv = np.mod(u, pitch_u), np.mod(v, pitch_v)
        open_k = (fu < street) | (fv < street)
        bu = np.floor(u / pitch_u).astype(np.int64)
        bv = np.floor(v / pitch_v).astype(np.int64)
        salt = int(rng.integers(1, 2**31))
        draw = ((bu * 73856093) ^ (bv * 19349663) ^ salt) % 10007 / 10007.0
        open_k |= draw < p_park
        alley = max(1.0, street / 2.0)
        middle = street + (pitch_u - street) / 2.0
        open_k |= (draw > 1.0 - p_alley) & (np.abs(fu - middle) < alley / 2.0)
        free |= open_k & (owner == k)
    return ~free


@dataclass(frozen=True)
class CaveConfig:
    """Caves and game-like open regions: multi-octave smooth noise, thresholded, with
    cellular-automaton smoothing; some maps are winding ridge passages.

    Attributes:
        feature_m: range of the largest feature size (m).
        free_fraction: range of the share of the map that is free before the largest region
            is kept.
        octaves: number of noise octaves (each half the feature size of the previous).
        roughness: range of the amplitude ratio between octaves.
        ridge_probability: chance of a ridge map (free where the noise is near zero).
        smoothing_steps: inclusive range of majority-vote (3x3) smoothing steps.
    """

    feature_m: Range = (0.5, 25.0)
    free_fraction: Range = (0.45, 0.7)
    octaves: int = 3
    roughness: Range = (0.25, 0.6)
    ridge_probability: float = 0.25
    smoothing_steps: tuple[int, int] = (0, 2)

    def __post_init__(self) -> None:
        check_range("feature_m", self.feature_m, low=1e-3)
        check_range("free_fraction", self.free_fraction, low=0.05, high=0.95)
        if not 1 <= self.octaves <= 6:
            raise ValueError(f"octaves must be in 1..6, got {self.octaves}")
        check_range("roughness", self.roughness, high=1.0)
        check_probability("ridge_probability", self.ridge_probability)
        check_range("smoothing_steps", self.smoothing_steps, high=8)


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
        if size < 6.0:  # finer octaves would need a full-size filter: too slow, barely seen
            break
        field += roughness ** octave * smooth_noise(rng, shape, size)
    fraction = rng.uniform(*config.free_fraction)
    if rng.random() < config.ridge_probability:
        np.abs(field, out=field)
        np.negative(field, out=field)
        fraction = min(fraction, 0.45)
    free = threshold_fraction(field, fraction)
    low, high = (int(s) for s in config.smoothing_steps)
    for _ in range(int(rng.integers(low, high + 1))):
        free = ndimage.uniform_filter(free.astype(np.float32), size=3, mode="constant") > 0.5
    blocked = ~free
    blocked[[0, -1], :] = True
    blocked[:, [0, -1]] = True
    return blocked
