"""Polyline helpers shared by the planner, its network policy, the benchmarks and evaluations."""

from __future__ import annotations

import numpy as np


def length_m(path_m: np.ndarray) -> float:
    """Length (metres) of a polyline ``[T, 2]`` (world metres); 0 for fewer than two points."""
    return float(np.linalg.norm(np.diff(path_m, axis=0), axis=1).sum())
