"""Nav2 costmaps as planning maps: which cost blocks, and which cells are the obstacles proper.

Nav2's costmap_2d publishes its costmap as a nav_msgs/OccupancyGrid with costs scaled to
0..100: 100 lethal (an obstacle), 99 inscribed (the robot's footprint would touch one), 1..98
the decaying inflation around them, 0 free, -1 unknown. The costmap is already inflated by the
robot's footprint, so planning on it means: the robot's centre may use any cell cheaper than a
blocking cost (99 by default: everything short of an inscribed collision).

:func:`planning_map_from_costmap` turns a costmap into an occupancy map that the planner's
usual blocking rule reads correctly: blocked cells become 100, the others 0, unknown stays -1
(the planner's ``unknown_is_obstacle`` decides). :func:`obstacle_cells` gives the cells that an
escape from an occupied start must avoid where it can (lethal on a costmap, the uninflated
obstacles on a map).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from lstm_planner_core.occupancy_map import UNKNOWN, BlockingConfig, MapError, OccupancyMap

# Nav2's OccupancyGrid translation of costmap_2d's LETHAL_OBSTACLE (254) and
# INSCRIBED_INFLATED_OBSTACLE (253).
LETHAL_COST = 100
INSCRIBED_COST = 99
# What an occupied cell of the planning map holds.
_BLOCKED_VALUE = 100
_FREE_VALUE = 0


@dataclass(frozen=True)
class CostmapConfig:
    """How a costmap's costs block the robot's centre.

    Attributes:
        blocking_cost: a cell with cost >= this (1..100) is blocked; the default 99 blocks
            inscribed and lethal cells, as Nav2's grid planners do.
    """

    blocking_cost: int = INSCRIBED_COST

    def __post_init__(self) -> None:
        if isinstance(self.blocking_cost, bool) or not isinstance(self.blocking_cost, int) \
                or not 1 <= self.blocking_cost <= LETHAL_COST:
            raise MapError(f"blocking_cost must be an integer in 1..{LETHAL_COST}, got "
                           f"{self.blocking_cost!r}")


def planning_map_from_costmap(costmap: OccupancyMap,
                              config: CostmapConfig = CostmapConfig()) -> OccupancyMap:
    """The occupancy map to plan on: cost >= blocking_cost -> 100, unknown -> -1, else 0.

    The planner then blocks exactly the costmap's blocked cells under any occupied threshold
    in 1..100; its robot radius should be 0, since the costmap is inflated already.
    """
    grid = costmap.grid
    out = np.where(grid >= config.blocking_cost, np.int8(_BLOCKED_VALUE), np.int8(_FREE_VALUE))
    out = np.where(grid == UNKNOWN, np.int8(UNKNOWN), out).astype(np.int8)
    return costmap.with_grid(out)


def lethal_cells(costmap: OccupancyMap) -> np.ndarray:
    """Bool ``[rows, cols]``: the costmap's lethal cells (the obstacles themselves)."""
    return np.ascontiguousarray(costmap.grid >= LETHAL_COST)


def obstacle_cells(occupancy: OccupancyMap, blocking: BlockingConfig) -> np.ndarray:
    """Bool ``[rows, cols]``: a map's obstacles before inflation by the robot radius."""
    return occupancy.blocked(replace(blocking, robot_radius_m=0.0))
