"""`lstm-planner scale-free data|train|evaluate`: the recall network for maps of any size.

Examples::

    lstm-planner scale-free data --out runs/sf/data.npz --maps-per-family 40
    lstm-planner scale-free train --data runs/sf/data.npz --out runs/sf --epochs 10
    lstm-planner scale-free train --data runs/sf/data.npz --out runs/sf --resume runs/sf/last.pt
    lstm-planner scale-free train --data runs/sf/data.npz --out runs/sf2 --init runs/sf/last.pt \
        --epochs 6 --dagger-from 0 --lr 1e-3
    lstm-planner scale-free evaluate --model runs/sf/model.pt --families --maps-per-family 5
    lstm-planner scale-free evaluate --model runs/sf/model.pt \
        --movingai /work/shared/benchmarks/movingai --max-queries 200

MovingAI maps are for evaluation only; the network trains on procedural family maps
(:mod:`lstm_planner_core.map_families`). See :mod:`lstm_planner_core.scale_free`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from lstm_planner_core.cli import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``scale-free`` sub-command with ``data``, ``train`` and ``evaluate``."""
    parser = subparsers.add_parser("scale-free", help="the recall network for maps of any size",
                                   description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="action", metavar="ACTION")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)

    data = sub.add_parser("data", help="family maps and the teacher's episodes on them")
    data.add_argument("--out", required=True, type=Path, metavar="FILE.npz")
    _data_options(data)
    data.add_argument("--step-cells", type=float, default=3.0, help="recall step (map cells)")
    data.add_argument("--no-progress", action="store_true", help="no progress bars")
    data.set_defaults(func=run_data)

    train = sub.add_parser("train", help="train on a data file (teacher forcing, then DAgger)")
    train.add_argument("--data", required=True, type=Path, metavar="FILE.npz")
    train.add_argument("--out", required=True, type=Path, metavar="DIR", help="run directory")
    train.add_argument("--epochs", type=int, default=10)
    train.add_argument("--dagger-from", type=int, default=3, metavar="EPOCH",
                       help="first epoch with DAgger rounds")
    train.add_argument("--dagger-queries", type=int, default=4, metavar="N",
                       help="queries recalled per map and DAgger round")
    train.add_argument("--dagger-teacher-share", type=float, default=0.3, metavar="S",
                       help="share of DAgger steps that follow the teacher")
    train.add_argument("--batch", type=int, default=32, help="episodes per batch")
    train.add_argument("--lr", type=float, default=2e-3, help="learning rate")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--threads", type=int, default=1, help="torch threads")
    train.add_argument("--hidden", type=int, default=128, help="LSTM hidden size")
    train.add_argument("--free-steps", action=argparse.BooleanOptionalAction, default=None,
                       help="recall (and DAgger) with the action mask: a colliding move is "
                            "turned to the nearest free one (default: off, or as the --init "
                            "checkpoint has it)")
    train.add_argument("--symmetries", action="store_true",
                       help="draw every training episode under a random grid symmetry "
                            "(mirrors, transpose) of its map")
    train.add_argument("--coarse-route", action="store_true",
                       help="train the network to follow the map's coarse route: every episode "
                            "sees the route's aim as its goal, and DAgger recalls along it")
    train.add_argument("--route-block", type=int, default=2, metavar="CELLS",
                       help="the coarse route's block side in map cells (with --coarse-route; "
                            "the checkpoint keeps it and the planner recalls with it)")
    train.add_argument("--resume", type=Path, metavar="last.pt")
    train.add_argument("--init", type=Path, metavar="CKPT",
                       help="fine-tune from a checkpoint's weights (and a last.pt's DAgger "
                            "episodes); a new optimiser and schedule")
    train.add_argument("--no-progress", action="store_true", help="no progress bars")
    train.set_defaults(func=run_train)

    ev = sub.add_parser("evaluate", help="network-only success and length ratios")
    ev.add_argument("--model", required=True, type=Path, metavar="model.pt")
    ev.add_argument("--families", action="store_true",
                    help="unseen maps of every family (seeds training never uses)")
    _data_options(ev, maps_default=5)
    ev.add_argument("--queries", type=int, default=20, help="queries per family map")
    ev.add_argument("--movingai", type=Path, metavar="DIR",
                    help="also every MovingAI .map + .scen in DIR (evaluation only)")
    ev.add_argument("--max-queries", type=int, default=200, help="scenarios per MovingAI map")
    ev.add_argument("--json", type=Path, metavar="FILE", help="write every figure as JSON")
    ev.add_argument("--no-coarse-route", dest="coarse_route", action="store_false",
                    help="steer for the goal alone instead of the map's coarse route (the "
                         "planner follows the route by default, so this evaluation does too)")
    ev.add_argument("--route-block", type=int, default=None, metavar="CELLS",
                    help="the coarse route's block side in map cells (default: the "
                         "checkpoint's own)")
    ev.add_argument("--baseline-straight", action="store_true",
                    help="replace the network by hand-set weights that step straight for the "
                         "aim (the route's portal, or the goal), with the model's action mask: "
                         "what the route and the mask do without learning")
    ev.add_argument("--threads", type=int, default=1, help="torch threads")
    ev.add_argument("--no-progress", action="store_true", help="no progress bars")
    ev.set_defaults(func=run_evaluate)


def _data_options(p: argparse.ArgumentParser, maps_default: int = 40) -> None:
    p.add_argument("--family", dest="family_names", nargs="+", metavar="FAMILY",
                   help="map families (default: all)")
    p.add_argument("--maps-per-family", type=int, default=maps_default)
    p.add_argument("--min-size", type=int, default=48, help="smallest map side (cells)")
    p.add_argument("--max-size", type=int, default=256, help="largest map side (cells)")
    p.add_argument("--resolution", type=float, default=0.05, help="metres per cell")
    p.add_argument("--max-resolution", type=float, default=None, metavar="M",
                   help="draw each map's metres per cell log-uniformly between --resolution "
                        "and this (default: every map at --resolution)")
    p.add_argument("--data-seed", type=int, default=0, help="seed of the maps and queries")
    p.add_argument("--min-distance", type=float, default=0.5,
                   help="start and goal at least this far apart (m)")


def _data_config(args: argparse.Namespace):
    from lstm_planner_core.scale_free.config import DataConfig
    fields = {"maps_per_family": args.maps_per_family, "min_size_cells": args.min_size,
              "max_size_cells": args.max_size, "resolution_m": args.resolution,
              "max_resolution_m": args.max_resolution,
              "seed": args.data_seed, "min_distance_m": args.min_distance}
    if args.family_names:
        fields["families"] = tuple(args.family_names)
    return DataConfig(**fields)


def run_data(args: argparse.Namespace) -> int:
    """Build and save a training set."""
    from lstm_planner_core.scale_free.config import NetworkConfig
    from lstm_planner_core.scale_free.data import build_training_data, save_training_data
    data = build_training_data(_data_config(args), NetworkConfig(step_cells=args.step_cells),
                               progress=not args.no_progress)
    out = save_training_data(data, args.out)
    print(f"{len(data.maps)} maps, {len(data.episodes)} episodes, {data.episodes.steps} steps "
          f"-> {out}")
    return 0


def run_train(args: argparse.Namespace) -> int:
    """Train a network on a saved training set."""
    import torch

    from lstm_planner_core.scale_free.config import NetworkConfig, TrainConfig
    from lstm_planner_core.scale_free.data import load_training_data
    from lstm_planner_core.scale_free.train import load_checkpoint, train
    torch.set_num_threads(args.threads)
    if not args.data.is_file():
        raise UserError(f"no data file {args.data}")
    data = load_training_data(args.data)
    if args.resume is not None:
        state = load_checkpoint(args.resume)
        from lstm_planner_core.scale_free.config import config_from_dict
        network = config_from_dict(NetworkConfig, state["network_config"])
        config = config_from_dict(TrainConfig, state["train_config"])
    elif args.init is not None:
        from lstm_planner_core.scale_free.config import config_from_dict
        network = config_from_dict(NetworkConfig, load_checkpoint(args.init)["network_config"])
        if args.free_steps is not None:
            network = dataclasses.replace(network, free_steps=args.free_steps)
    else:
        network = NetworkConfig(hidden_size=args.hidden, step_cells=data.step_cells,
                                free_steps=bool(args.free_steps))
    if args.resume is None:
        config = TrainConfig(epochs=args.epochs, batch_episodes=args.batch,
                             learning_rate=args.lr, dagger_from_epoch=args.dagger_from,
                             dagger_queries_per_map=args.dagger_queries,
                             dagger_teacher_share=args.dagger_teacher_share,
                             seed=args.seed, threads=args.threads,
                             symmetries=args.symmetries, coarse_route=args.coarse_route,
                             route_block_cells=args.route_block)
    metrics = train(data, network, config, args.out, resume=args.resume,
                    progress=not args.no_progress, init=args.init)
    print(f"epoch {metrics.get('epoch')}: loss {metrics.get('loss', float('nan')):.5f}; "
          f"model {args.out / 'model.pt'}")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    """Evaluate a trained network, network only."""
    import torch

    from lstm_planner_core.scale_free.evaluate import (
        evaluate_families,
        evaluate_movingai,
        format_table,
        summarise,
    )
    from lstm_planner_core.scale_free.network import straight_to_aim_net
    from lstm_planner_core.scale_free.recall import ScaleFreeRecaller
    from lstm_planner_core.scale_free.train import (
        load_checkpoint,
        network_of_checkpoint,
        route_of_checkpoint,
    )
    torch.set_num_threads(args.threads)
    if not (args.families or args.movingai):
        raise UserError("say what to evaluate on: --families and/or --movingai DIR")
    payload = load_checkpoint(args.model)
    factor = payload["train_config"].get("max_steps_factor", 3.0)
    route = route_of_checkpoint(payload)
    if args.route_block is not None:
        route = dataclasses.replace(route, block_cells=args.route_block)
    net = network_of_checkpoint(payload)
    if args.baseline_straight:
        net = straight_to_aim_net(net.config)
    recaller = ScaleFreeRecaller(net, max_steps_factor=factor,
                                 stop_on_collision=True,
                                 route=route if args.coarse_route else None)
    report: dict = {}
    if args.families:
        config = _data_config(args)
        scores = evaluate_families(recaller, config, args.queries,
                                   progress=not args.no_progress)
        print(format_table(scores, per_map=False))
        report["families"] = {"summary": summarise(scores),
                              "maps": [s.as_dict() for s in scores]}
    if args.movingai:
        scores = evaluate_movingai(recaller, args.movingai, args.max_queries,
                                   progress=not args.no_progress)
        print(format_table(scores, per_map=True))
        report["movingai"] = {"summary": summarise(scores),
                              "maps": [s.as_dict() for s in scores]}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1), encoding="utf-8")
    return 0
