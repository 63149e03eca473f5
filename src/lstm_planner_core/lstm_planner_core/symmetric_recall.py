"""More proposals from one network: recall again under the square's symmetries until one is free.

The network is not equivariant: recalled on the map mirrored across a diagonal (start and goal
mirrored alike) and mirrored back, a query gives another path, and where the first one
collides, another one is often free. :func:`recall_until_free` recalls a batch, checks every
path with the caller's exact check, and recalls only the queries whose path collides again,
under the next symmetry of :data:`PROPOSAL_ORDER`, up to ``attempts`` recalls in all; each
query keeps its first free path (else its first path). Every path comes from the network;
the check only chooses among them (measured on 10 unseen paper-generator maps with
models/general: 80.0% free with one recall, 96.2% with any of 8). The evaluation uses
:func:`recall_until_free`; the planner runs the same loop (:func:`first_free`) with its own
check over its proposer's attempts (each one :func:`recall_under`).

Deterministic: the order is fixed and each recall is. The symmetries map the network grid onto
itself cell by cell (:mod:`lstm_planner_core.symmetry`), so a transformed path is exactly the
path on the transformed map, and the start and goal come back bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.recall import BatchRecallResult, MapContext, Recaller, RecallError
from lstm_planner_core.symmetry import SYMMETRY, SquareSymmetry

PROPOSAL_ORDER: tuple[SquareSymmetry, ...] = tuple(SYMMETRY[name] for name in (
    "identity", "mirror_y_neg_x", "flip_x", "flip_y", "rot90", "rot180", "rot270", "mirror_y_x"))
"""The symmetry of each attempt: the map as it is first, then the mirror that keeps the paper's
Cs and Cg in place, then the others (by models/general's single-recall success under each, best
first, on unseen maps)."""
MAX_ATTEMPTS = len(PROPOSAL_ORDER)

FreeCheck = Callable[[BatchRecallResult, np.ndarray], np.ndarray]
"""``is_free(paths, rows)``: bool ``[b]``, whether each of ``b`` recalled paths (network frame,
padded like :class:`BatchRecallResult`) is collision-free; ``rows`` int ``[b]`` are the
queries' indices in the caller's batch."""


class SymmetricContexts:
    """One map's recall contexts under each symmetry of :data:`PROPOSAL_ORDER`, made (CAE
    encoding included) on first use.

    Args:
        recaller: the recaller whose contexts these are.
        image: float32 ``[N, N]`` the map's network image.
        frame: the map's network frame (kept in the contexts).
        base: the context of the map as it is, if already made.
    """

    def __init__(self, recaller: Recaller, image: np.ndarray, frame: NetworkFrame | None = None,
                 base: MapContext | None = None) -> None:
        self._recaller = recaller
        self._image = np.asarray(image, dtype=np.float32)
        self._frame = frame
        self._contexts: dict[int, MapContext] = {} if base is None else {0: base}

    def get(self, attempt: int) -> MapContext:
        """The context of attempt ``attempt`` (0 = the map as it is)."""
        context = self._contexts.get(attempt)
        if context is None:
            image = PROPOSAL_ORDER[attempt].image(self._image)
            context = self._recaller.context(image=image, frame=self._frame)
            self._contexts[attempt] = context
        return context


@dataclass(frozen=True)
class AttemptedRecall:
    """The chosen path of each query.

    Attributes:
        paths: the chosen recalls, in the original network frame (padded, as recalled).
        attempt: int64 ``[B]`` the index in :data:`PROPOSAL_ORDER` of each chosen recall.
        free: bool ``[B]`` the check's verdict on each chosen path.
        recalls: int64 ``[B]`` recalls run per query (``attempt + 1``, or ``attempts`` where
            none was free).
    """

    paths: BatchRecallResult
    attempt: np.ndarray
    free: np.ndarray
    recalls: np.ndarray


def check_attempts(attempts: object) -> int:
    """``attempts`` as an int in ``1..MAX_ATTEMPTS``.

    Raises:
        ValueError: anything else.
    """
    if isinstance(attempts, bool) or not isinstance(attempts, (int, np.integer)) \
            or not 1 <= attempts <= MAX_ATTEMPTS:
        raise ValueError(f"attempts must be an integer in 1..{MAX_ATTEMPTS}, got {attempts!r}")
    return int(attempts)


def recall_under(recaller: Recaller, contexts: SymmetricContexts, starts: np.ndarray,
                 goals: np.ndarray, attempt: int) -> BatchRecallResult:
    """Recall ``[B, 2] -> [B, 2]`` (network frame) on the map under the symmetry of attempt
    ``attempt`` (:data:`PROPOSAL_ORDER`; 0 = as it is), the paths transformed back."""
    symmetry = PROPOSAL_ORDER[attempt]
    batch = recaller.recall_batch(symmetry.points(np.asarray(starts, dtype=np.float64)),
                                  symmetry.points(np.asarray(goals, dtype=np.float64)),
                                  contexts=contexts.get(attempt))
    if attempt == 0:
        return batch
    return BatchRecallResult(paths=symmetry.inverse().points(batch.paths), lengths=batch.lengths,
                             reached_goal=batch.reached_goal, steps=batch.steps)


def first_free(count: int, attempts: int,
               try_attempt: Callable[[int, np.ndarray], np.ndarray]) -> tuple[np.ndarray,
                                                                                np.ndarray]:
    """The attempt loop: attempt 0 for all ``count`` queries, then attempt ``k`` for the queries
    whose every earlier attempt collided, up to ``attempts`` in all.

    Args:
        try_attempt: ``try_attempt(k, rows)`` makes attempt ``k`` for queries ``rows`` (int
            ``[b]``) and returns bool ``[b]``: which came out free.

    Returns:
        int64 ``[count]`` each query's first free attempt (-1: none), and int64 ``[count]`` the
        attempts made per query.

    Raises:
        ValueError: attempts out of range.
    """
    attempts = check_attempts(attempts)
    chosen = np.full(count, -1, dtype=np.int64)
    made = np.zeros(count, dtype=np.int64)
    pending = np.arange(count)
    for k in range(attempts):
        if pending.size == 0:
            break
        free = np.asarray(try_attempt(k, pending), dtype=bool)
        made[pending] += 1
        chosen[pending[free]] = k
        pending = pending[~free]
    return chosen, made


def recall_until_free(recaller: Recaller, contexts: SymmetricContexts, starts: np.ndarray,
                      goals: np.ndarray, is_free: FreeCheck, attempts: int) -> AttemptedRecall:
    """Recall every query, then again under the next symmetry while its path collides.

    Args:
        recaller: the network.
        contexts: the map's contexts (:class:`SymmetricContexts`).
        starts, goals: float ``[B, 2]`` network-frame points.
        is_free: the exact check (:data:`FreeCheck`), called once per recall round on the
            paths of that round.
        attempts: recalls per query at most (``1..MAX_ATTEMPTS``; 1 = one plain recall).

    Raises:
        ValueError: attempts out of range.
    """
    s = np.asarray(starts, dtype=np.float64)
    g = np.asarray(goals, dtype=np.float64)
    if s.ndim != 2 or s.shape[1:] != (2,) or g.shape != s.shape:
        raise RecallError(f"starts and goals must both be [B, 2], got {s.shape} and {g.shape}")
    rounds: dict[int, tuple[np.ndarray, BatchRecallResult]] = {}

    def try_attempt(k: int, rows: np.ndarray) -> np.ndarray:
        batch = recall_under(recaller, contexts, s[rows], g[rows], k)
        rounds[k] = (rows, batch)
        return is_free(batch, rows)

    chosen, made = first_free(s.shape[0], attempts, try_attempt)
    first = rounds[0][1] if rounds else recaller.recall_batch(s, g, contexts=contexts.get(0))
    paths, lengths = first.paths.copy(), first.lengths.copy()
    reached, steps = first.reached_goal.copy(), first.steps.copy()
    for k, (rows, batch) in rounds.items():
        take = chosen[rows] == k
        if k == 0 or not take.any():
            continue
        dst = rows[take]
        paths[dst], lengths[dst] = batch.paths[take], batch.lengths[take]
        reached[dst], steps[dst] = batch.reached_goal[take], batch.steps[take]
    result = BatchRecallResult(paths=paths, lengths=lengths, reached_goal=reached, steps=steps)
    return AttemptedRecall(paths=result, attempt=np.maximum(chosen, 0), free=chosen >= 0,
                           recalls=made)


__all__ = ["PROPOSAL_ORDER", "MAX_ATTEMPTS", "FreeCheck", "SymmetricContexts", "AttemptedRecall",
           "check_attempts", "recall_under", "first_free", "recall_until_free"]
