"""Shared helpers of the network tests: a tiny stand-in dataset and a tiny trained model.

The stand-in has the fields of ``dataset.MapSamples`` (occupancy, obstacles, starts, goals,
paths) on two paper-frame maps whose expert paths go around one box through opposite corners,
so the LSTM must read the map code to recall the right one.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lstm_planner_core.checkpoint import PathModel, Provenance, cae_checkpoint_dict, load_model
from lstm_planner_core.environments import (
    GOAL_REGION,
    START_REGION,
    Box,
    environment_from_obstacles,
)
from lstm_planner_core.networks import CAE, CAEConfig, PathLSTM, PathLSTMConfig
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.recall import RecallConfig
from lstm_planner_core.training import LSTMTrainConfig, lstm_loss, prepare_lstm_data, train_lstm

torch.set_num_threads(1)

TINY_LSTM = PathLSTMConfig(code_hidden=16, path_hidden=16, hidden_size=32)
TINY_RESIDUAL = PathLSTMConfig(code_hidden=16, path_hidden=16, hidden_size=32, bias=True,
                               output_mode="residual")
TINY_RECALL = RecallConfig(goal_threshold=0.1, max_steps=12)


@dataclass(frozen=True, eq=False)
class FakeMapSamples:
    """Same fields as ``dataset.MapSamples``."""

    occupancy: OccupancyMap
    obstacles: tuple[Box, ...]
    starts: np.ndarray
    goals: np.ndarray
    paths: np.ndarray


def fake_samples(n: int = 60, seed: int = 0) -> list[FakeMapSamples]:
    """Two maps, ``n`` paths each, 5 nodes ``[n, 5, 2]``, collision-free by construction."""
    rng = np.random.default_rng(seed)
    layouts = [((Box(-0.2, -0.2, 0.2, 0.2),), (-0.75, -0.75)),
               ((Box(-0.4, -0.1, 0.3, 0.3),), (0.75, 0.75))]
    out = []
    for boxes, corner in layouts:
        env = environment_from_obstacles(boxes)
        s, g = START_REGION.sample(rng, n), GOAL_REGION.sample(rng, n)
        w = np.broadcast_to(np.asarray(corner), s.shape)
        paths = np.stack([s, (s + w) / 2, w, (w + g) / 2, g], axis=1).astype(np.float32)
        out.append(FakeMapSamples(env.occupancy, boxes, s.astype(np.float32),
                                  g.astype(np.float32), paths))
    return out


def tiny_cae_checkpoint(seed: int = 0) -> dict:
    """An untrained (random, seeded) paper CAE's checkpoint dict."""
    torch.manual_seed(seed)
    return cae_checkpoint_dict(CAE(CAEConfig()).eval())


def tiny_cae_model() -> CAE:
    """The CAE of :func:`tiny_cae_checkpoint`."""
    from lstm_planner_core.checkpoint import cae_from_dict
    return cae_from_dict(tiny_cae_checkpoint()).model


def tiny_config(epochs: int = 3, **kwargs) -> LSTMTrainConfig:
    """A seconds-long LSTM training recipe."""
    base = dict(model=TINY_LSTM, epochs=epochs, batch_size=20, learning_rate=1e-2,
                val_fraction=0.1, num_threads=1, seed=0, plot_every=1000, recall=TINY_RECALL)
    base.update(kwargs)
    return LSTMTrainConfig(**base)


@functools.lru_cache(maxsize=1)
def _trained(out_dir: str) -> str:
    config = tiny_config(epochs=80, model=TINY_RESIDUAL, extra_goal_steps=2)
    train_lstm(fake_samples(), tiny_cae_checkpoint(), config, out_dir, progress=False,
               command="test")
    return out_dir


def tiny_trained_model(tmp_root: Path) -> PathModel:
    """A tiny residual LSTM trained on :func:`fake_samples` (once per test session, ~4 s); it
    reaches the goal on those maps with :data:`TINY_RECALL`."""
    return load_model(_trained(str(tmp_root / "tiny_model")))


def overfit_one_batch(config: LSTMTrainConfig, steps: int, samples=None
                      ) -> tuple[PathLSTM, float, float]:
    """Train a fresh ``config.model`` LSTM (seed 0) closed loop on all the paths of
    ``samples`` (default ``fake_samples(n=12)``) as one batch for ``steps`` Adam steps.

    Returns:
        The network, the first step's loss and the last step's loss.
    """
    samples = fake_samples(n=12) if samples is None else samples
    data = prepare_lstm_data(samples, tiny_cae_model(), config)   # seeded: whatever ran before
    torch.manual_seed(0)
    lstm = PathLSTM(config.model)
    opt = torch.optim.Adam(lstm.parameters(), lr=1e-2)
    idx = torch.arange(data.paths.shape[0])
    first = None
    for _ in range(steps):
        loss, _ = lstm_loss(lstm, data, idx, config, 0.0, None)
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    return lstm, first, float(loss.detach())


def random_model(config: PathLSTMConfig = TINY_LSTM, seed: int = 0) -> PathModel:
    """An untrained model (seeded) for shape and equivalence tests."""
    torch.manual_seed(seed)
    return PathModel(cae=CAE().eval(), lstm=PathLSTM(config).eval(), metrics={},
                     data_manifest="", provenance=Provenance())
