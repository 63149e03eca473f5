#!/usr/bin/env python3
"""Consistency of each teacher: do near-identical queries get the same route?

On the paper maps (models/paper/maps), for Q random Cs -> Cg queries per map, the query is
planned and (a) a twin query whose start and goal are each moved by up to +-NUDGE m, and (b)
its nearest-neighbour query among the Q (in the 4-D start/goal space). Both paths are resampled
by arc length to 32 nodes and compared: mean node distance (m), and the share of pairs whose
mean node distance exceeds 0.1 m (a different route: round an obstacle the other way).
Prints a table; not a test. Usage:

    scripts/with_env.sh python scripts/teacher_consistency.py [--queries 40] [--maps 10]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "lstm_planner_core"))

from lstm_planner_core.cli_maps import read_map_dir  # noqa: E402
from lstm_planner_core.dataset import resample_path  # noqa: E402
from lstm_planner_core.expert import ExpertConfig, ExpertPlanner, Teacher, default_clearance_m  # noqa: E402
from lstm_planner_core.queries import QueryRegion, sample_queries  # noqa: E402

NODES = 32
ROUTE_CHANGE_M = 0.1


def node_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean distance (m) between corresponding nodes after resampling both to NODES."""
    return float(np.linalg.norm(resample_path(a, NODES) - resample_path(b, NODES),
                                axis=1).mean())


def measure(teacher: Teacher, maps: list, queries: int, nudge_m: float) -> dict:
    config = ExpertConfig(teacher=teacher, clearance_m=default_clearance_m(teacher),
                          rrt_star_iterations=1500)
    twin, nearest, nn_gap = [], [], []
    t0 = time.perf_counter()
    for m, env in enumerate(maps):
        occ = env.occupancy if hasattr(env, "occupancy") else env
        planner = ExpertPlanner(occ, config=config)
        rng = np.random.default_rng(1000 + m)
        starts, goals = sample_queries(occ, occ.blocked(), queries, QueryRegion.PAPER, rng)
        shifted_s = starts + rng.uniform(-nudge_m, nudge_m, starts.shape)
        shifted_g = goals + rng.uniform(-nudge_m, nudge_m, goals.shape)
        paths = [planner.plan(s, g, seed=1 + k).path_m for k, (s, g) in
                 enumerate(zip(starts, goals))]
        twins = [planner.plan(s, g, seed=100_000 + k).path_m for k, (s, g) in
                 enumerate(zip(shifted_s, shifted_g))]
        twin += [node_distance(p, q) for p, q in zip(paths, twins) if len(p) and len(q)]
        key = np.concatenate([starts, goals], axis=1)
        dist = np.linalg.norm(key[:, None] - key[None], axis=2)
        np.fill_diagonal(dist, np.inf)
        for k, j in enumerate(np.argmin(dist, axis=1)):
            if len(paths[k]) and len(paths[j]):
                nearest.append(node_distance(paths[k], paths[j]))
                nn_gap.append(dist[k, j])
    twin_a, near_a = np.array(twin), np.array(nearest)
    return {"twin_mean": twin_a.mean(), "twin_flip": (twin_a > ROUTE_CHANGE_M).mean(),
            "nn_mean": near_a.mean(), "nn_flip": (near_a > ROUTE_CHANGE_M).mean(),
            "nn_gap": float(np.mean(nn_gap)), "s": time.perf_counter() - t0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=40, help="queries per map (default 40)")
    parser.add_argument("--maps", type=int, default=10, help="paper maps used (default 10)")
    parser.add_argument("--nudge", type=float, default=0.02,
                        help="twin queries move start and goal by up to +-this (m; default "
                             "0.02 = one cell)")
    parser.add_argument("--teachers", default=",".join(t.value for t in Teacher))
    args = parser.parse_args()
    maps = read_map_dir(ROOT / "models" / "paper" / "maps")[:args.maps]
    print(f"{len(maps)} paper maps x {args.queries} queries; paths resampled to {NODES} nodes; "
          f"'flip' = share of pairs with mean node distance > {ROUTE_CHANGE_M} m")
    print(f"{'teacher':20s} {'twin mean m':>11s} {'twin flip':>9s} {'NN mean m':>9s} "
          f"{'NN flip':>7s} {'NN query gap m':>14s} {'time s':>7s}")
    for name in args.teachers.split(","):
        r = measure(Teacher(name), maps, args.queries, args.nudge)
        print(f"{name:20s} {r['twin_mean']:11.3f} {r['twin_flip']:9.2f} {r['nn_mean']:9.3f} "
              f"{r['nn_flip']:7.2f} {r['nn_gap']:14.3f} {r['s']:7.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
