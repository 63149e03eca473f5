"""Path-LSTM training on several processes or machines: torch.distributed (DDP), torchrun.

Launch (one box, N processes; ``lstm-planner train lstm ... --nproc N`` runs exactly this)::

    torchrun --standalone --nproc-per-node N --max-restarts 3 \\
        -m lstm_planner_core.cli train lstm --data D --cae C --out RUN --threads 1

Several machines: the same line on each with ``--nnodes M --node-rank K --rdzv-backend c10d
--rdzv-endpoint HOST:29500`` instead of ``--standalone`` (docs/SCALE_OUT.md). Every process runs
:func:`train_lstm_ddp`, which runs the one training loop (:func:`training.train_lstm`) with
:class:`DDPContext` as its parallel hooks:

- backend: gloo on the CPU, nccl on CUDA (``device: cuda``/``auto`` puts rank r on the GPU
  ``cuda:LOCAL_RANK``);
- sharded batches: every process loads the dataset and draws the same epoch permutation (the
  seeded generator of the one-process run); rank r trains on rows ``r, r + W, ...`` of each
  global batch of ``batch_size`` rows, so the global batch is the recipe's;
- the same loss as one process: each rank's loss is weighted by its share of the batch's
  valid path steps (every term of :func:`training.lstm_loss` is a mean over them), and DDP's
  gradient average then gives the global batch's gradient; the logged parts are all-reduced
  the same way. One process and W processes follow the same loss curve up to float rounding
  (summation order), with one exception: teacher-forcing and feedback-noise draws are made per
  rank, so recipes that use them get draws of the same distribution, not the same numbers;
- one writer: rank 0 validates and writes ``last.pt``, ``model.pt``, the learning curve and
  the log; the others wait at the next collective;
- resume after any worker dies: torchrun (``--max-restarts``) restarts every process of the
  job, and a restarted process (``TORCHELASTIC_RESTART_COUNT > 0``) resumes from the run's
  ``last.pt``, written after every epoch; the epoch-seeded draws make the resumed run repeat
  the uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
from pathlib import Path
from typing import Any, Sequence

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.networks import CAE, PathLSTM
from lstm_planner_core.training import (
    LAST_FILE,
    LSTMData,
    LSTMTrainConfig,
    MapSamplesLike,
    OneProcess,
    TrainResult,
    lstm_loss,
    resolve_device,
    train_lstm,
)

# Rank 0 validates while the others wait in the next collective: allow for long validations.
_COLLECTIVE_TIMEOUT = datetime.timedelta(minutes=60)


class DistributedError(LstmPlannerError, RuntimeError):
    """torch.distributed cannot be used as asked (no torchrun environment, no GPU, ...)."""


def under_torchrun() -> bool:
    """Whether this process was started by torchrun (its rank environment is set)."""
    return all(key in os.environ for key in ("RANK", "WORLD_SIZE", "LOCAL_RANK"))


class _LossModule(torch.nn.Module):
    """The trained modules with the loss as ``forward``: DDP syncs gradients of what its own
    forward computed, and ``lstm_loss`` drives the LSTM through its rollout methods."""

    def __init__(self, lstm: PathLSTM, encoder: CAE | None) -> None:
        super().__init__()
        self.lstm = lstm
        self.encoder = encoder

    def forward(self, data: LSTMData, idx: torch.Tensor, config: LSTMTrainConfig,
                tf_prob: float, gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        return lstm_loss(self.lstm, data, idx, config, tf_prob, gen, self.encoder)


class DDPContext(OneProcess):
    """The training loop's parallel hooks for one rank of a torch.distributed job."""

    def __init__(self, rank: int, world_size: int, device: torch.device) -> None:
        self.rank = rank
        self.world_size = world_size
        self.device = device
        self.is_writer = rank == 0
        self._ddp: DistributedDataParallel | None = None

    def prepare(self, lstm: PathLSTM, encoder: CAE | None) -> None:
        """Wrap the trained modules in DDP (rank 0's weights are broadcast to all)."""
        ids = [self.device.index] if self.device.type == "cuda" else None
        # The CAE's decoder takes no part in the loss when its encoder is fine-tuned.
        self._ddp = DistributedDataParallel(_LossModule(lstm, encoder), device_ids=ids,
                                            find_unused_parameters=encoder is not None)

    def loss(self, lstm: PathLSTM, encoder: CAE | None, data: LSTMData, idx: torch.Tensor,
             config: LSTMTrainConfig, tf_prob: float, gen: torch.Generator
             ) -> tuple[torch.Tensor, dict[str, float]]:
        """This rank's share of the global batch ``idx``: the loss to back-propagate (weighted
        so that DDP's average is the global batch's gradient) and the global batch's parts."""
        if self._ddp is None:
            raise DistributedError("DDPContext.prepare was not called")
        steps = data.lengths[idx.to(data.lengths.device)] - 1 + config.extra_goal_steps
        total = float(steps.sum().clamp_min(1))
        mine = idx[self.rank::self.world_size]
        weight = float(steps[self.rank::self.world_size].sum()) / total
        if mine.numel() == 0:  # a last batch smaller than the world: take part with weight 0
            mine, weight = idx[:1], 0.0
        loss, parts = self._ddp(data, mine, config, tf_prob, gen)
        keys = sorted(parts)
        shares = torch.tensor([parts[k] * weight for k in keys], dtype=torch.float64,
                              device=self.device)
        dist.all_reduce(shares)
        return loss * (weight * self.world_size), dict(zip(keys, shares.tolist()))

    def barrier(self) -> None:
        """Wait for every rank."""
        dist.barrier()


def init_from_env(config: LSTMTrainConfig) -> tuple[DDPContext, LSTMTrainConfig]:
    """Join the torchrun job of this process: its context and the recipe with this rank's
    device (gloo on the CPU, nccl on ``cuda:LOCAL_RANK``).

    Raises:
        DistributedError: not started by torchrun, or CUDA asked for and missing.
    """
    if not under_torchrun():
        raise DistributedError("not started by torchrun (RANK, WORLD_SIZE, LOCAL_RANK unset); "
                               "use `lstm-planner train lstm --nproc N` or the torchrun line "
                               "of docs/SCALE_OUT.md")
    rank, world = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    local_rank = int(os.environ["LOCAL_RANK"])
    device = resolve_device(config.device)
    if device.type == "cuda":
        if local_rank >= torch.cuda.device_count():
            raise DistributedError(f"local rank {local_rank} has no GPU (this machine has "
                                   f"{torch.cuda.device_count()}); use --nproc-per-node <= "
                                   "the GPU count")
        device = torch.device("cuda", local_rank)
        torch.cuda.set_device(device)
        config = dataclasses.replace(config, device=str(device))
    backend = "nccl" if device.type == "cuda" else "gloo"
    if not dist.is_initialized():
        # torchrun's agent keeps its store across restarts: without a prefix per attempt, the
        # restarted ranks read the dead ranks' addresses and fail to connect.
        store, _, _ = next(dist.rendezvous("env://", timeout=_COLLECTIVE_TIMEOUT))
        attempt = os.environ.get("TORCHELASTIC_RESTART_COUNT", "0")
        dist.init_process_group(backend=backend, store=dist.PrefixStore(
            f"lstm_planner/attempt_{attempt}", store), rank=rank, world_size=world,
            timeout=_COLLECTIVE_TIMEOUT)
    return DDPContext(rank, world, device), config


def resume_after_restart(out_dir: str | Path, resume: str | Path | None) -> Path | None:
    """The checkpoint to resume from: the run's ``last.pt`` when torchrun restarted this job
    after a worker died (and one was written), else ``resume`` as given."""
    last = Path(out_dir) / LAST_FILE
    if int(os.environ.get("TORCHELASTIC_RESTART_COUNT", "0")) > 0 and last.is_file():
        return last
    return Path(resume) if resume is not None else None


def train_lstm_ddp(samples: Sequence[MapSamplesLike], cae_checkpoint: dict[str, Any],
                   config: LSTMTrainConfig, out_dir: str | Path,
                   resume: str | Path | None = None, data_manifest: str = "",
                   progress: bool = True, command: str | None = None,
                   init: str | Path | None = None,
                   context: DDPContext | None = None) -> TrainResult:
    """:func:`training.train_lstm` as one rank of a torchrun job (see the module docstring).

    ``context``: an already joined :class:`DDPContext` (default: :func:`init_from_env`, and the
    process group is destroyed at the end). The arguments are those of ``train_lstm``; only
    rank 0 shows progress and logs epochs. Every rank returns; rank 0's result has the history.
    """
    own = context is None
    if context is None:
        context, config = init_from_env(config)
    try:
        return train_lstm(samples, cae_checkpoint, config, out_dir,
                          resume=resume_after_restart(out_dir, resume),
                          data_manifest=data_manifest,
                          progress=progress and context.is_writer, command=command,
                          log_epochs=context.is_writer, init=init, parallel=context)
    finally:
        if own and dist.is_initialized():
            dist.destroy_process_group()


__all__ = ["DDPContext", "DistributedError", "init_from_env", "resume_after_restart",
           "train_lstm_ddp", "under_torchrun"]
