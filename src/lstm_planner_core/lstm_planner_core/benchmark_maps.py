"""Benchmark on real maps with scenario queries: the planner against OMPL and a C++ grid A*.

Per map, on the same queries, in one run (single queries interleaved: planner, OMPL
RRT-Connect + shortcut, pyastar2d's C++ 8-connected A*, one after another for each query, so
that the machine's load falls on all three alike):

- valid: the planner's SUCCESS paths that pass an exact check written apart from the planner
  (:func:`collision.polyline_blocked` on the full-resolution mask), and how many collide;
- where the paths came from (direct line, network, search), and whether a rerun of every query
  gives the identical path;
- length against the scenario's optimum (8-connected, no corner cutting): median, p90, p99, max;
- single-query latency p50 / p95 of each method, OMPL's solved share within its time limit,
  and the first query's time on a fresh cache (the map's per-map work included);
- batched throughput: the planner's ``plan_batch`` over all queries (best of 3), OMPL and A*
  one query after another;
- the network alone (:mod:`lstm_planner_core.network_only`: guarantee off, network asked on
  every query), at one recall and at the planner's attempts: solved share and its paths'
  length against the optimum.

pyastar2d lets diagonal moves pass a blocked corner (this project's rule forbids it), so its
paths can be shorter than the scenario optimum and its latency is a speed anchor only.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from lstm_planner_core.collision import polyline_blocked
from lstm_planner_core.expert import ExpertConfig, ExpertPlanner, Teacher
from lstm_planner_core.movingai import Queries
from lstm_planner_core.network_only import evaluate_network_only
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.paths import length_m
from lstm_planner_core.planner import LearnedPlanner
from lstm_planner_core.plotting import pyplot, save_figure

_BATCH_REPEATS = 3


@dataclass(frozen=True)
class MapBenchmarkConfig:
    """What the real-map benchmark runs.

    Attributes:
        max_queries: scenario queries per map at most (evenly spread over the file).
        ompl_queries: of those, how many OMPL also runs (it may take its whole time limit on
            every query of a maze).
        ompl_time_limit_s: OMPL's time limit per query.
        network_only: also run the network alone (one recall and the planner's attempts).
    """

    max_queries: int = 200
    ompl_queries: int = 50
    ompl_time_limit_s: float = 1.0
    network_only: bool = True

    def __post_init__(self) -> None:
        if self.max_queries < 1 or self.ompl_queries < 0:
            raise ValueError("max_queries must be >= 1 and ompl_queries >= 0")
        if not (math.isfinite(self.ompl_time_limit_s) and self.ompl_time_limit_s > 0):
            raise ValueError("ompl_time_limit_s must be finite and > 0")


@dataclass
class MapRow:
    """The figures of one map."""

    name: str
    cells: int
    queries: int
    valid_rate: float
    in_collision: int
    sources: dict[str, int]
    rerun_identical: bool
    length_median: float
    length_p90: float
    length_p99: float
    length_max: float
    p50_ms: float
    p95_ms: float
    max_ms: float
    first_query_ms: float
    batched_qps: float
    ompl_queries: int
    ompl_solved_rate: float
    ompl_p50_ms: float
    ompl_qps: float
    astar_p50_ms: float
    astar_qps: float
    network_policy: str = ""
    network_only: list[dict] = field(default_factory=list)

    @property
    def network_share(self) -> float:
        total = sum(self.sources.values())
        return self.sources.get("network", 0) / total if total else math.nan


def _pick(queries: Queries, n: int) -> Queries:
    if len(queries) <= n:
        return queries
    idx = np.linspace(0, len(queries) - 1, n).round().astype(int)
    return Queries(queries.starts_m[idx], queries.goals_m[idx], queries.optimal_m[idx])


def _astar() -> Callable[[np.ndarray, tuple[int, int], tuple[int, int]], object] | None:
    try:
        import pyastar2d
    except ImportError:
        return None
    return lambda w, s, g: pyastar2d.astar_path(w, s, g, allow_diagonal=True)


def benchmark_map(planner: LearnedPlanner, name: str, occ: OccupancyMap, queries: Queries,
                  config: MapBenchmarkConfig = MapBenchmarkConfig()) -> tuple[MapRow, list]:
    """Run every method on one map; returns its row and a few planned paths (for the PNG)."""
    queries = _pick(queries, config.max_queries)
    n = len(queries)
    blocking = planner.config.blocking
    blocked = occ.blocked(blocking)
    planner.reconfigure(planner.config)                 # a fresh cache: the first query cold
    expert = ExpertPlanner(occ, blocking, ExpertConfig(teacher=Teacher.RRT_CONNECT,
                                                       time_limit_s=config.ompl_time_limit_s))
    astar = _astar()
    weights = np.where(blocked, np.inf, 1.0).astype(np.float32)
    cells = np.floor(occ.world_to_cell(np.concatenate([queries.starts_m, queries.goals_m])))
    cells = cells.astype(int)
    s_cells, g_cells = cells[:n], cells[n:]
    times, ompl_times, astar_times, ompl_ok = [], [], [], []
    results = []
    for i in range(n):
        t0 = time.perf_counter()
        results.append(planner.plan(occ, queries.starts_m[i], queries.goals_m[i]))
        times.append(time.perf_counter() - t0)
        if i < config.ompl_queries:
            t0 = time.perf_counter()
            expert_result = expert.plan(queries.starts_m[i], queries.goals_m[i], seed=i)
            ompl_times.append(time.perf_counter() - t0)
            ompl_ok.append(expert_result.ok and not polyline_blocked(
                blocked, occ.world_to_cell(expert_result.path_m)).any())
        if astar is not None:
            t0 = time.perf_counter()
            astar(weights, (int(s_cells[i, 1]), int(s_cells[i, 0])),
                  (int(g_cells[i, 1]), int(g_cells[i, 0])))
            astar_times.append(time.perf_counter() - t0)
    best = math.inf
    for _ in range(_BATCH_REPEATS):
        t0 = time.perf_counter()
        planner.plan_batch(occ, queries.starts_m, queries.goals_m)
        best = min(best, time.perf_counter() - t0)
    rerun = [planner.plan(occ, s, g) for s, g in zip(queries.starts_m, queries.goals_m)]
    identical = all(a.status == b.status and np.array_equal(a.path_m, b.path_m)
                    for a, b in zip(results, rerun))
    valid, collide, ratios = 0, 0, []
    sources: dict[str, int] = {}
    for r, opt in zip(results, queries.optimal_m.tolist()):
        if not r.ok:
            continue
        if polyline_blocked(blocked, occ.world_to_cell(r.path_m)).any():
            collide += 1
            continue
        valid += 1
        if r.source is not None:
            sources[r.source.value] = sources.get(r.source.value, 0) + 1
        if opt > 0:
            ratios.append(length_m(r.path_m) / opt)
    rat = np.array(ratios) if ratios else np.array([math.nan])
    ms = np.array(times) * 1e3
    row = MapRow(
        name=name, cells=int(blocked.size), queries=n, valid_rate=valid / n,
        in_collision=collide, sources=sources, rerun_identical=identical,
        length_median=float(np.median(rat)), length_p90=float(np.percentile(rat, 90)),
        length_p99=float(np.percentile(rat, 99)), length_max=float(rat.max()),
        p50_ms=float(np.median(ms)), p95_ms=float(np.percentile(ms, 95)),
        max_ms=float(ms[1:].max()) if n > 1 else math.nan, first_query_ms=float(ms[0]),
        batched_qps=n / best,
        ompl_queries=len(ompl_times),
        ompl_solved_rate=float(np.mean(ompl_ok)) if ompl_ok else math.nan,
        ompl_p50_ms=float(np.median(ompl_times) * 1e3) if ompl_times else math.nan,
        ompl_qps=len(ompl_times) / sum(ompl_times) if ompl_times else math.nan,
        astar_p50_ms=float(np.median(astar_times) * 1e3) if astar_times else math.nan,
        astar_qps=len(astar_times) / sum(astar_times) if astar_times else math.nan,
        network_policy=planner.network_policy(occ).reason)
    if config.network_only:
        row.network_only = [
            evaluate_network_only(planner, occ, queries.starts_m, queries.goals_m,
                                  queries.optimal_m, k).to_dict()
            for k in sorted({1, planner.config.network_attempts})]
    drawn = [r.path_m for r in results[:: max(1, n // 6)] if r.ok][:6]
    return row, drawn


def run(planner: LearnedPlanner, maps: list[tuple[str, OccupancyMap, Queries]],
        config: MapBenchmarkConfig = MapBenchmarkConfig(),
        progress: Callable[[str], None] | None = None) -> tuple[list[MapRow], list[list]]:
    """:func:`benchmark_map` of every map, in order."""
    rows, drawn = [], []
    for k, (name, occ, queries) in enumerate(maps):
        if progress:
            progress(f"map {k + 1}/{len(maps)}: {name} ({occ.width_cells}x{occ.height_cells}, "
                     f"{min(len(queries), config.max_queries)} queries)")
        row, paths = benchmark_map(planner, name, occ, queries, config)
        rows.append(row)
        drawn.append(paths)
    return rows, drawn


def _f(value: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(value) else f"{value:.{digits}f}"


def markdown(rows: list[MapRow], model: str, config: MapBenchmarkConfig,
             network_note: str = "") -> str:
    """The per-map table, with the speed ratios the planner is held to (``network_note``: a
    sentence on what guides the network, for the network-only table)."""
    lines = [
        f"Real-map benchmark, model `{model}`: every scenario query planned with the guarantee "
        f"on; OMPL RRT-Connect + shortcut on the first {config.ompl_queries} queries of each "
        f"map ({config.ompl_time_limit_s} s limit), pyastar2d (C++ 8-connected grid A*) on all.",
        "",
        "| map | cells | queries | valid | in collision | sources | rerun identical | "
        "length / optimum: median, p90, p99, max | p50 / p95 / max [ms] | first query [ms] | "
        "OMPL solved | OMPL p50 [ms] | A* p50 [ms] | p50 vs OMPL | p50 vs A* | batched [q/s] | "
        "batched vs OMPL | batched vs A* |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        sources = ", ".join(f"{k} {v}" for k, v in sorted(r.sources.items())) or "-"
        lines.append(
            f"| {r.name} | {r.cells} | {r.queries} | {100 * r.valid_rate:.1f}% | "
            f"{r.in_collision} | {sources} | {'yes' if r.rerun_identical else 'NO'} | "
            f"{_f(r.length_median)}, {_f(r.length_p90)}, {_f(r.length_p99)}, "
            f"{_f(r.length_max)} | {_f(r.p50_ms)} / {_f(r.p95_ms)} / {_f(r.max_ms, 1)} | "
            f"{_f(r.first_query_ms, 1)} "
            f"| {_f(100 * r.ompl_solved_rate, 0)}% | {_f(r.ompl_p50_ms)} | {_f(r.astar_p50_ms)} "
            f"| {_f(r.p50_ms / r.ompl_p50_ms, 2)}x | {_f(r.p50_ms / r.astar_p50_ms, 2)}x | "
            f"{r.batched_qps:.0f} | {_f(r.batched_qps / r.ompl_qps, 1)}x | "
            f"{_f(r.batched_qps / r.astar_qps, 1)}x |")
    lines += ["", "Length: the scenario's optimum is 8-connected without corner cutting; the "
              "planner's paths are pulled tight (any angle), so they can be shorter. Latency: "
              "one `plan` call, after the first query of the map. First query: a fresh map "
              "cache, the map's per-map work included.", "", "The network policy of each map "
              "(decided once, from counted work):", ""]
    lines += [f"- {r.name}: {r.network_policy}" for r in rows]
    if any(r.network_only for r in rows):
        lines += ["", *network_only_markdown(rows, network_note)]
    return "\n".join(lines) + "\n"


def _is_maze(name: str) -> bool:
    return "maze" in name.lower()


def network_only_markdown(rows: list[MapRow], note: str = "") -> list[str]:
    """The network-alone table and the learning targets it is held to: solved >= 90% of the
    queries on every non-maze map at the planner's attempts (>= 50% on mazes), >= 75% with one
    recall on the non-maze maps, and the solved paths at most 1.05x the optimum (median) and
    1.2x (p90) on every map. ``note``: what guides the network, said under the heading."""
    lines = ["Network only (guarantee off: no straight line, no search of the map's cells; the "
             "network asked on every query): solved share, and the solved paths' length over "
             "the optimum." + (f" {note}" if note else ""), "",
             "| map | recalls | solved | length: median, p90 |", "|---|---|---|---|"]
    for r in rows:
        for n in r.network_only:
            lines.append(f"| {r.name} | {n['attempts']} | {_f(100 * n['solved_rate'], 1)}% | "
                         f"{_f(n['length_median'])}, {_f(n['length_p90'])} |")
    checks = []
    for r in rows:
        if not r.network_only:
            continue
        one, most = r.network_only[0], r.network_only[-1]
        need = 0.5 if _is_maze(r.name) else 0.9
        ok = most["solved_rate"] >= need
        if not _is_maze(r.name):
            ok = ok and one["solved_rate"] >= 0.75
        med, p90 = most["length_median"], most["length_p90"]
        ok = ok and med <= 1.05 and p90 <= 1.2
        checks.append(ok)
    lines += ["", f"Maps meeting every network-only target (solved >= 90%, mazes >= 50%, at the "
              f"planner's attempts; >= 75% with one recall off mazes; length median <= 1.05x, "
              f"p90 <= 1.2x): {sum(checks)} of {len(checks)}."]
    return lines


def save_png(maps: list[tuple[str, OccupancyMap, Queries]], drawn: list[list],
             rows: list[MapRow], path: str | Path) -> Path:
    """Each map with a few of its planned paths, and its headline figures as the title."""
    plt = pyplot()
    n = len(maps)
    cols = min(4, n)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 4.2 * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    colours = plt.get_cmap("tab10")
    for k, ((name, occ, _), paths, row) in enumerate(zip(maps, drawn, rows)):
        ax = axes.ravel()[k]
        x0, x1, y0, y1 = occ.extent_m
        ax.imshow(occ.blocked(), cmap="Greys", origin="lower", extent=(x0, x1, y0, y1),
                  interpolation="nearest")
        for j, p in enumerate(paths):
            ax.plot(p[:, 0], p[:, 1], "-", color=colours(j % 10), lw=1.4)
            ax.plot(p[0, 0], p[0, 1], "o", color=colours(j % 10), ms=4)
            ax.plot(p[-1, 0], p[-1, 1], "*", color=colours(j % 10), ms=7)
        ax.set_title(f"{name}\nvalid {100 * row.valid_rate:.0f}%, length x{row.length_median:.3f}"
                     f", p50 {row.p50_ms:.2f} ms", fontsize=8)
        ax.set_aspect("equal")
    fig.suptitle("lstm-planner on real maps: planned paths (o start, * goal; black = blocked)",
                 fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def write_json(rows: list[MapRow], path: str | Path) -> Path:
    """Every row as JSON."""
    out = Path(path)
    data = [dict(asdict(r), network_share=r.network_share) for r in rows]
    out.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n", encoding="utf-8")
    return out
