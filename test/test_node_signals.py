"""The nodes stop on SIGINT even when started in the background of a script.

A non-interactive shell starts ``node &`` with SIGINT ignored; `kill -INT` (what the README's
tour, scripts and launchers send) must still stop the node, as Ctrl-C does in a terminal.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.usefixtures("fresh_install")  # the installed nodes run

NODES = {
    "planner_node": ["--ros-args", "-p", f"model_path:={ROOT / 'models' / 'paper'}"],
    "dataset_builder_node": ["--ros-args", "-p", "data_root:=data"],
}


def _start_ignoring_sigint(name: str, args: list[str], cwd: Path,
                           log_path: Path) -> subprocess.Popen:
    exe = ROOT / "install" / "lstm_planner_ros" / "lib" / "lstm_planner_ros" / name
    if not exe.is_file():
        pytest.fail(f"{exe} does not exist: run `make build` first")
    log = log_path.open("w")
    # What bash does to a background job when job control is off.
    return subprocess.Popen([sys.executable, str(exe), *args], cwd=cwd, stdout=log,
                            stderr=subprocess.STDOUT, env=dict(os.environ),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))


def _wait_for_text(log_path: Path, text: str, proc: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in log_path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    pytest.fail(f"no {text!r} in the node's output:\n{log_path.read_text(errors='replace')}")


@pytest.mark.parametrize("name", sorted(NODES))
def test_node_started_with_sigint_ignored_stops_on_sigint(name, tmp_path):
    log_path = tmp_path / f"{name}.log"
    proc = _start_ignoring_sigint(name, NODES[name], tmp_path, log_path)
    try:
        _wait_for_text(log_path, "ready:", proc, timeout_s=60)
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{name} ignored SIGINT:\n{log_path.read_text(errors='replace')}")
        assert code == 0, log_path.read_text(errors="replace")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
