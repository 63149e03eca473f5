"""The planner's settings: one frozen, validated dataclass (YAML, ROS parameters and CLI
options become it at the edges)."""

from __future__ import annotations

import enum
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
        coarse_route: the scale-free network follows the map's coarse route (its block graph's
            cost-to-go, :mod:`lstm_planner_core.scale_free.coarse_route`) instead of steering
            for the goal alone; the paper's network has no use for it.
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
    coarse_route: bool = True

    def __post_init__(self) -> None:
        require_finite(self.goal_tolerance_m, "goal_tolerance_m", PlannerConfigError, above=0.0)
        if self.max_recall_steps is not None:
            require_int(self.max_recall_steps, "max_recall_steps", PlannerConfigError)
        if not isinstance(self.blocking, BlockingConfig):
            raise PlannerConfigError(f"blocking must be a BlockingConfig, got {self.blocking!r}")
        require_finite(self.repair_time_budget_s, "repair_time_budget_s", PlannerConfigError,
                       above=0.0)
        try:
            object.__setattr__(self, "network_mode", NetworkMode(self.network_mode))
        except ValueError as exc:
            raise PlannerConfigError(
                f"network_mode must be one of {[m.value for m in NetworkMode]}, got "
                f"{self.network_mode!r}") from exc
        require_finite(self.network_length_slack, "network_length_slack", PlannerConfigError,
                       at_least=0.0)
        if not valid_device(self.device):
            raise PlannerConfigError(
                f"device must be 'cpu', 'auto', 'cuda' or 'cuda:N', got {self.device!r}")
        require_int(self.map_cache_size, "map_cache_size", PlannerConfigError)
        require_int(self.map_cache_mb, "map_cache_mb", PlannerConfigError)
        require_int(self.recall_threads, "recall_threads", PlannerConfigError)
        if not isinstance(self.map_limits, MapLimits):
            raise PlannerConfigError(f"map_limits must be a MapLimits, got {self.map_limits!r}")
        if not isinstance(self.coarse_route, bool):
            raise PlannerConfigError(f"coarse_route must be a bool, got {self.coarse_route!r}")
        try:
            check_attempts(self.network_attempts)
        except ValueError as exc:
            raise PlannerConfigError(f"network_{exc}") from exc
