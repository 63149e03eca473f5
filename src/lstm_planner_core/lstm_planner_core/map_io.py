"""Read and write maps in the map_server format (YAML + PGM/PNG), as Nav2 and RViz use it.

Loading follows nav2_map_server: a pixel p in 0..255 has occupancy ``(255 - p) / 255`` (or
``p / 255`` with ``negate: 1``); in ``trinary`` mode occupancy > occupied_thresh is 100,
< free_thresh is 0, anything else unknown (-1); ``scale`` maps the band between the thresholds
linearly onto 0..99; ``raw`` stores the grid values themselves. Image row 0 is the top of the
map (largest y), so rows are flipped into the grid (row 0 = smallest y).

Loading checks the map against :class:`~lstm_planner_core.map_limits.MapLimits` before the
image is decoded (its size is read from the header), so a huge or degenerate map file is
refused with a :class:`MapError` naming the limit, never decoded into gigabytes.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from lstm_planner_core.map_limits import MapLimitError, MapLimits
from lstm_planner_core.occupancy_map import MapError, OccupancyMap

# A map YAML is a few lines; larger files are refused before parsing (PyYAML's pure-Python
# scanner is quadratic in bracket nesting).
_MAX_YAML_BYTES = 1 << 16
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
TRINARY_FREE = 254
TRINARY_OCCUPIED = 0
TRINARY_UNKNOWN = 205


@dataclass(frozen=True)
class MapFileConfig:
    """How a map is written (the fields of a map_server YAML that shape the image).

    Attributes:
        mode: ``trinary`` (free/occupied/unknown, what map_saver writes) or ``raw`` (exact).
        occupied_thresh: occupancy above this is occupied (0..1).
        free_thresh: occupancy below this is free (0..1).
        image_format: ``pgm`` or ``png``.
    """

    mode: str = "trinary"
    occupied_thresh: float = 0.65
    # 0.196 = (255 - 205) / 255: the unknown shade 205 is not below it, so it reads back as
    # unknown (with Nav2's 0.25 it would read back as free).
    free_thresh: float = 0.196
    image_format: str = "pgm"

    def __post_init__(self) -> None:
        if self.mode not in ("trinary", "raw"):
            raise MapError(f"write mode must be 'trinary' or 'raw', got {self.mode!r}")
        if not 0.0 <= self.free_thresh < self.occupied_thresh <= 1.0:
            raise MapError("need 0 <= free_thresh < occupied_thresh <= 1")
        if self.image_format not in ("pgm", "png"):
            raise MapError(f"image_format must be 'pgm' or 'png', got {self.image_format!r}")


def load_map(yaml_path: str | os.PathLike, limits: MapLimits = MapLimits()) -> OccupancyMap:
    """Load a map_server YAML file and its image into an :class:`OccupancyMap`.

    Args:
        yaml_path: the map's YAML file.
        limits: size, resolution and extent the map must keep to (checked before decoding).

    Raises:
        MapError: the file is missing, unreadable, not a valid map description, or outside
            ``limits`` (:class:`~lstm_planner_core.map_limits.MapLimitError`).
    """
    path = Path(yaml_path)
    meta = _read_meta(path)
    try:
        resolution = float(meta["resolution"])
        origin = [float(v) for v in meta["origin"]]
        negate = int(meta.get("negate", 0))
        occupied_thresh = float(meta.get("occupied_thresh", 0.65))
        free_thresh = float(meta.get("free_thresh", 0.25))
    except (TypeError, ValueError, OverflowError) as exc:
        raise MapError(f"map file {path} has a malformed value: {exc}") from exc
    mode = str(meta.get("mode", "trinary"))
    if len(origin) != 3:
        raise MapError(f"map file {path}: origin must be [x, y, yaw], got {meta['origin']}")
    if not math.isclose(origin[2], 0.0, abs_tol=1e-9):
        raise MapError(f"map file {path}: origin yaw {origin[2]} is not supported (must be 0)")
    if not (0.0 <= free_thresh <= occupied_thresh <= 1.0):
        raise MapError(f"map file {path}: need 0 <= free_thresh <= occupied_thresh <= 1, got "
                       f"{free_thresh} and {occupied_thresh}")
    if mode == "scale" and free_thresh == occupied_thresh:
        raise MapError(f"map file {path}: scale mode needs free_thresh < occupied_thresh")
    if not isinstance(meta["image"], str) or not meta["image"]:
        raise MapError(f"map file {path}: image must be a file name, got {meta['image']!r}")
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    pixels, alpha = _read_image(image_path, path, limits, resolution, (origin[0], origin[1]))
    grid = _pixels_to_grid(pixels, alpha, mode, negate, occupied_thresh, free_thresh)
    return OccupancyMap(np.flipud(grid), resolution, (origin[0], origin[1]),
                        frame_id=str(meta.get("frame_id", "map")))


def _read_meta(path: Path) -> dict:
    """The YAML mapping of a map file, with its required keys."""
    try:
        with open(path, "rb") as f:
            raw = f.read(_MAX_YAML_BYTES + 1)
        if len(raw) > _MAX_YAML_BYTES:
            raise MapError(f"map file {path} is larger than {_MAX_YAML_BYTES} bytes; a map "
                           "description is a few lines")
        meta = yaml.load(raw.decode("utf-8"), Loader=_YAML_LOADER)
    except OSError as exc:
        raise MapError(f"cannot read map file {path}: {exc.strerror or exc}") from exc
    except (yaml.YAMLError, UnicodeDecodeError, RecursionError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise MapError(f"map file {path} is not valid YAML: {reason}") from exc
    if not isinstance(meta, dict):
        raise MapError(f"map file {path} must hold a YAML mapping")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapError(f"map file {path} lacks the required key '{key}'")
    return meta


def _read_image(image_path: Path, yaml_path: Path, limits: MapLimits, resolution_m: float,
                origin_xy_m: tuple[float, float]) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey pixels float64 ``[rows, cols]`` (and the alpha channel, if any) of a map image,
    checked against ``limits`` from its header before it is decoded."""
    try:
        with warnings.catch_warnings():
            # The limits below decide what is too large, not PIL's bomb warning.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img_file = Image.open(image_path)
    except Image.DecompressionBombError as exc:
        raise MapLimitError(f"map image {image_path} is too large to decode ({exc}); "
                            f"max_map_cells is {limits.max_map_cells:,}") from exc
    except (OSError, ValueError, SyntaxError) as exc:
        raise MapError(f"cannot read map image {image_path}: "
                       f"{getattr(exc, 'strerror', None) or exc}") from exc
    with img_file as img:
        width, height = img.size
        try:
            limits.check(width, height, resolution_m, origin_xy_m)
        except MapError as exc:
            raise type(exc)(f"map {yaml_path}: {exc}") from exc
        try:
            img.load()
            has_alpha = img.mode in ("RGBA", "LA")
            alpha = np.asarray(img.getchannel("A")) if has_alpha else None
            pixels = np.asarray(img.convert("L"), dtype=np.float64)
        except Exception as exc:  # noqa: BLE001 - PIL's decoders raise many types on bad data
            raise MapError(f"cannot decode map image {image_path}: "
                           f"{type(exc).__name__}: {exc}") from exc
    return pixels, alpha


def _pixels_to_grid(pixels: np.ndarray, alpha: np.ndarray | None, mode: str, negate: int,
                    occupied_thresh: float, free_thresh: float) -> np.ndarray:
    """Occupancy values (int8, image row order) of grey pixels, per nav2_map_server."""
    if mode == "raw":
        return np.clip(np.where(pixels > 100, -1, pixels), -1, 100).astype(np.int8)
    occ = pixels / 255.0 if negate else (255.0 - pixels) / 255.0
    grid = np.full(pixels.shape, -1, dtype=np.int8)
    if mode == "trinary":
        grid[occ > occupied_thresh] = 100
        grid[occ < free_thresh] = 0
    elif mode == "scale":
        grid[occ > occupied_thresh] = 100
        grid[occ < free_thresh] = 0
        band = (occ >= free_thresh) & (occ <= occupied_thresh)
        scaled = 99.0 * (occ - free_thresh) / (occupied_thresh - free_thresh)
        grid[band] = np.rint(scaled[band]).astype(np.int8)
        if alpha is not None:
            grid[alpha < 255] = -1
    else:
        raise MapError(f"unknown map mode {mode!r} (expected trinary, scale or raw)")
    return grid


def save_map(occupancy: OccupancyMap, yaml_path: str | os.PathLike,
             config: MapFileConfig = MapFileConfig()) -> Path:
    """Write ``occupancy`` as a map_server YAML plus image next to it; return the YAML path.

    Trinary mode writes what map_saver writes (free 254, occupied 0, unknown 205), so values
    between the thresholds become unknown; raw mode keeps every value exactly.
    """
    path = Path(yaml_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image_path = path.with_suffix("." + config.image_format)
    grid = np.flipud(occupancy.grid).astype(np.int16)
    if config.mode == "raw":
        pixels = np.where(grid < 0, 255, grid).astype(np.uint8)
    else:
        pixels = np.full(grid.shape, TRINARY_UNKNOWN, dtype=np.uint8)
        pixels[(grid >= 0) & (grid <= config.free_thresh * 100)] = TRINARY_FREE
        pixels[grid >= config.occupied_thresh * 100] = TRINARY_OCCUPIED
    Image.fromarray(pixels, mode="L").save(image_path)
    meta = {
        "image": image_path.name,
        "mode": config.mode,
        "resolution": float(occupancy.resolution_m),
        "origin": [float(occupancy.origin_xy_m[0]), float(occupancy.origin_xy_m[1]), 0.0],
        "negate": 0,
        "occupied_thresh": float(config.occupied_thresh),
        "free_thresh": float(config.free_thresh),
    }
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        yaml.safe_dump(meta, f, sort_keys=False)
    os.replace(tmp, path)
    return path
