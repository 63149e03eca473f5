"""Whether install/ carries the sources: node tests run install/, the core tests run src/.

The node tests start the installed executables (``install/<pkg>/lib/<pkg>/``), which import
the installed copies of lstm_planner_core and lstm_planner_ros; the other tests import
``src/``. After an edit without ``make build`` the two differ, and the node tests would test
the old code without saying so. :func:`stale_files` lists every source file whose installed
copy is missing or differs (by sha256), wherever colcon put the package (a plain or a
``--symlink-install`` build, any Python version).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

PACKAGES = ("lstm_planner_core", "lstm_planner_ros")
# Files the installed nodes run: the modules, the native kernels' C sources (compiled from the
# installed copy), and the planner's installed parameter file.
PATTERNS = ("*.py", "native/*.c")
SHARED = {"lstm_planner_ros": ("config/planner.yaml",)}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def installed_package_dir(install: Path, package: str) -> Path | None:
    """The installed import directory of ``package`` (holding its ``__init__.py``), or None."""
    found = sorted(p.parent for p in (install / package).glob(f"lib/python*/site-packages/"
                                                               f"{package}/__init__.py"))
    return found[-1] if found else None


def stale_files(root: Path) -> list[str]:
    """Source files (relative to ``root``) whose copy under ``root/install`` is missing or
    differs; empty when install/ is up to date."""
    install = root / "install"
    stale: list[str] = []
    for package in PACKAGES:
        source = root / "src" / package / package
        installed = installed_package_dir(install, package)
        for pattern in PATTERNS:
            for path in sorted(source.glob(pattern)):
                rel = path.relative_to(source)
                copy = installed / rel if installed is not None else None
                if copy is None or not copy.is_file() or _sha256(copy) != _sha256(path):
                    stale.append(str(path.relative_to(root)))
        for rel_name in SHARED.get(package, ()):
            path = root / "src" / package / rel_name
            copy = install / package / "share" / package / rel_name
            if not copy.is_file() or _sha256(copy) != _sha256(path):
                stale.append(str(path.relative_to(root)))
    return stale


def stale_message(stale: list[str]) -> str:
    """The failure text of a stale install."""
    shown = ", ".join(stale[:8]) + (f" and {len(stale) - 8} more" if len(stale) > 8 else "")
    return (f"install/ is stale: run make build ({len(stale)} source file(s) differ from "
            f"their installed copy: {shown})")
