"""The Makefile's contracts: `make bench` runs every benchmark script, `make test` (what CI
runs) runs the lint and type gate first, and every dependency is pinned."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _recipe(target: str) -> tuple[str, str]:
    """The prerequisites and the recipe (its tab-indented lines) of a Makefile target."""
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    match = re.search(rf"^{re.escape(target)}:(.*)\n((?:\t.*\n)*)", text, flags=re.MULTILINE)
    assert match is not None, f"no '{target}' target in the Makefile"
    return match.group(1), match.group(2)


def test_bench_runs_every_benchmark_script() -> None:
    _, recipe = _recipe("bench")
    scripts = sorted(p.name for p in (ROOT / "scripts").glob("bench_*.py"))
    assert scripts, "no scripts/bench_*.py found"
    missing = [name for name in scripts if f"scripts/{name}" not in recipe]
    assert not missing, f"make bench does not run {missing}"


def test_test_targets_run_the_lint_gate_first() -> None:
    for target in ("test", "test-all"):
        prerequisites, _ = _recipe(target)
        assert prerequisites.split()[:1] == ["lint"], f"'{target}' does not start with lint"
    _, lint = _recipe("lint")
    assert "ruff check" in lint and "mypy" in lint


def test_every_requirement_is_pinned() -> None:
    for name in ("requirements.txt", "requirements-ray.txt", "requirements-dev.txt"):
        for line in (ROOT / name).read_text(encoding="utf-8").splitlines():
            line = line.split("#", 1)[0].strip()
            if line:
                assert re.fullmatch(r"[A-Za-z0-9_.\-\[\]]+==[A-Za-z0-9_.+\-]+", line), \
                    f"{name}: '{line}' is not pinned to one version"
