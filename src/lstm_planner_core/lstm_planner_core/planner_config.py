"""The planner's settings: one frozen, validated dataclass (YAML, ROS parameters and CLI
options become it at the edges)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from lstm_planner_core.devices import valid_device
from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.map_limits import MapLimits
from lstm_planner_core.occupancy_map import BlockingConfig
from lstm_planner_core.symmetric_recall import MAX_ATTEMPTS, check_attempts
from lstm_planner_core.validate import require_finite, require_int


class PlannerConfigError(LstmPlannerError, ValueError):
    """Raised for a planner configuration that cannot be used."""


class NetworkMode(str, enum.Enum):
    """When the planner asks the network before its complete search.

    ``auto``: where a probe of the map, when it first arrives, shows that the network's paths
    are near-optimal and that asking it first costs less than searching (see
    :mod:`lstm_planner_core.network_policy`); ``always``: on every query; ``off``: never (the
    complete search alone).
    """

    AUTO = "auto"
    ALWAYS = "always"
    OFF = "off"


def _positive_int(name: str, value: object) -> None:
    require_int(value, name, PlannerConfigError)


def _positive_float(name: str, value: object) -> None:
    require_finite(value, name, PlannerConfigError, above=0.0)


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the learned planner.

    Attributes:
        goal_tolerance_m: recall stops once a node is within this distance (metres, world
            frame) of the goal, then joins the goal.
        max_recall_steps: at most this many nodes are recalled before joining the goal; None
            = the number the model was trained and evaluated with (its checkpoint's).
        blocking: how occupancy values become blocked cells (threshold, unknown, robot radius).
        repair: the guarantee: a query the network does not answer with a free, near-optimal
            path is answered by the complete search (off: the network's path or
            NO_VALID_PATH).
        repair_time_budget_s: wall time of the complete search of one query; TIMEOUT past it.
        shortcut_network: pull the network's free paths tight under the check (off: keep the
            clearance the network learned from its teacher).
        network_mode: when the network is asked first (:class:`NetworkMode`).
        network_length_slack: a network path is kept when it is at most ``1 + slack`` times
            the bound it is held to (the straight distance, or the search's path); longer
            ones are replaced by the search's path.
        device: torch device of the network's encoder (``cpu``, ``cuda``, ``cuda:N``, or
            ``auto``: CUDA when available, else CPU); recall itself runs on the CPU.
        map_cache_size: how many maps keep their per-map work cached.
        map_cache_mb: the cache's memory bound (MiB); the newest map always stays.
        recall_threads: CPU threads a batch's recall is split over (the paths do not depend
            on it; single queries always run on one).
        map_limits: the maps accepted (size, resolution, extent); any other is INVALID_MAP.
        network_attempts: recalls per query at most: while the network's path collides, the
            query is recalled again on the map mirrored or rotated (start and goal alike, the
            path transformed back; :mod:`lstm_planner_core.symmetric_recall`), up to 8 in
            all, and the first free path is taken. 1 = one recall.
    """

    goal_tolerance_m: float = 0.05
    max_recall_steps: int | None = None
    blocking: BlockingConfig = field(default_factory=BlockingConfig)
    repair: bool = True
    repair_time_budget_s: float = 1.0
    shortcut_network: bool = True
    network_mode: NetworkMode = NetworkMode.AUTO
    network_length_slack: float = 0.02
    device: str = "cpu"
    map_cache_size: int = 4
    map_cache_mb: int = 1024
    recall_threads: int = 1
    network_attempts: int = MAX_ATTEMPTS
    map_limits: MapLimits = field(default_factory=MapLimits)

    def __post_init__(self) -> None:
        _positive_float("goal_tolerance_m", self.goal_tolerance_m)
        if self.max_recall_steps is not None:
            _positive_int("max_recall_steps", self.max_recall_steps)
        if not isinstance(self.blocking, BlockingConfig):
            raise PlannerConfigError(f"blocking must be a BlockingConfig, got {self.blocking!r}")
        _positive_float("repair_time_budget_s", self.repair_time_budget_s)
        try:
            object.__setattr__(self, "network_mode", NetworkMode(self.network_mode))
        except ValueError as exc:
            raise PlannerConfigError(
                f"network_mode must be one of {[m.value for m in NetworkMode]}, got "
                f"{self.network_mode!r}") from exc
        if isinstance(self.network_length_slack, bool) \
                or not isinstance(self.network_length_slack, (int, float)) \
                or not math.isfinite(self.network_length_slack) \
                or self.network_length_slack < 0.0:
            raise PlannerConfigError(
                f"network_length_slack must be finite and >= 0, got "
                f"{self.network_length_slack!r}")
        if not valid_device(self.device):
            raise PlannerConfigError(
                f"device must be 'cpu', 'auto', 'cuda' or 'cuda:N', got {self.device!r}")
        _positive_int("map_cache_size", self.map_cache_size)
        _positive_int("map_cache_mb", self.map_cache_mb)
        _positive_int("recall_threads", self.recall_threads)
        if not isinstance(self.map_limits, MapLimits):
            raise PlannerConfigError(f"map_limits must be a MapLimits, got {self.map_limits!r}")
        try:
            check_attempts(self.network_attempts)
        except ValueError as exc:
            raise PlannerConfigError(f"network_{exc}") from exc
