#!/usr/bin/env python3
"""Dataset throughput per teacher (refined paths/s per core) and 1 -> 2 worker scaling.

Runs the real builder (build_dataset: pair sampling, expert, refinement, filter, shard write)
on the paper maps of models/paper/maps and prints a table. Not a test; keep runs short on a
shared machine. Usage:

    scripts/with_env.sh python scripts/bench_dataset.py [--pairs 150] [--maps 4]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "lstm_planner_core"))

from lstm_planner_core.cli_maps import read_map_dir  # noqa: E402
from lstm_planner_core.dataset import DatasetConfig, build_dataset, load_dataset  # noqa: E402
from lstm_planner_core.expert import ExpertConfig, Teacher, default_clearance_m  # noqa: E402


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run(teacher: Teacher, maps: list, pairs: int, workers: int) -> dict:
    """One build in a temporary directory; rates of solved (refined) and kept paths."""
    expert = ExpertConfig(teacher=teacher, clearance_m=default_clearance_m(teacher))
    cfg = DatasetConfig(pairs_per_map=pairs, expert=expert, workers=workers, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        cpu0, t0 = _cpu_s(), time.perf_counter()
        summary = build_dataset(tmp, cfg, maps=maps, show_progress_bar=False)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - cpu0
        solved = sum(len(_counts(Path(tmp), i)) for i in range(len(maps)))
        load_dataset(tmp)
    return {"wall_s": wall, "cpu_s": cpu, "solved": solved, "attempted": summary.paths_attempted,
            "kept": summary.paths_kept}


def _counts(root: Path, index: int):
    import numpy as np
    with np.load(root / f"shard_{index:05d}.npz") as data:
        return data["node_counts"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=150, help="pairs per map (default 150)")
    parser.add_argument("--maps", type=int, default=4, help="paper maps used (default 4)")
    parser.add_argument("--star-pairs", type=int, default=20,
                        help="pairs per map for rrt_star, which is slow (default 20)")
    parser.add_argument("--scaling-pairs", type=int, default=500,
                        help="pairs per map of the 1 vs 2 worker rrt_paper runs (default 500)")
    parser.add_argument("--teachers", default=",".join(t.value for t in Teacher))
    args = parser.parse_args()
    maps = read_map_dir(ROOT / "models" / "paper" / "maps")[:args.maps]
    print(f"{len(maps)} paper maps; rates count refined (solved) paths; 'per core' = per CPU "
          "second (user+sys, workers included)")
    print(f"{'teacher':20s} {'workers':>7s} {'paths':>6s} {'wall s':>7s} {'paths/s':>8s} "
          f"{'paths/s/core':>12s} {'kept %':>7s}")
    rows = [(Teacher(t), 1, args.star_pairs if t == "rrt_star" else args.pairs)
            for t in args.teachers.split(",") if t]
    rows += [(Teacher.RRT_PAPER, w, args.scaling_pairs) for w in (1, 2)]
    base = None
    for index, (teacher, workers, pairs) in enumerate(rows):
        r = run(teacher, maps, pairs, workers)
        rate = r["solved"] / r["wall_s"]
        per_core = r["solved"] / r["cpu_s"]
        print(f"{teacher.value:20s} {workers:7d} {r['solved']:6d} {r['wall_s']:7.2f} "
              f"{rate:8.1f} {per_core:12.1f} {100 * r['kept'] / r['attempted']:7.1f}",
              flush=True)
        if index >= len(rows) - 2:  # the scaling pair
            if workers == 1:
                base = rate
            elif base:
                print(f"rrt_paper scaling 1 -> 2 workers: x{rate / base:.2f} wall-clock rate "
                      "(includes ~1 s of spawn start-up per worker)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
