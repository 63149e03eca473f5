"""dataset_client against a real dataset_builder_node over DDS: both run from install/.

The node listens on a remapped map topic (``client_map``) so that maps latched by other tests
cannot reach it. One tiny build runs to completion; a longer one is interrupted with SIGINT (as
Ctrl-C does) after its first progress line, and the client must cancel it on the node.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from lstm_planner_ros.node_process import NodeProcess, installed_executable

# These tests run install/: fail at once when it does not carry the sources (conftest.py).
pytestmark = pytest.mark.usefixtures("fresh_install")
ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
TIMEOUT_S = 60.0


@pytest.fixture(scope="module")
def builder(tmp_path_factory: pytest.TempPathFactory) -> Iterator[NodeProcess]:
    """dataset_builder_node, running for the module's tests."""
    log = tmp_path_factory.mktemp("logs") / "dataset_builder_node.log"
    root = tmp_path_factory.mktemp("data_root")
    proc = NodeProcess(installed_executable(INSTALL, "dataset_builder_node"),
                       ["--ros-args", "-r", "map:=client_map", "-p", f"data_root:={root}"],
                       log)
    proc.data_root = root  # type: ignore[attr-defined]
    yield proc
    status = proc.close(timeout_s=30.0)
    assert status == 0, f"node did not exit cleanly ({status}):\n{proc.output()}"


def _client(*args: str) -> list[str]:
    return [str(installed_executable(INSTALL, "dataset_client")), *args]


def test_dataset_client_builds_and_shows_progress(builder, tmp_path):
    out = builder.data_root / "tiny"
    res = subprocess.run(_client("--name", "tiny", "--maps", "2", "--pairs", "4",
                                 "--teacher", "shortest_clearance", "--workers", "1",
                                 "--seed", "5", "--no-progress", "--timeout", "30"),
                         capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert res.returncode == 0, res.stdout + res.stderr + builder.output()[-2000:]
    assert "maps 2/2, paths 8" in res.stdout  # the last feedback line
    assert res.stdout.strip().splitlines()[-1].startswith("done: 2 maps")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True


def test_dataset_client_rejects_negative_counts_before_sending(tmp_path):
    res = subprocess.run(_client("--name", "x", "--maps", "-1"),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 1 and "--maps must be >= 0" in res.stderr


def test_dataset_client_without_server_says_so(tmp_path, spare_domain_id):
    # A domain where no builder runs.
    env = dict(os.environ, ROS_DOMAIN_ID=str(spare_domain_id))
    res = subprocess.run(_client("--name", "x", "--timeout", "1"),
                         capture_output=True, text=True, timeout=60, env=env)
    assert res.returncode == 2 and "not found within 1 s" in res.stderr


def test_ctrl_c_cancels_the_build_on_the_node(builder, tmp_path):
    out = builder.data_root / "long"
    proc = subprocess.Popen(_client("--name", "long", "--maps", "200", "--pairs", "20",
                                    "--teacher", "shortest_clearance", "--workers", "1",
                                    "--no-progress", "--timeout", "30"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()  # blocks until the first progress line
        assert first.startswith("maps "), first + proc.stderr.read() if proc.stderr else first
        proc.send_signal(signal.SIGINT)
        rest, err = proc.communicate(timeout=TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, rest + err
    assert "cancelling" in err and "cancelled:" in rest, rest + err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is False  # stopped early; sent again, it would resume
