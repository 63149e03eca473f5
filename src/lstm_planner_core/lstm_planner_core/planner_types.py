"""Typed results of planning, shared by the core planner, the CLI and the ROS nodes.

Status codes mirror Nav2's ComputePathToPose error codes (and lstm_planner_msgs/srv/PlanPath).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class PlanStatus(enum.IntEnum):
    """Outcome of one planning query; values equal the PlanPath.srv error codes."""

    SUCCESS = 0
    UNKNOWN = 400
    START_OUTSIDE_MAP = 403
    GOAL_OUTSIDE_MAP = 404
    START_OCCUPIED = 405
    GOAL_OCCUPIED = 406
    TIMEOUT = 407
    NO_VALID_PATH = 408
    INVALID_MAP = 450
    INVALID_INPUT = 451


class PathSource(str, enum.Enum):
    """Where a returned path came from."""

    DIRECT = "direct"      # the straight segment from start to goal
    NETWORK = "network"    # the learned network's path
    SEARCH = "search"      # the complete grid search's path


@dataclass(frozen=True)
class PlanResult:
    """The answer to one query.

    Attributes:
        status: SUCCESS or the reason there is no path.
        path_m: float64 ``[T, 2]`` world points in metres, start first and goal last; empty
            ``[0, 2]`` on failure, except with repair off, where the network's (colliding) path
            is returned for inspection.
        source: which stage produced the path, or None on failure.
        planning_time_s: wall time spent on this query.
        message: a human-readable reason on failure ("" on success).
    """

    status: PlanStatus
    path_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    source: PathSource | None = None
    planning_time_s: float = 0.0
    message: str = ""

    @property
    def ok(self) -> bool:
        """Whether the query succeeded."""
        return self.status == PlanStatus.SUCCESS
