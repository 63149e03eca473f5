"""Loading a dataset: every recorded shard, verified against the manifest, in map order."""

from __future__ import annotations

import os
from pathlib import Path
from typing import cast

import numpy as np

from lstm_planner_core.dataset.config import MANIFEST_NAME, DatasetError, MapSamples
from lstm_planner_core.dataset.files import _read_manifest, _sha256_file
from lstm_planner_core.occupancy_map import OccupancyMap


def load_dataset(path: str | os.PathLike, require_complete: bool = False
                 ) -> list[MapSamples]:
    """Load every recorded shard of a dataset directory, in map order.

    Args:
        path: the dataset directory (or its manifest.json).
        require_complete: raise unless the build finished.

    Raises:
        DatasetError: missing/corrupt/mismatched manifest or shard (sha256, format, hash).
    """
    root = Path(path)
    if root.name == MANIFEST_NAME:
        root = root.parent
    manifest_file = root / MANIFEST_NAME
    if not manifest_file.exists():
        raise DatasetError(f"{root} is not a dataset (no {MANIFEST_NAME})")
    manifest = _read_manifest(manifest_file)
    if require_complete and not manifest.get("complete", False):
        raise DatasetError(f"dataset {root} is incomplete; rerun its build to finish it")
    samples = []
    for entry in sorted(manifest["shards"], key=lambda e: int(e["index"])):
        shard = root / str(entry.get("file", ""))
        if not shard.is_file():
            raise DatasetError(f"shard {shard} listed in the manifest is missing")
        if _sha256_file(shard) != entry.get("sha256"):
            raise DatasetError(f"shard {shard} does not match the manifest's sha256 (corrupt "
                               "or from another build)")
        samples.append(_load_shard(shard, manifest["config_hash"]))
    return samples


def _load_shard(path: Path, config_hash: str) -> MapSamples:
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["config_hash"]) != config_hash:
                raise DatasetError(f"shard {path} belongs to another build")
            paths = data["paths"].astype(np.float32)
            if paths.ndim != 3 or paths.shape[2] != 2:
                raise DatasetError(f"shard {path}: paths must be [N, T, 2], got {paths.shape}")
            origin = cast("tuple[float, float]", tuple(float(v) for v in data["origin_xy_m"]))
            occ = OccupancyMap(data["grid"], float(data["resolution_m"]), origin)
            groups = (tuple(int(g) for g in data["obstacle_groups"])
                      if "obstacle_groups" in data.files else ())
            return MapSamples(occ, data["obstacles"].astype(np.float64),
                              data["starts"].astype(np.float32),
                              data["goals"].astype(np.float32), paths,
                              int(data["map_seed"]), int(data["attempted"]), groups)
    except (OSError, KeyError, EOFError) as exc:
        raise DatasetError(f"cannot read shard {path}: {exc}") from exc
    except ValueError as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"cannot read shard {path}: {exc}") from exc
