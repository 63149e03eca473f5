"""`lstm-planner train cae|lstm`: train the networks (see :mod:`lstm_planner_core.training`).

Examples::

    lstm-planner train cae --config models/configs/paper.yaml --out runs/cae
    lstm-planner train lstm --data data/paper --cae runs/cae/model.pt \
        --config models/configs/improved.yaml --out runs/lstm
    lstm-planner train lstm ... --resume runs/lstm/last.pt      # continue an interrupted run
    lstm-planner train lstm ... --nproc 2 --threads 1           # DDP on 2 processes (torchrun)

A run directory holds ``model.pt`` (best so far), ``last.pt`` (resume state),
``learning_curve.csv`` / ``.png`` and ``recipe.yaml`` (the exact configuration used).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import subprocess
import sys
from pathlib import Path
from typing import TypeVar

import yaml

from lstm_planner_core.cli import UserError, user_input
from lstm_planner_core.training import (
    CAETrainConfig,
    LSTMTrainConfig,
    TrainingRecipe,
    load_recipe,
    train_config_to_dict,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train`` sub-command with ``cae`` and ``lstm``."""
    parser = subparsers.add_parser("train", help="train the CAE or the path LSTM",
                                   description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="network", metavar="NETWORK")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--out", required=True, type=Path, metavar="DIR", help="run directory")
        p.add_argument("--config", type=Path, metavar="RECIPE.yaml",
                       help="YAML recipe (models/configs/*.yaml); default: the paper's")
        p.add_argument("--epochs", type=int, help="override the recipe's epochs")
        p.add_argument("--seed", type=int, help="override the recipe's seed")
        p.add_argument("--threads", type=int, help="torch threads (default: the recipe's)")
        p.add_argument("--resume", type=Path, metavar="last.pt",
                       help="continue from a run's last.pt")
        p.add_argument("--no-progress", action="store_true", help="no progress bars")

    cae = sub.add_parser("cae", help="train the CAE on random environment images",
                         formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    common(cae)
    cae.add_argument("--images", type=int, help="override the number of training images")
    cae.set_defaults(func=run_cae)

    lstm = sub.add_parser("lstm", help="train the path LSTM on a dataset (closed loop, BPTT)",
                          formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    common(lstm)
    lstm.add_argument("--data", required=True, type=Path, nargs="+", metavar="DIR",
                      help="dataset directory (lstm-planner dataset build); several: their "
                           "maps together")
    lstm.add_argument("--cae", type=Path, metavar="CKPT",
                      help="the trained CAE (model.pt of a train cae run); not needed with "
                           "--resume or --init")
    lstm.add_argument("--init", type=Path, metavar="CKPT",
                      help="fine-tune: start from this LSTM model.pt (same architecture; a "
                           "fresh optimiser and schedule; its CAE unless --cae)")
    lstm.add_argument("--nproc", type=int, default=1, metavar="N",
                      help="train on N processes of this machine with torch.distributed (DDP, "
                           "launched through torchrun; the same global batch; use --threads 1 "
                           "on a CPU); several machines: the torchrun line of "
                           "docs/SCALE_OUT.md")
    lstm.add_argument("--max-restarts", type=int, default=3, metavar="R",
                      help="with --nproc: restart the job up to R times when a process dies; "
                           "it resumes from the run's last.pt")
    lstm.set_defaults(func=run_lstm)


def _recipe(args: argparse.Namespace) -> TrainingRecipe:
    if args.config is None:
        return TrainingRecipe()
    if not args.config.is_file():
        raise UserError(f"no recipe file {args.config}")
    return load_recipe(args.config)


_Config = TypeVar("_Config", CAETrainConfig, LSTMTrainConfig)


def _overrides(config: _Config, args: argparse.Namespace, extra: dict | None = None
               ) -> _Config:
    changes = {k: v for k, v in {"epochs": args.epochs, "seed": args.seed,
                                 "num_threads": args.threads, **(extra or {})}.items()
               if v is not None}
    with user_input("bad training option"):
        return dataclasses.replace(config, **changes)


def _write_recipe(out: Path, section: str, config: CAETrainConfig | LSTMTrainConfig) -> None:
    out.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump({section: train_config_to_dict(config)}, sort_keys=False)
    (out / "recipe.yaml").write_text(f"# {' '.join(sys.argv)}\n{text}", encoding="utf-8")


def run_cae(args: argparse.Namespace) -> int:
    """Train the CAE."""
    from lstm_planner_core.training import train_cae
    config = _overrides(_recipe(args).cae, args, {"num_images": args.images})
    _write_recipe(args.out, "cae", config)
    result = train_cae(config, args.out, resume=args.resume, progress=not args.no_progress)
    print(f"CAE: best val MSE {result.best.get('val_mse', float('nan')):.5f} at epoch "
          f"{result.best.get('epoch')}; model {result.model_path}")
    return 0


def _launch_torchrun(nproc: int, max_restarts: int) -> int:
    """Run this command line again as a torchrun job of ``nproc`` processes on this machine."""
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone",
               f"--nproc-per-node={nproc}", f"--max-restarts={max_restarts}",
               "-m", "lstm_planner_core.cli", *_without_launch_options(sys.argv[1:])]
    print("launching: torchrun " + " ".join(command[3:]), flush=True)
    return subprocess.call(command)


def _without_launch_options(argv: list[str]) -> list[str]:
    """``argv`` less ``--nproc`` and ``--max-restarts`` (torchrun would take them as its own;
    its processes know they are ranks from their environment)."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in ("--nproc", "--max-restarts"):
            skip = True
        elif not arg.startswith(("--nproc=", "--max-restarts=")):
            out.append(arg)
    return out


def run_lstm(args: argparse.Namespace) -> int:
    """Train the path LSTM (in this process, or as one rank of a torchrun job)."""
    from lstm_planner_core.checkpoint import KIND_CAE, KIND_LSTM, read_checkpoint
    from lstm_planner_core.dataset import load_dataset, manifest_hash
    from lstm_planner_core.training import train_lstm
    from lstm_planner_core.training.ddp import train_lstm_ddp, under_torchrun
    if args.nproc < 1 or args.max_restarts < 0:
        raise UserError("--nproc must be >= 1 and --max-restarts >= 0")
    distributed = under_torchrun()
    if args.nproc > 1 and not distributed:
        return _launch_torchrun(args.nproc, args.max_restarts)
    config = _overrides(_recipe(args).lstm, args)
    if args.cae is None and args.resume is None and args.init is None:
        raise UserError("give --cae (the trained CAE), --init or --resume")
    if args.cae is not None:
        cae = read_checkpoint(args.cae, kind=KIND_CAE)
    elif args.init is not None:
        cae = read_checkpoint(args.init, kind=KIND_LSTM)["cae"]
    else:
        cae = None
    samples = []
    for data_dir in args.data:
        loaded = load_dataset(data_dir)
        if not loaded:
            raise UserError(f"dataset {data_dir} has no finished maps")
        samples += loaded
    hashes = [manifest_hash(d) for d in args.data]
    # One dataset: its manifest's hash (as ever); several: the hash of theirs, in order.
    data_manifest = hashes[0] if len(hashes) == 1 else hashlib.sha256(
        "+".join(hashes).encode()).hexdigest()
    writer = not distributed or os.environ.get("RANK") == "0"
    if writer:
        _write_recipe(args.out, "lstm", config)
    train = train_lstm_ddp if distributed else train_lstm
    # MapSamplesLike declares settable attributes; MapSamples is frozen (read-only ones).
    result = train(samples, cae if cae is not None else {}, config,  # type: ignore[arg-type]
                   args.out, resume=args.resume, data_manifest=data_manifest,
                   progress=not args.no_progress, init=args.init)
    if not writer:
        return 0
    best = result.best
    print(f"LSTM: best val free rate {100 * best.get('val_free_rate', 0):.2f}%, node error "
          f"{best.get('val_node_error', float('nan')):.4f} at epoch {best.get('epoch')}; "
          f"model {result.model_path}")
    return 0
