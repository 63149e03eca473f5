"""`lstm-planner plan`: plan one query or a CSV file of queries on a map_server map.

Output is JSON Lines, one object per query in input order::

    {"status": "SUCCESS" | an error name, "source": "direct" | "network" | "search" | null,
     "path": [[x, y], ...], "planning_time_s": t}

The exit code is 0 when every query was processed, whatever its status; bad arguments,
unreadable files, maps beyond ``--max-map-cells`` (or finer than 1 mm/cell) and files that are
not models of this project give one error line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from lstm_planner_core.cli import UserError, user_input

# The default model is chosen in one place (models.py); re-exported for cli_benchmark.
from lstm_planner_core.models import default_model_dir
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.planner_types import PlanResult
from lstm_planner_core.plotting import draw_occupancy, pyplot, save_figure

QUERY_COLUMNS = ("start_x", "start_y", "goal_x", "goal_y")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plan`` sub-command."""
    parser = subparsers.add_parser(
        "plan", help="plan paths on a map with a trained model (JSON Lines out)",
        description="Plan collision-free paths with the learned planner: the straight line "
                    "where it is free, the network where it pays (--network-mode), the exact "
                    "check on the full-resolution map, and the complete grid search for "
                    "everything else (unless --no-repair). Prints one JSON object per "
                    "query: status, source, path [[x, y], ...] (metres), planning_time_s.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--map", required=True, type=Path, metavar="MAP.yaml",
                        help="map in map_server format (YAML + PGM/PNG)")
    parser.add_argument("--start", nargs=2, type=float, metavar=("X", "Y"),
                        help="start in metres, map frame (with --goal)")
    parser.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"),
                        help="goal in metres, map frame (with --start)")
    parser.add_argument("--queries", type=Path, metavar="FILE.csv",
                        help="CSV with header start_x,start_y,goal_x,goal_y (metres); planned "
                             "as one batch (instead of --start/--goal)")
    parser.add_argument("--model", type=Path, default=None, metavar="DIR",
                        help="model directory (default: the shipped model its metrics.json "
                             "proves best: models/scale_free as shipped, else models/general, "
                             "else models/paper)")
    parser.add_argument("--no-repair", action="store_true",
                        help="network only: SUCCESS iff the network's path is collision-free, "
                             "the network's path is returned either way")
    parser.add_argument("--network-mode", choices=("auto", "always", "off"), default="auto",
                        help="when the network is asked before the search: auto = where a "
                             "probe of the map shows it near-optimal and cheaper")
    parser.add_argument("--robot-radius", type=float, default=0.0, metavar="M",
                        help="inflate obstacles by this radius (metres)")
    parser.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N, auto")
    add_map_limit_argument(parser)
    parser.add_argument("--threads", type=int, default=1,
                        help="CPU threads for the recall of a --queries batch (same paths)")
    add_attempts_argument(parser)
    add_route_argument(parser)
    parser.add_argument("--out", type=Path, metavar="FILE.jsonl",
                        help="write the JSON Lines here (default: stdout)")
    parser.add_argument("--png", type=Path, metavar="FILE.png",
                        help="also draw the map and the paths into this PNG")
    parser.set_defaults(func=run)


def add_map_limit_argument(parser: argparse.ArgumentParser) -> None:
    """``--max-map-cells``: maps with more cells are refused before their image is decoded."""
    from lstm_planner_core.map_limits import DEFAULT_MAX_MAP_CELLS
    parser.add_argument("--max-map-cells", type=int, default=DEFAULT_MAX_MAP_CELLS,
                        metavar="N",
                        help="refuse maps of more cells (width * height) than this, before "
                             "decoding their image; resolutions below 1 mm/cell are refused "
                             "too")


def map_limits_of(args: argparse.Namespace) -> Any:
    """The :class:`MapLimits` of ``--max-map-cells``."""
    from lstm_planner_core.map_limits import MapLimits
    with user_input("--max-map-cells"):
        return MapLimits(max_map_cells=args.max_map_cells)


def add_attempts_argument(parser: argparse.ArgumentParser) -> None:
    """``--attempts``: the planner's ``network_attempts`` (``plan`` and ``benchmark``)."""
    from lstm_planner_core.symmetric_recall import MAX_ATTEMPTS
    parser.add_argument("--attempts", type=int, default=MAX_ATTEMPTS, metavar="K",
                        help="network recalls per query at most before the search: while the "
                             "path collides, recall again on the mirrored / rotated map "
                             f"(1..{MAX_ATTEMPTS}; 1 = one recall)")


def add_route_argument(parser: argparse.ArgumentParser) -> None:
    """``--no-coarse-route``: the planner's ``coarse_route`` off (``plan``, ``benchmark``,
    ``evaluate families``)."""
    parser.add_argument("--no-coarse-route", dest="coarse_route", action="store_false",
                        help="the scale-free network steers for the goal alone instead of "
                             "following the map's coarse route (block graph)")


def run(args: argparse.Namespace) -> int:
    """Run ``plan`` with parsed arguments; returns the exit code."""
    from lstm_planner_core.map_io import load_map
    from lstm_planner_core.planner import (
        LearnedPlanner,
        ModelLoadError,
        PlannerConfig,
        PlannerConfigError,
    )

    starts, goals = _queries(args)
    occupancy = load_map(args.map, map_limits_of(args))
    try:
        config = PlannerConfig(blocking=BlockingConfig(robot_radius_m=args.robot_radius),
                               repair=not args.no_repair, device=args.device,
                               recall_threads=args.threads, network_attempts=args.attempts,
                               network_mode=args.network_mode,
                               coarse_route=args.coarse_route)
    except ValueError as exc:
        raise UserError(str(exc)) from exc
    model_dir = args.model if args.model is not None else default_model_dir()
    try:
        planner = LearnedPlanner.from_model_dir(model_dir, config)
    except (ModelLoadError, PlannerConfigError) as exc:
        raise UserError(str(exc)) from exc
    if starts.shape[0] == 1:
        results = [planner.plan(occupancy, starts[0], goals[0])]
    else:
        results = planner.plan_batch(occupancy, starts, goals)
    lines = [json.dumps(result_record(r)) for r in results]
    if args.out is not None:
        try:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
        except OSError as exc:
            raise UserError(f"cannot write {args.out}: {exc.strerror or exc}") from exc
    else:
        _write_lines(sys.stdout, lines)
    for i, result in enumerate(results):
        if not result.ok:
            print(f"query {i}: {result.status.name}: {result.message}", file=sys.stderr)
    if args.png is not None:
        save_plan_png(occupancy, config.blocking, starts, goals, results, args.png)
    return 0


def result_record(result: PlanResult) -> dict[str, Any]:
    """The JSON object of one result (non-finite coordinates become null)."""
    path = [[_finite_or_none(x), _finite_or_none(y)] for x, y in np.asarray(result.path_m)]
    return {"status": result.status.name,
            "source": result.source.value if result.source is not None else None,
            "path": path, "planning_time_s": float(result.planning_time_s)}


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _write_lines(stream: TextIO, lines: list[str]) -> None:
    for line in lines:
        stream.write(line + "\n")
    stream.flush()


def _queries(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals float64 ``[N, 2]`` from --start/--goal or --queries."""
    single = args.start is not None or args.goal is not None
    if single and args.queries is not None:
        raise UserError("give either --start X Y --goal X Y or --queries FILE.csv, not both")
    if single:
        if args.start is None or args.goal is None:
            raise UserError("--start and --goal go together")
        if not np.isfinite([*args.start, *args.goal]).all():
            raise UserError(f"--start and --goal must be finite numbers, got {args.start} and "
                            f"{args.goal}")
        return np.array([args.start], dtype=np.float64), np.array([args.goal], dtype=np.float64)
    if args.queries is None:
        raise UserError("give --start X Y --goal X Y or --queries FILE.csv")
    return read_queries(args.queries)


def read_queries(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a query CSV (header ``start_x,start_y,goal_x,goal_y``, metres).

    Raises:
        UserError: unreadable file, missing columns, a non-numeric value, or no rows.
    """
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            header = [h.strip() for h in (reader.fieldnames or [])]
            missing = [c for c in QUERY_COLUMNS if c not in header]
            if missing:
                raise UserError(f"{path}: the header must hold {','.join(QUERY_COLUMNS)}; "
                                f"missing {','.join(missing)}")
            rows = []
            for line_no, row in enumerate(reader, start=2):
                row = {(k or "").strip(): v for k, v in row.items()}
                try:
                    rows.append([float(row[c]) for c in QUERY_COLUMNS])
                except (TypeError, ValueError):
                    raise UserError(f"{path}:{line_no}: expected four numbers, got "
                                    f"{[row.get(c) for c in QUERY_COLUMNS]}") from None
    except OSError as exc:
        raise UserError(f"cannot read queries {path}: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, csv.Error) as exc:
        raise UserError(f"{path} is not a readable CSV file: {exc}") from exc
    if not rows:
        raise UserError(f"{path} holds no queries")
    table = np.asarray(rows, dtype=np.float64)
    return table[:, :2].copy(), table[:, 2:].copy()


def save_plan_png(occupancy: OccupancyMap, blocking: BlockingConfig, starts_m: np.ndarray,
                  goals_m: np.ndarray, results: list[PlanResult], path: Path) -> None:
    """Draw the map (blocked cells dark, unknown grey) with every query's path into a PNG."""
    plt = pyplot()
    x0, x1, y0, y1 = occupancy.extent_m
    width = 6.0 * min(2.0, max(0.5, (x1 - x0) / max(y1 - y0, 1e-9)))
    fig, ax = plt.subplots(figsize=(width, 6.0))
    draw_occupancy(ax, occupancy, occupancy.blocked(blocking))
    colours = {"network": "tab:blue", "search": "tab:orange", "direct": "tab:purple"}
    for start, goal, result in zip(starts_m, goals_m, results):
        if result.path_m.shape[0] >= 2:
            colour = colours.get(result.source.value, "tab:blue") if result.source else "red"
            style = "-" if result.ok else "--"
            ax.plot(result.path_m[:, 0], result.path_m[:, 1], style, color=colour, lw=1.5)
        ax.plot(*start, "o", color="tab:green", ms=5)
        ax.plot(*goal, "*", color="tab:red", ms=8)
    ok = sum(r.ok for r in results)
    ax.set_title(f"{ok}/{len(results)} planned (blue network, orange search, purple "
                 f"straight line, red dashed failed)", fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    try:
        save_figure(fig, path, dpi=120, bbox_inches="tight")
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror or exc}") from exc
