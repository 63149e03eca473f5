"""A test workspace holding an interface package ``nav2_msgs`` (just ComputePathToPose.action).

nav2_msgs is no wheel here. The tests build ``test/nav2_msgs/`` (written to the Jazzy
interface) with colcon into ``build/nav2_test_ws/`` once, and reuse that build while the
package's files are unchanged (a stamp holds their hash), so only the first session pays the
~30 s interface build. :func:`nav2_environment` gives the environment a node subprocess needs
to import it; :func:`import_nav2_msgs` makes this process import it.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "test" / "nav2_msgs"
WORKSPACE = ROOT / "build" / "nav2_test_ws"
INSTALL = WORKSPACE / "install"
PREFIX = INSTALL / "nav2_msgs"
STAMP = WORKSPACE / "source.sha256"
PYTHON_DIR = PREFIX / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" / \
    "site-packages"
# The generated libraries the Python bindings load, in dependency order.
_LIBRARIES = ("libnav2_msgs__rosidl_generator_c.so", "libnav2_msgs__rosidl_typesupport_c.so",
              "libnav2_msgs__rosidl_typesupport_fastrtps_c.so",
              "libnav2_msgs__rosidl_typesupport_introspection_c.so",
              "libnav2_msgs__rosidl_generator_py.so")


class Nav2WorkspaceError(RuntimeError):
    """The test nav2_msgs package could not be built."""


def _source_hash() -> str:
    """sha256 over the package's files (names and contents)."""
    digest = hashlib.sha256()
    for path in sorted(p for p in SOURCE.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(SOURCE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def ensure_built() -> Path:
    """Build the workspace unless a build of the same sources exists; its install prefix.

    Raises:
        Nav2WorkspaceError: colcon failed (its output in the message).
    """
    wanted = _source_hash()
    WORKSPACE.parent.mkdir(parents=True, exist_ok=True)
    # One build at a time, also across concurrent test sessions.
    with open(WORKSPACE.parent / "nav2_test_ws.lock", "w", encoding="utf-8") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if STAMP.is_file() and STAMP.read_text().strip() == wanted and PYTHON_DIR.is_dir():
            return PREFIX
        return _build(wanted)


def _build(wanted: str) -> Path:
    """Build the package afresh into WORKSPACE and stamp it with ``wanted``."""
    shutil.rmtree(WORKSPACE, ignore_errors=True)
    src = WORKSPACE / "src" / "nav2_msgs"
    shutil.copytree(SOURCE, src, ignore=shutil.ignore_patterns("COLCON_IGNORE"))
    # The project's own `colcon build` must never pick this workspace up.
    (WORKSPACE / "COLCON_IGNORE").write_text("")
    venv = Path(sys.prefix)
    env = dict(os.environ, AMENT_PREFIX_PATH=str(venv), CMAKE_PREFIX_PATH=str(venv))
    cmd = ["colcon", "build", "--base-paths", "src", "--event-handlers", "console_cohesion-",
           "--cmake-args", f"-DPython3_EXECUTABLE={venv / 'bin' / 'python3'}",
           "-DBUILD_TESTING=OFF"]
    done = subprocess.run(cmd, cwd=WORKSPACE, env=env, capture_output=True, text=True,
                          timeout=600)
    if done.returncode != 0 or not PYTHON_DIR.is_dir():
        raise Nav2WorkspaceError(f"building the test nav2_msgs failed ({done.returncode}):\n"
                                 f"{done.stdout[-4000:]}\n{done.stderr[-4000:]}")
    STAMP.write_text(wanted + "\n")
    return PREFIX


def nav2_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with the built nav2_msgs on its paths."""
    env = dict(os.environ if base is None else base)

    def prepend(name: str, value: Path) -> None:
        env[name] = os.pathsep.join([str(value), *filter(None, [env.get(name, "")])])

    prepend("AMENT_PREFIX_PATH", PREFIX)
    prepend("PYTHONPATH", PYTHON_DIR)
    prepend("LD_LIBRARY_PATH", PREFIX / "lib")
    return env


def import_nav2_msgs():
    """Import the built ``nav2_msgs.action`` into this (already running) process.

    LD_LIBRARY_PATH is read at process start, so the generated libraries are loaded by path
    first; the Python bindings then find them already loaded.
    """
    for name in _LIBRARIES:
        path = PREFIX / "lib" / name
        if path.is_file():
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    if str(PYTHON_DIR) not in sys.path:
        sys.path.insert(0, str(PYTHON_DIR))
    from nav2_msgs import action
    return action
