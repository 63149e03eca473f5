"""Dataset builds killed with SIGKILL at random moments, and hostile model files.

SIGKILL: ``lstm-planner dataset build`` with two spawned workers is killed (``kill -9``, no
chance to clean up) at seeded random moments; 5 s later no process it started may be alive
(workers, the multiprocessing resource tracker), and the build resumed to the end must be
byte-identical (manifest and every shard) to one that was never interrupted. Processes are
found by a marker in their environment, which every descendant inherits.

Model files: random bytes, a pickle that would run a command, a torch archive holding a
foreign object, an empty and a truncated file are refused by the CLI and by the planner node
with "not a checkpoint of this project", never advising ``weights_only=False``, and never
running anything.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

# These tests run install/: fail at once when it does not carry the sources (conftest.py).
pytestmark = pytest.mark.usefixtures("fresh_install")
ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
CLI = INSTALL / "lstm_planner_core" / "lib" / "lstm_planner_core" / "lstm-planner"
BUILD_ARGS = ["dataset", "build", "--random", "6", "--pairs", "40", "--teacher",
              "shortest_clearance", "--seed", "11", "--workers", "2", "--no-progress"]
MARKER = "LSTM_PLANNER_TEST_MARKER"


def _tagged_processes(tag: str) -> list[int]:
    """Live (not zombie) processes whose environment holds ``MARKER=tag``."""
    needle = f"{MARKER}={tag}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if needle not in (entry / "environ").read_bytes().split(b"\0"):
                continue
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue  # gone meanwhile, or not ours
        if state != "Z":
            found.append(int(entry.name))
    return found


def _build(out: Path, tag: str) -> subprocess.Popen:
    env = dict(os.environ, **{MARKER: tag})
    return subprocess.Popen([str(CLI), *BUILD_ARGS, "--out", str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _digest(directory: Path) -> dict[str, str]:
    """sha256 of every file of a dataset directory."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.iterdir()) if p.is_file()}


def _kill_and_count(out: Path, delay_s: float) -> tuple[int, int]:
    """Start a build, SIGKILL it after ``delay_s``; (its exit signal, survivors 5 s later)."""
    tag = uuid.uuid4().hex
    proc = _build(out, tag)
    time.sleep(delay_s)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    time.sleep(5.0)
    survivors = _tagged_processes(tag)
    for pid in survivors:  # do not leave them running, even when the test fails
        os.kill(pid, signal.SIGKILL)
    return proc.returncode, len(survivors)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    out = tmp_path_factory.mktemp("reference") / "data"
    proc = _build(out, uuid.uuid4().hex)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err.decode(errors="replace")
    return _digest(out)


def test_a_killed_build_leaves_no_worker_and_resumes_byte_identical(tmp_path, reference):
    out = tmp_path / "data"
    tag = uuid.uuid4().hex
    proc = _build(out, tag)
    deadline = time.monotonic() + 120
    # Kill once the workers are busy: the first shard is on disk.
    while not list(out.glob("shard_*.npz")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode(errors="replace")
        time.sleep(0.01)
    assert len(_tagged_processes(tag)) >= 3  # the builder, its workers, the tracker
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    time.sleep(5.0)
    survivors = _tagged_processes(tag)
    for pid in survivors:
        os.kill(pid, signal.SIGKILL)
    assert survivors == [], f"{len(survivors)} processes outlived the killed build"
    resumed = _build(out, uuid.uuid4().hex)
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err.decode(errors="replace")
    assert _digest(out) == reference


@pytest.mark.slow
def test_sigkill_at_random_moments(tmp_path, reference):
    rng = np.random.default_rng(18)
    out = tmp_path / "data"
    kills = []
    for delay in rng.uniform(0.3, 4.0, size=8):
        kills.append(_kill_and_count(out, float(delay)))
        if kills[-1][0] == 0:  # the build had finished before the kill: nothing left to kill
            break
    resumed = _build(out, uuid.uuid4().hex)
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err.decode(errors="replace")
    identical = _digest(out) == reference
    survivors = sum(s for _, s in kills)
    hits = sum(code == -signal.SIGKILL for code, _ in kills)
    print(f"FIGURE SIGKILL of builds at {hits} random moments (0.3-4 s after the start): "
          f"{survivors} surviving processes 5 s later; resumed dataset byte-identical to an "
          f"uninterrupted build: {identical}")
    assert hits >= 4, kills
    assert survivors == 0 and identical


# ---------------------------------------------------------------------- hostile model files

class _RunsCommand:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _hostile_models(directory: Path, marker: Path) -> dict[str, Path]:
    import torch
    files = {}
    rng = np.random.default_rng(0)
    for name, payload in (("random", rng.bytes(4096)), ("empty", b""),
                          ("pickle", pickle.dumps(_RunsCommand(marker)))):
        files[name] = directory / f"{name}.pt"
        files[name].write_bytes(payload)
    files["torch_archive"] = directory / "torch_archive.pt"
    torch.save({"format": "lstm-planner-checkpoint", "x": _RunsCommand(marker)},
               files["torch_archive"])
    good = directory / "good"
    from lstm_planner_ros.tiny_model import write_tiny_model
    write_tiny_model(good)
    files["truncated"] = directory / "truncated.pt"
    files["truncated"].write_bytes((good / "model.pt").read_bytes()[:700])
    return files


def _run_cli(args: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str]:
    """``lstm-planner ARGS`` in this process (an uncaught exception fails the test)."""
    from lstm_planner_core.cli import main
    try:
        code = main(args)
    except SystemExit as exc:  # argparse's usage errors
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


def test_hostile_model_files_are_refused_without_running_anything(tmp_path, capsys):
    marker = tmp_path / "code_ran"
    files = _hostile_models(tmp_path, marker)
    map_yaml = ROOT / "models" / "paper" / "maps" / "map_00.yaml"
    plan = ["plan", "--map", str(map_yaml), "--start", "-0.75", "0.75", "--goal", "0.8", "-0.8"]
    for name, path in files.items():
        code, err = _run_cli([*plan, "--model", str(path)], capsys)
        assert code == 2, (name, err)
        errors = [line for line in err.splitlines() if "error:" in line]
        assert len(errors) == 1, (name, err)
        assert "not a checkpoint of this project" in errors[0] \
            or "not an lstm-planner checkpoint" in errors[0], (name, errors[0])
        assert "weights_only" not in err, (name, err)
    # The console script itself, once: the same one line, no traceback.
    result = subprocess.run([str(CLI), *plan, "--model", str(files["pickle"])],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert "not a checkpoint of this project" in result.stderr
    assert not marker.exists(), "a model file ran code"


def test_planner_node_refuses_a_hostile_model_and_says_why(tmp_path):
    from lstm_planner_ros.node_process import NodeProcess, installed_executable
    marker = tmp_path / "code_ran"
    files = _hostile_models(tmp_path, marker)
    model_dir = tmp_path / "hostile_dir"
    model_dir.mkdir()
    (model_dir / "model.pt").write_bytes(files["pickle"].read_bytes())
    with NodeProcess(installed_executable(INSTALL, "planner_node"),
                     ["--ros-args", "-r", "__ns:=/hostile_model", "-p",
                      f"model_path:={model_dir}"], tmp_path / "node.log") as node:
        status = node.wait_exit(60.0)
        output = node.output()
    assert status == 1, output
    assert "not a checkpoint of this project" in output and "weights_only" not in output
    assert "Traceback" not in output
    assert not marker.exists()


# The CLI cases live here too: every malformed input gives one line and exit code 2.
_BAD_MAP_FILES = {
    "huge.pgm": b"P5\n20000 20000\n255\n" + bytes(64),
    "small.pgm": b"P5\n10 10\n255\n" + b"\xfe" * 100,
    "trunc.pgm": b"P5\n100 100\n255\n" + b"\xfe" * 10,
    "huge.yaml": b"image: huge.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    "res300.yaml": b"image: small.pgm\nresolution: 1e-300\norigin: [0, 0, 0]\n",
    "res45.yaml": b"image: small.pgm\nresolution: 1e-45\norigin: [0, 0, 0]\n",
    "far.yaml": b"image: small.pgm\nresolution: 0.05\norigin: [1e300, 0, 0]\n",
    "nan.yaml": b"image: small.pgm\nresolution: .nan\norigin: [0, 0, 0]\n",
    "list_image.yaml": b"image: [a, b]\nresolution: 0.05\norigin: [0, 0, 0]\n",
    "binary.yaml": bytes(range(256)) * 2,
    "deep.yaml": b"[" * 5000 + b"]" * 5000,
    "trunc.yaml": b"image: trunc.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    "not_image.yaml": b"image: not_image.yaml\nresolution: 0.05\norigin: [0, 0, 0]\n",
    "origin.yaml": b"image: small.pgm\nresolution: 0.05\norigin: 5\n",
    "thresholds.yaml": b"image: small.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: scale\n"
                       b"free_thresh: 0.5\noccupied_thresh: 0.5\n",
    "missing_image.yaml": b"image: nowhere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    "ok.yaml": b"image: small.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    "queries.csv": b"\xff\xfe not text",
}


def _bad_cli_inputs(d: Path) -> list[list[str]]:
    plan = ["plan", "--start", "0.1", "0.1", "--goal", "0.3", "0.3", "--map"]
    cases = [[*plan, str(d / name)] for name in _BAD_MAP_FILES if name.endswith(".yaml")
             and name != "ok.yaml"]
    ok = str(d / "ok.yaml")
    cases += [
        ["plan", "--map", ok, "--start", "nan", "0", "--goal", "0", "0"],
        ["plan", "--map", ok, "--queries", str(d / "queries.csv")],
        ["plan", "--map", ok, "--queries", str(d / "missing.csv")],
        [*plan, ok, "--max-map-cells", "0"],
        [*plan, ok, "--threads", "0"],
        [*plan, ok, "--attempts", "99"],
        [*plan, ok, "--robot-radius", "nan"],
        [*plan, ok, "--device", "tpu"],
        [*plan, ok, "--model", str(d / "no_model")],
        [*plan, str(d / "no_such.yaml")],
        [*plan, str(d)],
        ["dataset", "build", "--out", str(d / "ds"), "--maps", str(d), "--pairs", "2"],
        ["dataset", "build", "--out", str(d / "ds2"), "--random", "1", "--clearance", "-1"],
        ["dataset", "build", "--out", str(d / "ds3"), "--random", "1", "--pairs", "x"],
        ["dataset", "info", str(d)],
        ["maps", "generate", "--out", str(d / "maps"), "--size-cells", "3"],
        ["evaluate", "table3", "--model", str(d / "ok.yaml")],
        ["train", "lstm", "--data", str(d), "--out", str(d / "run"), "--cae",
         str(d / "ok.yaml")],
    ]
    return cases


def test_malformed_cli_inputs_give_one_line_and_exit_2(tmp_path, capsys):
    for name, payload in _BAD_MAP_FILES.items():
        (tmp_path / name).write_bytes(payload)
    cases = _bad_cli_inputs(tmp_path)
    tracebacks = 0
    for args in cases:
        try:
            code, err = _run_cli(args, capsys)
        except Exception:  # noqa: BLE001 - counted, then the test fails below
            tracebacks += 1
            raise
        assert code == 2, (args, code, err)
        errors = [line for line in err.splitlines() if "error:" in line]
        assert len(errors) == 1, (args, err)
    # The console script itself on the cases: one line, no traceback, exit 2.
    for args in (cases[0], ["plan", "--map", str(tmp_path / "res300.yaml"), "--start", "0",
                            "0", "--goal", "0", "0"]):
        result = subprocess.run([str(CLI), *args], capture_output=True, text=True, timeout=120)
        tracebacks += "Traceback" in result.stderr
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    print(f"FIGURE malformed CLI inputs: {len(cases)} cases, {tracebacks} tracebacks, every "
          "one exit code 2 with one error line")


def test_internal_errors_keep_their_traceback():
    # A bug (not bad input) must not be hidden behind a one-line message.
    code = ("import sys; from lstm_planner_core import cli\n"
            "def boom(args): raise ValueError('a bug, not bad input')\n"
            "p = cli.build_parser(); a = p.parse_args(['dataset', 'info', 'x'])\n"
            "a.func = boom\n"
            "cli.build_parser = lambda: type('P', (), {'parse_args': lambda s, v: a})()\n"
            "sys.exit(cli.main([]))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 1 and "Traceback" in result.stderr
    assert "ValueError: a bug, not bad input" in result.stderr
