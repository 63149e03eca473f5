"""The dataset directory's files: shard names, sha256, atomic writes, the manifest's reading.

Every file the builder writes goes through a temporary sibling named
``.<file>.lstm-planner-tmp-<pid>-<thread>`` and ``os.replace``; only such files left by a
killed build are ever removed (:data:`_STALE_TMP`).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import threading
from pathlib import Path
from typing import IO, Any, Callable

from lstm_planner_core.dataset.config import FORMAT_VERSION, MANIFEST_NAME, DatasetError

# This builder's temporary files: ".<final name><marker><pid>-<thread id>".
_TMP_MARKER = ".lstm-planner-tmp-"
_STALE_TMP = re.compile(r"^\.(manifest\.json|shard_\d{5,}\.npz)\.lstm-planner-tmp-\d+-\d+$")


def _sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_atomic(path: Path, write: Callable[[Any], None], binary: bool) -> None:
    """Write a file through a temporary sibling, fsync, then os.replace (atomic on POSIX)."""
    tmp = path.with_name(f".{path.name}{_TMP_MARKER}{os.getpid()}-{threading.get_ident()}")
    try:
        handle: IO[Any] = open(tmp, "wb") if binary else open(tmp, "w", encoding="utf-8")
        with handle as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def manifest_hash(path: str | os.PathLike) -> str:
    """sha256 (hex) of a dataset's manifest.json (``path`` = the directory or the file)."""
    p = Path(path)
    if p.is_dir():
        p = p / MANIFEST_NAME
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise DatasetError(f"cannot read dataset manifest {p}: {exc.strerror or exc}") from exc



def _read_manifest(path: Path) -> dict:
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DatasetError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path} is corrupt (not valid JSON: {exc})") from exc
    if not isinstance(manifest, dict) or "format_version" not in manifest:
        raise DatasetError(f"{path} is not a dataset manifest")
    if manifest["format_version"] != FORMAT_VERSION:
        raise DatasetError(f"{path} has format_version {manifest['format_version']}; this "
                           f"version reads {FORMAT_VERSION}")
    for key in ("config_hash", "shards"):
        if key not in manifest:
            raise DatasetError(f"{path} lacks the field '{key}'")
    return manifest



def shard_name(index: int) -> str:
    """File name of the shard of map ``index``."""
    return f"shard_{index:05d}.npz"


def _shard_entry(path: Path, index: int, map_seed: int, attempted: int,
                 paths_shape: tuple[int, ...]) -> dict:
    return {"index": index, "file": path.name, "map_seed": int(map_seed),
            "attempted": int(attempted), "kept": int(paths_shape[0]),
            "nodes": int(paths_shape[1]), "sha256": _sha256_file(path)}

