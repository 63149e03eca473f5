"""`lstm-planner maps ...`: generate the paper's random maps, and draw sheets of maps.

Maps are written in the map_server format (``map_NN.yaml`` + ``map_NN.pgm``, loadable by Nav2
and RViz) with an obstacle sidecar ``map_NN.obstacles.json`` (the generator seed and the
rectangles that made the map), so that a map can be perturbed later (paper Fig. 8). Maps of a
generator with shapes made of several boxes (``--preset varied``) also store each box's shape
index (``"groups"``, sidecar format version 2), so that a shape moves as one when perturbed.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Sequence

from lstm_planner_core.cli import UserError, user_input
from lstm_planner_core.cli_map_families import add_family_options, generate_families
from lstm_planner_core.environments import (
    ENVIRONMENT_PRESETS,
    GOAL_REGION,
    START_REGION,
    Box,
    Environment,
    environment_preset,
    generate_environment,
)
from lstm_planner_core.map_io import load_map, save_map
from lstm_planner_core.occupancy_map import MapError, OccupancyMap
from lstm_planner_core.plotting import draw_occupancy, pyplot, save_figure

SIDECAR_SUFFIX = ".obstacles.json"
SIDECAR_VERSION = 1
SIDECAR_VERSION_GROUPS = 2
"""Sidecars with a ``groups`` list (boxes of multi-box shapes); plain ones stay version 1."""


def sidecar_path(yaml_path: str | os.PathLike) -> Path:
    """The obstacle sidecar next to a map YAML (``map_00.yaml`` -> ``map_00.obstacles.json``)."""
    path = Path(yaml_path)
    return path.with_name(path.stem + SIDECAR_SUFFIX)


def save_environment(env: Environment, yaml_path: str | os.PathLike) -> Path:
    """Write a generated environment: map_server YAML + PGM, and its obstacle sidecar."""
    path = save_map(env.occupancy, yaml_path)
    rows = ",\n  ".join(json.dumps([b.x_min, b.y_min, b.x_max, b.y_max]) for b in env.obstacles)
    version = SIDECAR_VERSION_GROUPS if env.groups else SIDECAR_VERSION
    groups = f',\n "groups": {json.dumps(list(env.groups))}' if env.groups else ""
    text = (f'{{"format_version": {version}, "seed": {int(env.seed)}, '
            f'"size_cells": {env.occupancy.width_cells},\n'
            f' "columns": ["x_min", "y_min", "x_max", "y_max"],\n'
            f' "obstacles_m": [\n  {rows}\n ]{groups}}}\n')
    sidecar = sidecar_path(path)
    tmp = sidecar.with_suffix(".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, sidecar)
    return path


def load_environment(yaml_path: str | os.PathLike) -> OccupancyMap | Environment:
    """Load a map; with an obstacle sidecar next to it, the :class:`Environment` it came from.

    Raises:
        MapError: the map or its sidecar cannot be read.
    """
    occupancy = load_map(yaml_path)
    sidecar = sidecar_path(yaml_path)
    if not sidecar.exists():
        return occupancy
    try:
        side = json.loads(sidecar.read_text(encoding="utf-8"))
        if side.get("format_version", SIDECAR_VERSION) not in (SIDECAR_VERSION,
                                                               SIDECAR_VERSION_GROUPS):
            raise ValueError(f"unknown format_version {side.get('format_version')!r}")
        boxes = tuple(Box(*(float(v) for v in row)) for row in side["obstacles_m"])
        seed = int(side.get("seed", -1))
        groups = tuple(int(g) for g in side.get("groups", ()))
        return Environment(occupancy, boxes, seed, groups)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise MapError(f"obstacle sidecar {sidecar} is unreadable: {exc}") from exc


def read_map_dir(directory: str | os.PathLike) -> list[OccupancyMap | Environment]:
    """Every ``*.yaml`` map of a directory, sorted by name (sidecars honoured).

    Raises:
        MapError: the directory is missing or holds no map YAML, or a map cannot be read.
    """
    root = Path(directory)
    if not root.is_dir():
        raise MapError(f"map directory {root} does not exist")
    files = sorted(p for p in root.glob("*.yaml") if p.is_file())
    if not files:
        raise MapError(f"no map YAML files (*.yaml) in {root}")
    return [load_environment(p) for p in files]


def draw_sheet(maps: Sequence[OccupancyMap | Environment], titles: Sequence[str],
               png_path: str | os.PathLike, show_regions: bool = True) -> Path:
    """Write a PNG sheet of maps (obstacles black, unknown grey, Cs/Cg outlined)."""
    from matplotlib.patches import Rectangle

    plt = pyplot()

    n = len(maps)
    cols = min(5, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.8 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, item, title in zip(axes.ravel(), maps, titles):
        occ = item.occupancy if isinstance(item, Environment) else item
        draw_occupancy(ax, occ)
        if show_regions:
            for region, colour in ((START_REGION, "tab:green"), (GOAL_REGION, "tab:red")):
                ax.add_patch(Rectangle((region.x_min, region.y_min),
                                       region.x_max - region.x_min,
                                       region.y_max - region.y_min,
                                       fill=False, edgecolor=colour, linewidth=1.2))
        ax.set_title(title, fontsize=9)
        ax.axis("on")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    return save_figure(fig, png_path)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {value}")
    return value


def _cmd_generate(args: argparse.Namespace) -> int:
    if args.family:
        return generate_families(args)
    if args.resolution is not None:
        raise UserError("--resolution applies to --family maps only")
    args.preset = args.preset or "paper"
    out = Path(args.out)
    with user_input("bad map settings"):
        config = environment_preset(args.preset, size_cells=args.size_cells)
    width = max(2, len(str(args.count - 1)))
    envs, titles = [], []
    for i in range(args.count):
        seed = args.seed + i
        try:
            env = generate_environment(seed, config)
        except RuntimeError as exc:  # no acceptable map for this seed
            raise UserError(str(exc)) from exc
        path = save_environment(env, out / f"map_{i:0{width}d}.yaml")
        envs.append(env)
        titles.append(f"{path.stem} (seed {seed}, {len(env.shape_parts())} obstacles)")
        if not args.quiet:
            print(f"wrote {path} (+ .pgm, {sidecar_path(path).name})")
    if args.quiet:
        print(f"wrote {args.count} maps ({args.preset} generator) into {out}")
    if args.png:
        print(f"wrote {draw_sheet(envs, titles, args.png)}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    maps, titles = [], []
    for name in args.maps:
        path = Path(name)
        items = read_map_dir(path) if path.is_dir() else [load_environment(path)]
        names = (sorted(p.stem for p in path.glob("*.yaml")) if path.is_dir() else [path.stem])
        maps.extend(items)
        titles.extend(names)
    print(f"wrote {draw_sheet(maps, titles, args.png, show_regions=not args.no_regions)}")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from lstm_planner_core.map_io import save_map
    from lstm_planner_core.movingai import queries_path, read_map, read_scenario, write_queries
    if not (args.resolution > 0.0 and args.resolution < float("inf")):
        raise UserError(f"--resolution must be finite and > 0, got {args.resolution}")
    out = Path(args.out)
    for name in args.maps:
        path = Path(name)
        occ = read_map(path, resolution_m=args.resolution)
        yaml_path = save_map(occ, out / f"{path.stem}.yaml")
        line = f"wrote {yaml_path} ({occ.width_cells}x{occ.height_cells} cells)"
        scen = sorted(path.parent.glob(f"{path.stem}*.scen")) if args.scen else []
        if scen:
            queries = read_scenario(scen[0], occ)
            csv_path = write_queries(queries, queries_path(yaml_path))
            line += f" and {csv_path} ({len(queries)} queries from {scen[0].name})"
        print(line)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``maps generate``, ``maps show`` and ``maps import`` to the top-level parser."""
    parser = subparsers.add_parser(
        "maps", help="generate random maps of the paper, draw map sheets",
        description="Random 2-D environments as in the paper: [-1, 1]^2 m as 100x100 cells "
                    "with rectangular obstacles kept out of the start region Cs and goal "
                    "region Cg. Written as map_server YAML + PGM (open them in RViz or Nav2) "
                    "plus an obstacle sidecar JSON.")
    sub = parser.add_subparsers(dest="maps_command", metavar="ACTION", required=True)
    gen = sub.add_parser(
        "generate", help="write N seeded random maps",
        description="Write map_00.yaml ... (seeds S, S+1, ...) into DIR; the same seed always "
                    "gives the same map.",
        epilog="example: lstm-planner maps generate --out maps/ --count 10 --seed 0 "
               "--png maps/maps_sheet.png")
    gen.add_argument("--out", required=True, metavar="DIR", help="output directory")
    gen.add_argument("--count", type=_positive_int, default=10, metavar="N",
                     help="number of maps (default 10)")
    gen.add_argument("--seed", type=int, default=0, metavar="S",
                     help="seed of the first map; map i uses S + i (default 0)")
    gen.add_argument("--size-cells", type=_positive_int, default=100, metavar="CELLS",
                     help="cells per side over [-1, 1] m (default 100: 0.02 m cells)")
    gen.add_argument("--preset", choices=sorted(ENVIRONMENT_PRESETS), default=None,
                     help="generator: paper = 4-8 rectangles (Fig. 4); varied = 3-12 "
                          "rectangles, L/T shapes, rotated bars and discs (default paper)")
    add_family_options(gen)
    gen.add_argument("--png", metavar="FILE", help="also draw all maps on one PNG sheet")
    gen.add_argument("--quiet", action="store_true", help="one summary line, not one per map")
    gen.set_defaults(func=_cmd_generate)
    show = sub.add_parser("show", help="draw maps (YAML files or directories) on a PNG sheet",
                          epilog="example: lstm-planner maps show maps/ --png sheet.png")
    show.add_argument("maps", nargs="+", metavar="MAP", help="map YAML files or directories")
    show.add_argument("--png", required=True, metavar="FILE", help="the PNG to write")
    show.add_argument("--no-regions", action="store_true",
                      help="do not outline the start and goal regions")
    show.set_defaults(func=_cmd_show)
    imp = sub.add_parser(
        "import", help="MovingAI .map (+ .scen) files to map_server YAML + queries CSV",
        description="Convert MovingAI grid maps to map_server YAML + PGM (row 0 of the .map is "
                    "the image's top row, origin (0, 0)), and each map's scenario file "
                    "(NAME*.scen beside it) to NAME.queries.csv (start_x, start_y, goal_x, "
                    "goal_y, optimal_m: the cells' centres and the optimal length, metres).",
        epilog="example: lstm-planner maps import ../shared/benchmarks/movingai/*.map "
               "--out data/movingai")
    imp.add_argument("maps", nargs="+", metavar="FILE.map", help="MovingAI map files")
    imp.add_argument("--out", required=True, metavar="DIR", help="output directory")
    imp.add_argument("--resolution", type=float, default=0.05, metavar="M",
                     help="metres per cell (default 0.05)")
    imp.add_argument("--no-scen", dest="scen", action="store_false",
                     help="do not convert the scenario files")
    imp.set_defaults(func=_cmd_import)
