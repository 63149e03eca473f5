"""Where the shipped models live and how they are found: one copy in the data package
src/lstm_planner_models (installed to its share/), the checkout's models/<name> linking to it,
and the core's lookup of installed prefixes."""

from __future__ import annotations

import os
import runpy
from pathlib import Path

from lstm_planner_core.models import (
    MODELS_PACKAGE,
    SHIPPED_MODEL_NAMES,
    default_model_dir,
    installed_models_roots,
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
