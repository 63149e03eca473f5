"""The project's native kernels: the C files of ``native/``, compiled on first use, via ctypes.

Three hot loops are in C: the LSTM's recall steps (``recall_kernel.c``, used by
:mod:`native_recall`), the conservative cell-walk segment check (``cell_walk.c``, used by
:class:`lstm_planner_core.cell_walk.CellWalkChecker`) and the planner's complete grid search with
its string pulling (``grid_search.c``, used by :mod:`lstm_planner_core.grid_search`). All are
accelerators of Python code that
stays in the project as the reference and the fallback: where no C compiler is found, or the
build fails, everything runs in Python and numpy (slower, same contract).
``LSTM_PLANNER_NATIVE=0`` (or ``off``) in the environment turns the kernels off the same way,
for the whole process (read on the first use): to compare with the Python reference, or to
rule the kernels out when a result looks wrong.

The library is compiled with the system C compiler (``$CC`` if set, else ``cc``, ``gcc`` or
``clang``) into a per-user cache (``$LSTM_PLANNER_CACHE_DIR``, else
``$XDG_CACHE_HOME/lstm_planner``, else ``~/.cache/lstm_planner``; a temporary directory where
none is writable), keyed by the sources, the flags, the compiler and the CPU's feature flags:
a cache shared between machines never loads code built for another CPU. Compiling takes
about a second, once per key.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

LOG = logging.getLogger(__name__)

SOURCE_DIR = Path(__file__).with_name("native")
_COMMON_FLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fPIC", "-std=c11")
# Per source: the recall kernel lets the compiler fuse multiply-adds (its determinism does not
# depend on it, see the file); the cell walk must round exactly as Python does.
# (-mprefer-vector-width is an x86 option: 512-bit vectors where the CPU has them.)
_X86 = platform.machine().lower() in ("x86_64", "amd64")
SOURCES = {
    "recall_kernel.c": ("-ffp-contract=fast",) + (("-mprefer-vector-width=512",) if _X86
                                                  else ()),
    "cell_walk.c": ("-ffp-contract=off",),
    "grid_search.c": ("-ffp-contract=off",),
}

F32P = ctypes.POINTER(ctypes.c_float)
_P = ctypes.c_void_p
_I64 = ctypes.c_int64
# The C API: name -> (restype, argtypes). Pointers are passed as addresses (ints).
_API = {
    "lp_recall": (ctypes.c_int, [_P, _I64, _P, _P, ctypes.c_int32, ctypes.c_float, _P, _P,
                                 _P]),
    "lp_segments_blocked": (None, [_P, _I64, _P, _P, _P]),
    "lp_points_blocked": (None, [_P, _I64, _P, _P]),
    "lp_search_new": (_P, [_P, _I64, _I64]),
    "lp_search_free": (None, [_P]),
    "lp_search_expanded": (_I64, [_P]),
    "lp_search_path": (_P, [_P]),
    "lp_search_points": (_P, [_P]),
    "lp_search_cells": (_I64, [_P, _I64, _I64, _I64, _I64, ctypes.c_double, ctypes.c_int32]),
    "lp_search_plan": (_I64, [_P, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                              ctypes.c_double, ctypes.c_double, ctypes.c_int32]),
    "lp_search_pull": (_I64, [_P, _I64, _P, _P]),
    "lp_search_plan_many": (_I64, [_P, _I64, _P, _P, ctypes.c_double, ctypes.c_int32, _P,
                                   _P]),
    "lp_search_batch_points": (_P, [_P]),
    "lp_search_segments_blocked": (None, [_P, _I64, _P, _P, _P]),
    "lp_search_segment_blocked": (ctypes.c_int, [_P, ctypes.c_double, ctypes.c_double,
                                                 ctypes.c_double, ctypes.c_double]),
}


# The environment switch: one of OFF_VALUES turns the native kernels off (the Python runs).
SWITCH_ENV = "LSTM_PLANNER_NATIVE"
OFF_VALUES = ("0", "off", "false", "no")


class NativeUnavailable(RuntimeError):
    """Raised when the native library cannot be built or loaded here (no compiler, ...)."""


_LIB: ctypes.CDLL | None = None
_LIB_ERROR: str | None = None
_LIB_LOCK = threading.Lock()


def cache_dir() -> Path:
    """Where compiled libraries are kept."""
    explicit = os.environ.get("LSTM_PLANNER_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "lstm_planner"


def _cpu_flags() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith(("flags", "Features")):
                    return line.strip()
    except OSError:
        pass
    return os.uname().machine


def _compiler() -> str:
    explicit = os.environ.get("CC")
    if explicit:
        return explicit
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    raise NativeUnavailable("no C compiler found (set CC, or install gcc)")


def _run(cmd: list[str]) -> str:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.SubprocessError) as exc:
        raise NativeUnavailable(f"{cmd[0]} failed to run: {exc}") from exc
    if proc.returncode != 0:
        raise NativeUnavailable(f"{' '.join(cmd[:3])} ... failed: {proc.stderr.strip()[:500]}")
    return proc.stdout


def build(target_dir: Path | None = None) -> Path:
    """Compile the library (unless the cache has it) and return its path.

    Raises:
        NativeUnavailable: no compiler, or the build failed.
    """
    compiler = _compiler()
    version = _run([compiler, "--version"])
    texts = {name: (SOURCE_DIR / name).read_text(encoding="utf-8") for name in SOURCES}
    key = hashlib.sha256("\0".join(
        [version, _cpu_flags(), " ".join(_COMMON_FLAGS)]
        + [f"{name}\0{' '.join(flags)}\0{texts[name]}" for name, flags in SOURCES.items()]
    ).encode()).hexdigest()[:16]
    directory = target_dir or cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=directory)
        probe.close()
    except OSError:
        directory = Path(tempfile.gettempdir()) / f"lstm_planner-{os.getuid()}"
        directory.mkdir(parents=True, exist_ok=True)
    target = directory / f"lstm_planner_native_{key}.so"
    if target.exists():
        return target
    # Build in a private directory, then rename: concurrent builders never see half a file.
    with tempfile.TemporaryDirectory(dir=directory) as work:
        objects = []
        for name, flags in SOURCES.items():
            obj = str(Path(work) / f"{Path(name).stem}.o")
            _run([compiler, *_COMMON_FLAGS, *flags, "-c", str(SOURCE_DIR / name), "-o", obj])
            objects.append(obj)
        lib = str(Path(work) / "lib.so")
        _run([compiler, "-shared", "-o", lib, *objects, "-lm"])
        os.replace(lib, target)
    return target


def _load() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(build()))
    for name, (restype, argtypes) in _API.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes
    return lib


def library() -> ctypes.CDLL:
    """The native library (built or loaded on the first call of the process).

    Raises:
        NativeUnavailable: no compiler, a failed build or an unloadable library (the first
            failure is remembered: later calls raise at once).
    """
    global _LIB, _LIB_ERROR
    with _LIB_LOCK:
        switch = os.environ.get(SWITCH_ENV, "").strip().lower()
        if _LIB is None and _LIB_ERROR is None and switch in OFF_VALUES:
            _LIB_ERROR = f"turned off by {SWITCH_ENV}={switch}"
            LOG.info("native kernels %s, using Python", _LIB_ERROR)
        if _LIB is None and _LIB_ERROR is None:
            try:
                _LIB = _load()
            except (NativeUnavailable, OSError, AttributeError) as exc:
                _LIB_ERROR = str(exc)
                LOG.info("native kernels unavailable, using Python: %s", exc)
        if _LIB is None:
            raise NativeUnavailable(_LIB_ERROR or "native library unavailable")
        return _LIB


def available() -> bool:
    """Whether the native library is usable in this process."""
    try:
        library()
    except NativeUnavailable:
        return False
    return True
