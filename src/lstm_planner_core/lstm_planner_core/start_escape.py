"""Escape from an occupied start: the shortest way out of an obstacle or its inflation.

A robot whose pose lies in a blocked cell (localisation put it in a wall's inflation, or an
obstacle was marked on top of it) cannot be planned for: every path from there touches a
blocked cell. NavFn answers this by clearing the start cell. Here, when enabled, the path
instead begins with the shortest *escape*: a polyline from the start to the nearest free
point, after which the ordinary planner takes over from that point. Only the escape touches
blocked cells; the rest of the path is collision-free under the exact rule of
:mod:`lstm_planner_core.collision` (a segment touching a blocked cell's closed square collides).

The search is a Dijkstra over the 8-connected cells within ``max_distance_m`` of the start,
from the start's cell to the nearest cells that are not blocked, whose centres (touching that
cell only) are free points. A step costs its length; a step into an *obstacle* cell (lethal on
a costmap, the uninflated obstacle on a map) costs ``obstacle_penalty`` times more, so an
escape leaves through inflation, not through a wall to its other side, unless the start is
inside the obstacle itself. The escape is the straight segment to the nearest of those free
centres that it reaches without touching an obstacle cell (exact rule); when there is none,
the cheapest chain of cell centres, pulled tight (from each kept point to the farthest later
point whose segment crosses no more obstacle cells than the chain did). Deterministic: ties
break by cell index.
"""

from __future__ import annotations

import enum
import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lstm_planner_core.collision import points_blocked, segments_blocked
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.planner_types import PlanResult, PlanStatus
from lstm_planner_core.validate import require_finite

_METRIC_SLACK = 1.09
_START_OFFSET_CELLS = 1.5
_NEIGHBOURS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True)
class EscapeConfig:
    """Settings of the start escape.

    Attributes:
        enabled: whether an occupied start may escape (off: START_OCCUPIED stays the answer).
        max_distance_m: free space must be within this distance of the start (metres, > 0).
        obstacle_penalty: cost factor (>= 1) of a step into an obstacle cell.
    """

    enabled: bool = False
    max_distance_m: float = 0.5
    obstacle_penalty: float = 10.0

    def __post_init__(self) -> None:
        require_finite(self.max_distance_m, "max_distance_m", ValueError, above=0.0)
        require_finite(self.obstacle_penalty, "obstacle_penalty", ValueError, at_least=1.0)


class EscapeStatus(enum.Enum):
    """Outcome of an escape search."""

    FOUND = "found"
    NOT_NEEDED = "not_needed"          # the start is free
    NO_FREE_SPACE = "no_free_space"    # nothing free within max_distance_m
    OUTSIDE_MAP = "outside_map"


@dataclass(frozen=True)
class Escape:
    """An escape from the start.

    Attributes:
        status: FOUND, or why there is none.
        path_m: float64 ``[K, 2]`` world points, the start first and a free point last
            (``[0, 2]`` unless FOUND).
        length_m: the escape's length in metres (0 unless FOUND).
        through_obstacle: whether the escape crosses obstacle cells (not only inflation).
    """

    status: EscapeStatus
    path_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    length_m: float = 0.0
    through_obstacle: bool = False

    @property
    def found(self) -> bool:
        return self.status == EscapeStatus.FOUND


def find_escape(occupancy: OccupancyMap, blocked: np.ndarray, obstacles: np.ndarray,
                start_m: np.ndarray, config: EscapeConfig = EscapeConfig()) -> Escape:
    """The shortest escape from ``start_m`` to free space (see the module doc).

    Args:
        occupancy: the map (its geometry converts metres and cells).
        blocked: bool ``[rows, cols]``: the cells the planner treats as blocked.
        obstacles: bool ``[rows, cols]``: the obstacles proper (a subset of ``blocked``);
            entering one costs ``obstacle_penalty`` times its length.
        start_m: float ``[2]`` the start in metres.
        config: search settings (``enabled`` is not consulted here).
    """
    start = np.asarray(start_m, dtype=np.float64).reshape(2)
    if blocked.shape != occupancy.grid.shape or obstacles.shape != blocked.shape:
        raise ValueError(f"masks {blocked.shape} / {obstacles.shape} do not match the map "
                         f"{occupancy.grid.shape}")
    if not (np.isfinite(start).all() and bool(occupancy.contains(start))):
        return Escape(EscapeStatus.OUTSIDE_MAP)
    start_cell = occupancy.world_to_cell(start)
    if not bool(points_blocked(blocked, start_cell[None, :])[0]):
        return Escape(EscapeStatus.NOT_NEEDED)
    chain, free_cells = _search(blocked, obstacles, start_cell, config.max_distance_m
                                / occupancy.resolution_m, config.obstacle_penalty)
    if chain is None:
        return Escape(EscapeStatus.NO_FREE_SPACE)
    tight = _straight_escape(obstacles, start_cell, free_cells)
    if tight is None:
        centres = np.asarray(chain, dtype=np.float64) + 0.5      # (col, row) cell centres
        tight = _pull_tight(obstacles, np.vstack([start_cell[None, :], centres]))
    path_m = occupancy.cell_to_world(tight)
    path_m[0] = start
    length = float(np.hypot(*np.diff(path_m, axis=0).T).sum())
    crosses = bool(segments_blocked(obstacles, tight[:-1], tight[1:]).any())
    return Escape(EscapeStatus.FOUND, path_m, length, crosses)


def _search(blocked: np.ndarray, obstacles: np.ndarray, start_cell: np.ndarray,
            reach_cells: float, penalty: float
            ) -> tuple[list[tuple[int, int]] | None, list[tuple[int, int]]]:
    """Dijkstra from the start's cell over blocked cells.

    Returns:
        the cells ``(col, row)`` to the cheapest free cell (None when there is none within
        reach), and every free cell reached at a cost close to it (the candidates of a
        straight escape).
    """
    rows, cols = blocked.shape
    c0 = min(int(math.floor(start_cell[0])), cols - 1)
    r0 = min(int(math.floor(start_cell[1])), rows - 1)
    sx, sy = start_cell[0] - 0.5, start_cell[1] - 0.5     # start in cell-centre units
    best: dict[tuple[int, int], float] = {(c0, r0): 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap: list[tuple[float, int, int]] = [(0.0, r0, c0)]
    reach2 = reach_cells * reach_cells
    first: list[tuple[int, int]] | None = None
    bound = math.inf
    free: list[tuple[int, int]] = []
    while heap:
        cost, r, c = heapq.heappop(heap)
        if cost > bound:
            break
        if cost > best.get((c, r), math.inf):
            continue
        if not blocked[r, c]:
            free.append((c, r))
            if first is None:
                chain = [(c, r)]
                while chain[-1] in parent:
                    chain.append(parent[chain[-1]])
                first = chain[::-1][1:] if len(chain) > 1 else chain
                # 8-connected steps overestimate straight lengths by < 8.3%, and the start
                # lies up to 0.71 cells off its cell's centre: nearer free cells cost at most
                # this much.
                bound = cost * _METRIC_SLACK + _START_OFFSET_CELLS
            continue                     # free space is not searched through
        for dc, dr in _NEIGHBOURS:
            nc, nr = c + dc, r + dr
            if not (0 <= nc < cols and 0 <= nr < rows):
                continue
            if (nc - sx) ** 2 + (nr - sy) ** 2 > reach2:
                continue
            step = math.hypot(dc, dr) * (penalty if obstacles[nr, nc] else 1.0)
            new = cost + step
            if new < best.get((nc, nr), math.inf):
                best[(nc, nr)] = new
                parent[(nc, nr)] = (c, r)
                heapq.heappush(heap, (new, nr, nc))
    return first, free


def _straight_escape(obstacles: np.ndarray, start_cell: np.ndarray,
                     free_cells: list[tuple[int, int]]) -> np.ndarray | None:
    """``[start, centre]`` to the nearest candidate centre reachable in a straight line that
    touches no obstacle cell (any straight line when the start is in an obstacle itself), or
    None when there is none."""
    if not free_cells:
        return None
    centres = np.asarray(free_cells, dtype=np.float64) + 0.5
    order = np.argsort(np.hypot(*(centres - start_cell).T), kind="stable")
    centres = centres[order]
    if bool(points_blocked(obstacles, start_cell[None, :])[0]):
        return np.vstack([start_cell, centres[0]])
    hits = segments_blocked(obstacles, np.repeat(start_cell[None, :], len(centres), axis=0),
                            centres)
    if hits.all():
        return None
    return np.vstack([start_cell, centres[int(np.argmin(hits))]])


def _pull_tight(obstacles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Drop chain points while a direct segment crosses no more obstacle cells than the chain."""
    hits = segments_blocked(obstacles, points[:-1], points[1:])
    # Obstacle crossings of the chain from point 0 up to point j.
    crossed = np.concatenate([[0], np.cumsum(hits)])
    kept = [0]
    i = 0
    last = len(points) - 1
    while i < last:
        candidates = np.arange(last, i, -1)
        direct = segments_blocked(obstacles, np.repeat(points[i:i + 1], candidates.size, 0),
                                  points[candidates])
        allowed = direct <= (crossed[candidates] - crossed[i] > 0)
        j = int(candidates[np.argmax(allowed)]) if allowed.any() else i + 1
        kept.append(j)
        i = j
    return points[kept]


@dataclass(frozen=True)
class EscapedPlan:
    """A planning answer that may begin with an escape.

    Attributes:
        result: the planner's result; on success with an escape, its path is the escape
            followed by the planned path (one point where they meet).
        escape: the escape taken, or None when the start was free or escape is off.
    """

    result: PlanResult
    escape: Escape | None = None

    @property
    def note(self) -> str:
        """One line saying that the path begins with an escape ("" when it does not)."""
        if self.escape is None or not self.escape.found or not self.result.ok:
            return ""
        where = "an obstacle" if self.escape.through_obstacle else "an obstacle's inflation"
        return (f"start was in {where}: the path begins with a {self.escape.length_m:.3f} m "
                "escape to free space")


def plan_with_escape(plan: Callable[[np.ndarray, np.ndarray], PlanResult],
                     occupancy: OccupancyMap, blocked: np.ndarray, obstacles: np.ndarray,
                     start_m: np.ndarray, goal_m: np.ndarray,
                     config: EscapeConfig) -> EscapedPlan:
    """Plan start -> goal; an occupied start escapes first when ``config.enabled``.

    Args:
        plan: plans ``(start_m, goal_m)`` on ``occupancy`` (the planner's ``plan``).
        occupancy, blocked, obstacles: the map and its masks (see :func:`find_escape`).
        start_m, goal_m: float ``[2]`` in metres.
        config: the escape settings.
    """
    first = plan(start_m, goal_m)
    if first.status != PlanStatus.START_OCCUPIED or not config.enabled:
        return EscapedPlan(first)
    escape = find_escape(occupancy, blocked, obstacles, start_m, config)
    if not escape.found:
        message = (f"{first.message}; no free space within {config.max_distance_m:g} m of the "
                   "start to escape to")
        return EscapedPlan(PlanResult(PlanStatus.START_OCCUPIED, message=message,
                                      planning_time_s=first.planning_time_s), escape)
    rest = plan(escape.path_m[-1], goal_m)
    elapsed = first.planning_time_s + rest.planning_time_s
    if not rest.ok:
        return EscapedPlan(PlanResult(rest.status, message=f"after escaping the occupied "
                                      f"start: {rest.message}", planning_time_s=elapsed), escape)
    path = np.vstack([escape.path_m[:-1], rest.path_m])
    return EscapedPlan(PlanResult(PlanStatus.SUCCESS, path, rest.source, elapsed), escape)
