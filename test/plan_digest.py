"""A short digest of planner answers (statuses, sources and path bytes), for recorded-output
tests: the same answers give the same 16 hex digits, any changed bit another."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

import numpy as np

from lstm_planner_core.planner_types import PlanResult


def plan_digest(results: Iterable[PlanResult]) -> str:
    h = hashlib.sha256()
    for r in results:
        h.update(r.status.name.encode())
        h.update((r.source.value if r.source else "-").encode())
        h.update(np.ascontiguousarray(r.path_m, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]
