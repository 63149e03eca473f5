"""Random 2-D environments of the paper: [-1, 1]^2 m as 100x100 cells with rectangles.

Each environment keeps its obstacle list with its map, so it can be perturbed as in the
paper's Fig. 8 (every obstacle moved independently by up to +-d m). No obstacle overlaps the
start region Cs or the goal region Cg.

Generator variety (issue 6; the defaults are the paper's generator, bit for bit): besides
rectangles (``rect``) an :class:`EnvironmentConfig` may draw ``L`` and ``T`` shapes, rotated bars
(``bar``) and discs (``disc``). Every shape is stored as a union of axis-aligned :class:`Box`
parts, so rasterising, collision checking, the dataset format and the sidecar stay box-based:
``L`` and ``T`` are two exact boxes; a bar or a disc is the staircase of the generator's grid
cells whose centres lie inside it (row runs merged into boxes on cell boundaries), so it
rasterises exactly to the continuous shape at the generator's resolution. The parts of one shape
share a group index (:attr:`Environment.groups`) and move together when perturbed.
:data:`ENVIRONMENT_PRESETS` names the ``paper`` and ``varied`` generators.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Callable

import numpy as np
from scipy import ndimage

from lstm_planner_core.collision import segments_blocked
from lstm_planner_core.occupancy_map import OccupancyMap


@dataclass(frozen=True)
class Box:
    """An axis-aligned rectangle ``[x_min, x_max] x [y_min, y_max]`` in metres."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float

    def overlaps(self, other: "Box") -> bool:
        """Whether the two closed rectangles share any point."""
        return not (self.x_max < other.x_min or other.x_max < self.x_min
                    or self.y_max < other.y_min or other.y_max < self.y_min)

    def shifted(self, dx_m: float, dy_m: float) -> "Box":
        """This box moved by (dx, dy) metres."""
        return Box(self.x_min + dx_m, self.y_min + dy_m, self.x_max + dx_m, self.y_max + dy_m)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``[n, 2]`` points drawn uniformly from the box (metres)."""
        low = np.array([self.x_min, self.y_min])
        high = np.array([self.x_max, self.y_max])
        return rng.uniform(low, high, size=(n, 2))


# The paper's workspace and its start and goal regions (section 4.2).
WORKSPACE = Box(-1.0, -1.0, 1.0, 1.0)
START_REGION = Box(-1.0, 0.5, -0.5, 1.0)
GOAL_REGION = Box(0.5, -1.0, 1.0, -0.5)


SHAPES = ("rect", "L", "T", "bar", "disc")
"""Obstacle shapes the generator can draw."""


@dataclass(frozen=True)
class EnvironmentConfig:
    """The random environment generator's settings (defaults: the paper's Fig. 4 maps).

    Attributes:
        size_cells: the map is ``size_cells`` square cells over the workspace.
        min_obstacles, max_obstacles: number of obstacles (shapes), inclusive range.
        min_side_m, max_side_m: side lengths of a shape's bounding box (metres); a disc's
            diameter, a bar's length.
        max_straight_fraction: reject a map when more than this share of random Cs -> Cg
            straight lines is collision-free (a degenerate map that teaches nothing).
        check_pairs: how many Cs -> Cg pairs the degeneracy and connectivity checks use.
        max_tries: give up after this many rejected draws.
        shapes: the shapes drawn, from :data:`SHAPES` (paper: rectangles only).
        shape_weights: relative probability of each of ``shapes`` (empty: uniform).
        min_thickness_m, max_thickness_m: arm width of ``L`` / ``T`` and width of ``bar``
            (metres; clipped to half the bounding box's shorter side).
    """

    size_cells: int = 100
    min_obstacles: int = 4
    max_obstacles: int = 8
    min_side_m: float = 0.15
    max_side_m: float = 0.6
    max_straight_fraction: float = 0.3
    check_pairs: int = 200
    max_tries: int = 200
    shapes: tuple[str, ...] = ("rect",)
    shape_weights: tuple[float, ...] = ()
    min_thickness_m: float = 0.06
    max_thickness_m: float = 0.16

    def __post_init__(self) -> None:
        if self.size_cells < 8:
            raise ValueError(f"size_cells must be >= 8, got {self.size_cells}")
        if not 0 <= self.min_obstacles <= self.max_obstacles:
            raise ValueError("need 0 <= min_obstacles <= max_obstacles")
        if not 0.0 < self.min_side_m <= self.max_side_m:
            raise ValueError("need 0 < min_side_m <= max_side_m")
        if not 0.0 <= self.max_straight_fraction <= 1.0:
            raise ValueError("max_straight_fraction must be in [0, 1]")
        if not self.shapes or any(s not in SHAPES for s in self.shapes):
            raise ValueError(f"shapes must be a non-empty tuple from {SHAPES}, "
                             f"got {self.shapes!r}")
        if self.shape_weights and (len(self.shape_weights) != len(self.shapes)
                                   or min(self.shape_weights) < 0
                                   or not sum(self.shape_weights) > 0):
            raise ValueError("shape_weights needs one weight >= 0 per shape, not all 0")
        if not 0.0 < self.min_thickness_m <= self.max_thickness_m:
            raise ValueError("need 0 < min_thickness_m <= max_thickness_m")

    @property
    def resolution_m(self) -> float:
        """Cell size in metres (0.02 m for the paper's 100x100)."""
        return (WORKSPACE.x_max - WORKSPACE.x_min) / self.size_cells

    def fingerprint(self) -> dict[str, Any]:
        """Plain-data identity of the generator: every field, except variety fields that hold
        their defaults (so the paper generator's fingerprint, and the dataset config hashes
        built from it, are those from before the variety options existed)."""
        data = asdict(self)
        for name in _VARIETY_FIELDS:
            if data[name] == _DEFAULT_VARIETY[name]:
                del data[name]
        return {k: list(v) if isinstance(v, tuple) else v for k, v in data.items()}

    def digest(self) -> str:
        """A short, process-independent hash of :meth:`fingerprint` (cache keys)."""
        text = json.dumps(self.fingerprint(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]


_VARIETY_FIELDS = ("shapes", "shape_weights", "min_thickness_m", "max_thickness_m")
_DEFAULT_VARIETY = {f.name: f.default for f in fields(EnvironmentConfig)
                    if f.name in _VARIETY_FIELDS}

ENVIRONMENT_PRESETS: dict[str, EnvironmentConfig] = {
    "paper": EnvironmentConfig(),
    "varied": EnvironmentConfig(min_obstacles=3, max_obstacles=12, min_side_m=0.1,
                                max_side_m=0.7, shapes=SHAPES,
                                shape_weights=(0.35, 0.2, 0.15, 0.15, 0.15)),
}
"""Named generators: ``paper`` (Fig. 4: 4-8 rectangles, 0.15-0.6 m) and ``varied`` (3-12
obstacles of all :data:`SHAPES`, 0.1-0.7 m)."""


def environment_preset(name: str, **overrides: Any) -> EnvironmentConfig:
    """The preset generator ``name`` (:data:`ENVIRONMENT_PRESETS`) with fields overridden.

    Raises:
        ValueError: unknown preset, or overrides the config rejects.
    """
    if name not in ENVIRONMENT_PRESETS:
        raise ValueError(f"unknown environment preset {name!r}; "
                         f"known: {sorted(ENVIRONMENT_PRESETS)}")
    values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                              for k, v in overrides.items()}
    try:
        return replace(ENVIRONMENT_PRESETS[name], **values)
    except TypeError as exc:
        raise ValueError(f"bad EnvironmentConfig override: {exc}") from exc


def environment_config_from_dict(data: dict[str, Any]) -> EnvironmentConfig:
    """An :class:`EnvironmentConfig` from a plain (YAML) dict; an optional ``preset`` key
    names the starting point (default ``paper``), the other keys override its fields.

    Raises:
        ValueError: not a mapping, unknown preset or keys, bad values.
    """
    if not isinstance(data, dict):
        raise ValueError(f"EnvironmentConfig needs a mapping, got {type(data).__name__}")
    values = dict(data)
    preset = str(values.pop("preset", "paper"))
    unknown = sorted(set(values) - {f.name for f in fields(EnvironmentConfig)})
    if unknown:
        raise ValueError(f"unknown EnvironmentConfig keys: {unknown}")
    return environment_preset(preset, **values)


@dataclass(frozen=True, eq=False)
class Environment:
    """A generated map and the obstacles that made it.

    Attributes:
        occupancy: the map.
        obstacles: the boxes (shape parts) that made it.
        seed: the generator seed (-1 when unknown).
        groups: per box, the index of the shape it belongs to (boxes of one shape move
            together when perturbed); empty means every box is its own obstacle.
    """

    occupancy: OccupancyMap
    obstacles: tuple[Box, ...]
    seed: int
    groups: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.groups and (len(self.groups) != len(self.obstacles)
                            or min(self.groups) < 0):
            raise ValueError(f"groups needs one index >= 0 per obstacle box "
                             f"({len(self.obstacles)}), got {len(self.groups)}")

    def shape_parts(self) -> list[tuple[int, ...]]:
        """Box indices of each shape, shapes in order of their first box."""
        return _shape_parts(self.groups, len(self.obstacles))

    def image(self) -> np.ndarray:
        """The paper's environment image ``[rows, cols]`` float32, 1 = obstacle, 0 = free."""
        return (self.occupancy.grid >= 50).astype(np.float32)


def rasterise(obstacles: tuple[Box, ...] | list[Box], size_cells: int) -> np.ndarray:
    """int8 grid ``[size, size]`` over the workspace: 100 where a cell centre is in a box."""
    res = (WORKSPACE.x_max - WORKSPACE.x_min) / size_cells
    centres = WORKSPACE.x_min + (np.arange(size_cells) + 0.5) * res
    grid = np.zeros((size_cells, size_cells), dtype=np.int8)
    for box in obstacles:
        cols = (centres >= box.x_min) & (centres <= box.x_max)
        rows = (centres >= box.y_min) & (centres <= box.y_max)
        grid[np.ix_(rows, cols)] = 100
    return grid


def environment_from_obstacles(obstacles: tuple[Box, ...], size_cells: int = 100,
                               seed: int = -1, groups: tuple[int, ...] = ()) -> Environment:
    """Build the environment (map over the paper's workspace) that these obstacles make."""
    res = (WORKSPACE.x_max - WORKSPACE.x_min) / size_cells
    occupancy = OccupancyMap(rasterise(obstacles, size_cells), res,
                             (WORKSPACE.x_min, WORKSPACE.y_min))
    return Environment(occupancy, tuple(obstacles), seed, tuple(int(g) for g in groups))


def _shape_parts(groups: tuple[int, ...], count: int) -> list[tuple[int, ...]]:
    """Box indices per shape (no groups: one shape per box), shapes by first appearance."""
    if not groups:
        return [(i,) for i in range(count)]
    parts: dict[int, list[int]] = {}
    for i, g in enumerate(groups):
        parts.setdefault(int(g), []).append(i)
    return [tuple(v) for v in parts.values()]


def staircase(inside: Callable[[np.ndarray, np.ndarray], np.ndarray], bounds: Box,
              size_cells: int) -> tuple[Box, ...]:
    """The grid cells (over the workspace) whose centres satisfy ``inside``, as boxes.

    Args:
        inside: vectorised test of cell centres: float64 ``x [R, C]``, ``y [R, C]`` (metres)
            -> bool ``[R, C]``.
        bounds: a box holding the shape (cells outside it are not tested).
        size_cells: the grid's cells per side over the workspace.

    Returns:
        Boxes on cell boundaries, one per maximal run of cells in a row, runs of consecutive
        rows with the same columns merged; rasterising them gives exactly the cells tested in.
    """
    res = (WORKSPACE.x_max - WORKSPACE.x_min) / size_cells
    lo = np.clip(np.floor((np.array([bounds.x_min, bounds.y_min]) - WORKSPACE.x_min) / res),
                 0, size_cells - 1).astype(int)
    hi = np.clip(np.ceil((np.array([bounds.x_max, bounds.y_max]) - WORKSPACE.x_min) / res),
                 1, size_cells).astype(int)
    cols, rows = np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1])
    cx = WORKSPACE.x_min + (cols + 0.5) * res
    cy = WORKSPACE.y_min + (rows + 0.5) * res
    mask = np.asarray(inside(*np.meshgrid(cx, cy)), dtype=bool)
    runs: list[tuple[int, int, int]] = []                    # (row, first col, last col)
    for r in range(mask.shape[0]):
        edges = np.diff(np.concatenate([[0], mask[r].astype(np.int8), [0]]))
        for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
            runs.append((int(rows[r]), int(cols[a]), int(cols[b - 1])))
    merged: list[list[int]] = []                             # [row0, row1, col0, col1]
    for row, c0, c1 in runs:
        for m in merged:
            if m[1] == row - 1 and m[2] == c0 and m[3] == c1:
                m[1] = row
                break
        else:
            merged.append([row, row, c0, c1])
    x0, y0 = WORKSPACE.x_min, WORKSPACE.y_min
    return tuple(Box(x0 + c0 * res, y0 + r0 * res, x0 + (c1 + 1) * res, y0 + (r1 + 1) * res)
                 for r0, r1, c0, c1 in merged)


def _draw_shape(kind: str, rng: np.random.Generator, config: EnvironmentConfig
                ) -> tuple[Box, ...]:
    """One shape's parts, its bounding box uniformly placed inside the workspace."""
    w, h = rng.uniform(config.min_side_m, config.max_side_m, size=2)
    x = rng.uniform(WORKSPACE.x_min, WORKSPACE.x_max - w)
    y = rng.uniform(WORKSPACE.y_min, WORKSPACE.y_max - h)
    if kind == "rect":
        return (Box(float(x), float(y), float(x + w), float(y + h)),)
    t = min(float(rng.uniform(config.min_thickness_m, config.max_thickness_m)),
            0.5 * float(min(w, h)))
    bounds = Box(float(x), float(y), float(x + w), float(y + h))
    if kind in ("L", "T"):
        flip_x, flip_y = rng.integers(0, 2, size=2)
        # In a unit frame: a horizontal arm along the bottom and a vertical arm at the left
        # (L) or in the middle (T, stem), then flipped within the bounding box.
        stem_x = 0.0 if kind == "L" else 0.5 * (w - t)
        local = ((0.0, 0.0, w, t), (stem_x, 0.0, stem_x + t, h))
        parts = []
        for a0, b0, a1, b1 in local:
            if flip_x:
                a0, a1 = w - a1, w - a0
            if flip_y:
                b0, b1 = h - b1, h - b0
            parts.append(Box(float(x + a0), float(y + b0), float(x + a1), float(y + b1)))
        return tuple(parts)
    cx, cy = x + 0.5 * w, y + 0.5 * h
    if kind == "disc":
        r = 0.5 * float(min(w, h))
        return staircase(lambda px, py: (px - cx) ** 2 + (py - cy) ** 2 <= r * r, bounds,
                         config.size_cells)
    # bar: length = the bounding box's diagonal-limited extent, rotated by theta
    theta = float(rng.uniform(0.0, np.pi))
    ux, uy = np.cos(theta), np.sin(theta)
    half_len = 0.5 * float(min(abs(w / ux) if ux else np.inf, abs(h / uy) if uy else np.inf,
                               max(w, h)))

    def in_bar(px: np.ndarray, py: np.ndarray) -> np.ndarray:
        along = (px - cx) * ux + (py - cy) * uy
        across = -(px - cx) * uy + (py - cy) * ux
        return (np.abs(along) <= half_len) & (np.abs(across) <= 0.5 * t)
    return staircase(in_bar, bounds, config.size_cells)


def _draw_obstacles(rng: np.random.Generator, config: EnvironmentConfig
                    ) -> tuple[list[Box], list[int]]:
    """The boxes of one draw and, per box, its shape's index.

    With rectangles only (the paper), the random draws are exactly the original generator's.
    """
    count = int(rng.integers(config.min_obstacles, config.max_obstacles + 1))
    boxes: list[Box] = []
    groups: list[int] = []
    shapes = 0
    attempts = 0
    weights = np.asarray(config.shape_weights or [1.0] * len(config.shapes), dtype=np.float64)
    while shapes < count and attempts < 50 * max(count, 1):
        attempts += 1
        kind = config.shapes[0] if len(config.shapes) == 1 else config.shapes[
            int(rng.choice(len(config.shapes), p=weights / weights.sum()))]
        parts = _draw_shape(kind, rng, config)
        if not parts or any(b.overlaps(START_REGION) or b.overlaps(GOAL_REGION)
                            for b in parts):
            continue
        boxes.extend(parts)
        groups.extend([shapes] * len(parts))
        shapes += 1
    return boxes, groups


def _connected(blocked: np.ndarray, a_cell: tuple[int, int], b_cell: tuple[int, int]) -> bool:
    """Whether two free cells (col, row) are 4-connected through free cells."""
    labels, _ = ndimage.label(~blocked)
    la = labels[a_cell[1], a_cell[0]]
    return bool(la != 0 and la == labels[b_cell[1], b_cell[0]])


def is_degenerate(env: Environment, config: EnvironmentConfig, rng: np.random.Generator) -> bool:
    """Whether a map teaches nothing (most straight lines free) or Cs cannot reach Cg."""
    occ = env.occupancy
    blocked = occ.blocked()
    starts = START_REGION.sample(rng, config.check_pairs)
    goals = GOAL_REGION.sample(rng, config.check_pairs)
    hit = segments_blocked(blocked, occ.world_to_cell(starts), occ.world_to_cell(goals))
    if float(np.mean(~hit)) > config.max_straight_fraction:
        return True
    a = np.floor(occ.world_to_cell(np.array([START_REGION.x_min + 0.25,
                                             START_REGION.y_min + 0.25]))).astype(int)
    b = np.floor(occ.world_to_cell(np.array([GOAL_REGION.x_min + 0.25,
                                             GOAL_REGION.y_min + 0.25]))).astype(int)
    return not _connected(blocked, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])))


def generate_environment(seed: int, config: EnvironmentConfig = EnvironmentConfig()
                         ) -> Environment:
    """Draw one non-degenerate random environment; the same seed gives the same map.

    Raises:
        RuntimeError: no acceptable map within ``config.max_tries`` draws.
    """
    rng = np.random.default_rng(seed)
    for _ in range(config.max_tries):
        boxes, groups = _draw_obstacles(rng, config)
        # A generator of single boxes stores no groups (the paper's environments as before).
        env = environment_from_obstacles(tuple(boxes), config.size_cells, seed,
                                         tuple(groups) if len(set(groups)) < len(groups)
                                         else ())
        if not is_degenerate(env, config, rng):
            return env
    raise RuntimeError(f"no non-degenerate environment in {config.max_tries} draws "
                       f"(seed {seed}); relax the EnvironmentConfig")


def perturb_environment(env: Environment, max_shift_m: float, seed: int,
                        max_tries: int = 100) -> Environment:
    """Move every obstacle independently by up to +-``max_shift_m`` in x and y (Fig. 8).

    An obstacle is a shape: all boxes of one group move by the same offset. An offset that
    would push any of its boxes into Cs or Cg (or out of the workspace) is redrawn, so the
    start and goal regions stay free; after ``max_tries`` the shape stays where it was.
    """
    if max_shift_m < 0 or not np.isfinite(max_shift_m):
        raise ValueError(f"max_shift_m must be finite and >= 0, got {max_shift_m}")
    rng = np.random.default_rng(seed)
    moved = list(env.obstacles)
    for part in env.shape_parts():
        for _ in range(max_tries):
            dx, dy = rng.uniform(-max_shift_m, max_shift_m, size=2)
            cand = [env.obstacles[i].shifted(float(dx), float(dy)) for i in part]
            if all(_placeable(b) for b in cand):
                for i, b in zip(part, cand):
                    moved[i] = b
                break
    out = environment_from_obstacles(tuple(moved), env.occupancy.width_cells, env.seed,
                                     env.groups)
    return replace(out, seed=env.seed)


def _placeable(box: Box) -> bool:
    """Whether a box lies in the workspace and off the start and goal regions."""
    inside = (box.x_min >= WORKSPACE.x_min and box.x_max <= WORKSPACE.x_max
              and box.y_min >= WORKSPACE.y_min and box.y_max <= WORKSPACE.y_max)
    return inside and not box.overlaps(START_REGION) and not box.overlaps(GOAL_REGION)
