"""Path-LSTM training (the paper's phase 3): the closed-loop loss, validation, the loop.

Closed-loop training as the paper's section 3.3: each recalled node is fed back as the next
input, the squared node error is accumulated over the whole path and back-propagated through
time (BPTT), Adam, mini-batch 200; the recipe's options (:mod:`lstm_planner_core.training`)
add teacher forcing, feedback noise, a collision-aware term, a multi-hypothesis head's terms
and encoder fine-tuning. Every epoch is validated on the held-out queries with recall as
deployed; :class:`OneProcess` holds the loop's parallel hooks (torch.distributed:
:mod:`lstm_planner_core.training.ddp`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from lstm_planner_core.checkpoint import (
    KIND_LSTM,
    MODEL_FILE,
    CheckpointError,
    PathModel,
    Provenance,
    cae_from_dict,
    lstm_checkpoint_dict,
    read_checkpoint,
    save_checkpoint,
)
from lstm_planner_core.networks import (
    CAE,
    ConfigError,
    PathLSTM,
    PathLSTMConfig,
    carry_weights,
    config_from_dict,
    set_torch_threads,
)
from lstm_planner_core.recall import Recaller
from lstm_planner_core.training.curves import _plot_now, _progress, write_learning_curve
from lstm_planner_core.training.lstm_data import (
    LSTMData,
    MapSamplesLike,
    _batch_codes,
    _data_to,
    _encode_all,
    prepare_lstm_data,
)
from lstm_planner_core.training.recipe import LSTMTrainConfig, resolve_device, train_config_to_dict
from lstm_planner_core.training.runs import (
    LAST_FILE,
    TrainResult,
    _epoch_generator,
    _optimizer_and_schedule,
    _restore,
    _resume_state,
    _seed_all,
)


def _collision_term(pred: torch.Tensor, starts: torch.Tensor, mask: torch.Tensor,
                    fields: torch.Tensor, margin: float, samples: int) -> torch.Tensor:
    """Mean hinge ``relu(margin - clearance)`` over points along the recalled segments.

    Args:
        pred: ``[B, S, 2]`` recalled nodes; starts ``[B, 2]``; mask bool ``[B, S]``.
        fields: ``[B, 1, N, N]`` clearance fields of each query's map.
    """
    nodes = torch.cat([starts[:, None], pred], dim=1)
    t = (torch.arange(samples, dtype=pred.dtype, device=pred.device) + 1) / samples  # (0, 1]
    a, b = nodes[:, :-1, None], nodes[:, 1:, None]                        # [B, S, 1, 2]
    pts = a + (b - a) * t[None, None, :, None]                            # [B, S, K, 2]
    grid = pts.reshape(pts.shape[0], -1, 1, 2)
    clear = F.grid_sample(fields, grid, mode="bilinear", padding_mode="border",
                          align_corners=False)[:, 0, :, 0].reshape(pts.shape[:3])
    outside = F.relu(pts.abs() - 1.0).sum(-1)
    hinge = F.relu(margin - clear) + outside
    w = mask[..., None].to(pred.dtype).expand_as(hinge)
    return (hinge * w).sum() / w.sum().clamp_min(1.0)


_LOSER_SHARE = 0.05
"""Relaxed winner-takes-all: weight of the mean error of all hypotheses, next to the winner's."""


def lstm_loss(lstm: PathLSTM, data: LSTMData, idx: torch.Tensor, config: LSTMTrainConfig,
              tf_prob: float, gen: torch.Generator | None, encoder: CAE | None = None
              ) -> tuple[torch.Tensor, dict[str, float]]:
    """Closed-loop loss of the training paths ``idx``: accumulated squared node error (+ terms).

    ``encoder``: the CAE being fine-tuned (codes computed from the images, with gradients), or
    None for the stored codes. Random draws are made on the CPU with ``gen``, then moved to the
    data's device. Returns the loss and its parts (``node_mse``, ``collision``).
    """
    device = data.paths.device
    idx = idx.to(device)
    lengths = data.lengths[idx]
    extra = config.extra_goal_steps
    steps = int(lengths.max()) - 1 + extra
    paths = data.paths[idx, :steps + 1]
    codes = _batch_codes(data, data.map_index[idx], encoder)
    starts, targets = paths[:, 0], paths[:, 1:]
    goals = paths[torch.arange(paths.shape[0], device=device), lengths - 1]
    mask = torch.arange(steps, device=device)[None, :] < (lengths[:, None] - 1 + extra)  # [B, S]
    teacher = teacher_mask = noise = None
    if tf_prob > 0:
        teacher = targets
        teacher_mask = (torch.rand(mask.shape, generator=gen) < tf_prob).to(device)
    if config.feedback_noise_std > 0:
        noise = (torch.randn(targets.shape, generator=gen)
                 * config.feedback_noise_std).to(device)
    multi = lstm.config.hypotheses > 1
    pred, points, scores = lstm.rollout_hypotheses(
        codes, starts, goals, steps, teacher=teacher, teacher_mask=teacher_mask,
        feedback_noise=noise, detach_feedback=config.detach_feedback,
        choose_by=targets if multi else None, images=data.image_tensor,
        image_index=data.map_index[idx])
    sq = ((pred - targets) ** 2).sum(-1)
    node_mse = (sq * mask).sum() / mask.sum().clamp_min(1)
    loss = node_mse
    parts = {"node_mse": float(node_mse.detach())}
    if scores is not None:  # a multi-hypothesis head (K > 1)
        # Relaxed winner-takes-all: the losers get a small share, so none is left untrained.
        all_sq = ((points - targets[:, :, None]) ** 2).sum(-1)                  # [B, S, K]
        loss = loss + _LOSER_SHARE * (all_sq.mean(-1) * mask).sum() / mask.sum().clamp_min(1)
        winner = all_sq.detach().argmin(-1)                                     # [B, S]
        ce = F.cross_entropy(scores.reshape(-1, scores.shape[-1]), winner.reshape(-1),
                             reduction="none").reshape(winner.shape)
        score_loss = (ce * mask).sum() / mask.sum().clamp_min(1)
        loss = loss + config.score_weight * score_loss
        parts["score_ce"] = float(score_loss.detach())
    if config.collision_weight > 0:
        fields = data.clearance[data.map_index[idx]]
        col = _collision_term(pred, starts, mask, fields, config.collision_margin,
                              config.collision_samples)
        loss = loss + config.collision_weight * col
        parts["collision"] = float(col.detach())
    return loss, parts


def validate_lstm(model: PathModel, data: LSTMData, config: LSTMTrainConfig) -> dict[str, float]:
    """Closed-loop node error and collision-free rate on the held-out queries.

    ``val_node_error``: mean distance (network units) between the nodes recalled for the
    expert's node count and the expert's nodes; ``val_free_rate``: share of recalled paths
    (recall as deployed, goal joined) that touch no blocked cell of the full-resolution map;
    ``val_min_free_rate``: the worst map's collision-free rate; ``val_reached_rate``: share that
    came within the goal threshold. The rates are over ``data.val_free`` (the held-out pairs,
    and the cross pairs of ``val_cross_queries``).
    """
    from lstm_planner_core.evaluate import paths_free_world
    lstm = model.lstm.eval()
    device = data.codes.device
    recaller = Recaller(model, config.recall)
    errs, free, reached = [], [], []
    for m, (starts, goals, paths) in enumerate(data.val):
        steps = paths.shape[1] - 1
        with torch.no_grad():
            codes = data.codes[m:m + 1].expand(starts.shape[0], -1)
            pred = lstm.rollout(codes, torch.from_numpy(starts).float().to(device),
                                torch.from_numpy(goals).float().to(device),
                                steps, images=data.image_tensor[m:m + 1]
                                ).double().cpu().numpy()
        errs.append(np.linalg.norm(pred - paths[:, 1:], axis=-1).mean(axis=1))
        free_starts, free_goals = data.val_free[m]
        context = recaller.context(code=data.codes[m].cpu().numpy(), image=data.images[m])
        res = recaller.recall_batch(free_starts, free_goals, contexts=context)
        world = data.frames[m].net_to_world(res.paths)
        free.append(paths_free_world(data.occupancies[m], world, res.lengths, config.blocking))
        reached.append(res.reached_goal)
    return {"val_node_error": float(np.concatenate(errs).mean()),
            "val_free_rate": float(np.concatenate(free).mean()),
            "val_min_free_rate": float(min(f.mean() for f in free)),
            "val_reached_rate": float(np.concatenate(reached).mean())}


def finetuned_cae_dict(cae: CAE, base: dict[str, Any], data_manifest: str) -> dict[str, Any]:
    """The CAE checkpoint dict ``base`` with the fine-tuned weights of ``cae``.

    Its config and provenance (the CAE's own training) are kept; ``metrics`` gains
    ``finetuned_with_lstm: True`` and ``data_manifest`` names the LSTM data it was tuned on.
    """
    out = {k: v for k, v in base.items() if k != "resume"}
    out["state_dict"] = {k: v.detach().cpu().clone() for k, v in cae.state_dict().items()}
    out["metrics"] = {**dict(base.get("metrics", {})), "finetuned_with_lstm": True}
    out["data_manifest"] = data_manifest
    return out


def _better(row: dict[str, float], best: dict[str, float]) -> bool:
    if not best:
        return True
    if row["val_free_rate"] != best["val_free_rate"]:
        return row["val_free_rate"] > best["val_free_rate"]
    return row["val_node_error"] < best["val_node_error"]


class OneProcess:
    """The training loop's parallel hooks for one process (the default).

    :class:`lstm_planner_core.training.ddp.DDPContext` has the same members for
    torch.distributed: ``prepare`` wraps the trained modules, ``loss`` computes a global
    batch's loss (each rank its share), ``is_writer`` says which process writes files and
    ``barrier`` waits for the others.
    """

    is_writer = True

    def prepare(self, lstm: PathLSTM, encoder: CAE | None) -> None:
        """Nothing to wrap in one process."""

    def loss(self, lstm: PathLSTM, encoder: CAE | None, data: LSTMData, idx: torch.Tensor,
             config: LSTMTrainConfig, tf_prob: float, gen: torch.Generator
             ) -> tuple[torch.Tensor, dict[str, float]]:
        """The loss of the batch ``idx`` and its parts (:func:`lstm_loss`)."""
        return lstm_loss(lstm, data, idx, config, tf_prob, gen, encoder)

    def barrier(self) -> None:
        """Nothing to wait for in one process."""


def train_lstm(samples: Sequence[MapSamplesLike], cae_checkpoint: dict[str, Any],
               config: LSTMTrainConfig, out_dir: str | Path,
               resume: str | Path | None = None, data_manifest: str = "",
               progress: bool = True, command: str | None = None,
               log_epochs: bool = True, init: str | Path | None = None,
               parallel: OneProcess | None = None) -> TrainResult:
    """Train the path LSTM in closed loop on the maps' expert paths.

    Args:
        samples: per map its occupancy and expert paths (``dataset.load_dataset``).
        cae_checkpoint: the CAE's checkpoint dict (:func:`checkpoint.read_checkpoint`); it is
            embedded in every LSTM checkpoint. On resume the embedded one is used.
        config: the recipe.
        out_dir: the run's directory (created).
        resume: a ``last.pt`` to continue from.
        data_manifest: the dataset's manifest hash, recorded (and checked on resume).
        progress: tqdm bars.
        command: the command line recorded in the checkpoints.
        log_epochs: print one line of figures per epoch (the run's log).
        init: fine-tune: start from the weights of this LSTM checkpoint (a ``model.pt`` of the
            same architecture, or one the recipe changes as
            :func:`~lstm_planner_core.networks.carry_weights` allows) with a fresh optimiser
            and schedule; ignored on resume (the resumed run started from it already).
        parallel: the parallel hooks (default :class:`OneProcess`); for torch.distributed use
            :func:`lstm_planner_core.training.ddp.train_lstm_ddp`. Only the writer process
            validates and writes checkpoints, curves and the log.

    Raises:
        CheckpointError: an unusable CAE / resume / init checkpoint, or resuming on other
            data.
        ConfigError: ``init`` has another architecture than ``config.model`` (beyond what
            :func:`~lstm_planner_core.networks.carry_weights` allows).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    par = parallel or OneProcess()
    set_torch_threads(config.num_threads)
    device = resolve_device(config.device)
    _seed_all(config.seed, device)
    state = _resume_state(resume, KIND_LSTM)
    if state is not None:
        if state.get("data_manifest", "") != data_manifest:
            raise CheckpointError(f"{resume} was trained on data {state.get('data_manifest')!r},"
                                  f" not {data_manifest!r}")
        cae_checkpoint = state["cae"]
    cae = cae_from_dict(cae_checkpoint).model
    if cae.config.code_size != config.model.code_size:
        raise ConfigError(f"the CAE makes {cae.config.code_size}-d codes, the LSTM config "
                          f"expects {config.model.code_size}")
    data = _data_to(prepare_lstm_data(samples, cae, config), device)
    lstm = PathLSTM(config.model)
    if init is not None and state is None:
        start = read_checkpoint(init, "cpu", kind=KIND_LSTM)
        lstm.load_state_dict(carry_weights(
            start["state_dict"], config_from_dict(PathLSTMConfig, start["config"]),
            config.model))
    lstm = lstm.to(device)
    encoder = cae.to(device) if config.finetune_encoder else None
    groups: list[dict[str, Any]] = [{"params": list(lstm.parameters())}]
    if encoder is not None:
        groups.append({"params": list(encoder.encoder.parameters()),
                       "lr": config.encoder_learning_rate})
    trained = [p for g in groups for p in g["params"]]
    par.prepare(lstm, encoder)
    opt, sched = _optimizer_and_schedule(groups, config.learning_rate,
                                         config.epochs, config.lr_schedule, config.min_lr_factor)
    history, best, start_epoch = _restore(state, lstm, opt, sched)
    train_dict = train_config_to_dict(config)
    n = data.paths.shape[0]
    for epoch in range(start_epoch, config.epochs):
        lstm.train()
        gen = _epoch_generator(config.seed, epoch)
        tf_prob = config.teacher_forcing(epoch)
        perm = torch.randperm(n, generator=gen)
        sums: dict[str, float] = {}
        batches = 0
        bar = _progress(range(0, n, config.batch_size), progress,
                        desc=f"lstm {epoch + 1}/{config.epochs}")
        for lo in bar:
            loss, parts = par.loss(lstm, encoder, data, perm[lo:lo + config.batch_size],
                                   config, tf_prob, gen)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(trained, config.grad_clip)
            opt.step()
            for key, value in parts.items():
                sums[key] = sums.get(key, 0.0) + value
            batches += 1
        lr = float(opt.param_groups[0]["lr"])
        sched.step()
        if encoder is not None:
            data = dataclasses.replace(data, codes=_encode_all(encoder, data.images))
            cae_checkpoint = finetuned_cae_dict(encoder, cae_checkpoint, data_manifest)
        if not par.is_writer:
            continue
        model = PathModel(cae=cae, lstm=lstm.eval(), metrics={}, data_manifest=data_manifest,
                          provenance=Provenance())
        row = {"epoch": epoch + 1, "lr": lr, "teacher_forcing": tf_prob}
        row.update({f"train_{k}": v / max(batches, 1) for k, v in sums.items()})
        row.update(validate_lstm(model, data, config))
        history.append(row)
        is_best = _better(row, best)
        if is_best:
            best = dict(row)
        provenance = Provenance.now(train_dict, command)
        resume_state = {"optimizer": opt.state_dict(), "epoch": epoch, "history": history,
                        "best": best}
        save_checkpoint(lstm_checkpoint_dict(lstm, cae_checkpoint, row, data_manifest,
                                             provenance, resume_state), out / LAST_FILE)
        if is_best:
            save_checkpoint(lstm_checkpoint_dict(lstm, cae_checkpoint, best, data_manifest,
                                                 provenance), out / MODEL_FILE)
        write_learning_curve(history, out, "path LSTM",
                             [("loss", ("train_node_mse", "train_collision")),
                              ("node error", ("val_node_error",)),
                              ("rate", ("val_free_rate", "val_min_free_rate",
                                        "val_reached_rate"))],
                             png=_plot_now(epoch, config.epochs, config.plot_every))
        if log_epochs:
            print(f"lstm epoch {epoch + 1}: " + " ".join(
                f"{k} {v:.5g}" for k, v in row.items() if k != "epoch"), flush=True)
    par.barrier()  # the writer's last checkpoint is written before any process returns
    if par.is_writer and not (out / MODEL_FILE).is_file():
        raise CheckpointError(f"no epoch was trained into {out} (epochs={config.epochs})")
    return TrainResult(out_dir=out, model_path=out / MODEL_FILE, last_path=out / LAST_FILE,
                       history=history, best=best)


__all__ = ["OneProcess", "finetuned_cae_dict", "lstm_loss", "train_lstm", "validate_lstm"]
