"""`lstm-planner dataset ...`: build a training dataset of expert paths, or summarise one."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lstm_planner_core.cli import UserError, user_input
from lstm_planner_core.cli_maps import _positive_int, read_map_dir


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text}")
    return value


def _cmd_build(args: argparse.Namespace) -> int:
    # Imported here so that `lstm-planner --help` does not load OMPL.
    from lstm_planner_core.dataset import DatasetConfig, build_dataset
    from lstm_planner_core.dataset_ray import BuildBackend
    from lstm_planner_core.expert import ExpertConfig, Teacher, default_clearance_m

    teacher = Teacher(args.teacher)
    clearance = default_clearance_m(teacher) if args.clearance is None else args.clearance
    if args.narrow_clearance and teacher != Teacher.SHORTEST_CLEARANCE:
        raise UserError("--narrow-clearance needs --teacher shortest_clearance")
    with user_input("bad build settings"):
        expert = ExpertConfig(teacher=teacher, time_limit_s=args.time_limit,
                              clearance_m=clearance, narrow_clearance=args.narrow_clearance)
        config = DatasetConfig(pairs_per_map=args.pairs, expert=expert,
                               pair_sampling=args.sampling, node_filter=args.filter,
                               resample_nodes=args.nodes, seed=args.seed, workers=args.workers)
    if args.address and args.backend != "ray":
        raise UserError("--address needs --backend ray")
    backend = BuildBackend(kind=args.backend, address=args.address or "")
    maps = read_map_dir(args.maps) if args.maps else None
    summary = build_dataset(args.out, config, num_random_maps=args.random or 0, maps=maps,
                            show_progress_bar=not args.no_progress, backend=backend)
    print(summary.message)
    if summary.cancelled:
        return 130
    return 0 if summary.ok else 1


def _cmd_info(args: argparse.Namespace) -> int:
    from lstm_planner_core.dataset import MANIFEST_NAME, DatasetError, manifest_hash

    path = Path(args.dataset) / MANIFEST_NAME
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        counts = manifest["counts"]
        print(f"dataset {args.dataset}: teacher {manifest['teacher']}, "
              f"{counts['maps_done']}/{manifest['maps_total']} maps, "
              f"{counts['paths_kept']} of {counts['paths_attempted']} paths kept "
              f"({100 * counts['kept_fraction']:.1f}%), "
              f"{'complete' if manifest['complete'] else 'INCOMPLETE'}, "
              f"manifest sha256 {manifest_hash(args.dataset)[:16]}")
    except (OSError, ValueError, KeyError, TypeError, DatasetError) as exc:
        raise DatasetError(f"cannot read dataset manifest {path}: {exc}") from exc
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``dataset build`` and ``dataset info`` to the top-level parser."""
    from lstm_planner_core.dataset import NODE_FILTERS, PAIR_SAMPLINGS
    teachers = ("rrt_paper", "rrt_connect", "rrt_star", "shortest_clearance")

    parser = subparsers.add_parser(
        "dataset", help="build a training dataset of expert paths",
        description="Plan many start/goal pairs per map with an expert planner (OMPL RRT "
                    "refined as in the paper, or another teacher), keep paths of one node "
                    "count, and store one shard per map with a manifest (docs/"
                    "DATASET_FORMAT.md).")
    sub = parser.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)
    build = sub.add_parser(
        "build", help="build (or resume) a dataset",
        description="Build a dataset into DIR. Runs in parallel over maps and shows a progress "
                    "bar. Interrupted (Ctrl-C or killed)? Run the same command again: finished "
                    "maps are kept and only the rest is built.",
        epilog="examples:\n"
               "  lstm-planner dataset build --out data/paper --maps models/paper/maps "
               "--pairs 3500\n"
               "  lstm-planner dataset build --out data/sc --random 20 --pairs 500 "
               "--teacher shortest_clearance --filter resample --nodes 32\n"
               "  lstm-planner dataset build --out data/big --random 5000 --pairs 3500 "
               "--backend ray --address HEAD:6379",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    build.add_argument("--out", required=True, metavar="DIR", help="dataset directory")
    source = build.add_mutually_exclusive_group(required=True)
    source.add_argument("--maps", metavar="DIR",
                        help="use the map YAML files of DIR (e.g. from `maps generate`)")
    source.add_argument("--random", type=_positive_int, metavar="N",
                        help="generate N random maps (seeds S .. S+N-1)")
    build.add_argument("--pairs", type=_positive_int, default=100, metavar="N",
                       help="start/goal pairs per map (the paper: 3500; default 100)")
    build.add_argument("--teacher", choices=teachers, default="rrt_paper",
                       help="expert planner: rrt_paper = RRT + pruning + shortcut + B-spline "
                            "(the paper); shortest_clearance = consistent shortest route "
                            "keeping a clearance margin; rrt_connect; rrt_star "
                            "(default rrt_paper)")
    build.add_argument("--sampling", choices=PAIR_SAMPLINGS, default="paper",
                       help="paper = start in Cs [-1,-0.5]x[0.5,1], goal in Cg "
                            "[0.5,1]x[-1,-0.5]; anywhere = any free points; mixed = half of each "
                            "map's pairs paper, half anywhere (default paper)")
    build.add_argument("--filter", choices=NODE_FILTERS, default="mode",
                       help="mode = keep paths with the most common node count (the paper); "
                            "resample = resample every path by arc length to --nodes nodes; "
                            "vertices = keep every expert vertex, add nodes on the longest "
                            "segments up to --nodes (default mode)")
    build.add_argument("--nodes", type=_positive_int, default=32, metavar="K",
                       help="node count of --filter resample and vertices (default 32)")
    build.add_argument("--seed", type=int, default=0, metavar="S",
                       help="seeds random maps and all sampling (default 0)")
    build.add_argument("--workers", type=_non_negative_int, default=0, metavar="W",
                       help="worker processes (default 0 = one per CPU core)")
    build.add_argument("--backend", choices=("local", "ray"), default="local",
                       help="local = a process pool on this machine; ray = one Ray task per "
                            "map, on a local Ray instance or the cluster of --address (the same "
                            "dataset, byte for byte; docs/SCALE_OUT.md) (default local)")
    build.add_argument("--address", metavar="ADDR",
                       help="with --backend ray: the Ray cluster to use (HOST:6379 of `ray "
                            "start --head`, ray://HOST:10001 or auto); default: start a local "
                            "Ray instance with --workers CPUs")
    build.add_argument("--clearance", type=float, default=None, metavar="M",
                       help="clearance margin from obstacles in metres (default 0.06 for "
                            "shortest_clearance, 0 for the RRT teachers)")
    build.add_argument("--narrow-clearance", action="store_true",
                       help="shortest_clearance: inside the margin (narrow passages, next to "
                            "starts and goals) keep the route a quarter cell off obstacles "
                            "instead of grazing their corners")
    build.add_argument("--time-limit", type=_positive_float, default=1.0, metavar="SEC",
                       help="wall-clock cap per query in seconds (default 1)")
    build.add_argument("--no-progress", action="store_true", help="no progress bar")
    build.set_defaults(func=_cmd_build)
    info = sub.add_parser("info", help="summarise a dataset's manifest")
    info.add_argument("dataset", metavar="DIR", help="dataset directory")
    info.set_defaults(func=_cmd_info)
