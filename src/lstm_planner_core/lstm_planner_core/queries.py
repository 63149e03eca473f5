"""Start/goal queries: the one sampler that the dataset, the benchmark and the evaluations call.

Two choices make a sampling:

- :class:`QueryRegion`, where the points lie: ``paper`` (start in the paper's start region Cs,
  goal in its goal region Cg), ``anywhere`` (both anywhere in the map) or ``mixed`` (the first
  ``count // 2`` queries ``paper``, the rest ``anywhere``). These are the names users write on
  command lines and in YAML; the benchmark's former names ``cs_cg`` and ``free`` are accepted
  as aliases of ``paper`` and ``anywhere`` (:meth:`QueryRegion.parse`).
- :class:`QueryDraw`, the order in which the random generator is drawn and what is redrawn.
  Each protocol keeps its own order, so that every recorded dataset, benchmark and evaluation
  is reproduced bit for bit from its seed: ``pairs`` (the dataset builder's: pairs drawn
  together and redrawn together), ``ends`` (the benchmark's: all starts, then all goals) and
  ``unchecked`` (Table 3's: uniform in the regions, blocked points kept, since the protocol
  counts a query from a blocked start as a failure of the network).
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np

from lstm_planner_core.collision import points_blocked
from lstm_planner_core.environments import GOAL_REGION, START_REGION, Box
from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.occupancy_map import OccupancyMap

# ``pairs``: draws of candidate pairs per missing pair before a map is declared unusable.
_PAIR_TRIES = 50
# ``ends``: draws of candidate points per end before a map is declared unusable.
_END_TRIES = 1000


class QuerySamplingError(LstmPlannerError, ValueError):
    """Queries cannot be drawn on a map (regions outside it, too few free points)."""


class QueryRegion(str, enum.Enum):
    """Where start and goal lie."""

    PAPER = "paper"
    ANYWHERE = "anywhere"
    MIXED = "mixed"

    @classmethod
    def parse(cls, value: QueryRegion | str) -> QueryRegion:
        """The region named ``value``; ``cs_cg`` and ``free`` are aliases of ``paper`` and
        ``anywhere``.

        Raises:
            ValueError: an unknown name.
        """
        if isinstance(value, cls):
            return value
        name = _ALIASES.get(str(value), str(value))
        try:
            return cls(name)
        except ValueError:
            names = [r.value for r in cls] + sorted(_ALIASES)
            raise ValueError(f"query region must be one of {names}, got {value!r}") from None


_ALIASES = {"cs_cg": QueryRegion.PAPER.value, "free": QueryRegion.ANYWHERE.value}
QUERY_REGIONS = tuple(r.value for r in QueryRegion)
"""The canonical region names (without the aliases)."""


class QueryDraw(enum.Enum):
    """How the random generator is drawn (each protocol's own order, kept for its seeds).

    ``PAIRS``: rounds of ``2 * missing + 8`` starts then as many goals; a pair is kept when
    neither end touches a blocked cell (closed cells) and, for ``anywhere``, its ends are at
    least ``min_distance_m`` apart. ``ENDS``: all starts, then all goals, in rounds of
    ``4 * count`` points; a point is kept when it lies in the map and its cell is free.
    ``UNCHECKED``: ``count`` starts then ``count`` goals, uniform in the regions, kept as drawn.
    """

    PAIRS = "pairs"
    ENDS = "ends"
    UNCHECKED = "unchecked"


class QueryPairs(NamedTuple):
    """Start and goal points, float64 ``[N, 2]`` each (world metres); unpacks as a pair."""

    starts_m: np.ndarray
    goals_m: np.ndarray


def sample_queries(occupancy: OccupancyMap | None, blocked: np.ndarray | None, count: int,
                   region: QueryRegion | str, rng: np.random.Generator, *,
                   draw: QueryDraw = QueryDraw.PAIRS,
                   min_distance_m: float = 0.0) -> QueryPairs:
    """``count`` seeded start/goal queries on a map (see :class:`QueryRegion`, :class:`QueryDraw`).

    Args:
        occupancy: the map; None only for ``paper`` queries drawn ``UNCHECKED``.
        blocked: bool ``[rows, cols]`` blocked mask of ``occupancy`` (None where unchecked).
        count: queries to draw (>= 0).
        region: ``paper``, ``anywhere`` or ``mixed`` (or an alias, :meth:`QueryRegion.parse`).
        rng: the generator drawn from (its state advances by the draw's own order).
        draw: the draw order (the protocol whose seeds are reproduced).
        min_distance_m: ``PAIRS`` with ``anywhere`` only: closer pairs are redrawn (m).

    Raises:
        QuerySamplingError: ``PAIRS`` with ``paper`` on a map not covering Cs and Cg, or too
            few free points were found.
        ValueError: a missing map or mask, or an unknown region.
    """
    where = QueryRegion.parse(region)
    if where is QueryRegion.MIXED:
        half = count // 2
        paper = sample_queries(occupancy, blocked, half, QueryRegion.PAPER, rng, draw=draw)
        anywhere = sample_queries(occupancy, blocked, count - half, QueryRegion.ANYWHERE, rng,
                                  draw=draw, min_distance_m=min_distance_m)
        return QueryPairs(np.concatenate([paper.starts_m, anywhere.starts_m]),
                          np.concatenate([paper.goals_m, anywhere.goals_m]))
    if draw is QueryDraw.UNCHECKED:
        start_box, goal_box = _regions(occupancy, where)
        return QueryPairs(start_box.sample(rng, count), goal_box.sample(rng, count))
    if occupancy is None or blocked is None:
        raise ValueError(f"{draw.value} queries need the map and its blocked mask")
    if draw is QueryDraw.ENDS:
        return _draw_ends(occupancy, blocked, count, where, rng)
    return _draw_pairs(occupancy, blocked, count, where, rng, min_distance_m)


def _regions(occupancy: OccupancyMap | None, region: QueryRegion) -> tuple[Box, Box]:
    """The boxes that starts and goals are drawn from."""
    if region is QueryRegion.PAPER:
        return START_REGION, GOAL_REGION
    if occupancy is None:
        raise ValueError("anywhere queries need the map")
    x_min, x_max, y_min, y_max = occupancy.extent_m
    extent = Box(x_min, y_min, x_max, y_max)
    return extent, extent


def _draw_pairs(occupancy: OccupancyMap, blocked: np.ndarray, count: int, region: QueryRegion,
                rng: np.random.Generator, min_distance_m: float) -> QueryPairs:
    """The dataset builder's draw (:attr:`QueryDraw.PAIRS`)."""
    if region is QueryRegion.PAPER:
        x_min, x_max, y_min, y_max = occupancy.extent_m
        for box in (START_REGION, GOAL_REGION):
            if not (box.x_min >= x_min and box.x_max <= x_max
                    and box.y_min >= y_min and box.y_max <= y_max):
                raise QuerySamplingError(
                    "paper pair sampling needs a map covering Cs and Cg (the paper's "
                    f"[-1, 1]^2 m workspace); this map spans x {x_min:g}..{x_max:g}, "
                    f"y {y_min:g}..{y_max:g} m")
    start_box, goal_box = _regions(occupancy, region)
    starts = np.zeros((0, 2))
    goals = np.zeros((0, 2))
    for _ in range(_PAIR_TRIES):
        need = count - len(starts)
        if need <= 0:
            break
        n = 2 * need + 8
        s, g = start_box.sample(rng, n), goal_box.sample(rng, n)
        ok = ~(points_blocked(blocked, occupancy.world_to_cell(s))
               | points_blocked(blocked, occupancy.world_to_cell(g)))
        if region is QueryRegion.ANYWHERE:
            ok &= np.linalg.norm(s - g, axis=1) >= min_distance_m
        starts = np.concatenate([starts, s[ok]])[:count]
        goals = np.concatenate([goals, g[ok]])[:count]
    if len(starts) < count:
        raise QuerySamplingError(f"found only {len(starts)} of {count} free start/goal pairs "
                                 "(is the map mostly blocked?)")
    return QueryPairs(starts, goals)


def _draw_ends(occupancy: OccupancyMap, blocked: np.ndarray, count: int, region: QueryRegion,
               rng: np.random.Generator) -> QueryPairs:
    """The benchmark's draw (:attr:`QueryDraw.ENDS`)."""
    out = []
    for box in _regions(occupancy, region):
        points = np.zeros((0, 2))
        for _ in range(_END_TRIES):
            cand = box.sample(rng, 4 * count)
            cand = cand[occupancy.contains(cand)]
            cells = np.floor(occupancy.world_to_cell(cand)).astype(np.intp)
            free = ~blocked[cells[:, 1], cells[:, 0]]
            points = np.concatenate([points, cand[free]])[:count]
            if len(points) == count:
                break
        if len(points) < count:
            raise QuerySamplingError("could not sample enough free query points on the map")
        out.append(points)
    return QueryPairs(out[0], out[1])
