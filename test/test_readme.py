"""The README's commands, taken from README.md itself so that they cannot drift.

- The blocks marked ``<!-- readme-test: NAME -->`` (the quick tour, the manual environment
  steps) run exactly as written, in order, with bash (-e: the first failing command fails the
  test) in a scratch copy of a checkout: links to this checkout's .venv, install/, scripts/,
  models/, src/ and test/, so every file the commands write lands in the scratch directory.
- Every other ``lstm-planner ...`` command the README shows (code blocks and table cells)
  must parse with the CLI's own parser, so a renamed or removed option fails here.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
from pathlib import Path

import pytest

from lstm_planner_core.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
LINKED = (".venv", "install", "scripts", "models", "src", "test")
MARKED_BLOCK = re.compile(r"<!-- readme-test: ([\w-]+) -->\s*\n```(bash|python)\n(.*?)\n```",
                          re.S)


def marked_blocks(text: str) -> dict[str, str]:
    """{name: source} of every block marked for this test (bash or Python)."""
    return {m.group(1): m.group(3) for m in MARKED_BLOCK.finditer(text)}


def shown_cli_commands(text: str) -> list[str]:
    """The argument strings of every ``lstm-planner`` command the README shows: backticked
    spans and code-block lines (continuations joined), after ``lstm-planner``."""
    found = [m.group(1) for m in re.finditer(r"`(?:scripts/with_env\.sh )?lstm-planner ([^`]+)`",
                                             text)]
    joined = re.sub(r"\\\n\s*", " ", text)
    for line in joined.splitlines():
        line = line.split("#", 1)[0]
        if "`" in line:
            continue
        m = re.search(r"(?:^|\s)lstm-planner ([^;&|]+)", line)
        if m:
            found.append(m.group(1))
    return [f.strip() for f in found
            if "--help" not in f and not re.search(r"\b[A-Z]{3,}\b", f)]


def scratch_checkout(tmp_path: Path) -> Path:
    """A directory that looks like a checkout after `make setup`; outputs stay in it."""
    root = tmp_path / "clone"
    root.mkdir()
    for name in LINKED:
        (root / name).symlink_to(ROOT / name)
    return root


def run_block(source: str, cwd: Path, timeout_s: float,
              domain_id: int) -> subprocess.CompletedProcess:
    # A ROS domain of the block's own (conftest's spare_domain_id): the block's nodes and
    # clients must not meet a node another test left running.
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    return subprocess.run(["bash", "-eo", "pipefail", "-c", source], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout_s, env=env)


TEXT = README.read_text(encoding="utf-8")
BLOCKS = marked_blocks(TEXT)


def test_readme_has_the_marked_blocks():
    assert {"quick-tour", "environment", "python-api"} <= set(BLOCKS)


def test_readme_python_example_runs_as_written(tmp_path):
    clone = scratch_checkout(tmp_path)
    script = clone / "example.py"
    script.write_text(BLOCKS["python-api"] + "\n", encoding="utf-8")
    res = subprocess.run([str(ROOT / "scripts" / "with_env.sh"), "python", str(script)],
                         cwd=clone, capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:]
    assert re.fullmatch(r"SUCCESS (direct|network|search) \(\d+, 2\)\n", res.stdout), res.stdout


@pytest.mark.parametrize("args", shown_cli_commands(TEXT))
def test_every_cli_command_in_the_readme_parses(args):
    try:
        parsed = build_parser().parse_args(shlex.split(args))
    except SystemExit as exc:
        pytest.fail(f"`lstm-planner {args}` does not parse (exit {exc.code})")
    assert getattr(parsed, "func", None) is not None, args


# The tour trains and evaluates models and runs two nodes: minutes on a busy 2-core machine, so
# it has its own pytest timeout, above the block's.
@pytest.mark.timeout(960)
@pytest.mark.usefixtures("fresh_install")  # the blocks run the installed nodes
def test_readme_quick_tour_runs_as_written(tmp_path, spare_domain_id):
    clone = scratch_checkout(tmp_path)
    res = run_block(BLOCKS["quick-tour"], clone, timeout_s=900, domain_id=spare_domain_id)
    assert res.returncode == 0, f"stdout:\n{res.stdout[-4000:]}\nstderr:\n{res.stderr[-4000:]}"
    plan = json.loads(next(line for line in res.stdout.splitlines() if line.startswith("{")))
    assert plan["status"] == "SUCCESS" and plan["path"][0] == [-0.75, 0.75]
    for produced in ("out/tour/plan.png", "out/tour/demo/plan.png", "maps/tour/sheet.png",
                     "data/tour/manifest.json",
                     "runs/tour/cae/model.pt", "runs/tour/lstm/model.pt",
                     "runs/tour/eval/table3.csv", "runs/tour/eval_paper/table3.csv",
                     "benchmark/tour/benchmark.md", "benchmark/tour/benchmark.png",
                     "data/tour_ros/manifest.json"):
        assert (clone / produced).is_file(), produced
    assert json.loads((clone / "data/tour_ros/manifest.json").read_text())["complete"] is True
    assert "done: 2 maps" in res.stdout  # dataset_client's last line
    # demo planned with the installed shipped model on the installed shipped map.
    assert re.search(r"map: \S*share/lstm_planner_models/paper/maps/map_00\.yaml", res.stdout)
    assert re.search(r"shipped model \S*share/lstm_planner_models/scale_free", res.stdout)
    # The paper model on its own maps, network only: the tour's 100 pairs a map all but solve.
    summary = json.loads((clone / "runs/tour/eval_paper/summary.json").read_text())
    assert summary["table3"]["mean_success_rate"] > 0.95


@pytest.mark.usefixtures("fresh_install")
def test_readme_environment_steps_put_the_commands_on_path(tmp_path, spare_domain_id):
    clone = scratch_checkout(tmp_path)
    res = run_block(BLOCKS["environment"] + "\ncommand -v planner_node demo dataset_client",
                    clone, timeout_s=300, domain_id=spare_domain_id)
    assert res.returncode == 0, res.stderr[-3000:]
    assert '"status": "SUCCESS"' in res.stdout
    assert len([line for line in res.stdout.splitlines() if line.startswith("/")]) == 3
