"""The learned planner with a validity guarantee: network proposal, exact check, repair, fallback.

``LearnedPlanner.plan(map, start, goal)`` returns a :class:`PlanResult` and never raises:

1. Inputs are validated first: non-finite or mis-shaped points give INVALID_INPUT, a map that is
   not a usable :class:`OccupancyMap` gives INVALID_MAP, a start (goal) outside the map gives
   START_OUTSIDE_MAP (GOAL_OUTSIDE_MAP), a start (goal) touching a blocked cell gives
   START_OCCUPIED (GOAL_OCCUPIED).
2. The network stage (a :class:`PathProposer`; the real one recalls with the CAE + LSTM in the
   network frame of :mod:`lstm_planner_core.frames`) proposes a path in world metres.
3. The proposal, pinned to the exact start and goal, is checked on the *full-resolution* map as
   given, with the exact closed-square rule of :mod:`lstm_planner_core.collision`, in two
   tiers with that rule's verdict: the expert's conservative cell walk clears most segments in
   microseconds, and the exact check decides every segment it flags. While it collides, the
   proposer is asked for its next attempt (the real one: the query recalled on the mirrored or
   rotated map, :mod:`lstm_planner_core.symmetric_recall`), up to ``network_attempts``, each
   checked alike; the first free one is kept, else the first proposal goes on.
   Free: source NETWORK, as the network made it (it keeps the clearance the network learned
   from its teacher); pruned by checked shortcuts only when ``shortcut_network`` is on.
4. Otherwise, with repair on, every colliding stretch is replaced by an RRT-Connect path
   (:mod:`lstm_planner_core.expert`) between the nearest valid nodes around it, within
   ``repair_time_budget_s`` for all stretches together, and the result is shortcut (when
   ``shortcut`` is on, the default): source
   REPAIR. If a stretch cannot be repaired, a full RRT-Connect plan from start to goal within
   ``fallback_time_budget_s`` is the fallback: source FALLBACK. Only then NO_VALID_PATH (or
   TIMEOUT when the fallback ran out of time).
5. Whatever the source, the final path is checked once more, last; a SUCCESS path never
   touches a blocked cell.

With repair off, the status is SUCCESS exactly when the network's path is collision-free, else
NO_VALID_PATH with the network's (pinned) path returned for inspection.

Determinism: the same map content, blocking config, start and goal give the identical path, bit
for bit: every sampling seed is derived from a hash of the map's bytes and the query. (A repair
or fallback that hits its time budget can only change that outcome by timing.)

Per-map work (blocked mask, network frame and image, the proposer's map encoding, the OMPL
set-up) is cached by map content, so planning many goals on one map pays for it once.
"""

from __future__ import annotations

import hashlib
import logging
import math
import re
import threading
import time
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, Sequence

import numpy as np
import torch

from lstm_planner_core.checkpoint import CheckpointError, PathModel, load_model
from lstm_planner_core.collision import points_blocked, segments_blocked
from lstm_planner_core.expert import ExpertConfig, ExpertPlanner, ExpertStatus, Teacher
# The expert's pure-Python cell walk, conservative w.r.t. the exact check (it never calls a
# segment free that the exact check blocks): the planner's fast first tier of checking.
from lstm_planner_core.expert import CellWalkChecker as ConservativeChecker
from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.planner_types import PathSource, PlanResult, PlanStatus
from lstm_planner_core.recall import RecallConfig, Recaller
from lstm_planner_core.symmetric_recall import (MAX_ATTEMPTS, SymmetricContexts, check_attempts,
                                                first_free, recall_under)

LOG = logging.getLogger(__name__)

# Maps up to this many cells get the fast conservative checker (it holds the grid as Python
# lists); larger maps use the exact numpy check alone.
_FAST_CHECK_MAX_CELLS = 2_000_000
_DEVICE_PATTERN = re.compile(r"^(cpu|auto|cuda(:\d+)?)$")


class PlannerConfigError(ValueError):
    """Raised for a planner configuration that cannot be used."""


class ModelLoadError(RuntimeError):
    """Raised when a model directory is missing, incomplete or holds a corrupt checkpoint."""


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the learned planner.

    Attributes:
        goal_tolerance_m: recall stops once a node is within this distance (metres, world
            frame) of the goal, then joins the goal.
        max_recall_steps: at most this many nodes are recalled before joining the goal.
        blocking: how occupancy values become blocked cells (threshold, unknown, robot radius).
        repair: repair colliding stretches and fall back to a full plan (the guarantee).
        repair_time_budget_s: wall time for repairing all colliding stretches of one query.
        fallback_time_budget_s: wall time for the full fallback plan of one query.
        shortcut: prune the vertices of repaired and fallback paths wherever a straight
            segment is free (checked); OMPL's paths zigzag without it.
        shortcut_network: prune the network's own free paths the same way: about 1.5% shorter
            on the paper maps, but they then graze obstacles instead of keeping the learned
            clearance, and it is a third of a query's time.
        device: torch device of the network (``cpu``, ``cuda``, ``cuda:N``, or ``auto``:
            CUDA when available, else CPU).
        map_cache_size: how many maps keep their per-map work cached.
        recall_threads: CPU threads a batch's recall is split over (the paths do not depend
            on it; single queries always run on one).
        network_attempts: recalls per query at most before repair: while the network's path
            collides, the query is recalled again on the map mirrored or rotated (start and
            goal alike, the path transformed back; :mod:`lstm_planner_core.symmetric_recall`),
            up to 8 in all, and the first free path is taken. 1 = one recall. Each path is the
            network's own; the attempts only cut how often repair runs.
    """

    goal_tolerance_m: float = 0.05
    max_recall_steps: int = 60
    blocking: BlockingConfig = field(default_factory=BlockingConfig)
    repair: bool = True
    repair_time_budget_s: float = 0.5
    fallback_time_budget_s: float = 2.0
    shortcut: bool = True
    shortcut_network: bool = False
    device: str = "cpu"
    map_cache_size: int = 4
    recall_threads: int = 1
    network_attempts: int = MAX_ATTEMPTS

    def __post_init__(self) -> None:
        if not (isinstance(self.goal_tolerance_m, (int, float))
                and math.isfinite(self.goal_tolerance_m) and self.goal_tolerance_m > 0.0):
            raise PlannerConfigError(
                f"goal_tolerance_m must be finite and > 0, got {self.goal_tolerance_m!r}")
        if isinstance(self.max_recall_steps, bool) or not isinstance(self.max_recall_steps, int) \
                or self.max_recall_steps < 1:
            raise PlannerConfigError(
                f"max_recall_steps must be an integer >= 1, got {self.max_recall_steps!r}")
        if not isinstance(self.blocking, BlockingConfig):
            raise PlannerConfigError(f"blocking must be a BlockingConfig, got {self.blocking!r}")
        for name in ("repair_time_budget_s", "fallback_time_budget_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise PlannerConfigError(f"{name} must be finite and > 0, got {value!r}")
        if not isinstance(self.device, str) or not _DEVICE_PATTERN.match(self.device):
            raise PlannerConfigError(
                f"device must be 'cpu', 'auto', 'cuda' or 'cuda:N', got {self.device!r}")
        if isinstance(self.map_cache_size, bool) or not isinstance(self.map_cache_size, int) \
                or self.map_cache_size < 1:
            raise PlannerConfigError(
                f"map_cache_size must be an integer >= 1, got {self.map_cache_size!r}")
        if isinstance(self.recall_threads, bool) or not isinstance(self.recall_threads, int) \
                or self.recall_threads < 1:
            raise PlannerConfigError(
                f"recall_threads must be an integer >= 1, got {self.recall_threads!r}")
        try:
            check_attempts(self.network_attempts)
        except ValueError as exc:
            raise PlannerConfigError(f"network_{exc}") from exc


@dataclass(eq=False)
class MapContext:
    """Everything computed once per (map content, blocking config), shared by all queries.

    Attributes:
        occupancy: the map as given.
        blocking: the blocking config the mask was made with.
        digest: 32-byte hash of the map's content, geometry and blocking config.
        blocked: bool ``[rows, cols]`` blocked mask at full resolution (read-only).
        frame: the map's network frame.
        extras: per-map state of the proposer (e.g. the CAE code), keyed by its own names.
    """

    occupancy: OccupancyMap
    blocking: BlockingConfig
    digest: bytes
    blocked: np.ndarray
    frame: NetworkFrame
    extras: dict[str, Any] = field(default_factory=dict)
    _image: np.ndarray | None = None
    _expert: ExpertPlanner | None = None
    _fast: ConservativeChecker | None = None

    @property
    def image(self) -> np.ndarray:
        """The network's input image float32 ``[100, 100]`` (computed once)."""
        if self._image is None:
            image = self.frame.image(self.blocked)
            image.setflags(write=False)
            self._image = image
        return self._image

    def _fast_checker(self) -> ConservativeChecker | None:
        if self._fast is None and self.blocked.size <= _FAST_CHECK_MAX_CELLS:
            self._fast = ConservativeChecker(self.blocked, self.occupancy.resolution_m,
                                             self.occupancy.origin_xy_m)
        return self._fast

    def points_blocked(self, points_m: np.ndarray) -> np.ndarray:
        """Bool ``[N]``: the exact closed-square verdict on world points ``[N, 2]``.

        Tiers with the verdict of :func:`collision.points_blocked`: the conservative checker
        (:meth:`CellWalkChecker.points_blocked_batch`) clears most points in microseconds, the
        exact check decides the ones it flags.
        """
        cells = self.occupancy.world_to_cell(np.asarray(points_m, dtype=np.float64))
        fast = self._fast_checker()
        if fast is None or not np.isfinite(cells).all():
            return points_blocked(self.blocked, cells)
        hit = fast.points_blocked_batch(cells)
        flagged = np.flatnonzero(hit)
        if flagged.size:
            hit[flagged] = points_blocked(self.blocked, cells[flagged])
        return hit

    def segments_blocked(self, path_m: np.ndarray) -> np.ndarray:
        """Bool ``[T - 1]``: the exact closed-square verdict on each segment of ``[T, 2]``
        (T >= 2); see :meth:`segments_blocked_many`."""
        return self.segments_blocked_many([path_m])[0]

    def segments_blocked_many(self, paths_m: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The exact closed-square verdict on every segment of each path ``[T_i, 2]``
        (T_i >= 2): bool ``[T_i - 1]`` per path.

        Tiers with the verdict of :func:`collision.polyline_blocked`: the conservative checker
        (:meth:`CellWalkChecker.segments_blocked_batch`, free under the exact rule too) clears
        most segments, all paths in one call; the exact check decides the segments it flags.
        """
        if not paths_m:
            return []
        # All paths as one point array (one transform); segment i joins point i and i + 1,
        # except where one path ends and the next begins.
        sizes = np.array([len(p) for p in paths_m])
        cells = self.occupancy.world_to_cell(np.concatenate(
            [np.asarray(p, dtype=np.float64) for p in paths_m]))
        within = np.ones(cells.shape[0] - 1, dtype=bool)
        within[np.cumsum(sizes)[:-1] - 1] = False
        starts, ends = cells[:-1][within], cells[1:][within]
        bounds = [0, *np.cumsum(sizes - 1).tolist()]

        def per_path(hit: np.ndarray) -> list[np.ndarray]:   # np.split, without its overhead
            return [hit[a:b] for a, b in zip(bounds[:-1], bounds[1:])]

        fast = self._fast_checker()
        if fast is None:
            return per_path(segments_blocked(self.blocked, starts, ends))
        finite = np.flatnonzero(np.isfinite(starts).all(axis=1) & np.isfinite(ends).all(axis=1))
        hit = np.ones(starts.shape[0], dtype=bool)
        hit[finite] = fast.segments_blocked_batch(starts[finite], ends[finite])
        flagged = finite[hit[finite]]
        if flagged.size:
            hit[flagged] = segments_blocked(self.blocked, starts[flagged], ends[flagged])
        return per_path(hit)

    def shortcut(self, path_m: np.ndarray) -> np.ndarray:
        """Greedy forward vertex pruning (string pulling) of a free path ``[T, 2]``.

        From each kept node, go on to the next node while the straight segment to it is still
        free; keep the last one that was. About ``T`` segment checks, mostly of free segments
        (cheap for the conservative checker), where a farthest-first scan checks up to
        ``T^2 / 2``, mostly blocked ones. A shortcut is taken only when the conservative
        checker (or, on large maps, the exact check) clears it, so a free path stays free.
        Deterministic.
        """
        n = path_m.shape[0]
        if n <= 2:
            return path_m
        cells = self.occupancy.world_to_cell(path_m)
        fast = self._fast_checker()
        xy = cells.tolist()

        def blocked(i: int, j: int) -> bool:
            if fast is not None:
                return fast.segment_blocked(*xy[i], *xy[j])
            return bool(segments_blocked(self.blocked, cells[i:i + 1], cells[j:j + 1])[0])

        keep = [0]
        i = 0
        while i < n - 1:
            j = i + 1
            while j + 1 < n and not blocked(i, j + 1):
                j += 1
            keep.append(j)
            i = j
        return path_m[keep]

    def expert(self) -> ExpertPlanner:
        """The RRT-Connect expert of this map (built once), used for repair and fallback."""
        if self._expert is None:
            self._expert = ExpertPlanner(self.occupancy, self.blocking,
                                         ExpertConfig(teacher=Teacher.RRT_CONNECT))
        return self._expert


class PathProposer(Protocol):
    """The network stage of the planner (the seam that tests use to inject bad proposals).

    Attributes:
        attempts: how many different proposals it can make per query (attempt ``0`` to
            ``attempts - 1``); 1 when it always proposes the same.
    """

    attempts: int

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> Sequence[np.ndarray]:
        """Propose one path per query, all queries of one map at once.

        Args:
            context: the map's cached context (image, frame, ``extras`` for per-map state).
            starts_m: float64 ``[N, 2]`` starts (world metres, inside the map and free).
            goals_m: float64 ``[N, 2]`` goals (world metres, inside the map and free).
            attempt: which proposal (``0 <= attempt < attempts``); the planner asks for the
                next one for the queries whose proposal collided.

        Returns:
            N arrays float ``[T_i, 2]`` in world metres, start first and goal last; the planner
            pins the first and last node to the exact start and goal, so they may differ from
            them by rounding. Any other content (NaN, nodes in obstacles) is caught by the
            check.
        """
        ...


class NetworkProposer:
    """The real network stage: the CAE + LSTM of a trained model, recalled in numpy.

    Per map, the CAE code of the map's network image and the constant gate input it gives are
    computed once and kept in the map context (for each symmetry the attempts use, on first
    use). All queries of one call are recalled in one batched pass (a single query is a batch
    of one: the same engine, the same path); attempt ``k`` recalls them on the map under the
    ``k``-th symmetry of :data:`lstm_planner_core.symmetric_recall.PROPOSAL_ORDER`. The goal
    threshold is ``goal_tolerance_m`` in network units, but never below one network cell,
    the finest distance the network can resolve on a large map; the node that comes within
    it is replaced by the goal.
    """

    _EXTRAS_KEY = "recall_contexts"
    attempts = MAX_ATTEMPTS

    def __init__(self, model: PathModel, config: PlannerConfig = PlannerConfig()) -> None:
        self.model = model
        self.config = config
        self._recallers: dict[float, Recaller] = {}
        self._lock = threading.Lock()

    @classmethod
    def from_model_dir(cls, path: str | Path,
                       config: PlannerConfig = PlannerConfig()) -> "NetworkProposer":
        """Load the model in directory (or checkpoint file) ``path`` onto ``config.device``.

        Raises:
            ModelLoadError: missing, incomplete or corrupt model, or an unusable device.
        """
        model_path = Path(path)
        if not model_path.exists():
            raise ModelLoadError(f"model not found: {model_path} does not exist")
        try:
            model = load_model(model_path, map_location=_torch_device(config.device))
        except (CheckpointError, OSError, RuntimeError, ValueError) as exc:
            # torch's messages run over many lines; the first one says what is wrong.
            reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise ModelLoadError(f"cannot load the model in {model_path}: {reason}") from exc
        return cls(model, config)

    def _recaller(self, frame: NetworkFrame) -> Recaller:
        threshold = max(frame.length_to_net(self.config.goal_tolerance_m),
                        2.0 / frame.net_size_cells)
        with self._lock:
            recaller = self._recallers.get(threshold)
            if recaller is None:
                # The node that came within the tolerance is replaced by the goal itself: kept,
                # it can lie just past the goal, and the path would end with a step back.
                recaller = Recaller(self.model, RecallConfig(
                    goal_threshold=threshold, max_steps=self.config.max_recall_steps,
                    keep_final_node=False, threads=self.config.recall_threads))
                self._recallers[threshold] = recaller
            return recaller

    def propose(self, context: MapContext, starts_m: np.ndarray, goals_m: np.ndarray,
                attempt: int = 0) -> list[np.ndarray]:
        """Recall one path per query (world metres), all queries in one batched pass, on the
        map under attempt ``attempt``'s symmetry."""
        recaller = self._recaller(context.frame)
        contexts = context.extras.get(self._EXTRAS_KEY)
        if contexts is None:
            contexts = SymmetricContexts(recaller, context.image, context.frame)
            context.extras[self._EXTRAS_KEY] = contexts
        frame = context.frame
        batch = recall_under(recaller, contexts, frame.world_to_net(starts_m),
                             frame.world_to_net(goals_m), attempt)
        world = frame.net_to_world(batch.paths)      # one transform for the padded batch
        return [world[i, :n] for i, n in enumerate(batch.lengths.tolist())]


def _torch_device(device: str) -> str:
    """The torch device string of a config device (``auto``: CUDA when available)."""
    if device != "auto":
        return device
    return "cuda" if torch.cuda.is_available() else "cpu"


def map_digest(occupancy: OccupancyMap, blocking: BlockingConfig) -> bytes:
    """32-byte BLAKE2b digest of a map's grid, geometry and the blocking config."""
    h = hashlib.blake2b(digest_size=32)
    h.update(np.asarray(occupancy.grid.shape, dtype=np.int64).tobytes())
    h.update(np.asarray([occupancy.resolution_m, *occupancy.origin_xy_m],
                        dtype=np.float64).tobytes())
    h.update(np.asarray([blocking.occupied_threshold, int(blocking.unknown_is_obstacle)],
                        dtype=np.int64).tobytes())
    h.update(np.float64(blocking.robot_radius_m).tobytes())
    h.update(np.ascontiguousarray(occupancy.grid).tobytes())
    return h.digest()


def query_seed(digest: bytes, start_m: np.ndarray, goal_m: np.ndarray, salt: int = 0) -> int:
    """A 31-bit sampling seed from the map digest, the query's exact bytes and a salt."""
    h = hashlib.blake2b(digest_size=8)
    h.update(digest)
    h.update(np.asarray(start_m, dtype=np.float64).tobytes())
    h.update(np.asarray(goal_m, dtype=np.float64).tobytes())
    h.update(np.int64(salt).tobytes())
    return int.from_bytes(h.digest(), "little") & 0x7FFFFFFF


class _MapCache:
    """Contexts by content digest (LRU), with a weak identity index to skip re-hashing."""

    def __init__(self, size: int) -> None:
        self._size = size
        self._by_digest: OrderedDict[bytes, MapContext] = OrderedDict()
        self._digest_of: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._lock = threading.Lock()

    def get(self, occupancy: OccupancyMap, blocking: BlockingConfig) -> MapContext:
        with self._lock:
            digests = self._digest_of.get(occupancy)
            digest = digests.get(blocking) if digests else None
            if digest is None:
                digest = map_digest(occupancy, blocking)
                self._digest_of.setdefault(occupancy, {})[blocking] = digest
            context = self._by_digest.get(digest)
            if context is not None:
                self._by_digest.move_to_end(digest)
                return context
            context = MapContext(occupancy=occupancy, blocking=blocking, digest=digest,
                                 blocked=occupancy.blocked(blocking),
                                 frame=NetworkFrame.for_map(occupancy))
            self._by_digest[digest] = context
            while len(self._by_digest) > self._size:
                self._by_digest.popitem(last=False)
            return context


@dataclass(frozen=True)
class _Query:
    """One validated query (or its rejection)."""

    start_m: np.ndarray | None
    goal_m: np.ndarray | None
    rejection: PlanResult | None = None


class LearnedPlanner:
    """CAE + LSTM recall with exact checking, RRT-Connect repair and OMPL fallback.

    Build it with :meth:`from_model_dir` (the real network) or directly with any
    :class:`PathProposer` (tests inject deliberately bad ones).
    """

    def __init__(self, proposer: PathProposer, config: PlannerConfig = PlannerConfig()) -> None:
        if not isinstance(config, PlannerConfig):
            raise PlannerConfigError(f"config must be a PlannerConfig, got {config!r}")
        self.proposer = proposer
        self.config = config
        self._cache = _MapCache(config.map_cache_size)

    @classmethod
    def from_model_dir(cls, path: str | Path,
                       config: PlannerConfig = PlannerConfig()) -> "LearnedPlanner":
        """Load the shipped or trained model in ``path`` once.

        Raises:
            ModelLoadError: the directory is missing, incomplete or its checkpoint is corrupt.
        """
        return cls(NetworkProposer.from_model_dir(path, config), config)

    # ---------------------------------------------------------------- public planning API

    def plan(self, occupancy: OccupancyMap, start_m: Any, goal_m: Any,
             allow_repair: bool | None = None) -> PlanResult:
        """Plan one query; never raises (see the module docstring for the statuses)."""
        t0 = time.perf_counter()
        try:
            return self._plan_many(occupancy, [start_m], [goal_m], allow_repair, t0)[0]
        except Exception as exc:  # the promise: no exception escapes plan()
            LOG.exception("planner failed internally")
            return PlanResult(PlanStatus.UNKNOWN, planning_time_s=time.perf_counter() - t0,
                              message=f"internal planner error: {type(exc).__name__}: {exc}")

    def plan_batch(self, occupancy: OccupancyMap, starts_m: Any, goals_m: Any,
                   allow_repair: bool | None = None) -> list[PlanResult]:
        """Plan N queries on one map with one network pass for all of them; never raises.

        Args:
            occupancy: the map.
            starts_m: ``[N, 2]`` starts (world metres).
            goals_m: ``[N, 2]`` goals (world metres).
            allow_repair: override of ``config.repair`` (None: use the config).

        Returns:
            N results in input order. Each result's ``planning_time_s`` is its share of the
            shared work (validation, the network pass and the check of every proposal,
            divided evenly) plus its own repair, shortcut and fallback time.
        """
        t0 = time.perf_counter()
        try:
            starts = np.asarray(starts_m, dtype=np.float64)
            goals = np.asarray(goals_m, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            n = len(starts_m) if hasattr(starts_m, "__len__") else 1
            return [PlanResult(PlanStatus.INVALID_INPUT, message=f"bad query arrays: {exc}")
                    for _ in range(n)]
        if starts.ndim != 2 or starts.shape[1:] != (2,) or goals.shape != starts.shape:
            n = starts.shape[0] if starts.ndim >= 1 else 1
            message = (f"starts and goals must both be [N, 2], got {starts.shape} and "
                       f"{goals.shape}")
            return [PlanResult(PlanStatus.INVALID_INPUT, message=message) for _ in range(n)]
        try:
            return self._plan_many(occupancy, list(starts), list(goals), allow_repair, t0)
        except Exception as exc:  # the promise: no exception escapes plan_batch()
            LOG.exception("planner failed internally")
            elapsed = time.perf_counter() - t0
            return [PlanResult(PlanStatus.UNKNOWN, planning_time_s=elapsed,
                               message=f"internal planner error: {type(exc).__name__}: {exc}")
                    for _ in range(starts.shape[0])]

    def map_context(self, occupancy: OccupancyMap) -> MapContext:
        """The cached per-map context (blocked mask, frame, image, encodings) of ``occupancy``."""
        return self._cache.get(occupancy, self.config.blocking)

    # ----------------------------------------------------------------------- internals

    def _plan_many(self, occupancy: Any, starts: list[Any], goals: list[Any],
                   allow_repair: bool | None, t0: float) -> list[PlanResult]:
        repair = self.config.repair if allow_repair is None else bool(allow_repair)
        n = len(starts)
        if n == 0:
            return []
        context, map_error = self._context_or_error(occupancy)
        if context is None:
            return [PlanResult(PlanStatus.INVALID_MAP, message=map_error,
                               planning_time_s=(time.perf_counter() - t0) / n)
                    for _ in range(n)]
        queries = self._validate(context, starts, goals)
        todo = [i for i, q in enumerate(queries) if q.rejection is None]
        pinned, bad_of, collides_of = self._propose(
            context, {i: (queries[i].start_m, queries[i].goal_m) for i in todo})
        shared_s = (time.perf_counter() - t0) / n
        results: list[PlanResult] = []
        for i, query in enumerate(queries):
            if query.rejection is not None:
                results.append(_with_time(query.rejection, shared_s))
                continue
            t_query = time.perf_counter()
            result = self._finish(context, query.start_m, query.goal_m, pinned[i], bad_of[i],
                                  collides_of[i], repair)
            results.append(_with_time(result, shared_s + time.perf_counter() - t_query))
        return results

    def _propose(self, context: MapContext, ends: dict[int, tuple[np.ndarray, np.ndarray]]
                 ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray], dict[int, bool]]:
        """The checked proposal of each valid query ``{index: (start, goal)}``: the first free
        one of up to ``network_attempts`` (else the first), pinned; its per-segment verdicts;
        whether it collides. All queries of an attempt in one ``propose`` call."""
        index = list(ends)
        starts = np.array([ends[i][0] for i in index]).reshape(-1, 2)
        goals = np.array([ends[i][1] for i in index]).reshape(-1, 2)
        pinned: dict[int, np.ndarray] = {}
        bad_of: dict[int, np.ndarray] = {}
        collides_of: dict[int, bool] = {}

        def try_attempt(k: int, rows: np.ndarray) -> np.ndarray:
            proposals = list(self.proposer.propose(context, starts[rows], goals[rows],
                                                   attempt=k))
            if len(proposals) != len(rows):
                raise RuntimeError(f"the proposer returned {len(proposals)} paths for "
                                   f"{len(rows)} queries")
            paths = _pin_endpoints_many(proposals, starts[rows], goals[rows])
            verdicts = context.segments_blocked_many(paths)
            collides = _any_per_path(verdicts)
            for j, r in enumerate(rows.tolist()):
                if k == 0 or not collides[j]:          # the first, replaced by a free one
                    i = index[r]
                    pinned[i], bad_of[i], collides_of[i] = paths[j], verdicts[j], collides[j]
            return ~np.array(collides, dtype=bool)

        attempts = min(self.config.network_attempts, self.proposer.attempts)
        first_free(len(index), attempts, try_attempt)
        return pinned, bad_of, collides_of

    def _context_or_error(self, occupancy: Any) -> tuple[MapContext | None, str]:
        if not isinstance(occupancy, OccupancyMap):
            return None, f"map must be an OccupancyMap, got {type(occupancy).__name__}"
        try:
            context = self._cache.get(occupancy, self.config.blocking)
        except ValueError as exc:
            return None, f"unusable map: {exc}"
        if bool(context.blocked.all()):
            return None, "every cell of the map is blocked"
        return context, ""

    @staticmethod
    def _validate(context: MapContext, starts: list[Any], goals: list[Any]) -> list[_Query]:
        """Validate every query: points first, one by one; then map bounds and obstacles, for
        all well-formed queries at once."""
        queries = LearnedPlanner._parse_many(starts, goals)
        ok = [i for i, q in enumerate(queries) if q.rejection is None]
        if not ok:
            return queries
        occ = context.occupancy
        points = np.stack([np.array([queries[i].start_m for i in ok]),
                           np.array([queries[i].goal_m for i in ok])], axis=1)
        inside = occ.contains(points.reshape(-1, 2)).reshape(-1, 2)
        hit = np.ones_like(inside)
        hit[inside] = context.points_blocked(points[inside])
        for k, i in enumerate(ok):
            start_m, goal_m = queries[i].start_m, queries[i].goal_m
            if not inside[k, 0]:
                queries[i] = _Query(None, None, PlanResult(
                    PlanStatus.START_OUTSIDE_MAP,
                    message=f"start {start_m.tolist()} is outside the map {occ.extent_m}"))
            elif not inside[k, 1]:
                queries[i] = _Query(None, None, PlanResult(
                    PlanStatus.GOAL_OUTSIDE_MAP,
                    message=f"goal {goal_m.tolist()} is outside the map {occ.extent_m}"))
            elif hit[k, 0]:
                queries[i] = _Query(None, None, PlanResult(
                    PlanStatus.START_OCCUPIED,
                    message=f"start {start_m.tolist()} is in an obstacle"))
            elif hit[k, 1]:
                queries[i] = _Query(None, None, PlanResult(
                    PlanStatus.GOAL_OCCUPIED, message=f"goal {goal_m.tolist()} is in an obstacle"))
        return queries

    @staticmethod
    def _parse_many(starts: list[Any], goals: list[Any]) -> list[_Query]:
        """:meth:`_parse` of every query; well-formed ``[N, 2]`` input in one step."""
        try:
            s_arr = np.array(starts, dtype=np.float64)
            g_arr = np.array(goals, dtype=np.float64)
        except (TypeError, ValueError):
            s_arr = g_arr = None
        n = len(starts)
        if s_arr is None or s_arr.shape != (n, 2) or g_arr.shape != (n, 2):
            return [LearnedPlanner._parse(s, g) for s, g in zip(starts, goals)]
        finite = (np.isfinite(s_arr).all(axis=1) & np.isfinite(g_arr).all(axis=1)).tolist()
        # Rows of the fresh copies: each query owns its points.
        return [_Query(s_arr[i], g_arr[i]) if finite[i] else LearnedPlanner._parse(starts[i],
                                                                                   goals[i])
                for i in range(n)]

    @staticmethod
    def _parse(start: Any, goal: Any) -> _Query:
        """A query of two finite (x, y) points, or its INVALID_INPUT rejection."""
        points = []
        for name, value in (("start", start), ("goal", goal)):
            try:
                point = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                return _Query(None, None, PlanResult(
                    PlanStatus.INVALID_INPUT, message=f"{name} is not a point: {value!r}"))
            if point.shape != (2,):
                return _Query(None, None, PlanResult(
                    PlanStatus.INVALID_INPUT,
                    message=f"{name} must be (x, y), got shape {point.shape}"))
            if not np.isfinite(point).all():
                return _Query(None, None, PlanResult(
                    PlanStatus.INVALID_INPUT, message=f"{name} is not finite: {point.tolist()}"))
            points.append(point.copy())
        return _Query(points[0], points[1])

    def _finish(self, context: MapContext, start_m: np.ndarray, goal_m: np.ndarray,
                path: np.ndarray, bad: np.ndarray, collides: bool, repair: bool) -> PlanResult:
        """Given the pinned proposal, its checked segments and whether any collides, repair /
        fall back as needed; check the result last."""
        if not collides:
            if not self.config.shortcut_network:
                # This very array was just checked: that check is the last one.
                return PlanResult(PlanStatus.SUCCESS, path_m=path, source=PathSource.NETWORK)
            return self._checked(context, context.shortcut(path), PathSource.NETWORK)
        if not repair:
            return PlanResult(PlanStatus.NO_VALID_PATH, path_m=path,
                              message=f"the network's path collides on {int(bad.sum())} of "
                                      f"{bad.size} segments (repair off)")
        seed = query_seed(context.digest, start_m, goal_m)
        repaired = self._repair(context, path, bad, seed)
        if repaired is not None:
            if self.config.shortcut:
                repaired = context.shortcut(repaired)
            return self._checked(context, repaired, PathSource.REPAIR)
        return self._fallback(context, start_m, goal_m, seed)

    def _repair(self, context: MapContext, path: np.ndarray, bad: np.ndarray,
                seed: int) -> np.ndarray | None:
        """Replace each colliding stretch by an RRT-Connect path between the nearest valid
        nodes around it; None when a stretch cannot be repaired within the budget."""
        node_ok = ~context.points_blocked(path)
        node_ok[0] = node_ok[-1] = True  # start and goal are validated free
        deadline = time.perf_counter() + self.config.repair_time_budget_s
        pieces: list[np.ndarray] = []
        last = 0  # index of the last node already placed (a valid node)
        for k, (left, right) in enumerate(_colliding_stretches(bad, node_ok)):
            pieces.append(path[last:left + 1])
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                return None
            result = context.expert().plan(path[left], path[right],
                                           seed=query_seed(context.digest, path[left],
                                                           path[right], salt=seed + k),
                                           time_limit_s=remaining)
            if result.status != ExpertStatus.SOLVED or len(result.path_m) < 2:
                LOG.debug("repair of nodes %d..%d failed: %s", left, right, result.status)
                return None
            bridge = _pin_endpoints(result.path_m, path[left], path[right])
            pieces.append(bridge[1:-1])
            last = right
        pieces.append(path[last:])
        return np.concatenate(pieces, axis=0)

    def _fallback(self, context: MapContext, start_m: np.ndarray, goal_m: np.ndarray,
                  seed: int) -> PlanResult:
        result = context.expert().plan(start_m, goal_m, seed=seed,
                                       time_limit_s=self.config.fallback_time_budget_s)
        if result.status == ExpertStatus.SOLVED and len(result.path_m) >= 2:
            path = _pin_endpoints(result.path_m, start_m, goal_m)
            if self.config.shortcut:
                path = context.shortcut(path)
            return self._checked(context, path, PathSource.FALLBACK)
        if result.status == ExpertStatus.TIMEOUT:
            return PlanResult(PlanStatus.TIMEOUT,
                              message="repair failed and the fallback plan found no path within "
                                      f"{self.config.fallback_time_budget_s} s")
        return PlanResult(PlanStatus.NO_VALID_PATH,
                          message=f"repair failed and the fallback plan found no path "
                                  f"({result.status.name})")

    @staticmethod
    def _checked(context: MapContext, path: np.ndarray, source: PathSource) -> PlanResult:
        """The last check: a SUCCESS path never touches a blocked cell."""
        if path.shape[0] >= 2 and not context.segments_blocked(path).any():
            return PlanResult(PlanStatus.SUCCESS, path_m=path, source=source)
        LOG.error("a %s path failed the final check; rejected", source.value)
        return PlanResult(PlanStatus.NO_VALID_PATH,
                          message=f"the {source.value} path failed the final collision check")


def _pin_endpoints(path: Any, start_m: np.ndarray, goal_m: np.ndarray) -> np.ndarray:
    """float64 ``[T, 2]`` path with the exact start first and goal last.

    A first (last) node within 1e-9 m of the start (goal) is replaced by it; otherwise the start
    (goal) is added. A malformed proposal becomes the straight line start -> goal with NaN in
    between, which the check rejects.
    """
    try:
        nodes = np.array(path, dtype=np.float64).reshape(-1, 2)
    except (TypeError, ValueError):
        nodes = np.full((1, 2), np.nan)
    if nodes.shape[0] == 0:
        nodes = np.full((1, 2), np.nan)

    def near(a: list[float], b: list[float]) -> bool:   # NaN is never near
        return abs(a[0] - b[0]) <= 1e-9 and abs(a[1] - b[1]) <= 1e-9

    if near(nodes[0].tolist(), start_m.tolist()):
        nodes[0] = start_m
    else:
        nodes = np.concatenate([start_m[None], nodes], axis=0)
    if nodes.shape[0] >= 2 and near(nodes[-1].tolist(), goal_m.tolist()):
        nodes[-1] = goal_m
    else:
        nodes = np.concatenate([nodes, goal_m[None]], axis=0)
    return nodes


def _any_per_path(verdicts: Sequence[np.ndarray]) -> list[bool]:
    """Whether any segment collides, per path (bool ``[T_i - 1]`` each, T_i >= 2): one
    vectorised reduction instead of one ``ndarray.any`` (~1 us) per path."""
    if not verdicts:
        return []
    offsets = np.cumsum([0] + [v.size for v in verdicts[:-1]])
    return np.logical_or.reduceat(np.concatenate(verdicts), offsets).tolist()


def _pin_endpoints_many(paths: Sequence[Any], starts_m: Sequence[np.ndarray],
                        goals_m: Sequence[np.ndarray]) -> list[np.ndarray]:
    """:func:`_pin_endpoints` of every path; well-formed proposals (float ``[T >= 2, 2]``
    arrays whose ends lie within 1e-9 m of their start and goal, as the network's do) in one
    pass: copied into one array, pinned there, and returned as its row slices."""
    well_formed = all(isinstance(p, np.ndarray) and p.ndim == 2 and p.shape[1] == 2
                      and p.shape[0] >= 2 for p in paths)
    if not paths or not well_formed:
        return [_pin_endpoints(p, s, g) for p, s, g in zip(paths, starts_m, goals_m)]
    sizes = np.fromiter(map(len, paths), dtype=np.int64, count=len(paths))
    ends = np.cumsum(sizes)
    firsts, lasts = ends - sizes, ends - 1
    flat = np.concatenate(paths).astype(np.float64, copy=False)
    starts, goals = np.asarray(starts_m, dtype=np.float64), np.asarray(goals_m, dtype=np.float64)
    near = ((np.abs(flat[firsts] - starts) <= 1e-9).all(axis=1)
            & (np.abs(flat[lasts] - goals) <= 1e-9).all(axis=1))   # NaN is never near
    flat[firsts], flat[lasts] = starts, goals
    bounds = ends.tolist()
    pinned = [flat[a:b] for a, b in zip([0, *bounds[:-1]], bounds)]
    for i in np.flatnonzero(~near).tolist():                      # the rest one by one
        pinned[i] = _pin_endpoints(paths[i], starts_m[i], goals_m[i])
    return pinned


def _colliding_stretches(bad: np.ndarray, node_ok: np.ndarray) -> list[tuple[int, int]]:
    """Node index pairs ``(left, right)`` bounding the colliding stretches of a path.

    Args:
        bad: bool ``[T - 1]``, segment ``i`` (node i -> i + 1) collides.
        node_ok: bool ``[T]``, node is free (start and goal always true).

    Returns:
        Sorted, disjoint pairs: ``left`` is the last valid node before a run of colliding
        segments and ``right`` the first valid node after it; runs separated only by invalid
        nodes are merged.
    """
    stretches: list[tuple[int, int]] = []
    i = 0
    n_seg = bad.size
    while i < n_seg:
        if not bad[i]:
            i += 1
            continue
        left = i
        while not node_ok[left]:
            left -= 1
        right = i + 1
        while right < n_seg and (bad[right] or not node_ok[right]):
            right += 1
        while not node_ok[right]:
            right += 1
        if stretches and left <= stretches[-1][1]:
            left = stretches.pop()[0]
        stretches.append((left, right))
        i = right
    return stretches


def _with_time(result: PlanResult, planning_time_s: float) -> PlanResult:
    return PlanResult(result.status, path_m=result.path_m, source=result.source,
                      planning_time_s=float(planning_time_s), message=result.message)
