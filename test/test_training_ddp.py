"""Path-LSTM training with torch.distributed: real torchrun jobs of 2 CPU processes (gloo)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import ddp_child
import pytest
import torch

from lstm_planner_core.checkpoint import read_checkpoint, save_checkpoint
from lstm_planner_core.dataset import DatasetConfig, build_dataset, load_dataset
from lstm_planner_core.environments import Box, environment_from_obstacles
from lstm_planner_core.expert import ExpertConfig, Teacher
from lstm_planner_core.training import load_recipe, train_lstm
from lstm_planner_core.training.ddp import DistributedError, init_from_env

from lstm_fixtures import tiny_cae_checkpoint

ROOT = Path(__file__).resolve().parents[1]
TEST = Path(__file__).resolve().parent


def _env() -> dict[str, str]:
    """The environment of a torchrun job: the sources under test first, one thread each."""
    paths = [str(ROOT / "src" / "lstm_planner_core"), str(TEST), os.environ.get("PYTHONPATH")]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p),
            "OMP_NUM_THREADS": "1"}


def _torchrun(*args: str) -> list[str]:
    return [sys.executable, "-m", "torch.distributed.run", "--standalone",
            "--nproc-per-node=2", *args]


def test_two_ddp_processes_follow_the_one_process_loss_curve(tmp_path):
    proc = subprocess.run(_torchrun(str(TEST / "ddp_child.py"), "ddp", str(tmp_path / "ddp")),
                          env=_env(), capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ddp = json.loads((tmp_path / "ddp" / "steps.json").read_text())
    one = ddp_child.run("one", tmp_path / "one")
    assert len(one) == len(ddp) == 20
    assert max(abs(a - b) for a, b in zip(one, ddp)) < 1e-5, (one, ddp)
    assert one[-1] < one[0]  # it trained
    # The one checkpoint writer's weights after 20 steps are the one process's.
    ours = read_checkpoint(tmp_path / "ddp" / "last.pt")["state_dict"]
    theirs = read_checkpoint(tmp_path / "one" / "last.pt")["state_dict"]
    for name, value in theirs.items():
        torch.testing.assert_close(ours[name], value, atol=1e-5, rtol=0)


def _dataset(root: Path) -> Path:
    """A small real dataset (2 maps, fast teacher) for the CLI."""
    out = root / "data"
    maps = [environment_from_obstacles((box,)).occupancy
            for box in (Box(-0.2, -0.6, 0.2, 0.6), Box(-0.6, -0.2, 0.6, 0.2))]
    cfg = DatasetConfig(pairs_per_map=60, pair_sampling="anywhere", node_filter="resample",
                        resample_nodes=6, workers=1, seed=5,
                        expert=ExpertConfig(teacher=Teacher.SHORTEST_CLEARANCE))
    assert build_dataset(out, cfg, maps=maps, show_progress_bar=False).ok
    return out


_RECIPE = ("lstm:\n  model: {code_hidden: 16, path_hidden: 16, hidden_size: 32}\n"
           "  epochs: 4\n  batch_size: 4\n  learning_rate: 0.01\n  val_fraction: 0.1\n"
           "  num_threads: 1\n  plot_every: 1000\n")


def _rank_pid(out: Path, rank: int) -> int | None:
    """PID of the first-generation worker of ``rank`` training into ``out``."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if str(out).encode() not in (entry / "cmdline").read_bytes():
                continue
            env = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"RANK={rank}".encode() in env and b"TORCHELASTIC_RESTART_COUNT=0" in env:
            return int(entry.name)
    return None


def _curve(run: Path) -> list[dict[str, float]]:
    with open(run / "learning_curve.csv", newline="", encoding="utf-8") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def test_cli_nproc_2_resumes_after_sigkill_of_a_rank_to_the_one_process_run(tmp_path):
    data = _dataset(tmp_path)
    save_checkpoint(tiny_cae_checkpoint(), tmp_path / "cae.pt")
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(_RECIPE)
    run = tmp_path / "run"
    command = [sys.executable, "-m", "lstm_planner_core.cli", "train", "lstm", "--config",
               str(recipe), "--data", str(data), "--cae", str(tmp_path / "cae.pt"), "--out",
               str(run), "--no-progress", "--nproc", "2", "--max-restarts", "1"]
    proc = subprocess.Popen(command, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    killed = None
    try:
        deadline = time.monotonic() + 120
        while killed is None and time.monotonic() < deadline and proc.poll() is None:
            if (run / "last.pt").is_file():  # epoch 1 is checkpointed: kill rank 1 now
                pid = _rank_pid(run, 1)
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                    killed = pid
            time.sleep(0.01)
        log, _ = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "rank 1 was not found running"
    assert proc.returncode == 0, log[-3000:]
    assert "LSTM: best val free rate" in log
    assert read_checkpoint(run / "last.pt")["resume"]["epoch"] == 3   # all 4 epochs done
    # The resumed 2-process run follows the uninterrupted one-process run.
    config = load_recipe(recipe).lstm
    cae = read_checkpoint(tmp_path / "cae.pt")
    train_lstm(load_dataset(data), cae, config, tmp_path / "one", progress=False,
               log_epochs=False)
    ours, theirs = _curve(run), _curve(tmp_path / "one")
    assert [r["epoch"] for r in ours] == [1, 2, 3, 4]
    for a, b in zip(ours, theirs):
        assert abs(a["train_node_mse"] - b["train_node_mse"]) < 1e-5
        assert abs(a["val_node_error"] - b["val_node_error"]) < 1e-4


def test_ddp_outside_torchrun_is_a_clear_error(monkeypatch):
    for key in ("RANK", "WORLD_SIZE", "LOCAL_RANK"):
        monkeypatch.delenv(key, raising=False)
    with pytest.raises(DistributedError, match="torchrun"):
        init_from_env(ddp_child.recipe())
