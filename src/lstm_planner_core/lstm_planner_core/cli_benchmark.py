"""`lstm-planner benchmark`: the learned planner against OMPL planners on identical queries."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from lstm_planner_core.cli import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``benchmark`` sub-command."""
    parser = subparsers.add_parser(
        "benchmark", help="benchmark the learned planner against OMPL planners",
        description="Run the learned planner (network only, and with the guarantee), "
                    "RRT-Connect + shortcut, RRT + the paper's refinement and RRT* (fixed "
                    "time) on the same queries; write a Markdown table, a PNG, a JSON and an "
                    "OMPL benchmark log (for Planner Arena).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--model", type=Path, default=None, metavar="DIR",
                        help="model directory (default: the shipped model)")
    parser.add_argument("--maps", type=Path, nargs="+", metavar="MAP.yaml",
                        help="maps in map_server format (default: models/paper/maps/*.yaml "
                             "of the model's directory tree, else the shipped paper maps)")
    parser.add_argument("--max-maps", type=int, default=10, help="use at most this many maps")
    parser.add_argument("--queries", nargs="+", default=["50"], metavar="N|scenario|CSV",
                        help="N: sample N queries per map (the paper's protocol, against OMPL's "
                             "planners); 'scenario': each map's NAME.queries.csv beside it (as "
                             "`maps import` writes them); or one queries CSV per map. The "
                             "last two run the real-map benchmark: per map, valid share, length "
                             "against the optimum, latency and throughput against OMPL "
                             "RRT-Connect + shortcut and a C++ grid A* (pyastar2d)")
    parser.add_argument("--max-queries", type=int, default=200, metavar="N",
                        help="real-map benchmark: scenario queries per map at most")
    parser.add_argument("--ompl-queries", type=int, default=50, metavar="N",
                        help="real-map benchmark: how many of them OMPL also runs")
    parser.add_argument("--no-network-only", action="store_true",
                        help="real-map benchmark: skip the network-alone figures (one recall "
                             "and --attempts, guarantee off)")
    parser.add_argument("--pairs", choices=("paper", "anywhere", "cs_cg", "free"),
                        default="paper",
                        help="queries from the paper's start/goal regions, or anywhere free "
                             "(cs_cg and free: the former names of the two)")
    parser.add_argument("--repeats", type=int, default=20,
                        help="repeats of one query for the path-length spread")
    parser.add_argument("--rrt-star-time", type=float, default=0.05, metavar="S",
                        help="RRT*'s fixed wall time per query")
    parser.add_argument("--seed", type=int, default=0, help="seeds the queries and OMPL")
    parser.add_argument("--device", default="cpu", help="torch device for the CAE")
    from lstm_planner_core.cli_plan import add_attempts_argument, add_route_argument
    add_attempts_argument(parser)
    add_route_argument(parser)
    parser.add_argument("--out-dir", type=Path, default=Path("benchmark"), metavar="DIR",
                        help="where benchmark.md/.png/.json/.log go")
    parser.set_defaults(func=run)


def _default_maps() -> list[Path]:
    from lstm_planner_core.cli_plan import default_model_dir
    for root in (Path.cwd() / "models" / "paper" / "maps",
                 default_model_dir().parent / "paper" / "maps"):
        maps = sorted(root.glob("*.yaml"))
        if maps:
            return maps
    raise UserError("no maps given and no models/paper/maps/*.yaml found; use --maps")


def run(args: argparse.Namespace) -> int:
    """Run ``benchmark`` with parsed arguments; returns the exit code."""
    from lstm_planner_core.benchmark import (
        BenchmarkConfig,
        markdown_table,
        run_benchmark,
        save_png,
        write_json,
        write_ompl_log,
    )
    from lstm_planner_core.map_io import load_map

    if args.max_maps < 1:
        raise UserError("--max-maps must be >= 1")
    if len(args.queries) > 1 or not args.queries[0].isdigit():
        return _run_real_maps(args)
    try:
        config = BenchmarkConfig(queries_per_map=int(args.queries[0]), pairs=args.pairs,
                                 repeats=args.repeats, rrt_star_time_s=args.rrt_star_time,
                                 seed=args.seed)
    except ValueError as exc:
        raise UserError(str(exc)) from exc
    paths = (args.maps or _default_maps())[:args.max_maps]
    maps = [(p.stem, load_map(p)) for p in paths]
    model_dir, planner = _planner(args)
    report = run_benchmark(planner, maps, config, model=str(model_dir),
                           progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    try:
        args.out_dir.mkdir(parents=True, exist_ok=True)
        table = markdown_table(report)
        (args.out_dir / "benchmark.md").write_text(table, encoding="utf-8")
        save_png(report, args.out_dir / "benchmark.png")
        write_json(report, args.out_dir / "benchmark.json")
        write_ompl_log(report, args.out_dir / "benchmark.log")
    except OSError as exc:
        raise UserError(f"cannot write to {args.out_dir}: {exc.strerror or exc}") from exc
    print(table)
    print(f"wrote {args.out_dir}/benchmark.md, .png, .json, .log", file=sys.stderr)
    return 0


def _run_real_maps(args: argparse.Namespace) -> int:
    """The real-map benchmark (``--queries scenario`` or CSV files)."""
    from lstm_planner_core import benchmark_maps as bm
    from lstm_planner_core.map_io import load_map
    from lstm_planner_core.movingai import MovingAIError, queries_path, read_queries

    if not args.maps:
        raise UserError("the real-map benchmark needs --maps (e.g. from `lstm-planner maps "
                        "import`)")
    paths = args.maps[:args.max_maps]
    if args.queries == ["scenario"]:
        csvs = [queries_path(p) for p in paths]
    elif len(args.queries) == len(args.maps):
        csvs = [Path(q) for q in args.queries][:args.max_maps]
    else:
        raise UserError(f"--queries: give 'scenario' or one CSV per map ({len(args.maps)}), "
                        f"got {len(args.queries)}")
    try:
        config = bm.MapBenchmarkConfig(max_queries=args.max_queries,
                                       ompl_queries=args.ompl_queries,
                                       network_only=not args.no_network_only)
        maps = [(p.stem, load_map(p), read_queries(q)) for p, q in zip(paths, csvs)]
    except (ValueError, MovingAIError) as exc:
        raise UserError(str(exc)) from exc
    model_dir, planner = _planner(args)
    rows, drawn = bm.run(planner, maps, config,
                         progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    route = getattr(planner.proposer, "coarse_route", None)
    note = ("" if route is None else
            f"The network follows the map's coarse route: a Dijkstra from the goal on the "
            f"block graph ({route.block_cells} x {route.block_cells}-cell blocks' free "
            f"components; `--no-coarse-route`: the goal alone).")
    table = bm.markdown(rows, str(model_dir), config, note)
    try:
        args.out_dir.mkdir(parents=True, exist_ok=True)
        (args.out_dir / "benchmark_maps.md").write_text(table, encoding="utf-8")
        bm.save_png(maps, drawn, rows, args.out_dir / "benchmark_maps.png")
        bm.write_json(rows, args.out_dir / "benchmark_maps.json")
    except OSError as exc:
        raise UserError(f"cannot write to {args.out_dir}: {exc.strerror or exc}") from exc
    print(table)
    print(f"wrote {args.out_dir}/benchmark_maps.md, .png, .json", file=sys.stderr)
    return 0


def _planner(args: argparse.Namespace) -> tuple[Path, Any]:
    """The model directory and the planner the benchmark runs (the shipped model by default)."""
    from lstm_planner_core.cli_plan import default_model_dir
    from lstm_planner_core.planner import (
        LearnedPlanner,
        ModelLoadError,
        PlannerConfig,
        PlannerConfigError,
    )
    model_dir = args.model if args.model is not None else default_model_dir()
    try:
        return model_dir, LearnedPlanner.from_model_dir(model_dir, PlannerConfig(
            device=args.device, network_attempts=args.attempts,
            coarse_route=args.coarse_route))
    except (ModelLoadError, PlannerConfigError) as exc:
        raise UserError(str(exc)) from exc
