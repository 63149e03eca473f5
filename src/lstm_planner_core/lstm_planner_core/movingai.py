"""MovingAI grid benchmarks: ``.map`` files to :class:`OccupancyMap`, ``.scen`` files to queries.

Conventions (N. Sturtevant, "Benchmarks for Grid-Based Pathfinding", 2012): a ``.map`` has a
header ``type octile`` / ``height H`` / ``width W`` / ``map`` and then H lines of W characters,
row 0 at the top; ``.`` and ``G`` are passable, every other character is an obstacle. A
``.scen`` (after ``version 1``) has one query a line: bucket, map file, width, height, start
column, start row (from the top), goal column, goal row, optimal length in cells (8-connected,
no corner cutting).

Here a map becomes an int8 grid (0 free, 100 occupied) with row 0 at the *bottom* (REP 103 /
map_server: the image's top row is the largest y), ``resolution_m`` metres per cell and the
origin at ``origin_xy_m``; a scenario cell (x, y) becomes the world point of its centre,
``origin + ((x + 0.5) * res, (H - 1 - y + 0.5) * res)``, and the optimal length is in metres.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lstm_planner_core.occupancy_map import MapError, OccupancyMap

PASSABLE = frozenset(".G")
OCCUPIED_VALUE = 100
QUERY_FIELDS = ("start_x", "start_y", "goal_x", "goal_y", "optimal_m")


class MovingAIError(MapError):
    """Raised for a ``.map`` or ``.scen`` file that does not follow the format."""


@dataclass(frozen=True)
class Queries:
    """Start/goal queries with their optimal lengths.

    Attributes:
        starts_m: float64 ``[N, 2]`` world points (metres).
        goals_m: float64 ``[N, 2]`` world points (metres).
        optimal_m: float64 ``[N]`` optimal 8-connected lengths (metres; NaN where unknown).
    """

    starts_m: np.ndarray
    goals_m: np.ndarray
    optimal_m: np.ndarray

    def __len__(self) -> int:
        return int(self.starts_m.shape[0])


def read_map(path: str | os.PathLike, resolution_m: float = 0.05,
             origin_xy_m: tuple[float, float] = (0.0, 0.0)) -> OccupancyMap:
    """Read a MovingAI ``.map`` file.

    Raises:
        MovingAIError: a malformed header or body.
        OSError: the file cannot be read.
    """
    lines = Path(path).read_text(encoding="ascii", errors="replace").splitlines()
    header: dict[str, str] = {}
    body_at = None
    for i, line in enumerate(lines[:10]):
        words = line.split()
        if words == ["map"]:
            body_at = i + 1
            break
        if len(words) == 2:
            header[words[0]] = words[1]
    if body_at is None or "height" not in header or "width" not in header:
        raise MovingAIError(f"{path}: not a MovingAI map (no height/width/map header)")
    try:
        height, width = int(header["height"]), int(header["width"])
    except ValueError as exc:
        raise MovingAIError(f"{path}: height/width are not integers") from exc
    rows = [line.rstrip("\r\n") for line in lines[body_at:body_at + height]]
    if height <= 0 or width <= 0 or len(rows) != height or any(len(r) < width for r in rows):
        raise MovingAIError(f"{path}: expected {height} rows of {width} characters")
    chars = np.array([list(r[:width]) for r in rows])
    free = np.isin(chars, list(PASSABLE))
    grid = np.where(free, 0, OCCUPIED_VALUE).astype(np.int8)
    return OccupancyMap(np.flipud(grid), resolution_m, origin_xy_m)


def read_scenario(path: str | os.PathLike, occupancy: OccupancyMap) -> Queries:
    """Read a MovingAI ``.scen`` file as world queries on ``occupancy`` (read by :func:`read_map`).

    Raises:
        MovingAIError: a malformed line, or a query outside the map.
    """
    starts, goals, optimal = [], [], []
    height = occupancy.height_cells
    res = occupancy.resolution_m
    ox, oy = occupancy.origin_xy_m
    for number, line in enumerate(Path(path).read_text(encoding="ascii").splitlines(), 1):
        words = line.split()
        if not words or words[0] == "version":
            continue
        if len(words) < 9:
            raise MovingAIError(f"{path}:{number}: expected 9 fields, got {len(words)}")
        try:
            sx, sy, gx, gy = (int(w) for w in words[4:8])
            length = float(words[8])
        except ValueError as exc:
            raise MovingAIError(f"{path}:{number}: {exc}") from exc
        for x, y in ((sx, sy), (gx, gy)):
            if not (0 <= x < occupancy.width_cells and 0 <= y < height):
                raise MovingAIError(f"{path}:{number}: cell ({x}, {y}) is outside the map")
        starts.append((ox + (sx + 0.5) * res, oy + (height - 1 - sy + 0.5) * res))
        goals.append((ox + (gx + 0.5) * res, oy + (height - 1 - gy + 0.5) * res))
        optimal.append(length * res)
    return Queries(np.array(starts, dtype=np.float64).reshape(-1, 2),
                   np.array(goals, dtype=np.float64).reshape(-1, 2),
                   np.array(optimal, dtype=np.float64))


def write_queries(queries: Queries, path: str | os.PathLike) -> Path:
    """Write queries as CSV (header ``start_x,start_y,goal_x,goal_y,optimal_m``, metres)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(QUERY_FIELDS)
        for s, g, o in zip(queries.starts_m.tolist(), queries.goals_m.tolist(),
                           queries.optimal_m.tolist()):
            writer.writerow([repr(s[0]), repr(s[1]), repr(g[0]), repr(g[1]), repr(o)])
    return out


def read_queries(path: str | os.PathLike) -> Queries:
    """Read a queries CSV (:func:`write_queries`; ``optimal_m`` may be missing or empty).

    Raises:
        MovingAIError: a missing column or a value that is not a number.
        OSError: the file cannot be read.
    """
    rows: list[list[float]] = []
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = [k for k in QUERY_FIELDS[:4] if k not in (reader.fieldnames or [])]
        if missing:
            raise MovingAIError(f"{path}: missing column(s) {', '.join(missing)}")
        for number, row in enumerate(reader, 2):
            try:
                values = [float(row[k]) for k in QUERY_FIELDS[:4]]
                opt = row.get("optimal_m") or ""
                values.append(float(opt) if opt.strip() else float("nan"))
            except ValueError as exc:
                raise MovingAIError(f"{path}:{number}: {exc}") from exc
            rows.append(values)
    arr = np.array(rows, dtype=np.float64).reshape(-1, 5)
    return Queries(arr[:, 0:2].copy(), arr[:, 2:4].copy(), arr[:, 4].copy())


def queries_path(map_yaml: str | os.PathLike) -> Path:
    """Where ``maps import`` writes a map's queries: ``NAME.queries.csv`` beside ``NAME.yaml``."""
    p = Path(map_yaml)
    return p.with_name(p.stem + ".queries.csv")
