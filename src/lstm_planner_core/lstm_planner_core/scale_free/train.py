"""Training of the scale-free network on CPU: teacher forcing, then DAgger; checkpoints.

Epochs ``< dagger_from_epoch`` fit the teacher's own episodes (teacher forcing: the network
sees the teacher's nodes). From ``dagger_from_epoch`` on, each epoch first recalls the network
on fresh queries of every training map (a share ``dagger_teacher_share`` of the steps follows
the teacher, so recall also reaches the later parts of long routes), labels every node it
visited with the teacher's step there (:mod:`.oracle`) and adds those episodes for good: the
network learns to recover from its own errors (exposure bias). With ``symmetries`` each batch
draws every episode under a random grid symmetry of its map (:mod:`.augment`). The loss is the
mean squared error of the displacement in step units over every step; the learning rate decays
from ``learning_rate`` to a tenth of it along a cosine over the epochs. DAgger recalls with the
network's own :attr:`NetworkConfig.free_steps`, so it labels the nodes that recall visits.

Determinism: the weights come from ``torch.manual_seed(seed)``; every epoch's batch order and
DAgger queries from generators seeded with ``(seed, epoch)``. A run directory holds
``model.pt`` (the latest weights, self-describing: format version, configs, weights,
metrics; ``torch.load(weights_only=True)``), ``last.pt`` (also the optimiser and the DAgger
episodes: ``--resume`` continues at the next epoch) and ``log.csv``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.queries import QueryRegion, QuerySamplingError, sample_queries
from lstm_planner_core.scale_free.augment import symmetric_bank, transformed_episodes
from lstm_planner_core.scale_free.coarse_route import BlockGraph, CoarseRoutes, RouteConfig
from lstm_planner_core.scale_free.config import (
    DataConfig,
    NetworkConfig,
    ScaleFreeError,
    TrainConfig,
    config_from_dict,
    config_to_dict,
)
from lstm_planner_core.scale_free.data import EpisodeSet, TrainingData, step_limit, teacher_horizon
from lstm_planner_core.scale_free.network import ScaleFreeRecallNet
from lstm_planner_core.scale_free.oracle import Episode, TeacherOracle
from lstm_planner_core.scale_free.recall import recall_cells
from lstm_planner_core.scale_free.views import PyramidBank, scalar_features

CHECKPOINT_FORMAT = "lstm-planner-scale-free-recall"
CHECKPOINT_VERSION = 1


def batch_tensors(bank: PyramidBank, episodes: EpisodeSet, chosen: np.ndarray,
                  step_cells: float) -> dict[str, torch.Tensor]:
    """Padded tensors of episodes ``chosen``: views ``[B, T, C, P, P]``, scalars
    ``[B, T, 5]``, previous ``[B, T, 2]`` and targets ``[B, T, 2]`` (step units), mask
    ``[B, T]`` (float32 each)."""
    lengths = episodes.lengths[chosen]
    b, t = len(chosen), int(lengths.max())
    rows = episodes.offsets[chosen][:, None] + np.minimum(np.arange(t)[None],
                                                          lengths[:, None] - 1)
    rows = rows.ravel()
    maps = np.repeat(episodes.map_index[chosen], t)
    aims = episodes.aims[rows]                      # the goal, or the route's aim
    nodes = episodes.nodes_cell[rows]
    views = bank.views(maps, nodes, aims)
    scalars = scalar_features(nodes, aims)
    mask = (np.arange(t)[None] < lengths[:, None]).astype(np.float32)
    return {
        "views": torch.from_numpy(views.reshape(b, t, *views.shape[1:])),
        "scalars": torch.from_numpy(scalars.reshape(b, t, -1)),
        "previous": torch.from_numpy((episodes.previous_cell[rows] / step_cells)
                                     .astype(np.float32).reshape(b, t, 2)),
        "targets": torch.from_numpy((episodes.targets_cell[rows] / step_cells)
                                    .astype(np.float32).reshape(b, t, 2)),
        "mask": torch.from_numpy(mask)}


def sequence_loss(net: ScaleFreeRecallNet, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """Masked mean squared displacement error (step units) of a batch."""
    out, _ = net(batch["views"], batch["scalars"], batch["previous"])
    err = ((out - batch["targets"]) ** 2).sum(dim=-1)
    return (err * batch["mask"]).sum() / batch["mask"].sum()


def epoch_batches(lengths: np.ndarray, batch_episodes: int,
                  rng: np.random.Generator) -> list[np.ndarray]:
    """Episode indices per batch: episodes of similar length together (little padding), in a
    seeded random order."""
    order = np.lexsort((rng.random(lengths.size), lengths))
    batches = [order[i:i + batch_episodes] for i in range(0, order.size, batch_episodes)]
    return [batches[i] for i in rng.permutation(len(batches))]


def dagger_round(net: ScaleFreeRecallNet, data: TrainingData, bank: PyramidBank,
                 train: TrainConfig, rng: np.random.Generator, progress: bool
                 ) -> tuple[EpisodeSet, float]:
    """The network's own episodes on fresh queries of every map, labelled by the teacher,
    and the share of the recalls that reached the goal free (teacher steps included)."""
    net.eval()
    step = net.config.step_cells
    horizon = teacher_horizon(step)
    cfg = data.config
    items: list[tuple[int, np.ndarray, Episode]] = []
    aims: list[np.ndarray] = []
    reached = 0
    total = 0
    for m, occupancy in enumerate(tqdm(data.maps, desc="dagger", disable=not progress,
                                       leave=False)):
        oracle = TeacherOracle(occupancy, clearance_m=cfg.clearance_m,
                               clearance_penalty=cfg.clearance_penalty)
        try:
            starts_m, goals_m = sample_queries(occupancy, oracle.blocked,
                                               train.dagger_queries_per_map,
                                               QueryRegion.ANYWHERE, rng,
                                               min_distance_m=cfg.min_distance_m)
        except QuerySamplingError:
            continue
        starts, goals = occupancy.world_to_cell(starts_m), occupancy.world_to_cell(goals_m)
        fields = [oracle.field(g) for g in goals]

        def teacher(rows: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            label = np.zeros((rows.size, 2))
            valid = np.zeros(rows.size, dtype=bool)
            for i in np.unique(rows).tolist():
                sel = rows == i
                s = fields[i].steps(nodes[sel], step, horizon)
                label[sel], valid[sel] = s.displacement_cell, s.valid
            return label, valid

        limits = step_limit(starts, goals, step, train.max_steps_factor)
        guide = None
        if train.coarse_route:
            route = RouteConfig(block_cells=train.route_block_cells)
            routes = CoarseRoutes(BlockGraph(oracle.blocked, route.block_for(
                oracle.blocked.shape)), starts, goals, route)
            for i, f in enumerate(fields):
                routes.follow_teacher(np.array([i]), f.cost, f.next_cell)
            limits, guide = routes.step_limits(limits, step), routes.aims
        batch = recall_cells(net, bank, m, oracle.blocked, starts, goals, limits,
                             teacher=teacher, teacher_share=train.dagger_teacher_share,
                             rng=rng, free_steps=net.config.free_steps, guide=guide)
        for i in range(len(starts)):
            labels = batch.labels_cell[i]
            total += 1
            reached += int(batch.reached[i])
            if len(labels) == 0:
                continue
            k = len(labels)
            previous = np.concatenate([np.zeros((1, 2)), batch.executed_cell[i][:k - 1]])
            items.append((m, goals[i], Episode(batch.paths_cell[i][:k], labels, previous)))
            aims.append(batch.aims_cell[i][:k])
    episodes = EpisodeSet.of(items)
    if aims:
        episodes = episodes.with_aims(np.concatenate(aims))
    return episodes, reached / max(total, 1)


def route_aims(episodes: EpisodeSet, maps: list[OccupancyMap], config: DataConfig,
               route: RouteConfig = RouteConfig()) -> EpisodeSet:
    """``episodes`` seeing the coarse route's aims in place of their goals: per map (``maps``,
    by map index) its block graph, and per episode the route from its first node to its goal,
    through the teacher's own doors (:meth:`CoarseRoutes.follow_teacher`; one teacher field,
    of ``config``'s clearance, per distinct goal)."""
    aims = episodes.aims.copy()
    lengths = episodes.lengths
    for m in np.unique(episodes.map_index).tolist():
        chosen = np.flatnonzero(episodes.map_index == m)
        oracle = TeacherOracle(maps[m], clearance_m=config.clearance_m,
                               clearance_penalty=config.clearance_penalty)
        graph = BlockGraph(oracle.blocked, route.block_for(oracle.blocked.shape))
        goals = episodes.goals_cell[chosen]
        routes = CoarseRoutes(graph, episodes.nodes_cell[episodes.offsets[chosen]], goals,
                              route)
        distinct, where = np.unique(goals, axis=0, return_inverse=True)
        for g, goal in enumerate(distinct):
            f = oracle.field(goal)
            routes.follow_teacher(np.flatnonzero(where.reshape(-1) == g), f.cost, f.next_cell)
        rows = np.concatenate([np.arange(episodes.offsets[e], episodes.offsets[e + 1])
                               for e in chosen.tolist()])
        aims[rows] = routes.aims(np.repeat(np.arange(chosen.size), lengths[chosen]),
                                 episodes.nodes_cell[rows])
    return episodes.with_aims(aims)


def save_checkpoint(path: Path, net: ScaleFreeRecallNet, data_config: DataConfig,
                    train_config: TrainConfig, epoch: int, metrics: dict[str, Any],
                    extra: dict[str, Any] | None = None) -> None:
    """Write a self-describing checkpoint (atomically: a temporary file, then a rename)."""
    payload: dict[str, Any] = {
        "format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION,
        "network_config": config_to_dict(net.config),
        "data_config": config_to_dict(data_config),
        "train_config": config_to_dict(train_config),
        "epoch": int(epoch), "metrics": metrics, "state_dict": net.state_dict()}
    payload.update(extra or {})
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The payload of a checkpoint (``weights_only=True``).

    Raises:
        ScaleFreeError: not a checkpoint of this network, or another format version.
    """
    try:
        payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    except OSError:
        raise
    except Exception as exc:  # torch raises many types for a file that is no checkpoint
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ScaleFreeError(f"{path} is not a scale-free recall checkpoint: {reason}") from exc
    return checked_payload(payload, path)


def checked_payload(payload: Any, source: str | Path) -> dict[str, Any]:
    """``payload``, data already read from ``source``, once it is known to be a checkpoint of
    this network in this format version.

    Raises:
        ScaleFreeError: not a checkpoint of this network, or another format version.
    """
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ScaleFreeError(f"{source} is not a scale-free recall checkpoint")
    if payload.get("format_version") != CHECKPOINT_VERSION:
        raise ScaleFreeError(f"{source}: format version {payload.get('format_version')}, "
                             f"expected {CHECKPOINT_VERSION}")
    return payload


def route_of_checkpoint(payload: dict[str, Any]) -> RouteConfig:
    """The coarse route a checkpoint's network was trained to follow (the default route for
    one trained without it, or before the block side was a setting)."""
    block = payload.get("train_config", {}).get("route_block_cells", RouteConfig.block_cells)
    return RouteConfig(block_cells=int(block))


def network_of_checkpoint(payload: dict[str, Any]) -> ScaleFreeRecallNet:
    """The trained network of a checkpoint's payload (:func:`load_checkpoint`), in eval
    mode."""
    net = ScaleFreeRecallNet(config_from_dict(NetworkConfig, payload["network_config"]))
    net.load_state_dict(payload["state_dict"])
    return net.eval()


def load_network(path: str | Path) -> ScaleFreeRecallNet:
    """The trained network of a checkpoint file, in eval mode."""
    return network_of_checkpoint(load_checkpoint(path))


def train(data: TrainingData, network: NetworkConfig, config: TrainConfig, out_dir: Path,
          resume: Path | None = None, progress: bool = True,
          stop_after: int | None = None, init: Path | None = None) -> dict[str, Any]:
    """Train (or continue) a network on ``data``; returns the latest epoch's metrics.

    ``stop_after`` ends the run after that epoch (a time budget): ``resume`` with the run's
    ``last.pt`` continues it exactly where it stopped. ``init`` fine-tunes: a new run that
    starts from a checkpoint's weights (the same network config) and, when it is a
    ``last.pt``, keeps its DAgger episodes; a fresh optimiser and schedule.
    """
    if data.step_cells != network.step_cells:
        raise ScaleFreeError(f"the data's episodes step {data.step_cells} cells, the network "
                             f"{network.step_cells}")
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    net = ScaleFreeRecallNet(network)
    optimiser = torch.optim.Adam(net.parameters(), lr=config.learning_rate,
                                 weight_decay=config.weight_decay)
    masks = [m.blocked() for m in data.maps]
    shapes = [(int(b.shape[0]), int(b.shape[1])) for b in masks]
    # with the symmetries, index m of the bank is still map m itself (the identity comes first)
    bank = symmetric_bank(masks, network) if config.symmetries else \
        PyramidBank(masks, network.pool_factors, network.view_cells)
    episodes = route_aims(data.episodes, data.maps, data.config, RouteConfig(
        block_cells=config.route_block_cells)) if config.coarse_route else data.episodes
    dagger = EpisodeSet.empty()
    first_epoch = 0
    metrics: dict[str, Any] = {}
    if init is not None and resume is None:
        state = load_checkpoint(init)
        shape = config_from_dict(NetworkConfig, state["network_config"])
        if dataclasses.replace(shape, free_steps=network.free_steps) != network:
            raise ScaleFreeError(f"{init} holds another network shape than this run's")
        net.load_state_dict(state["state_dict"])
        if "dagger" in state:
            dagger = EpisodeSet.from_arrays({k: v.numpy() for k, v in state["dagger"].items()})
    if resume is not None:
        state = load_checkpoint(resume)
        net.load_state_dict(state["state_dict"])
        optimiser.load_state_dict(state["optimizer"])
        dagger = EpisodeSet.from_arrays({k: v.numpy() for k, v in state["dagger"].items()})
        first_epoch = int(state["epoch"]) + 1
        metrics = dict(state["metrics"])
    log_path = out_dir / "log.csv"
    if first_epoch == 0:
        with open(log_path, "w", newline="") as f:
            csv.writer(f).writerow(["epoch", "episodes", "steps", "loss", "dagger_reached",
                                    "seconds"])
    last_epoch = config.epochs - 1 if stop_after is None else min(stop_after,
                                                                   config.epochs - 1)
    for epoch in range(first_epoch, last_epoch + 1):
        t0 = time.perf_counter()
        rng = np.random.default_rng([config.seed, epoch])
        reached = float("nan")
        if epoch >= config.dagger_from_epoch:
            new, reached = dagger_round(net, data, bank, config, rng, progress)
            dagger = dagger.joined(new)
        current = episodes.joined(dagger)
        for group in optimiser.param_groups:       # cosine decay to a tenth over the epochs
            group["lr"] = config.learning_rate * (0.55 + 0.45 * math.cos(
                math.pi * epoch / max(config.epochs - 1, 1)))
        net.train()
        total, weight = 0.0, 0
        batches = epoch_batches(current.lengths, config.batch_episodes, rng)
        bar = tqdm(batches, desc=f"epoch {epoch}", disable=not progress, leave=False)
        for chosen in bar:
            if config.symmetries:
                drawn = transformed_episodes(current, chosen,
                                             rng.integers(0, 8, size=len(chosen)), shapes)
                batch = batch_tensors(bank, drawn, np.arange(len(chosen)), network.step_cells)
            else:
                batch = batch_tensors(bank, current, chosen, network.step_cells)
            loss = sequence_loss(net, batch)
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip)
            optimiser.step()
            steps = int(batch["mask"].sum())
            total += float(loss.detach()) * steps
            weight += steps
            bar.set_postfix(loss=f"{total / weight:.4f}")
        seconds = time.perf_counter() - t0
        metrics = {"epoch": epoch, "loss": total / max(weight, 1),
                   "dagger_reached": reached, "episodes": len(current),
                   "steps": current.steps}
        with open(log_path, "a", newline="") as f:
            csv.writer(f).writerow([epoch, len(current), current.steps,
                                    f"{metrics['loss']:.6f}", f"{reached:.4f}",
                                    f"{seconds:.1f}"])
        save_checkpoint(out_dir / "model.pt", net, data.config, config, epoch, metrics)
        save_checkpoint(out_dir / "last.pt", net, data.config, config, epoch, metrics, {
            "optimizer": optimiser.state_dict(),
            "dagger": {k: torch.from_numpy(np.ascontiguousarray(v))
                       for k, v in dagger.arrays().items()}})
    return metrics
