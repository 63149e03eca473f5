"""Drive the nodes from outside, over real DDS: for the tests and the latency benchmark.

- :class:`NodeProcess` runs an installed node (``install/lstm_planner_ros/lib/...``) as a
  subprocess, its output in a log file, stopped with SIGINT (then SIGKILL) on close.
- :class:`RosoutWatcher` collects /rosout lines of named nodes and waits for one.
- :func:`spin_until` (from cli_common) spins a node until a condition holds, with a timeout.
- :func:`write_tiny_model` saves an untrained, seeded tiny CAE + LSTM model directory, which is
  enough to exercise the nodes (the planner's repair makes its paths valid).
"""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from lstm_planner_ros.cli_common import spin_until

# Like rcl's rosout publisher (transient_local, depth 1000): lines logged before this reader
# matched the node's writer (a node's first lines) are still received.
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def installed_executable(install_dir: Path, name: str,
                         package: str = "lstm_planner_ros") -> Path:
    """``install/<package>/lib/<package>/<name>``, where ``ros2 run`` finds it.

    Raises:
        FileNotFoundError: not built (run ``make build``).
    """
    path = Path(install_dir) / package / "lib" / package / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: run `make build` first")
    return path


class NodeProcess:
    """One node run as a subprocess with its output captured to a file."""

    def __init__(self, executable: Path, args: Sequence[str], log_path: Path,
                 env: dict[str, str] | None = None) -> None:
        """Start ``executable args...``; stdout and stderr go to ``log_path``."""
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log: IO[bytes] = open(self.log_path, "wb")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen([str(executable), *args], stdout=self._log,
                                     stderr=subprocess.STDOUT,
                                     env=dict(os.environ if env is None else env))

    def output(self) -> str:
        """Everything the process wrote so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def wait_exit(self, timeout_s: float) -> int | None:
        """The exit status once the process ends within ``timeout_s``, else None."""
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def close(self, timeout_s: float = 10.0) -> int | None:
        """Stop the process like Ctrl-C does (SIGINT), SIGKILL if it lingers; its status."""
        status: int | None = self.proc.poll()
        if status is None:
            self.proc.send_signal(signal.SIGINT)
            status = self.wait_exit(timeout_s)
            if status is None:
                self.proc.kill()
                status = self.wait_exit(timeout_s)
        self._log.close()
        return status

    def __enter__(self) -> "NodeProcess":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RosoutWatcher:
    """Collects /rosout messages of some nodes and waits for a line containing a text."""

    def __init__(self, node: Node, names: Sequence[str] | None = None) -> None:
        """Subscribe on ``node``; keep messages whose logger name is in ``names`` (or all)."""
        self.node = node
        self.names = set(names) if names else None
        self.lines: list[Log] = []
        node.create_subscription(Log, "/rosout", self._on_log, ROSOUT_QOS)

    def _on_log(self, msg: Log) -> None:
        if self.names is None or msg.name in self.names:
            self.lines.append(msg)

    def mark(self) -> int:
        """A position: :meth:`wait_for` with ``since`` only looks at lines after it."""
        return len(self.lines)

    def wait_for(self, text: str, timeout_s: float, since: int = 0,
                 name: str | None = None) -> Log | None:
        """The first line after ``since`` (of node ``name``) containing ``text``, or None."""
        found: list[Log] = []

        def hit() -> bool:
            for msg in self.lines[since:]:
                if text in msg.msg and (name is None or msg.name == name):
                    found.append(msg)
                    return True
            return False

        spin_until(self.node, hit, timeout_s)
        return found[0] if found else None


def write_tiny_model(model_dir: Path, seed: int = 0) -> Path:
    """Save an untrained tiny CAE + LSTM as a model directory (``model_dir/model.pt``)."""
    import torch

    from lstm_planner_core.checkpoint import (
        MODEL_FILE,
        Provenance,
        cae_checkpoint_dict,
        lstm_checkpoint_dict,
        save_checkpoint,
    )
    from lstm_planner_core.networks import CAE, CAEConfig, PathLSTM, PathLSTMConfig

    torch.manual_seed(seed)
    cae = CAE(CAEConfig(channels=(2, 2, 3)))
    lstm = PathLSTM(PathLSTMConfig(code_size=cae.config.code_size, code_hidden=8,
                                   path_hidden=8, hidden_size=8, num_layers=1))
    # Plain strings only: the checkpoint is read back with weights_only=True.
    provenance = Provenance(command="lstm_planner_ros.harness.write_tiny_model",
                            versions={"torch": str(torch.__version__)})
    cae_dict = cae_checkpoint_dict(cae, provenance=provenance)
    save_checkpoint(lstm_checkpoint_dict(lstm, cae_dict, provenance=provenance),
                    Path(model_dir) / MODEL_FILE)
    return Path(model_dir)
