"""Where the shipped models live and how they are found: one copy in the data package
src/lstm_planner_models (installed to its share/), the checkout's models/<name> linking to it,
and the core's lookup of installed prefixes."""

from __future__ import annotations

import json
import os
import runpy
from pathlib import Path

from lstm_planner_core.models import (
    MODELS_PACKAGE,
    SHIPPED_MODEL_NAMES,
    choose_model,
    default_model_dir,
    installed_models_roots,
    scale_free_beats_general,
)

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = ROOT / "src" / MODELS_PACKAGE


def test_checkout_models_link_into_the_data_package():
    for name in SHIPPED_MODEL_NAMES:
        link = ROOT / "models" / name
        assert link.is_symlink() and not Path(os.readlink(link)).is_absolute()
        assert link.resolve() == (PACKAGE_DIR / name).resolve()
        assert (link / "model.pt").is_file() and (link / "MODEL_CARD.md").is_file()


def test_data_package_installs_every_file_of_every_model(monkeypatch):
    monkeypatch.chdir(PACKAGE_DIR)
    import setuptools
    captured = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kw: captured.update(kw))
    runpy.run_path(str(PACKAGE_DIR / "setup.py"), run_name="__main__")
    installed = {str(Path(target) / Path(src).name)
                 for target, sources in captured["data_files"] for src in sources}
    for name in SHIPPED_MODEL_NAMES:
        for path in (PACKAGE_DIR / name).rglob("*"):
            if path.is_file() and not path.name.startswith("."):
                rel = path.relative_to(PACKAGE_DIR)
                assert str(Path("share") / MODELS_PACKAGE / rel) in installed, rel


def test_installed_roots_come_from_ament_prefix_path_in_order(tmp_path):
    first, second, bare = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for prefix in (first, second):
        (prefix / "share" / MODELS_PACKAGE).mkdir(parents=True)
    bare.mkdir()
    value = os.pathsep.join([str(second), str(bare), "", str(first), str(second)])
    assert installed_models_roots(value) == [second / "share" / MODELS_PACKAGE,
                                             first / "share" / MODELS_PACKAGE]
    assert installed_models_roots("") == []


def test_default_model_dir_falls_back_to_an_installed_prefix(tmp_path):
    root = tmp_path / "share" / MODELS_PACKAGE
    (root / "paper").mkdir(parents=True)
    assert default_model_dir([tmp_path / "nowhere", root]) == root / "paper"
    assert default_model_dir([tmp_path / "nowhere"]) == tmp_path / "nowhere" / "paper"


def _scale_free_metrics(path: Path, real: tuple[float, float], cs_cg: tuple[float, float],
                        anywhere: tuple[float, float] | None) -> None:
    """A scale-free metrics.json: (own, general's) for each figure the rule compares."""
    own = {"movingai_summary": {"solved_8_mean": real[0]},
           "paper_like_heldout": {"network_only_success": cs_cg[0]}}
    base = {"model": "models/general", "movingai_summary": {"solved_8_mean": real[1]},
            "paper_like_heldout": {"network_only_success": cs_cg[1]}}
    if anywhere is not None:
        own["paper_like_heldout_anywhere"] = {"network_only_success": anywhere[0]}
        base["paper_like_heldout_anywhere"] = {"network_only_success": anywhere[1]}
    path.write_text(json.dumps({**own, "baseline": base}))


def test_scale_free_is_the_default_only_when_better_on_real_maps_and_no_worse_on_paper_like(
        tmp_path):
    root = tmp_path / "models"
    for name in ("paper", "general", "scale_free"):
        (root / name).mkdir(parents=True)
    (root / "general" / "model.pt").write_bytes(b"x")
    (root / "general" / "metrics.json").write_text(json.dumps(
        {"unseen": {"mean_success_rate": 0.9},
         "baseline": {"unseen": {"mean_success_rate": 0.2}}}))
    scale_free = root / "scale_free"
    assert choose_model(root).name == "general"                    # no model.pt
    (scale_free / "model.pt").write_bytes(b"x")
    choice = choose_model(root)                                     # no metrics.json
    assert choice.name == "general" and "metrics.json" in choice.reason
    _scale_free_metrics(scale_free / "metrics.json", (1.0, 0.29), (1.0, 0.97), None)
    ok, reason = scale_free_beats_general(scale_free)
    assert not ok and "paper_like_heldout_anywhere.network_only_success" in reason
    _scale_free_metrics(scale_free / "metrics.json", (0.29, 0.29), (1.0, 0.97), (1.0, 0.9))
    ok, reason = scale_free_beats_general(scale_free)
    assert not ok and reason.startswith("not better on the real maps")
    _scale_free_metrics(scale_free / "metrics.json", (1.0, 0.29), (1.0, 0.97), (0.89, 0.9))
    choice = choose_model(root)                                     # worse for any start/goal
    assert choice.name == "general" and "worse on paper-like maps" in choice.reason
    _scale_free_metrics(scale_free / "metrics.json", (1.0, 0.29), (0.97, 0.97), (1.0, 0.9))
    choice = choose_model(root)                                     # equal counts as no worse
    assert choice.path == scale_free
    assert choice.reason.startswith("scale_free 100.00% vs general 29.00% on the real")
    assert "97.00% vs 97.00% and 100.00% vs 90.00%" in choice.reason
    assert default_model_dir([tmp_path / "nowhere", root]) == scale_free


def test_the_shipped_default_is_the_scale_free_model():
    choice = choose_model(ROOT / "models")
    assert choice.name == "scale_free", choice.reason
    assert default_model_dir([ROOT / "models"]) == ROOT / "models" / "scale_free"
