"""scripts/train_general.sh and scripts/train_paper.sh: a smoke run never touches the shipped
models, and the quick mode runs the whole pipeline with every epoch setting reaching every
stage (slow: a couple of minutes)."""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ("train_general.sh", "train_paper.sh")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("script", SCRIPTS)
def test_quick_mode_refuses_to_ship(script):
    res = subprocess.run([str(ROOT / "scripts" / script)], cwd=ROOT, capture_output=True,
                         text=True, timeout=60, env=dict(os.environ, QUICK="1", SHIP="1"))
    assert res.returncode == 2 and "never shipped" in res.stderr


@pytest.mark.slow
def test_train_general_quick_writes_under_work_and_tunes_every_stage_as_told(tmp_path):
    shipped = {name: _digest(ROOT / "models" / name / "model.pt") for name in ("general",
                                                                             "paper")}
    work, data = tmp_path / "work", tmp_path / "data"
    env = dict(os.environ, QUICK="1", WORK=str(work), DATA=str(data), LSTM_EPOCHS="2",
               THREADS="1")
    res = subprocess.run([str(ROOT / "scripts" / "train_general.sh")], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-4000:]
    assert (work / "model" / "model.pt").is_file() and (work / "model" / "metrics.json").is_file()
    assert {n: _digest(ROOT / "models" / n / "model.pt") for n in shipped} == shipped
    # The LSTM stage and the three fine-tunes each ran LSTM_EPOCHS = 2 epochs.
    stages = re.findall(r"LSTM: best .* at epoch \d+; model (\S+)/model\.pt", res.stdout)
    assert [Path(s).name for s in stages] == ["lstm", "lstm_finetune", "lstm_finetune2",
                                              "lstm_finetune3"]
    for stage in stages:
        log = (Path(stage) / "learning_curve.csv").read_text().strip().splitlines()
        assert len(log) == 1 + 2, f"{stage}: {log}"  # header + one row per epoch
