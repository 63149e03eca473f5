"""Per-map work of the planner, done once per map content and kept in a bounded cache.

A :class:`MapContext` holds what every query on one map shares: the blocked mask at full
resolution, the complete search's workspace and component labels
(:class:`lstm_planner_core.grid_search.GridSearch`), the network frame and image, the network
proposer's per-map state and the network policy the planner decided for the map. The checks
here are the exact closed-square rule of :mod:`lstm_planner_core.collision`, tiered: the
search's conservative C cell walk clears most segments in microseconds, the exact numpy check
decides the segments it flags, so every verdict is the exact rule's.

:class:`MapCache` keeps contexts by content digest, least recently used first out, bounded by
count and by bytes.
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from lstm_planner_core.collision import points_blocked, segments_blocked
from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.grid_search import GridSearch
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap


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
        policy: the planner's network policy for this map (decided on first use).
    """

    occupancy: OccupancyMap
    blocking: BlockingConfig
    digest: bytes
    blocked: np.ndarray
    frame: NetworkFrame
    extras: dict[str, Any] = field(default_factory=dict)
    policy: Any = None
    _image: np.ndarray | None = None
    _search: GridSearch | None = None
    _all_blocked: bool | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def image(self) -> np.ndarray:
        """The network's input image float32 ``[100, 100]`` (computed once)."""
        if self._image is None:
            image = self.frame.image(self.blocked)
            image.setflags(write=False)
            self._image = image
        return self._image

    @property
    def search(self) -> GridSearch:
        """The complete search of this map (built once)."""
        with self._lock:
            if self._search is None:
                self._search = GridSearch(self.blocked)
            return self._search

    @property
    def blocked_everywhere(self) -> bool:
        """Whether every cell is blocked (computed once)."""
        if self._all_blocked is None:
            self._all_blocked = bool(self.blocked.all())
        return self._all_blocked

    @property
    def nbytes(self) -> int:
        """Approximate memory this context holds (bytes)."""
        total = self.blocked.nbytes + self.occupancy.grid.nbytes
        if self._search is not None:
            total += self._search.nbytes
        if self._image is not None:
            total += self._image.nbytes
        return int(total)

    def to_cell(self, points_m: np.ndarray) -> np.ndarray:
        """Continuous cell coordinates ``[..., 2]`` of world points ``[..., 2]`` (metres)."""
        return self.occupancy.world_to_cell(points_m)

    def points_blocked(self, points_m: np.ndarray) -> np.ndarray:
        """Bool ``[N]``: the exact closed-square verdict on world points ``[N, 2]``, tiered
        like the segments (a point is a segment of length 0)."""
        cells = self.to_cell(np.asarray(points_m, np.float64)).reshape(-1, 2)
        search = self.search
        if not search.native or not np.isfinite(cells).all():
            return points_blocked(self.blocked, cells)
        hit = search.segments_blocked(cells, cells)
        flagged = np.flatnonzero(hit)
        if flagged.size:
            hit[flagged] = points_blocked(self.blocked, cells[flagged])
        return hit

    def segments_blocked(self, path_m: np.ndarray) -> np.ndarray:
        """Bool ``[T - 1]``: the exact verdict on each segment of ``[T, 2]`` (T >= 2)."""
        return self.segments_blocked_many([path_m])[0]

    def segments_blocked_many(self, paths_m: Sequence[np.ndarray],
                              exact: bool = True) -> list[np.ndarray]:
        """The exact closed-square verdict on every segment of each path ``[T_i, 2]``
        (T_i >= 2): bool ``[T_i - 1]`` per path; all paths in one call of each tier.

        With ``exact`` off, the first tier's conservative verdict alone: a segment it calls
        free is free, one it calls blocked may graze a blocked cell within 1e-6 cells.
        """
        if not paths_m:
            return []
        # All paths as one point array (one transform); segment i joins point i and i + 1,
        # except where one path ends and the next begins.
        sizes = np.array([len(p) for p in paths_m])
        cells = self.to_cell(np.concatenate([np.asarray(p, dtype=np.float64) for p in paths_m]))
        within = np.ones(cells.shape[0] - 1, dtype=bool)
        within[np.cumsum(sizes)[:-1] - 1] = False
        starts, ends = cells[:-1][within], cells[1:][within]
        bounds = [0, *np.cumsum(sizes - 1).tolist()]
        search = self.search
        if not search.native:
            hit = segments_blocked(self.blocked, starts, ends)
        else:
            finite = np.flatnonzero(np.isfinite(starts).all(axis=1)
                                    & np.isfinite(ends).all(axis=1))
            hit = np.ones(starts.shape[0], dtype=bool)
            hit[finite] = search.segments_blocked(starts[finite], ends[finite])
            flagged = finite[hit[finite]]
            if flagged.size and exact:
                hit[flagged] = segments_blocked(self.blocked, starts[flagged], ends[flagged])
        return [hit[a:b] for a, b in zip(bounds[:-1], bounds[1:])]

    def path_blocked(self, path_m: np.ndarray) -> bool:
        """Whether any segment of a finite path ``[T, 2]`` (T >= 2, metres) collides, by the
        exact rule: :meth:`segments_blocked_many`'s tiers for one path, with less overhead."""
        cells = self.to_cell(path_m)
        search = self.search
        if not search.native:
            return bool(segments_blocked(self.blocked, cells[:-1], cells[1:]).any())
        hit = search.segments_blocked(cells[:-1], cells[1:])
        if not hit.any():
            return False
        flagged = np.flatnonzero(hit)
        return bool(segments_blocked(self.blocked, cells[flagged], cells[flagged + 1]).any())

    def pull(self, path_m: np.ndarray) -> np.ndarray:
        """A free path ``[T, 2]`` (metres) pulled tight: from each kept node on to the next
        while the straight segment stays free under the search's conservative walk, so a free
        path stays free. Deterministic; the first and last node are kept as they are."""
        if path_m.shape[0] <= 2:
            return path_m
        keep = self.search.pull(self.to_cell(path_m))
        return path_m[keep]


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


class MapCache:
    """Contexts by content digest (LRU), bounded by count and by bytes, with a weak identity
    index to skip re-hashing a map object seen before.

    The newest context always stays, even alone over the byte bound: the planner needs it.
    """

    def __init__(self, size: int, max_bytes: int) -> None:
        self._size = size
        self._max_bytes = max_bytes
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
            self._trim()
            return context

    def _trim(self) -> None:
        """Drop the least recently used contexts past the count or byte bound."""
        while len(self._by_digest) > 1 and (
                len(self._by_digest) > self._size
                or sum(c.nbytes for c in self._by_digest.values()) > self._max_bytes):
            self._by_digest.popitem(last=False)

    def clear(self) -> None:
        """Drop every context."""
        with self._lock:
            self._by_digest.clear()

    @property
    def nbytes(self) -> int:
        """Bytes held by the cached contexts (approximate)."""
        with self._lock:
            return sum(c.nbytes for c in self._by_digest.values())
