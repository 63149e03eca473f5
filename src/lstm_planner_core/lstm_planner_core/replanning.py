"""Replanning when the environment changes: when a new map makes the active path collide.

The active path is the last goal's path. When a new map (or costmap) arrives, the part of it
still ahead of the robot is checked on it with the exact rule of
:mod:`lstm_planner_core.collision`; only if it now collides is the goal planned again, from
the robot's latest pose. :class:`ReplanPolicy` makes that
decision and rate-limits it: replans are at least ``min_interval_s`` apart, and a map that
arrives sooner is checked once the interval has passed (the latest map then, so a burst of maps
costs one check), which bounds the time from a map's arrival to its replan by
``min_interval_s`` plus one planning query.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from lstm_planner_core.collision import polyline_blocked
from lstm_planner_core.occupancy_map import OccupancyMap


@dataclass(frozen=True)
class ReplanConfig:
    """Settings of replanning on map changes.

    Attributes:
        enabled: whether a new map is checked against the active path at all.
        min_interval_s: replans are at least this far apart (seconds, >= 0; 0: no limit).
    """

    enabled: bool = True
    min_interval_s: float = 0.1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_interval_s) and self.min_interval_s >= 0.0):
            raise ValueError(f"min_interval_s must be finite and >= 0, got {self.min_interval_s}")


@dataclass(frozen=True)
class ActivePath:
    """The path being followed: the last goal's.

    Attributes:
        goal_m: float64 ``[2]`` its goal (metres, map frame).
        path_m: float64 ``[T, 2]`` the path last published for it.
        frame_id: the frame both are in.
    """

    goal_m: np.ndarray
    path_m: np.ndarray
    frame_id: str


class ReplanDecision(enum.Enum):
    """What to do with a new map."""

    OFF = "off"                # replanning disabled
    NO_ACTIVE_PATH = "no_active_path"
    OTHER_FRAME = "other_frame"
    STILL_FREE = "still_free"  # the active path is collision-free on the new map
    REPLAN = "replan"
    DEFER = "defer"            # collides, but the last replan is too recent: check later


@dataclass(frozen=True)
class Verdict:
    """A decision, and for DEFER how long to wait (seconds)."""

    decision: ReplanDecision
    wait_s: float = 0.0


def remaining_path(path_m: np.ndarray, robot_xy: np.ndarray | None) -> np.ndarray:
    """The part of a polyline ``[T, 2]`` still ahead of the robot (metres).

    The robot is projected onto its nearest segment; the rest starts at that projection. With
    no robot pose (None) the whole path is ahead.
    """
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    if robot_xy is None or path.shape[0] < 2:
        return path
    robot = np.asarray(robot_xy, dtype=np.float64).reshape(2)
    a, b = path[:-1], path[1:]
    d = b - a
    length2 = np.einsum("ij,ij->i", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(np.einsum("ij,ij->i", robot - a, d) / length2, 0.0, 1.0)
    t = np.where(length2 > 0.0, t, 0.0)
    foot = a + t[:, None] * d
    k = int(np.argmin(np.einsum("ij,ij->i", foot - robot, foot - robot)))
    return np.vstack([foot[k:k + 1], path[k + 1:]])


def path_collides(occupancy: OccupancyMap, blocked: np.ndarray, path_m: np.ndarray) -> bool:
    """Whether a world polyline ``[T, 2]`` touches a blocked cell (or leaves the map)."""
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    return bool(polyline_blocked(blocked, occupancy.world_to_cell(path)).any())


class ReplanPolicy:
    """Decides, per new map, whether the active path must be replanned now, later or not."""

    def __init__(self, config: ReplanConfig = ReplanConfig()) -> None:
        self.config = config
        self._last_replan_s = -math.inf

    def decide(self, active: ActivePath | None, occupancy: OccupancyMap,
               blocked: np.ndarray, now_s: float,
               robot_xy: np.ndarray | None = None) -> Verdict:
        """The verdict for ``occupancy`` (with its ``blocked`` mask) at time ``now_s``; only
        the path ahead of ``robot_xy`` (when given) is checked."""
        if not self.config.enabled:
            return Verdict(ReplanDecision.OFF)
        if active is None:
            return Verdict(ReplanDecision.NO_ACTIVE_PATH)
        if active.frame_id != occupancy.frame_id:
            return Verdict(ReplanDecision.OTHER_FRAME)
        if not path_collides(occupancy, blocked, remaining_path(active.path_m, robot_xy)):
            return Verdict(ReplanDecision.STILL_FREE)
        wait = self._last_replan_s + self.config.min_interval_s - now_s
        if wait > 0.0:
            return Verdict(ReplanDecision.DEFER, wait)
        return Verdict(ReplanDecision.REPLAN)

    def replanned(self, now_s: float) -> None:
        """Record that a replan ran at ``now_s``."""
        self._last_replan_s = now_s
