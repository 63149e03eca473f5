#!/usr/bin/env python3
"""Time the map-family generators on large maps and check their connectivity.

Prints, per family, the median and worst wall time of ``generate`` over a few seeds at one size
and resolution, next to the floor every family pays (labelling the free region of a map of
that size once), and the free share and region count of the maps made.

    scripts/with_env.sh python scripts/bench_map_families.py --size-cells 2000 --seeds 3
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import ndimage

from lstm_planner_core.map_families import family_names, generate
from lstm_planner_core.map_family_tools import FOUR_CONNECTED


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size-cells", type=int, default=2000)
    parser.add_argument("--resolution", type=float, default=0.05)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--families", nargs="*", default=list(family_names()))
    args = parser.parse_args()
    size = args.size_cells
    rng = np.random.default_rng(0)
    free = rng.random((size, size)) < 0.6
    t0 = time.perf_counter()
    ndimage.label(free, structure=FOUR_CONNECTED)
    floor_ms = (time.perf_counter() - t0) * 1e3
    print(f"{size}x{size} cells at {args.resolution} m, {args.seeds} seeds; floor (one 4-conn "
          f"label of the map): {floor_ms:.0f} ms")
    print(f"{'family':<10} {'median ms':>10} {'max ms':>8} {'free':>6} {'unknown':>8} "
          f"{'regions':>8}")
    for family in args.families:
        times, free_share, unknown_share, regions = [], [], [], []
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            occupancy = generate(family, seed, size, args.resolution)
            times.append((time.perf_counter() - t0) * 1e3)
            grid = occupancy.grid
            free_share.append(np.mean(grid == 0))
            unknown_share.append(np.mean(grid == -1))
            regions.append(ndimage.label(grid == 0, structure=FOUR_CONNECTED)[1])
        print(f"{family:<10} {np.median(times):>10.0f} {max(times):>8.0f} "
              f"{np.mean(free_share):>6.2f} {np.mean(unknown_share):>8.2f} {max(regions):>8d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
