"""One process of the DDP equivalence test (run by torchrun, or plainly for one process).

Trains the tiny recipe of :func:`recipe` on :func:`samples` and writes, from the writer, the
global batch loss of every step to ``OUT/steps.json``. Usage: ``ddp_child.py ddp|one OUT``.
"""

import json
import sys
from pathlib import Path

import numpy as np

from lstm_planner_core.dataset import resample_path
from lstm_planner_core.training import OneProcess, train_lstm
from lstm_planner_core.training.ddp import DDPContext, init_from_env, train_lstm_ddp

from lstm_fixtures import FakeMapSamples, fake_samples, tiny_cae_checkpoint, tiny_config

EPOCHS = 4   # 5 steps an epoch: 20 steps


def samples() -> list[FakeMapSamples]:
    """The tiny maps, the second map's paths resampled to 8 nodes: a batch then mixes path
    lengths, so the ranks' shares of a batch's path steps differ."""
    first, second = fake_samples(n=64)
    longer = np.stack([resample_path(p, 8) for p in second.paths]).astype(np.float32)
    return [first, FakeMapSamples(second.occupancy, second.obstacles, second.starts,
                                  second.goals, longer)]


def recipe():
    return tiny_config(epochs=EPOCHS, batch_size=24)


def _recording(base):
    class Recording(base):
        steps: list[float] = []

        def loss(self, *args, **kwargs):
            loss, parts = super().loss(*args, **kwargs)
            self.steps.append(parts["node_mse"])
            return loss, parts
    return Recording


def run(mode: str, out: Path) -> list[float]:
    """Train; the global batch loss of each step."""
    config = recipe()
    if mode == "ddp":
        joined, config = init_from_env(config)
        context = _recording(DDPContext)(joined.rank, joined.world_size, joined.device)
        train_lstm_ddp(samples(), tiny_cae_checkpoint(), config, out, progress=False,
                       context=context)
    else:
        context = _recording(OneProcess)()
        train_lstm(samples(), tiny_cae_checkpoint(), config, out, progress=False,
                   log_epochs=False, parallel=context)
    if context.is_writer:
        (out / "steps.json").write_text(json.dumps(context.steps))
    return context.steps


if __name__ == "__main__":
    run(sys.argv[1], Path(sys.argv[2]))
    if sys.argv[1] == "ddp":
        import torch.distributed as dist
        dist.destroy_process_group()
