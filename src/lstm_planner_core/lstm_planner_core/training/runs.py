"""What the CAE and the LSTM training loops share: a run's result, seeding, the optimiser
with its learning-rate schedule, and resuming from a run's ``last.pt``.

Determinism: the weights are seeded with the recipe's ``seed``; the draws of epoch ``e``
(shuffling, teacher forcing, noise) come from a generator seeded with ``(seed, e)``, so a
resumed run repeats the uninterrupted one.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import torch

from lstm_planner_core.checkpoint import CheckpointError, read_checkpoint

LAST_FILE = "last.pt"


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced.

    Attributes:
        out_dir: the run's directory.
        model_path: the best model's checkpoint (``model.pt``).
        last_path: the resume checkpoint (``last.pt``).
        history: one dict of figures per epoch.
        best: the best epoch's figures.
    """

    out_dir: Path
    model_path: Path
    last_path: Path
    history: list[dict[str, float]]
    best: dict[str, float]


def _seed_all(seed: int, device: torch.device | None = None) -> None:
    torch.manual_seed(seed)
    if device is not None and device.type == "cuda":
        # cuBLAS needs this workspace setting to be deterministic; some CUDA kernels (e.g. the
        # backward of grid_sample) have no deterministic variant: warn instead of failing.
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.use_deterministic_algorithms(True, warn_only=True)
    else:
        torch.use_deterministic_algorithms(True)


def _epoch_generator(seed: int, epoch: int) -> torch.Generator:
    gen = torch.Generator()
    gen.manual_seed(int(seed) * 100_003 + int(epoch) + 1)
    return gen


def _optimizer_and_schedule(params: Any, lr: float, epochs: int, schedule: str,
                            min_factor: float) -> tuple[torch.optim.Optimizer, Any]:
    opt = torch.optim.Adam(params, lr=lr)

    def cosine(e: int) -> float:
        return min_factor + (1 - min_factor) * 0.5 * (
            1 + math.cos(math.pi * min(e, epochs) / max(1, epochs)))

    def constant(e: int) -> float:
        return 1.0

    lam: Callable[[int], float] = cosine if schedule == "cosine" else constant
    return opt, torch.optim.lr_scheduler.LambdaLR(opt, lam)


def _restart_schedule(sched: Any, epoch: int) -> None:
    """Put a LambdaLR at ``epoch`` of *this* run's schedule (the resumed run may have another
    epoch count than the one that wrote the checkpoint)."""
    sched.last_epoch = epoch
    for group, base, lam in zip(sched.optimizer.param_groups, sched.base_lrs, sched.lr_lambdas):
        group["lr"] = base * lam(epoch)


def _resume_state(resume_path: str | Path | None, kind: str) -> dict[str, Any] | None:
    if resume_path is None:
        return None
    data = read_checkpoint(resume_path, "cpu", kind=kind)
    if not data.get("resume"):
        raise CheckpointError(f"{resume_path} holds no resume state (use the run's {LAST_FILE})")
    return data


def _restore(state: dict[str, Any] | None, model: torch.nn.Module, opt: Any, sched: Any
             ) -> tuple[list[dict[str, float]], dict[str, float], int]:
    """Load a resume state into model, optimiser and schedule.

    Returns:
        (history so far, best metrics so far, first epoch to run); empty and 0 for a fresh run.
    """
    if state is None:
        return [], {}, 0
    model.load_state_dict(state["state_dict"])
    opt.load_state_dict(state["resume"]["optimizer"])
    start_epoch = int(state["resume"]["epoch"]) + 1
    _restart_schedule(sched, start_epoch)
    return list(state["resume"]["history"]), dict(state["resume"]["best"]), start_epoch


__all__ = ["LAST_FILE", "TrainResult"]
