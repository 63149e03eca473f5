"""Benchmark: the learned planner against OMPL planners on identical queries, in one run.

Methods (all on the same maps and the same start/goal queries):

- ``learned (network only)``: the CAE + LSTM recall, checked, no repair (SUCCESS iff free);
- ``learned (guarantee)``: the planner as deployed: the straight line where free, the network
  where its map's policy says it pays, the exact check, the complete grid search otherwise;
- ``RRT-Connect + shortcut``, ``RRT + paper refinement``: the expert module's OMPL teachers;
- ``RRT* (fixed time)``: OMPL RRT* for a fixed wall time per query.

Measured per method: success (a path that passes the exact collision check; every method's
paths are re-checked here), single-query latency p50/p95 (wall time of one ``plan`` call),
throughput (queries/s: the learned planner batched over all queries of a map in one
``plan_batch``, the best of 3 such calls (the same work each time, deterministic); the OMPL
planners one query after another, as they cannot batch, the sum of their times), path length
relative to the grid-shortest path (8-connected Dijkstra on free cells + string pulling with
the exact check, clearance 0: an upper bound within a few percent of the true shortest), and the
spread of path length over repeats of one query (the learned planner is deterministic; the OMPL
planners get a new seed per repeat, as they would run unseeded).

Outputs: a Markdown table, a PNG, a JSON of all figures and OMPL's benchmark log format (one
"experiment" with one entry per planner, runs = queries), which ``ompl_benchmark_statistics.py``
turns into the database that Planner Arena reads.
"""

from __future__ import annotations

import json
import math
import platform
import socket
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.expert import ExpertConfig, ExpertPlanner, Teacher
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.paths import length_m
from lstm_planner_core.planner import LearnedPlanner
from lstm_planner_core.queries import QueryDraw, QueryRegion, sample_queries

NETWORK_ONLY = "learned (network only)"
GUARANTEE = "learned (guarantee)"
RRT_CONNECT = "RRT-Connect + shortcut"
RRT_PAPER = "RRT + paper refinement"
RRT_STAR = "RRT* (fixed time)"
METHODS = (NETWORK_ONLY, GUARANTEE, RRT_CONNECT, RRT_PAPER, RRT_STAR)

# OMPL's PlannerStatus names in enum order (the log's "status" enum).
_OMPL_STATUS = ("Unknown status", "Invalid start", "Invalid goal", "Unrecognized goal type",
                "Timeout", "Approximate solution", "Exact solution", "Crash", "Abort",
                "Infeasible")
_EXACT, _TIMEOUT_STATUS, _UNKNOWN = 6, 4, 0
_BATCH_REPEATS = 3
# The benchmark's query regions; its queries are drawn start side first (QueryDraw.ENDS).
_BENCHMARK_REGIONS = (QueryRegion.PAPER, QueryRegion.ANYWHERE)


@dataclass(frozen=True)
class BenchmarkConfig:
    """What the benchmark runs.

    Attributes:
        queries_per_map: start/goal pairs per map.
        pairs: ``paper`` (the paper's start and goal regions Cs and Cg) or ``anywhere``
            (anywhere free); the former names ``cs_cg`` and ``free`` are accepted as aliases.
        repeats: runs of one query (the first of the first map) for the spread figure.
        rrt_star_time_s: RRT*'s fixed wall time per query.
        expert_time_limit_s: wall-clock cap of the RRT and RRT-Connect queries.
        seed: seeds the queries and the OMPL planners.
    """

    queries_per_map: int = 50
    pairs: str = "paper"
    repeats: int = 20
    rrt_star_time_s: float = 0.05
    expert_time_limit_s: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.queries_per_map < 1 or self.repeats < 1:
            raise ValueError("queries_per_map and repeats must be >= 1")
        region = QueryRegion.parse(self.pairs)
        if region not in _BENCHMARK_REGIONS:
            raise ValueError(f"pairs must be 'paper' or 'anywhere', got {self.pairs!r}")
        object.__setattr__(self, "pairs", region.value)
        for name in ("rrt_star_time_s", "expert_time_limit_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")


@dataclass
class Run:
    """One query of one method."""

    map_index: int
    query_index: int
    solved: bool
    time_s: float
    length_m: float
    shortest_m: float
    status: str
    source: str | None = None


@dataclass
class MethodStats:
    """Summary figures of one method."""

    name: str
    queries: int
    solvable: int
    success_rate: float
    success_rate_solvable: float
    latency_p50_ms: float
    latency_p95_ms: float
    throughput_qps: float
    length_ratio_median: float
    length_ratio_p95: float
    spread_std_m: float
    spread_range_m: float
    sources: dict[str, int] = field(default_factory=dict)


@dataclass
class BenchmarkReport:
    """Every run and the per-method summaries."""

    config: BenchmarkConfig
    map_names: list[str]
    runs: dict[str, list[Run]]
    stats: dict[str, MethodStats]
    spread_lengths_m: dict[str, list[float]]
    total_s: float
    model: str
    network_attempts: int = 1

    def ratios(self) -> dict[str, float]:
        """The issue's targets as ratios against RRT-Connect + shortcut."""
        base = self.stats[RRT_CONNECT]
        learned = self.stats[GUARANTEE]
        return {
            "latency_p50_ratio_vs_rrt_connect": learned.latency_p50_ms / base.latency_p50_ms,
            "network_only_latency_p50_ratio_vs_rrt_connect":
                self.stats[NETWORK_ONLY].latency_p50_ms / base.latency_p50_ms,
            "batched_throughput_ratio_vs_rrt_connect":
                learned.throughput_qps / base.throughput_qps,
            "network_only_batched_throughput_ratio_vs_rrt_connect":
                self.stats[NETWORK_ONLY].throughput_qps / base.throughput_qps,
            "guarantee_valid_on_solvable": learned.success_rate_solvable,
            "guarantee_length_ratio_median": learned.length_ratio_median,
        }


def _length(path_m: np.ndarray) -> float:
    return length_m(path_m) if len(path_m) > 1 else math.nan


def _seeded_solver(expert: Any, seed_base: int) -> Callable[[np.ndarray, np.ndarray, int], Any]:
    """An expert's solve of query ``qi`` with its own seed, ``seed_base + qi``."""
    return lambda s, g, qi: expert.plan(s, g, seed=seed_base + qi)


def run_benchmark(planner: LearnedPlanner, maps: list[tuple[str, OccupancyMap]],
                  config: BenchmarkConfig = BenchmarkConfig(), model: str = "",
                  progress: Callable[[str], None] | None = None) -> BenchmarkReport:
    """Run every method on the same queries of every map and summarise."""
    t_start = time.perf_counter()
    say = progress or (lambda _msg: None)
    rng = np.random.default_rng(config.seed)
    runs: dict[str, list[Run]] = {m: [] for m in METHODS}
    batch_time = {NETWORK_ONLY: 0.0, GUARANTEE: 0.0}
    batch_count = 0
    spread: dict[str, list[float]] = {m: [] for m in METHODS}
    blocking = planner.config.blocking
    for mi, (name, occ) in enumerate(maps):
        say(f"map {mi + 1}/{len(maps)}: {name}")
        experts = {
            RRT_CONNECT: ExpertPlanner(occ, blocking, ExpertConfig(
                teacher=Teacher.RRT_CONNECT, time_limit_s=config.expert_time_limit_s)),
            RRT_PAPER: ExpertPlanner(occ, blocking, ExpertConfig(
                teacher=Teacher.RRT_PAPER, time_limit_s=config.expert_time_limit_s)),
            RRT_STAR: ExpertPlanner(occ, blocking, ExpertConfig(
                teacher=Teacher.RRT_STAR, rrt_star_iterations=0,
                time_limit_s=config.rrt_star_time_s)),
        }
        shortest = ExpertPlanner(occ, blocking, ExpertConfig(
            teacher=Teacher.SHORTEST_CLEARANCE, clearance_m=0.0))
        starts, goals = sample_queries(occ, occ.blocked(blocking), config.queries_per_map,
                                       config.pairs, rng, draw=QueryDraw.ENDS)
        ref = [shortest.plan(s, g, seed=0) for s, g in zip(starts, goals)]
        ref_len = [_length(r.path_m) if r.ok else math.nan for r in ref]
        planner.map_context(occ)  # per-map set-up is not part of any query's latency
        # Batched: all queries of the map in one call (one network pass); the best of
        # _BATCH_REPEATS calls, as timeit does (one call is only a few ms: a single
        # measurement mostly measures whatever else the machine did in those ms).
        for method, repair in ((NETWORK_ONLY, False), (GUARANTEE, True)):
            planner.plan_batch(occ, starts[:1], goals[:1], allow_repair=repair)  # warm
            best = math.inf
            for _ in range(_BATCH_REPEATS):
                t0 = time.perf_counter()
                planner.plan_batch(occ, starts, goals, allow_repair=repair)
                best = min(best, time.perf_counter() - t0)
            batch_time[method] += best
        batch_count += len(starts)
        # One method at a time over all queries of the map (as OMPL's benchmark does), so that
        # no method pays for the cache another one just evicted.
        solvers: list[tuple[str, Callable[[np.ndarray, np.ndarray, int], Any]]] = [
            (NETWORK_ONLY, lambda s, g, _qi: planner.plan(occ, s, g, allow_repair=False)),
            (GUARANTEE, lambda s, g, _qi: planner.plan(occ, s, g, allow_repair=True))]
        for method, expert in experts.items():
            solvers.append((method, _seeded_solver(expert, config.seed * 1_000_003 + mi * 10_007)))
        for method, solve in solvers:
            for qi, (s, g) in enumerate(zip(starts, goals)):
                t0 = time.perf_counter()
                result = solve(s, g, qi)
                elapsed = time.perf_counter() - t0
                solved = result.ok and path_is_free_m(occ, result.path_m, blocking)
                source = getattr(result, "source", None)
                runs[method].append(Run(mi, qi, solved, elapsed,
                                        _length(result.path_m) if solved else math.nan,
                                        ref_len[qi], result.status.name,
                                        source.value if source is not None else None))
        if mi == 0:
            say(f"  spread: {config.repeats} repeats of query 0")
            s, g = starts[0], goals[0]
            for _ in range(config.repeats):
                for method, repair in ((NETWORK_ONLY, False), (GUARANTEE, True)):
                    result = planner.plan(occ, s, g, allow_repair=repair)
                    spread[method].append(_length(result.path_m) if result.ok else math.nan)
            for method, expert in experts.items():
                for rep in range(config.repeats):
                    result = expert.plan(s, g, seed=config.seed * 7919 + rep)
                    spread[method].append(_length(result.path_m) if result.ok else math.nan)
    stats = {}
    for method in METHODS:
        throughput = (batch_count / batch_time[method] if method in batch_time
                      else len(runs[method]) / sum(r.time_s for r in runs[method]))
        stats[method] = _summarise(method, runs[method], throughput, spread[method])
    return BenchmarkReport(config=config, map_names=[n for n, _ in maps], runs=runs,
                           stats=stats, spread_lengths_m=spread,
                           total_s=time.perf_counter() - t_start, model=model,
                           network_attempts=planner.config.network_attempts)


def _summarise(name: str, runs: list[Run], throughput_qps: float,
               spread_m: list[float]) -> MethodStats:
    times = np.array([r.time_s for r in runs])
    solvable = [r for r in runs if math.isfinite(r.shortest_m)]
    ratios = np.array([r.length_m / r.shortest_m for r in solvable if r.solved])
    spread = np.array([v for v in spread_m if math.isfinite(v)])
    sources: dict[str, int] = {}
    for r in runs:
        if r.solved and r.source:
            sources[r.source] = sources.get(r.source, 0) + 1
    return MethodStats(
        name=name, queries=len(runs), solvable=len(solvable),
        success_rate=float(np.mean([r.solved for r in runs])),
        success_rate_solvable=float(np.mean([r.solved for r in solvable])) if solvable
        else math.nan,
        latency_p50_ms=float(np.percentile(times, 50) * 1e3),
        latency_p95_ms=float(np.percentile(times, 95) * 1e3),
        throughput_qps=float(throughput_qps),
        length_ratio_median=float(np.median(ratios)) if ratios.size else math.nan,
        length_ratio_p95=float(np.percentile(ratios, 95)) if ratios.size else math.nan,
        spread_std_m=float(spread.std()) if spread.size else math.nan,
        spread_range_m=float(np.ptp(spread)) if spread.size else math.nan,
        sources=sources)


def markdown_table(report: BenchmarkReport) -> str:
    """The summary as a Markdown table, with the target ratios below it."""
    cfg = report.config
    n_maps = len(report.map_names)
    lines = [
        f"Benchmark: {n_maps} map(s) x {cfg.queries_per_map} queries ({cfg.pairs}), "
        f"seed {cfg.seed}, model `{report.model}` (network attempts "
        f"{report.network_attempts}); {platform.processor() or platform.machine()}"
        f", {report.total_s:.0f} s in all.",
        "",
        "| method | success | success (solvable) | latency p50 [ms] | latency p95 [ms] | "
        "throughput [q/s] | length / shortest (median, p95) | spread over "
        f"{cfg.repeats} repeats (std, range) [m] | sources |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in report.stats.values():
        sources = ", ".join(f"{k} {v}" for k, v in sorted(s.sources.items())) or "-"
        lines.append(
            f"| {s.name} | {100 * s.success_rate:.1f}% | {100 * s.success_rate_solvable:.1f}% "
            f"| {s.latency_p50_ms:.3f} | {s.latency_p95_ms:.3f} | {s.throughput_qps:.0f} | "
            f"{s.length_ratio_median:.3f}, {s.length_ratio_p95:.3f} | "
            f"{s.spread_std_m:.4f}, {s.spread_range_m:.4f} | {sources} |")
    lines += ["", "Against RRT-Connect + shortcut (targets: latency <= 0.5x, batched throughput "
              ">= 20x, 100% valid on solvable queries, length median <= 1.05x shortest):", ""]
    for key, value in report.ratios().items():
        lines.append(f"- {key}: {value:.3f}")
    lines += ["", "Throughput: the learned planner batched (one plan_batch per map); the OMPL "
              "planners one query after another. Shortest: 8-connected Dijkstra + string "
              "pulling, clearance 0. Success counts only paths that pass the exact check."]
    return "\n".join(lines) + "\n"


def save_png(report: BenchmarkReport, path: str | Path) -> None:
    """Latency, success and path-length ratio per method (one labelled row per method)."""
    from lstm_planner_core.plotting import save_benchmark_png
    save_benchmark_png(report, path)


def write_ompl_log(report: BenchmarkReport, path: str | Path) -> None:
    """Write the runs in OMPL's benchmark log format (ompl::tools::Benchmark::saveResultsToFile).

    One experiment; one planner entry per method; each query is one run with the properties
    ``time REAL``, ``solved BOOLEAN``, ``status ENUM``, ``length REAL``,
    ``length ratio REAL`` and ``map INTEGER``. ``ompl_benchmark_statistics.py file.log`` turns
    it into the SQLite database Planner Arena reads.
    """
    cfg = report.config
    out = [
        "OMPL version 2.0.1",
        "Experiment lstm-planner-benchmark",
        "3 experiment properties",
        f"maps INTEGER = {len(report.map_names)}",
        f"queries_per_map INTEGER = {cfg.queries_per_map}",
        f"rrt_star_time REAL = {cfg.rrt_star_time_s}",
        f"Running on {socket.gethostname() or 'UNKNOWN'}",
        f"Starting at {time.strftime('%Y-%b-%d %H:%M:%S')}",
        "<<<|", f"maps: {', '.join(report.map_names)}; model: {report.model}", "|>>>",
        "<<<|", f"{platform.platform()} {platform.processor()}", "|>>>",
        f"{cfg.seed} is the random seed",
        f"{cfg.expert_time_limit_s} seconds per run",
        "0 MB per run",
        f"{len(next(iter(report.runs.values())))} runs per planner",
        f"{report.total_s} seconds spent to collect the data",
        "1 enum type",
        "status|" + "|".join(_OMPL_STATUS),
        f"{len(report.runs)} planners",
    ]
    props = ["length REAL", "length ratio REAL", "map INTEGER", "solved BOOLEAN",
             "status ENUM", "time REAL"]
    for method, runs in report.runs.items():
        out += [method.replace(" ", "_"), "0 common properties",
                f"{len(props)} properties for each run", *props, f"{len(runs)} runs"]
        for r in runs:
            status = (_EXACT if r.solved else _TIMEOUT_STATUS if r.status == "TIMEOUT"
                      else _UNKNOWN)
            ratio = r.length_m / r.shortest_m if r.solved and math.isfinite(r.shortest_m) \
                else math.nan
            values = [_num(r.length_m), _num(ratio), str(r.map_index), str(int(r.solved)),
                      str(status), _num(r.time_s)]
            out.append("; ".join(values) + "; ")
        out.append(".")
    Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")


def _num(value: float) -> str:
    return repr(float(value)) if math.isfinite(value) else "nan"


def write_json(report: BenchmarkReport, path: str | Path) -> None:
    """All summary figures and the target ratios as JSON."""
    data = {"config": asdict(report.config), "maps": report.map_names, "model": report.model,
            "total_s": report.total_s, "ratios": report.ratios(),
            "stats": {k: asdict(v) for k, v in report.stats.items()},
            "spread_lengths_m": report.spread_lengths_m}
    Path(path).write_text(json.dumps(data, indent=2, default=_json_default) + "\n",
                          encoding="utf-8")


def _json_default(value: object) -> object:
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")

