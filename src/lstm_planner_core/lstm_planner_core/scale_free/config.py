"""Typed, frozen settings of the scale-free recall network, its data and its training.

All lengths the network sees are map cells (its views are the map's own cells and fixed
poolings of them); a step is ``step_cells`` cells of arc length, ``step_cells * resolution_m``
metres on a map. Each config validates its fields and raises :class:`ScaleFreeError`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, TypeVar

from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.map_families import family_names
from lstm_planner_core.validate import require_finite, require_int


class ScaleFreeError(LstmPlannerError, ValueError):
    """A bad setting, checkpoint or input of the scale-free recall network."""


@dataclass(frozen=True)
class NetworkConfig:
    """The network's shape.

    Attributes:
        view_cells: side P of every view (odd; P x P cells centred on the node's cell).
        pool_factors: the pyramid: one view per factor, the map pooled by that many cells per
            side (1 = the map's own cells, binary; larger = the blocked share of each block).
        step_cells: arc length of one recall step (map cells, > 0).
        conv_channels: channels of the view encoder's three convolutions.
        feature_size: size of the encoded views.
        hidden_size: LSTM hidden size.
        lstm_layers: stacked LSTM layers.
        free_steps: the recall's action mask: a move that would collide is turned or
            shortened to the nearest free one (:func:`.recall.free_moves`), and the goal is
            joined only over a free segment. A recall setting, not a weight: the network is
            trained (DAgger) with the recall it is used with.
    """

    view_cells: int = 17
    pool_factors: tuple[int, ...] = (1, 4, 16, 64)
    step_cells: float = 3.0
    conv_channels: int = 32
    feature_size: int = 128
    hidden_size: int = 128
    lstm_layers: int = 1
    free_steps: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.free_steps, bool):
            raise ScaleFreeError(f"free_steps must be a bool, got {self.free_steps!r}")
        require_int(self.view_cells, "view_cells", ScaleFreeError, minimum=5)
        if self.view_cells % 2 != 1:
            raise ScaleFreeError(f"view_cells must be odd, got {self.view_cells}")
        factors = tuple(self.pool_factors)
        if not factors:
            raise ScaleFreeError("pool_factors must name at least one factor")
        for f in factors:
            require_int(f, "each pool factor", ScaleFreeError)
        if list(factors) != sorted(set(factors)):
            raise ScaleFreeError(f"pool_factors must increase strictly, got {factors}")
        object.__setattr__(self, "pool_factors", tuple(int(f) for f in factors))
        require_finite(self.step_cells, "step_cells", ScaleFreeError, above=0.0)
        object.__setattr__(self, "step_cells", float(self.step_cells))
        for name in ("conv_channels", "feature_size", "hidden_size", "lstm_layers"):
            require_int(getattr(self, name), name, ScaleFreeError)

    @property
    def view_channels(self) -> int:
        """Input channels of the view encoder: (blocked, goal) per pyramid level."""
        return 2 * len(self.pool_factors)


@dataclass(frozen=True)
class DataConfig:
    """Which training episodes are drawn.

    Attributes:
        families: map families drawn (:func:`lstm_planner_core.map_families.family_names`).
        maps_per_family: maps of each family.
        seed: seed of the maps (map ``i`` of a family has seed ``seed + i``) and the queries.
        min_size_cells, max_size_cells: map sides are drawn log-uniformly in this range.
        resolution_m: metres per cell of the maps.
        max_resolution_m: when set, each map's resolution is drawn log-uniformly between
            ``resolution_m`` and this (the families scale their features in metres, so the same
            family shows other widths in cells).
        goals_per_map: goals per map (one cost-to-go field each).
        starts_per_goal: starts per goal.
        min_distance_m: start and goal at least this far apart (m).
        clearance_m: the teacher's clearance margin (m, ``shortest_clearance``).
        clearance_penalty: the teacher's cost factor inside the margin.
    """

    families: tuple[str, ...] = family_names()
    maps_per_family: int = 40
    seed: int = 0
    min_size_cells: int = 48
    max_size_cells: int = 256
    resolution_m: float = 0.05
    max_resolution_m: float | None = None
    goals_per_map: int = 4
    starts_per_goal: int = 4
    min_distance_m: float = 0.5
    clearance_m: float = 0.06
    clearance_penalty: float = 10.0

    def __post_init__(self) -> None:
        known = family_names()
        fams = tuple(self.families)
        if not fams or any(f not in known for f in fams):
            raise ScaleFreeError(f"families must be among {', '.join(known)}, got {fams}")
        object.__setattr__(self, "families", fams)
        require_int(self.maps_per_family, "maps_per_family", ScaleFreeError)
        require_int(self.seed, "seed", ScaleFreeError, minimum=0)
        require_int(self.min_size_cells, "min_size_cells", ScaleFreeError, minimum=32)
        require_int(self.max_size_cells, "max_size_cells", ScaleFreeError, minimum=32)
        if self.max_size_cells < self.min_size_cells:
            raise ScaleFreeError("max_size_cells must be >= min_size_cells")
        require_finite(self.resolution_m, "resolution_m", ScaleFreeError, above=0.0)
        if self.max_resolution_m is not None:
            require_finite(self.max_resolution_m, "max_resolution_m", ScaleFreeError,
                           at_least=float(self.resolution_m))
        require_int(self.goals_per_map, "goals_per_map", ScaleFreeError)
        require_int(self.starts_per_goal, "starts_per_goal", ScaleFreeError)
        require_finite(self.min_distance_m, "min_distance_m", ScaleFreeError, at_least=0.0)
        require_finite(self.clearance_m, "clearance_m", ScaleFreeError, at_least=0.0)
        require_finite(self.clearance_penalty, "clearance_penalty", ScaleFreeError,
                       at_least=0.0)


@dataclass(frozen=True)
class TrainConfig:
    """How the network is trained.

    Attributes:
        epochs: passes over the (growing) episode set.
        batch_episodes: episodes per batch (padded to the longest; batches hold episodes of
            similar length).
        learning_rate: Adam's step size.
        weight_decay: Adam's L2 weight decay.
        grad_clip: gradient norm clip.
        dagger_from_epoch: from this epoch on, each epoch first recalls the network on fresh
            queries of the training maps and adds its own nodes, labelled by the teacher
            (DAgger); epochs before it are teacher forcing only.
        dagger_queries_per_map: queries recalled per map and DAgger round.
        dagger_teacher_share: share of DAgger steps that follow the teacher's step instead of
            the network's (so recall reaches later parts of long routes).
        max_steps_factor: recall step limit as a multiple of the octile distance in steps.
        seed: seeds the weights and the draws of every epoch.
        threads: torch threads.
        symmetries: draw every training episode under a random one of the grid's eight
            symmetries (:mod:`.augment`; DAgger recalls on the maps themselves).
        coarse_route: train the network to follow the map's coarse route
            (:mod:`.coarse_route`): the teacher's episodes see the route's aim in place of the
            goal, and DAgger recalls along the route, as the planner does. The route
            follows the teacher's doors (:meth:`.coarse_route.CoarseRoutes.follow_teacher`).
        route_block_cells: the coarse route's block side (map cells) in training.
    """

    epochs: int = 12
    batch_episodes: int = 32
    learning_rate: float = 2e-3
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    dagger_from_epoch: int = 4
    dagger_queries_per_map: int = 4
    dagger_teacher_share: float = 0.3
    max_steps_factor: float = 3.0
    seed: int = 0
    threads: int = 1
    symmetries: bool = False
    coarse_route: bool = False
    route_block_cells: int = 2

    def __post_init__(self) -> None:
        if not isinstance(self.symmetries, bool):
            raise ScaleFreeError(f"symmetries must be a bool, got {self.symmetries!r}")
        if not isinstance(self.coarse_route, bool):
            raise ScaleFreeError(f"coarse_route must be a bool, got {self.coarse_route!r}")
        require_int(self.epochs, "epochs", ScaleFreeError)
        require_int(self.batch_episodes, "batch_episodes", ScaleFreeError)
        require_finite(self.learning_rate, "learning_rate", ScaleFreeError, above=0.0)
        require_finite(self.weight_decay, "weight_decay", ScaleFreeError, at_least=0.0)
        require_finite(self.grad_clip, "grad_clip", ScaleFreeError, above=0.0)
        require_int(self.dagger_from_epoch, "dagger_from_epoch", ScaleFreeError, minimum=0)
        require_int(self.dagger_queries_per_map, "dagger_queries_per_map", ScaleFreeError)
        require_finite(self.dagger_teacher_share, "dagger_teacher_share", ScaleFreeError,
                       at_least=0.0)
        if self.dagger_teacher_share > 1.0:
            raise ScaleFreeError("dagger_teacher_share must be in [0, 1]")
        require_finite(self.max_steps_factor, "max_steps_factor", ScaleFreeError, at_least=1.0)
        require_int(self.seed, "seed", ScaleFreeError, minimum=0)
        require_int(self.threads, "threads", ScaleFreeError)
        require_int(self.route_block_cells, "route_block_cells", ScaleFreeError)


C = TypeVar("C", NetworkConfig, DataConfig, TrainConfig)


def config_to_dict(config: NetworkConfig | DataConfig | TrainConfig) -> dict[str, Any]:
    """A dict of plain values (tuples as lists) that ``torch.load(weights_only=True)`` reads."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}


def config_from_dict(kind: type[C], values: dict[str, Any]) -> C:
    """The config ``kind`` of a dict written by :func:`config_to_dict`.

    Raises:
        ScaleFreeError: an unknown field or a bad value.
    """
    names = {f.name for f in fields(kind)}
    unknown = set(values) - names
    if unknown:
        raise ScaleFreeError(f"unknown {kind.__name__} field(s): {', '.join(sorted(unknown))}")
    plain: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                             for k, v in values.items()}
    return kind(**plain)
