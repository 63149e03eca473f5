"""`lstm-planner evaluate ...`: the paper's evaluations of a trained model (network only).

    table3   success rate per trained map over N random Cs -> Cg pairs (default 10,000):
             table on stdout, table3.csv, table3_examples.png (like Fig. 6)
    perturb  Fig. 8: map K's obstacles moved by up to +-d, collision rate vs d
             (perturb.csv, perturb.png)
    unseen   Fig. 7: Table 3's protocol on new random maps (unseen.csv, unseen_examples.png);
             --preset varied for the varied generator, --sampling anywhere for free start and
             goal anywhere (unseen_anywhere.csv ...); per-map minimum, median and mean
    lengths  recalled path length vs the expert's and vs the shortest path (printed)
    latency  single-query and batched recall time (printed)
    families the planner's network alone on unseen maps of every map family, at their own
             size and resolution: per map and per family (min / median / mean), one recall
             and the planner's attempts, length over the complete search's path
             (families.md)

Every protocol writes into --out (default: runs/eval/<protocol>/) and says so when done: the
files named above and summary.json, which holds each protocol's figures under its name (run
several protocols with one --out to collect them in one file).

Recall stops at the first node within the goal threshold; that node is replaced by the goal
(as the planner does: kept, it can lie just past the goal, and the path ends with a step
back), or kept with --keep-final-node.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from lstm_planner_core.cli import UserError, user_input

DEFAULT_SHIFTS = (0.01, 0.02, 0.05, 0.08, 0.1, 0.12, 0.15, 0.2)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``evaluate`` sub-command and its protocols."""
    parser = subparsers.add_parser("evaluate", help="the paper's evaluations (Table 3, Fig. 8, "
                                   "unseen maps, lengths, latency)", description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="protocol", metavar="PROTOCOL")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)

    def common(p: argparse.ArgumentParser, data: bool = True) -> None:
        p.add_argument("--model", required=True, type=Path, metavar="DIR|CKPT",
                       help="model directory (model.pt) or LSTM checkpoint")
        if data:
            p.add_argument("--data", required=True, type=Path, metavar="DIR",
                           help="the dataset the model was trained on (its maps)")
        p.add_argument("--out", type=Path, metavar="DIR",
                       help="write CSV/PNG/summary.json here (default: runs/eval/<protocol>/)")
        p.add_argument("--seed", type=int, default=0, help="seeds the random queries")
        p.add_argument("--goal-threshold", type=float, help="recall stop distance "
                       "(network units; default: the model's training setting)")
        p.add_argument("--max-steps", type=int, help="recall step limit (default: model's)")
        p.add_argument("--keep-final-node", action="store_true",
                       help="keep the recalled node that came within the goal threshold before "
                            "joining the goal (default: it is replaced by the goal, as the "
                            "planner does; kept, it can lie past the goal)")
        p.add_argument("--threads", type=int, default=1,
                       help="threads of batched recall (the paths do not depend on it); the "
                            "CAE (torch, once per map) runs on one thread either way")

    def attempts(p: argparse.ArgumentParser) -> None:
        p.add_argument("--attempts", type=int, default=1, metavar="K",
                       help="recalls per query at most: a query whose path collides is "
                            "recalled again under the next symmetry of the square (mirrored / "
                            "rotated map, start and goal), up to K = 8 in all; 1 = the paper's "
                            "single recall")

    t3 = sub.add_parser("table3", help="success rate per trained map (Table 3)",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    common(t3, data=False)
    t3_maps = t3.add_mutually_exclusive_group(required=True)
    t3_maps.add_argument("--data", type=Path, metavar="DIR",
                         help="the dataset the model was trained on (its maps)")
    t3_maps.add_argument("--maps", type=Path, metavar="DIR",
                         help="or a directory of map YAML files (e.g. models/paper/maps)")
    t3.add_argument("--pairs", type=int, default=10_000, help="queries per map")
    t3.add_argument("--examples", type=int, default=8, help="paths drawn per map in the PNG")
    attempts(t3)
    t3.set_defaults(func=run_table3)

    pe = sub.add_parser("perturb", help="collision rate vs obstacle shift on one map (Fig. 8)",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    common(pe)
    pe.add_argument("--map-index", type=int, default=0, help="0-based map (map 1 = 0)")
    pe.add_argument("--shifts", default=",".join(str(d) for d in DEFAULT_SHIFTS),
                    help="comma-separated largest shifts d (metres)")
    pe.add_argument("--maps-per-shift", type=int, default=20, help="perturbed maps per d")
    pe.add_argument("--pairs", type=int, default=500, help="queries per perturbed map")
    attempts(pe)
    pe.set_defaults(func=run_perturb)

    un = sub.add_parser("unseen", help="Table 3's protocol on new random maps (Fig. 7)",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    common(un, data=False)
    un.add_argument("--maps", type=int, default=20, help="new random maps")
    un.add_argument("--pairs", type=int, default=1000, help="queries per map")
    un.add_argument("--preset", default="paper", help="map generator: paper or varied")
    un.add_argument("--sampling", choices=("paper", "anywhere"), default="paper",
                    help="paper = start in Cs, goal in Cg; anywhere = free points anywhere")
    un.add_argument("--min-distance", type=float, default=0.2, metavar="M",
                    help="anywhere: least start-goal distance (metres)")
    un.add_argument("--examples", type=int, default=8, help="paths drawn per map in the PNG")
    attempts(un)
    un.set_defaults(func=run_unseen)

    le = sub.add_parser("lengths", help="path length vs the expert and the shortest path",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    common(le)
    le.add_argument("--queries", type=int, default=200, help="dataset queries per map")
    le.add_argument("--shortest", type=int, default=50,
                    help="of those, how many per map get a shortest path (0 = skip)")
    le.set_defaults(func=run_lengths)

    la = sub.add_parser("latency", help="single-query and batched recall latency",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    common(la)
    la.add_argument("--map-index", type=int, default=0, help="0-based map")
    la.add_argument("--queries", type=int, default=300, help="single queries timed")
    la.add_argument("--batch", type=int, default=1000, help="batch size timed")
    la.set_defaults(func=run_latency)


    fa = sub.add_parser("families", help="the network alone on unseen map-family maps",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    fa.add_argument("--model", required=True, type=Path, metavar="DIR",
                    help="model directory (model.pt)")
    fa.add_argument("--out", type=Path, metavar="DIR",
                    help="write families.md and summary.json here (default: "
                         "runs/eval/families/)")
    fa.add_argument("--families", default="all",
                    help="comma-separated family names, or all")
    fa.add_argument("--maps-per-family", type=int, default=3, help="unseen maps per family")
    fa.add_argument("--size-cells", type=int, default=256, help="map edge (cells)")
    fa.add_argument("--resolution", type=float, default=0.05, help="cell edge (metres)")
    fa.add_argument("--pairs", type=int, default=100, help="queries per map")
    fa.add_argument("--map-seed", type=int, default=None,
                    help="first map seed (default: the evaluation's, above every training "
                         "seed)")
    fa.add_argument("--seed", type=int, default=0, help="seeds the queries")
    fa.add_argument("--min-distance", type=float, default=1.0, metavar="M",
                    help="least start-goal distance (metres)")
    fa.add_argument("--attempts", default="1,8", metavar="K[,K]",
                    help="recall attempt counts evaluated (each 1..8)")
    from lstm_planner_core.cli_plan import add_route_argument
    add_route_argument(fa)
    fa.set_defaults(func=run_families)


def _setup(args: argparse.Namespace) -> tuple[Any, list[Any]]:
    """The recaller and (when --data is given) the dataset's maps."""
    import torch

    from lstm_planner_core.checkpoint import load_model
    from lstm_planner_core.recall import Recaller, model_recall_config
    from lstm_planner_core.symmetric_recall import check_attempts
    if args.threads < 1:
        raise UserError("--threads must be >= 1")
    try:
        check_attempts(getattr(args, "attempts", 1))
    except ValueError as exc:
        raise UserError(f"--{exc}") from exc
    # One torch thread whatever --threads: torch's idle OpenMP workers spin on the cores the
    # recall threads need (measured: 2 torch threads made 2 recall threads no faster than 1).
    torch.set_num_threads(1)
    model = load_model(args.model)
    with user_input("bad recall option"):
        config = model_recall_config(model, goal_threshold=args.goal_threshold,
                                     max_steps=args.max_steps,
                                     keep_final_node=bool(args.keep_final_node),
                                     threads=args.threads)
    samples: list[Any] = []
    if getattr(args, "data", None) is not None:
        from lstm_planner_core.dataset import load_dataset
        samples = load_dataset(args.data)
        if not samples:
            raise UserError(f"dataset {args.data} has no maps")
    return Recaller(model, config), samples


def _out(args: argparse.Namespace, name: str) -> Path:
    out = args.out if args.out is not None else Path("runs") / "eval" / name
    out.mkdir(parents=True, exist_ok=True)
    return out


def _summary(out: Path, name: str, payload: dict[str, Any]) -> None:
    path = out / "summary.json"
    data = json.loads(path.read_text()) if path.is_file() else {}
    data[name] = payload
    path.write_text(json.dumps(data, indent=2, default=float) + "\n", encoding="utf-8")


def _report_runs(args: argparse.Namespace, name: str, runs: list[Any],
                 maps: list[Any], extra: dict[str, Any] | None = None) -> int:
    from lstm_planner_core.evaluate import (
        format_table,
        plot_examples,
        success_summary,
        write_rows_csv,
    )
    out = _out(args, name)
    rows = [r.evaluation for r in runs]
    print(format_table(rows))
    write_rows_csv(rows, out / f"{name}.csv")
    plot_examples(runs, maps, out / f"{name}_examples.png", examples=args.examples)
    spread = success_summary(rows)
    _summary(out, name, {"model": str(args.model), "pairs": args.pairs, "seed": args.seed,
                         "attempts": args.attempts, **(extra or {}), **asdict(spread),
                         "worst_success_rate": spread.min_success_rate,
                         "maps": [asdict(r) for r in rows]})
    print(f"wrote {out / f'{name}.csv'}, {out / f'{name}_examples.png'}, "
          f"{out / 'summary.json'}")
    return 0


def run_table3(args: argparse.Namespace) -> int:
    """Table 3 on the dataset's maps."""
    from lstm_planner_core.cli_maps import read_map_dir
    from lstm_planner_core.environments import Environment
    from lstm_planner_core.evaluate import table3
    recaller, samples = _setup(args)
    if args.maps is not None:
        items = read_map_dir(args.maps)
        maps = [m.occupancy if isinstance(m, Environment) else m for m in items]
    else:
        maps = [s.occupancy for s in samples]
    runs = table3(recaller, maps, pairs=args.pairs, seed=args.seed, attempts=args.attempts)
    source = {"maps_dir": str(args.maps)} if args.maps is not None else {"data": str(args.data)}
    return _report_runs(args, "table3", runs, maps, source)


def run_unseen(args: argparse.Namespace) -> int:
    """Table 3's protocol on new random maps."""
    from lstm_planner_core.environments import environment_preset
    from lstm_planner_core.evaluate import unseen, unseen_environments
    if args.maps < 1 or args.pairs < 1:
        raise UserError("--maps and --pairs must be >= 1")
    with user_input("bad --preset"):
        config = environment_preset(args.preset)
    recaller, _ = _setup(args)
    runs = unseen(recaller, maps=args.maps, pairs=args.pairs, seed=args.seed, config=config,
                  sampling=args.sampling, min_distance_m=args.min_distance,
                  attempts=args.attempts)
    maps = [e.occupancy for e in unseen_environments(args.maps, args.seed, config)]
    name = "unseen" if args.sampling == "paper" else "unseen_anywhere"
    return _report_runs(args, name, runs, maps, {"preset": args.preset,
                                                "sampling": args.sampling})


def run_perturb(args: argparse.Namespace) -> int:
    """Fig. 8 on one trained map."""
    from lstm_planner_core.evaluate import (
        environment_of,
        perturb_curve,
        plot_perturb,
        write_rows_csv,
    )
    recaller, samples = _setup(args)
    if not 0 <= args.map_index < len(samples):
        raise UserError(f"--map-index {args.map_index} outside 0..{len(samples) - 1}")
    env = environment_of(samples[args.map_index])
    if not env.obstacles:
        raise UserError("that map has no obstacle list (a given map); perturb needs boxes")
    try:
        shifts = [float(v) for v in args.shifts.split(",") if v.strip()]
    except ValueError as exc:
        raise UserError(f"bad --shifts: {exc}") from exc
    rows = perturb_curve(recaller, env, shifts, args.maps_per_shift, args.pairs, args.seed,
                         attempts=args.attempts)
    out = _out(args, "perturb")
    print(f"{'d [m]':>8}{'collision %':>13}{'std':>8}")
    for r in rows:
        print(f"{r.max_shift_m:>8.3f}{100 * r.collision_rate:>13.2f}"
              f"{100 * r.collision_rate_std:>8.2f}")
    write_rows_csv(rows, out / "perturb.csv")
    plot_perturb(rows, out / "perturb.png")
    _summary(out, "perturb", {"model": str(args.model), "map_index": args.map_index,
                              "attempts": args.attempts,
                              "rows": [asdict(r) for r in rows]})
    print(f"wrote {out / 'perturb.csv'}, {out / 'perturb.png'}, {out / 'summary.json'}")
    return 0


def run_lengths(args: argparse.Namespace) -> int:
    """Path lengths vs the expert and the shortest path."""
    from lstm_planner_core.evaluate import compare_lengths
    recaller, samples = _setup(args)
    res = compare_lengths(recaller, samples, args.queries, args.shortest, args.seed)
    print(f"queries {res.queries}, success {100 * res.success_rate:.2f}%, length / expert "
          f"{res.ratio_to_expert:.4f}, length / shortest {res.ratio_to_shortest:.4f} "
          f"({res.shortest_queries} shortest paths){'; ' + res.note if res.note else ''}")
    out = _out(args, "lengths")
    _summary(out, "lengths", {"model": str(args.model), **asdict(res)})
    print(f"wrote {out / 'summary.json'}")
    return 0


def run_latency(args: argparse.Namespace) -> int:
    """Recall latency on one map."""
    from lstm_planner_core.evaluate import measure_latency
    recaller, samples = _setup(args)
    if not 0 <= args.map_index < len(samples):
        raise UserError(f"--map-index {args.map_index} outside 0..{len(samples) - 1}")
    res = measure_latency(recaller, samples[args.map_index].occupancy, args.queries,
                          args.batch, args.seed)
    print(f"per map: {res.context_ms:.3f} ms; single query: median {res.single_ms_median:.3f} "
          f"ms, p95 {res.single_ms_p95:.3f} ms, {res.single_us_per_step:.1f} us/step over "
          f"{res.mean_steps:.1f} steps; batch of {res.batch_size}: "
          f"{res.batch_us_per_query:.1f} us/query")
    out = _out(args, "latency")
    _summary(out, "latency", {"model": str(args.model), **asdict(res)})
    print(f"wrote {out / 'summary.json'}")
    return 0


def run_families(args: argparse.Namespace) -> int:
    """The network alone on unseen map-family maps."""
    import sys

    import torch

    from lstm_planner_core import evaluate_families as ef
    from lstm_planner_core.map_families import family_names
    from lstm_planner_core.planner import (
        LearnedPlanner,
        ModelLoadError,
        PlannerConfig,
        PlannerConfigError,
    )
    torch.set_num_threads(1)
    families = family_names() if args.families == "all" else tuple(
        f.strip() for f in args.families.split(",") if f.strip())
    with user_input("bad --attempts"):
        attempts = tuple(int(k) for k in str(args.attempts).split(","))
    try:
        config = ef.FamilyEvalConfig(
            families=families, maps_per_family=args.maps_per_family,
            size_cells=args.size_cells, resolution_m=args.resolution, pairs=args.pairs,
            map_seed=ef.EVAL_MAP_SEED if args.map_seed is None else args.map_seed,
            query_seed=args.seed, min_distance_m=args.min_distance, attempts=attempts)
        planner = LearnedPlanner.from_model_dir(args.model, PlannerConfig(
            network_attempts=max(attempts), coarse_route=args.coarse_route))
    except (ef.FamilyEvaluationError, ModelLoadError, PlannerConfigError) as exc:
        raise UserError(str(exc)) from exc
    rows = ef.evaluate_families(planner, config,
                                progress=lambda m: print(m, file=sys.stderr, flush=True))
    table = ef.markdown(rows, config, str(args.model))
    out = _out(args, "families")
    (out / "families.md").write_text(table, encoding="utf-8")
    _summary(out, "families", {
        "model": str(args.model), "config": {**asdict(config), "families": list(families)},
        "families": ef.family_summary(rows),
        "maps": [{"family": r.family, "seed": r.seed, "cells": r.cells,
                  "results": [n.to_dict() for n in r.results]} for r in rows]})
    print(table)
    print(f"wrote {out / 'families.md'}, {out / 'summary.json'}")
    return 0
