"""`lstm-planner maps generate --family NAME`: seeded maps of the procedural map families.

Maps are written in the map_server format (``<family>_NN.yaml`` + ``.pgm``) with a provenance
sidecar ``<family>_NN.family.json`` (family, seed, size, resolution and the generator config),
so that any map can be drawn again with :func:`map_families.generate`. ``--family all`` writes
``--count`` maps of every family, and ``--png`` draws them on one sheet, a row per family (at
most :data:`SHEET_MAPS_PER_FAMILY` maps each).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Sequence

from lstm_planner_core.cli import UserError
from lstm_planner_core.map_families import (
    config_summary,
    default_config,
    describe_family,
    family_names,
    generate,
)
from lstm_planner_core.map_io import save_map
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.plotting import draw_occupancy, pyplot, save_figure

FAMILY_SIDECAR_SUFFIX = ".family.json"
ALL_FAMILIES = "all"
DEFAULT_RESOLUTION_M = 0.05
SHEET_MAPS_PER_FAMILY = 8
"""The sheet shows at most this many maps of each family (the first ones)."""


def add_family_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--family`` and ``--resolution`` to the ``maps generate`` parser."""
    names = ", ".join(f"{n} ({describe_family(n)})" for n in family_names())
    parser.add_argument("--family", choices=(*family_names(), ALL_FAMILIES), metavar="NAME",
                        help=f"draw maps of a procedural family instead of the paper's "
                             f"generator (--preset): {names}; or 'all' (every family). "
                             f"--size-cells is then the map's side in cells (32-4096)")
    parser.add_argument("--resolution", type=float, metavar="M",
                        help=f"metres per cell of --family maps (default "
                             f"{DEFAULT_RESOLUTION_M}; the families are tuned for 0.02-0.1)")


def generate_families(args: argparse.Namespace) -> int:
    """Write the maps of ``args.family`` (one family or all) and optionally a PNG sheet."""
    if getattr(args, "preset", None) is not None:
        raise UserError("--preset and --family exclude each other (--preset is the paper's "
                         "generator)")
    resolution = DEFAULT_RESOLUTION_M if args.resolution is None else float(args.resolution)
    families = family_names() if args.family == ALL_FAMILIES else (args.family,)
    out = Path(args.out)
    width = max(2, len(str(args.count - 1)))
    rows: list[list[OccupancyMap]] = []
    titles: list[list[str]] = []
    for family in families:
        rows.append([])
        titles.append([])
        for i in range(args.count):
            seed = args.seed + i
            occupancy = generate(family, seed, args.size_cells, resolution)
            path = save_map(occupancy, out / f"{family}_{i:0{width}d}.yaml")
            _write_sidecar(path, family, seed, args.size_cells, resolution)
            if i < SHEET_MAPS_PER_FAMILY:
                rows[-1].append(occupancy)
                titles[-1].append(f"{family}, seed {seed}")
            if not args.quiet:
                print(f"wrote {path} (+ .pgm, {path.stem}{FAMILY_SIDECAR_SUFFIX})")
    if args.quiet:
        print(f"wrote {args.count * len(families)} maps ({', '.join(families)}) into {out}")
    if args.png:
        shown = "" if args.count <= SHEET_MAPS_PER_FAMILY else (
            f" (the first {SHEET_MAPS_PER_FAMILY} maps of each family)")
        print(f"wrote {draw_family_sheet(rows, titles, args.png)}{shown}")
    return 0


def family_sidecar_path(yaml_path: str | os.PathLike) -> Path:
    """The provenance sidecar next to a map YAML (``rooms_00.yaml`` -> ``.family.json``)."""
    path = Path(yaml_path)
    return path.with_name(path.stem + FAMILY_SIDECAR_SUFFIX)


def _write_sidecar(yaml_path: Path, family: str, seed: int, size_cells: int,
                   resolution_m: float) -> Path:
    record = {"format_version": 1, "family": family, "seed": int(seed),
              "size_cells": int(size_cells), "resolution_m": resolution_m,
              "config": config_summary(default_config(family))}
    sidecar = family_sidecar_path(yaml_path)
    tmp = sidecar.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, sidecar)
    return sidecar


def draw_family_sheet(rows: Sequence[Sequence[OccupancyMap]],
                      titles: Sequence[Sequence[str]], png_path: str | os.PathLike) -> Path:
    """A PNG sheet with one row of maps per family (free white, unknown grey, occupied black)."""
    plt = pyplot()
    n_rows = len(rows)
    n_cols = max(len(r) for r in rows)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(2.4 * n_cols, 2.5 * n_rows),
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for r, (maps, names) in enumerate(zip(rows, titles)):
        for c, (occupancy, title) in enumerate(zip(maps, names)):
            ax = axes[r, c]
            draw_occupancy(ax, occupancy)
            ax.set_title(f"{title}\n{occupancy.width_cells} cells, "
                         f"{occupancy.resolution_m:g} m", fontsize=8)
            ax.axis("on")
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    return save_figure(fig, png_path)
