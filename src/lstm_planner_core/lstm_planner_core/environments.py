"""Random 2-D environments of the paper: [-1, 1]^2 m as 100x100 cells with rectangles.

Each environment keeps its obstacle list with its map, so it can be perturbed as in the
paper's Fig. 8 (every obstacle moved independently by up to +-d m). No obstacle overlaps the
start region Cs or the goal region Cg.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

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


@dataclass(frozen=True)
class EnvironmentConfig:
    """The random environment generator's settings (defaults: the paper's Fig. 4 maps).

    Attributes:
        size_cells: the map is ``size_cells`` square cells over the workspace.
        min_obstacles, max_obstacles: number of rectangles, inclusive range.
        min_side_m, max_side_m: rectangle side lengths (metres).
        max_straight_fraction: reject a map when more than this share of random Cs -> Cg
            straight lines is collision-free (a degenerate map that teaches nothing).
        check_pairs: how many Cs -> Cg pairs the degeneracy and connectivity checks use.
        max_tries: give up after this many rejected draws.
    """

    size_cells: int = 100
    min_obstacles: int = 4
    max_obstacles: int = 8
    min_side_m: float = 0.15
    max_side_m: float = 0.6
    max_straight_fraction: float = 0.3
    check_pairs: int = 200
    max_tries: int = 200

    def __post_init__(self) -> None:
        if self.size_cells < 8:
            raise ValueError(f"size_cells must be >= 8, got {self.size_cells}")
        if not 0 <= self.min_obstacles <= self.max_obstacles:
            raise ValueError("need 0 <= min_obstacles <= max_obstacles")
        if not 0.0 < self.min_side_m <= self.max_side_m:
            raise ValueError("need 0 < min_side_m <= max_side_m")
        if not 0.0 <= self.max_straight_fraction <= 1.0:
            raise ValueError("max_straight_fraction must be in [0, 1]")

    @property
    def resolution_m(self) -> float:
        """Cell size in metres (0.02 m for the paper's 100x100)."""
        return (WORKSPACE.x_max - WORKSPACE.x_min) / self.size_cells


@dataclass(frozen=True, eq=False)
class Environment:
    """A generated map and the obstacles that made it."""

    occupancy: OccupancyMap
    obstacles: tuple[Box, ...]
    seed: int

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
                               seed: int = -1) -> Environment:
    """Build the environment (map over the paper's workspace) that these obstacles make."""
    res = (WORKSPACE.x_max - WORKSPACE.x_min) / size_cells
    occupancy = OccupancyMap(rasterise(obstacles, size_cells), res,
                             (WORKSPACE.x_min, WORKSPACE.y_min))
    return Environment(occupancy, tuple(obstacles), seed)


def _draw_obstacles(rng: np.random.Generator, config: EnvironmentConfig) -> list[Box]:
    count = int(rng.integers(config.min_obstacles, config.max_obstacles + 1))
    boxes: list[Box] = []
    attempts = 0
    while len(boxes) < count and attempts < 50 * max(count, 1):
        attempts += 1
        w, h = rng.uniform(config.min_side_m, config.max_side_m, size=2)
        x = rng.uniform(WORKSPACE.x_min, WORKSPACE.x_max - w)
        y = rng.uniform(WORKSPACE.y_min, WORKSPACE.y_max - h)
        box = Box(float(x), float(y), float(x + w), float(y + h))
        if box.overlaps(START_REGION) or box.overlaps(GOAL_REGION):
            continue
        boxes.append(box)
    return boxes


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
        env = environment_from_obstacles(tuple(_draw_obstacles(rng, config)),
                                         config.size_cells, seed)
        if not is_degenerate(env, config, rng):
            return env
    raise RuntimeError(f"no non-degenerate environment in {config.max_tries} draws "
                       f"(seed {seed}); relax the EnvironmentConfig")


def perturb_environment(env: Environment, max_shift_m: float, seed: int,
                        max_tries: int = 100) -> Environment:
    """Move every obstacle independently by up to +-``max_shift_m`` in x and y (Fig. 8).

    An offset that would push a box into Cs or Cg (or out of the workspace) is redrawn, so the
    start and goal regions stay free; after ``max_tries`` the box stays where it was.
    """
    if max_shift_m < 0 or not np.isfinite(max_shift_m):
        raise ValueError(f"max_shift_m must be finite and >= 0, got {max_shift_m}")
    rng = np.random.default_rng(seed)
    moved = []
    for box in env.obstacles:
        new_box = box
        for _ in range(max_tries):
            dx, dy = rng.uniform(-max_shift_m, max_shift_m, size=2)
            cand = box.shifted(float(dx), float(dy))
            inside = (cand.x_min >= WORKSPACE.x_min and cand.x_max <= WORKSPACE.x_max
                      and cand.y_min >= WORKSPACE.y_min and cand.y_max <= WORKSPACE.y_max)
            if inside and not cand.overlaps(START_REGION) and not cand.overlaps(GOAL_REGION):
                new_box = cand
                break
        moved.append(new_box)
    out = environment_from_obstacles(tuple(moved), env.occupancy.width_cells, env.seed)
    return replace(out, seed=env.seed)
