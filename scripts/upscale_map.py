#!/usr/bin/env python3
"""Make a larger copy of a benchmark map: every cell split into F x F cells of 1/F the edge, so
the world (and its scenario queries, in metres) stays the same and the grid holds F^2 times the
cells. It gives maps of millions of cells from the MovingAI ones for the large-map speed check.

Usage: scripts/with_env.sh python scripts/upscale_map.py data/movingai/brc202d.yaml 2 OUT_DIR
(writes OUT_DIR/brc202d_x2.yaml, its image and, when the map has one, its queries CSV).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from lstm_planner_core.map_io import load_map, save_map
from lstm_planner_core.map_limits import MapLimits
from lstm_planner_core.movingai import queries_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("map", type=Path, help="map_server YAML")
    parser.add_argument("factor", type=int, help="cells per side each cell becomes (>= 2)")
    parser.add_argument("out_dir", type=Path)
    args = parser.parse_args(argv)
    if args.factor < 2:
        print("factor must be >= 2", file=sys.stderr)
        return 2
    occupancy = load_map(args.map, MapLimits(max_map_cells=1 << 30))
    f = args.factor
    grid = np.repeat(np.repeat(occupancy.grid, f, axis=0), f, axis=1)
    big = replace(occupancy, grid=grid, resolution_m=occupancy.resolution_m / f)
    name = f"{args.map.stem}_x{f}"
    out = save_map(big, args.out_dir / f"{name}.yaml")
    queries = queries_path(args.map)
    if queries.is_file():
        shutil.copyfile(queries, queries_path(out))
    print(f"{out}: {grid.shape[1]} x {grid.shape[0]} cells at {big.resolution_m} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
