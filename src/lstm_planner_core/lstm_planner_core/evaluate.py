"""The paper's evaluations of a trained model: Table 3, Fig. 8, unseen maps, lengths, latency.

Success of a query (Table 3) = the recalled polyline start -> nodes -> goal touches no blocked
cell of the full-resolution map (the exact closed-square check of
:mod:`lstm_planner_core.collision`); the network alone, no repair. Queries are drawn uniformly
from the paper's start region Cs and goal region Cg with a seeded generator, so every figure is
reproducible from its command. On unseen maps the queries may also be drawn anywhere in free
space (``sampling="anywhere"``, as the dataset builder draws them), and the spread over maps
is reported (:func:`success_summary`: minimum, median and mean per-map success).

Every protocol takes ``attempts`` (default 1, the paper's single recall): with more, a query
whose path collides is recalled again under the next symmetry of the square
(:mod:`lstm_planner_core.symmetric_recall`) and counts as solved when one of its recalls is
free. Still the network alone: the check chooses among its paths, nothing repairs them.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lstm_planner_core.collision import segments_blocked
from lstm_planner_core.environments import (
    Box,
    Environment,
    EnvironmentConfig,
    environment_from_obstacles,
    generate_environment,
    perturb_environment,
)
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.paths import length_m
from lstm_planner_core.plotting import draw_occupancy, pyplot, save_figure
from lstm_planner_core.queries import QueryDraw, QueryPairs, QueryRegion, sample_queries
from lstm_planner_core.recall import BatchRecallResult, MapContext, Recaller
from lstm_planner_core.recall_engine import RecallError
from lstm_planner_core.symmetric_recall import SymmetricContexts, recall_until_free

UNSEEN_SEED_BASE = 20_000_000
"""Unseen evaluation maps use generator seeds from here on."""


def paths_free_world(occupancy: OccupancyMap, paths_m: np.ndarray, lengths: np.ndarray,
                     blocking: BlockingConfig = BlockingConfig()) -> np.ndarray:
    """Bool ``[B]``: whether each padded world polyline touches no blocked cell.

    Args:
        occupancy: the full-resolution map.
        paths_m: float ``[B, L, 2]`` world points (metres), row ``i`` valid up to
            ``lengths[i]``; non-finite points in the valid part make the path collide.
        lengths: int ``[B]`` points per path (>= 2).
    """
    paths = np.asarray(paths_m, dtype=np.float64)
    lens = np.asarray(lengths, dtype=np.int64)
    if paths.ndim != 3 or paths.shape[2] != 2 or lens.shape != (paths.shape[0],):
        raise ValueError(f"paths must be [B, L, 2] with lengths [B], got {paths.shape}, "
                         f"{lens.shape}")
    if lens.size and (lens.min() < 2 or lens.max() > paths.shape[1]):
        raise ValueError("every path needs 2 <= length <= L points")
    cells = occupancy.world_to_cell(paths)
    valid = np.arange(paths.shape[1] - 1)[None, :] < (lens[:, None] - 1)     # [B, L - 1]
    hit = segments_blocked(occupancy.blocked(blocking), cells[:, :-1][valid],
                           cells[:, 1:][valid])
    owner = np.nonzero(valid)[0]
    collides = np.bincount(owner, weights=hit.astype(np.float64), minlength=lens.size) > 0
    return ~collides


def path_lengths(paths: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """float64 ``[B]`` polyline lengths of padded paths ``[B, L, 2]`` with ``lengths [B]``."""
    p = np.asarray(paths, dtype=np.float64)
    seg = np.linalg.norm(np.diff(p, axis=1), axis=-1)
    valid = np.arange(p.shape[1] - 1)[None, :] < (np.asarray(lengths)[:, None] - 1)
    return np.where(valid, seg, 0.0).sum(axis=1)


@dataclass(frozen=True)
class MapEvaluation:
    """Network-only results on one map.

    Attributes:
        name: the map's label (``map1``...).
        queries: number of Cs -> Cg queries.
        success_rate: share of collision-free recalled paths.
        reached_rate: share that came within the goal threshold before the step limit.
        mean_length_m: mean path length over the successful paths (NaN if none).
        mean_nodes: mean number of path points (start and goal included).
        recall_s: wall time of the batched recall and its checks (seconds).
        mean_recalls: recalls per query (1 unless the evaluation makes several attempts).
    """

    name: str
    queries: int
    success_rate: float
    reached_rate: float
    mean_length_m: float
    mean_nodes: float
    recall_s: float
    mean_recalls: float = 1.0


@dataclass(frozen=True, eq=False)
class MapRun:
    """One map's evaluation with the recalled paths (world metres) and per-query success."""

    evaluation: MapEvaluation
    paths: BatchRecallResult
    success: np.ndarray


def evaluate_queries(recaller: Recaller, occupancy: OccupancyMap, starts_m: np.ndarray,
                     goals_m: np.ndarray, name: str = "map",
                     blocking: BlockingConfig = BlockingConfig(),
                     context: MapContext | None = None, attempts: int = 1) -> MapRun:
    """Recall every query ``[B, 2] -> [B, 2]`` (world metres) in batches and check it.

    Args:
        attempts: recalls per query at most: while a query's path collides, it is recalled
            again under the next symmetry of the square
            (:func:`lstm_planner_core.symmetric_recall.recall_until_free`); 1 = one recall.
    """
    ctx = context if context is not None else recaller.context_for_map(occupancy, blocking)
    frame = ctx.frame
    if frame is None:
        raise ValueError("the context needs a frame (Recaller.context_for_map)")
    image = ctx.image if ctx.image is not None else frame.image(occupancy.blocked(blocking))
    starts_m = np.asarray(starts_m, dtype=np.float64)
    goals_m = np.asarray(goals_m, dtype=np.float64)

    def world_paths(batch: BatchRecallResult, rows: np.ndarray) -> np.ndarray:
        world = frame.net_to_world(batch.paths)
        idx = np.arange(len(batch))
        world[idx, 0] = starts_m[rows]
        world[idx, batch.lengths - 1] = goals_m[rows]
        return world

    def is_free(batch: BatchRecallResult, rows: np.ndarray) -> np.ndarray:
        return paths_free_world(occupancy, world_paths(batch, rows), batch.lengths, blocking)

    t0 = time.perf_counter()
    chosen = recall_until_free(recaller, SymmetricContexts(recaller, image, frame, base=ctx),
                               frame.world_to_net(starts_m), frame.world_to_net(goals_m),
                               is_free, attempts)
    elapsed = time.perf_counter() - t0
    res, ok = chosen.paths, chosen.free
    world_res = BatchRecallResult(paths=world_paths(res, np.arange(len(res))),
                                  lengths=res.lengths, reached_goal=res.reached_goal,
                                  steps=res.steps)
    lengths = path_lengths(world_res.paths, res.lengths)
    ev = MapEvaluation(name=name, queries=int(len(res)), success_rate=float(ok.mean()),
                       reached_rate=float(res.reached_goal.mean()),
                       mean_length_m=float(lengths[ok].mean()) if ok.any() else float("nan"),
                       mean_nodes=float(res.lengths.mean()), recall_s=elapsed,
                       mean_recalls=float(chosen.recalls.mean()))
    return MapRun(evaluation=ev, paths=world_res, success=ok)


def random_queries(n: int, seed: int) -> QueryPairs:
    """``n`` seeded Cs -> Cg query pairs (Table 3's, blocked points kept): starts and goals
    float64 ``[n, 2]`` (metres)."""
    return sample_queries(None, None, n, QueryRegion.PAPER, np.random.default_rng(seed),
                          draw=QueryDraw.UNCHECKED)


def anywhere_queries(occupancy: OccupancyMap, n: int, seed: int,
                     blocking: BlockingConfig = BlockingConfig(),
                     min_distance_m: float = 0.2) -> QueryPairs:
    """``n`` seeded pairs of free points anywhere in the map, at least ``min_distance_m``
    apart (the dataset's ``anywhere`` sampling): float64 ``[n, 2]`` each (metres)."""
    return sample_queries(occupancy, occupancy.blocked(blocking), n, QueryRegion.ANYWHERE,
                          np.random.default_rng(seed), draw=QueryDraw.PAIRS,
                          min_distance_m=min_distance_m)


@dataclass(frozen=True)
class SuccessSummary:
    """The spread of per-map success rates.

    Attributes:
        map_count: number of maps.
        queries: queries over all maps.
        mean_success_rate: mean of the per-map rates.
        median_success_rate: median of the per-map rates.
        min_success_rate: the worst map's rate.
        max_success_rate: the best map's rate.
        pooled_success_rate: successes / queries over all maps.
    """

    map_count: int
    queries: int
    mean_success_rate: float
    median_success_rate: float
    min_success_rate: float
    max_success_rate: float
    pooled_success_rate: float


def success_summary(rows: Sequence[MapEvaluation]) -> SuccessSummary:
    """Minimum, median, mean (and pooled) success over the maps of ``rows``.

    Raises:
        ValueError: no rows.
    """
    if not rows:
        raise ValueError("no maps to summarise")
    rates = np.array([r.success_rate for r in rows], dtype=np.float64)
    queries = np.array([r.queries for r in rows], dtype=np.float64)
    return SuccessSummary(map_count=len(rows), queries=int(queries.sum()),
                          mean_success_rate=float(rates.mean()),
                          median_success_rate=float(np.median(rates)),
                          min_success_rate=float(rates.min()),
                          max_success_rate=float(rates.max()),
                          pooled_success_rate=float((rates * queries).sum()
                                                    / max(queries.sum(), 1.0)))


def table3(recaller: Recaller, maps: Sequence[OccupancyMap], pairs: int = 10_000,
           seed: int = 0, blocking: BlockingConfig = BlockingConfig(),
           names: Sequence[str] | None = None, attempts: int = 1) -> list[MapRun]:
    """Table 3: success rate per map over ``pairs`` random Cs -> Cg queries."""
    runs = []
    for i, occ in enumerate(maps):
        starts, goals = random_queries(pairs, seed * 1000 + i)
        name = names[i] if names is not None else f"map{i + 1}"
        runs.append(evaluate_queries(recaller, occ, starts, goals, name, blocking,
                                     attempts=attempts))
    return runs


def obstacles_of(obstacles: Any) -> tuple[Box, ...]:
    """Obstacle boxes from a tuple of :class:`Box` or an array ``[K, 4]`` of
    ``(x_min, y_min, x_max, y_max)``."""
    if len(obstacles) and isinstance(obstacles[0], Box):
        return tuple(obstacles)
    arr = np.asarray(obstacles, dtype=np.float64).reshape(-1, 4)
    return tuple(Box(*map(float, row)) for row in arr)


@dataclass(frozen=True)
class PerturbRow:
    """Fig. 8, one shift: ``d`` (metres), maps, queries, collision rate (mean and std over
    maps)."""

    max_shift_m: float
    maps: int
    queries: int
    collision_rate: float
    collision_rate_std: float


def perturb_curve(recaller: Recaller, env: Environment, shifts_m: Sequence[float],
                  maps_per_shift: int = 20, pairs_per_map: int = 500, seed: int = 0,
                  blocking: BlockingConfig = BlockingConfig(),
                  attempts: int = 1) -> list[PerturbRow]:
    """Fig. 8: collision rate vs the largest obstacle shift ``d`` on perturbed copies of a map."""
    rows = []
    for j, d in enumerate(shifts_m):
        rates = []
        for k in range(maps_per_shift):
            pert = perturb_environment(env, float(d), seed=seed * 100_000 + j * 1000 + k)
            starts, goals = random_queries(pairs_per_map, seed * 100_000 + j * 1000 + k)
            run = evaluate_queries(recaller, pert.occupancy, starts, goals, f"d{d}", blocking,
                                   attempts=attempts)
            rates.append(1.0 - run.evaluation.success_rate)
        rows.append(PerturbRow(max_shift_m=float(d), maps=maps_per_shift,
                               queries=maps_per_shift * pairs_per_map,
                               collision_rate=float(np.mean(rates)),
                               collision_rate_std=float(np.std(rates))))
    return rows


def unseen_environments(maps: int = 20, seed: int = 0,
                        config: EnvironmentConfig = EnvironmentConfig()) -> list[Environment]:
    """The unseen evaluation maps: generator seeds ``UNSEEN_SEED_BASE + seed * 1000 + i``."""
    return [generate_environment(UNSEEN_SEED_BASE + seed * 1000 + i, config)
            for i in range(maps)]


def unseen(recaller: Recaller, maps: int = 20, pairs: int = 1000, seed: int = 0,
           config: EnvironmentConfig = EnvironmentConfig(),
           blocking: BlockingConfig = BlockingConfig(), sampling: QueryRegion | str = "paper",
           min_distance_m: float = 0.2, attempts: int = 1) -> list[MapRun]:
    """Fig. 7: the same protocol as Table 3 on new random maps (seeds never trained on).

    Args:
        sampling: ``paper`` (Cs -> Cg, Table 3's queries) or ``anywhere`` (free start and goal
            anywhere, at least ``min_distance_m`` apart); ``cs_cg`` and ``free`` are aliases.

    Raises:
        ValueError: unknown sampling.
    """
    envs = unseen_environments(maps, seed, config)
    names = [f"unseen{e.seed}" for e in envs]
    try:
        region: QueryRegion | None = QueryRegion.parse(sampling)
    except ValueError:
        region = None
    if region is QueryRegion.PAPER:
        return table3(recaller, [e.occupancy for e in envs], pairs, seed + 1, blocking,
                      names=names, attempts=attempts)
    if region is not QueryRegion.ANYWHERE:
        raise ValueError(f"sampling must be paper or anywhere, got {sampling!r}")
    runs = []
    for i, (env, name) in enumerate(zip(envs, names)):
        starts, goals = anywhere_queries(env.occupancy, pairs, (seed + 1) * 1000 + i, blocking,
                                         min_distance_m)
        runs.append(evaluate_queries(recaller, env.occupancy, starts, goals, name, blocking,
                                     attempts=attempts))
    return runs


@dataclass(frozen=True)
class LengthComparison:
    """Recalled path length relative to references, over queries where both exist.

    Attributes:
        queries: queries compared against the expert.
        success_rate: share of those where the recalled path was collision-free.
        ratio_to_expert: mean (recalled length / expert length) over successful queries.
        ratio_to_shortest: mean (recalled / shortest-path length) where the shortest planner
            succeeded (NaN when it was not run or is unavailable).
        shortest_queries: how many shortest paths were planned.
        note: why the shortest comparison is missing, when it is.
    """

    queries: int
    success_rate: float
    ratio_to_expert: float
    ratio_to_shortest: float
    shortest_queries: int
    note: str = ""


def compare_lengths(recaller: Recaller, samples: Sequence[Any], max_queries: int = 200,
                    shortest_queries: int = 50, seed: int = 0,
                    blocking: BlockingConfig = BlockingConfig()) -> LengthComparison:
    """Lengths vs the expert (the dataset's own paths) and vs the shortest path.

    The shortest path is the SHORTEST_CLEARANCE teacher of :mod:`lstm_planner_core.expert`
    with zero clearance, planned for the first ``shortest_queries`` queries of each map.
    """
    rng = np.random.default_rng(seed)
    ratios, ratios_short, oks, total, n_short = [], [], [], 0, 0
    note = ""
    planner_cls = None
    try:
        from lstm_planner_core import expert as expert_mod
        planner_cls = expert_mod
    except ImportError as exc:
        note = f"shortest path unavailable: {exc}"
    for m, ms in enumerate(samples):
        n = np.asarray(ms.paths).shape[0]
        idx = rng.permutation(n)[:max_queries]
        expert = np.asarray(ms.paths, dtype=np.float64)[idx]
        run = evaluate_queries(recaller, ms.occupancy, expert[:, 0], expert[:, -1],
                               f"map{m + 1}", blocking)
        lens = path_lengths(run.paths.paths, run.paths.lengths)
        exp_len = path_lengths(expert, np.full(idx.size, expert.shape[1]))
        ok = run.success
        oks.append(ok)
        ratios.append(lens[ok] / exp_len[ok])
        total += idx.size
        if planner_cls is not None and shortest_queries > 0:
            try:
                cfg = planner_cls.ExpertConfig(teacher=planner_cls.Teacher.SHORTEST_CLEARANCE,
                                               clearance_m=0.0)
                planner = planner_cls.ExpertPlanner(ms.occupancy, blocking, cfg)
            except (TypeError, AttributeError, ValueError) as exc:
                note = f"shortest path unavailable: {exc}"
                planner_cls = None
                continue
            for q in range(min(shortest_queries, idx.size)):
                if not ok[q]:
                    continue
                res = planner.plan(expert[q, 0], expert[q, -1], seed=q)
                path = np.asarray(getattr(res, "path_m", np.zeros((0, 2))))
                if path.shape[0] >= 2:
                    short = length_m(path)
                    ratios_short.append(lens[q] / short)
                    n_short += 1
    ok_all = np.concatenate(oks) if oks else np.zeros(0, bool)
    r = np.concatenate(ratios) if ratios else np.zeros(0)
    return LengthComparison(queries=total, success_rate=float(ok_all.mean()) if total else 0.0,
                            ratio_to_expert=float(r.mean()) if r.size else float("nan"),
                            ratio_to_shortest=float(np.mean(ratios_short)) if ratios_short
                            else float("nan"), shortest_queries=n_short, note=note)


@dataclass(frozen=True)
class LatencyResult:
    """Recall latency on one map (wall time, this machine).

    Attributes:
        context_ms: per-map preparation (CAE encoding and the constant gate projection).
        single_ms_median, single_ms_p95: one query, start to goal.
        single_us_per_step: median single-query time divided by its network steps.
        mean_steps: network steps per query.
        batch_size: queries in the batched measurement.
        batch_us_per_query: batched recall time per query.
    """

    context_ms: float
    single_ms_median: float
    single_ms_p95: float
    single_us_per_step: float
    mean_steps: float
    batch_size: int
    batch_us_per_query: float


def measure_latency(recaller: Recaller, occupancy: OccupancyMap, queries: int = 300,
                    batch_size: int = 1000, seed: int = 0,
                    blocking: BlockingConfig = BlockingConfig()) -> LatencyResult:
    """Time single-query and batched recall on random Cs -> Cg queries of one map."""
    t0 = time.perf_counter()
    for _ in range(10):
        ctx = recaller.context_for_map(occupancy, blocking)
    context_ms = (time.perf_counter() - t0) / 10 * 1e3
    frame = ctx.frame
    if frame is None:
        raise RecallError("the recall context has no network frame")
    starts, goals = random_queries(max(queries, batch_size), seed)
    s_net, g_net = frame.world_to_net(starts), frame.world_to_net(goals)
    for i in range(min(20, queries)):
        recaller.recall(ctx, s_net[i], g_net[i])
    times, steps = [], []
    for i in range(queries):
        t = time.perf_counter()
        res = recaller.recall(ctx, s_net[i], g_net[i])
        times.append(time.perf_counter() - t)
        steps.append(res.steps)
    times_ms = np.asarray(times) * 1e3
    batch_s = math.inf
    for _ in range(3):          # the best of 3, as timeit: one call is only tens of ms
        t = time.perf_counter()
        recaller.recall_batch(s_net[:batch_size], g_net[:batch_size], contexts=ctx)
        batch_s = min(batch_s, time.perf_counter() - t)
    med = float(np.median(times_ms))
    mean_steps = float(np.mean(steps))
    return LatencyResult(context_ms=context_ms, single_ms_median=med,
                         single_ms_p95=float(np.percentile(times_ms, 95)),
                         single_us_per_step=med * 1e3 / max(mean_steps, 1.0),
                         mean_steps=mean_steps, batch_size=batch_size,
                         batch_us_per_query=batch_s / batch_size * 1e6)


# --------------------------------------------------------------------------------------------
# Output


def write_rows_csv(rows: Sequence[Any], path: str | Path) -> Path:
    """Write dataclass rows to CSV (one column per field)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    dicts = [asdict(r) for r in rows]
    with open(out, "w", newline="", encoding="utf-8") as handle:
        if dicts:
            writer = csv.DictWriter(handle, fieldnames=list(dicts[0].keys()))
            writer.writeheader()
            writer.writerows(dicts)
    return out


def format_table(rows: Sequence[MapEvaluation]) -> str:
    """Table 3 as text: one line per map, then the mean and the worst map."""
    lines = [f"{'map':<14}{'queries':>9}{'success %':>11}{'reached %':>11}"
             f"{'length m':>10}{'nodes':>7}{'recalls':>9}"]
    for r in rows:
        lines.append(f"{r.name:<14}{r.queries:>9}{100 * r.success_rate:>11.2f}"
                     f"{100 * r.reached_rate:>11.2f}{r.mean_length_m:>10.3f}"
                     f"{r.mean_nodes:>7.2f}{r.mean_recalls:>9.2f}")
    if rows:
        summary = success_summary(rows)
        lines.append(f"{'mean':<14}{summary.queries:>9}{100 * summary.mean_success_rate:>11.2f}")
        lines.append(f"{'median':<14}{'':>9}{100 * summary.median_success_rate:>11.2f}")
        lines.append(f"{'worst':<14}{'':>9}{100 * summary.min_success_rate:>11.2f}")
    return "\n".join(lines)


def plot_examples(runs: Sequence[MapRun], maps: Sequence[OccupancyMap], path: str | Path,
                  examples: int = 8, blocking: BlockingConfig = BlockingConfig()) -> Path:
    """Fig. 6-like PNG: each map with some recalled paths (green free, red colliding), a
    legend saying so, and each panel titled with the map and its network-only success."""
    plt = pyplot()
    from matplotlib.lines import Line2D
    cols = min(5, len(runs))
    rows = int(np.ceil(len(runs) / max(cols, 1)))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.9 * rows + 0.9), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for i, (run, occ) in enumerate(zip(runs, maps)):
        ax = axes[i // cols][i % cols]
        ax.set_axis_on()  # a frame marks the map's edge; ticks would only crowd the panels
        ax.set_xticks([])
        ax.set_yticks([])
        x0, x1, y0, y1 = occ.extent_m
        draw_occupancy(ax, occ, occ.blocked(blocking))
        for q in range(min(examples, len(run.paths))):
            p = run.paths.path(q)
            ax.plot(p[:, 0], p[:, 1], "-", color="tab:green" if run.success[q] else "tab:red",
                    lw=1.2)
            ax.plot(p[0, 0], p[0, 1], "D", ms=4, color="tab:blue")
            ax.plot(p[-1, 0], p[-1, 1], "*", ms=7, color="tab:orange")
        ax.set_title(f"{run.evaluation.name}: {100 * run.evaluation.success_rate:.2f}% free\n"
                     f"({run.evaluation.queries} queries)", fontsize=8)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    handles = [Line2D([], [], color="tab:green", lw=1.5, label="recalled path, collision-free"),
               Line2D([], [], color="tab:red", lw=1.5, label="recalled path, collides"),
               Line2D([], [], ls="", marker="D", ms=5, color="tab:blue", label="start"),
               Line2D([], [], ls="", marker="*", ms=8, color="tab:orange", label="goal")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle(f"Network-only recall, first {examples} queries of each map "
                 "(black: obstacles)", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.05, 1.0, 0.97))
    return save_figure(fig, path)


def plot_perturb(rows: Sequence[PerturbRow], path: str | Path) -> Path:
    """Fig. 8-like PNG: collision rate vs the largest obstacle shift (mean over the perturbed
    maps, bars one standard deviation, clipped at 0%: a rate cannot be negative)."""
    plt = pyplot()
    d = [r.max_shift_m for r in rows]
    rate = np.array([100 * r.collision_rate for r in rows])
    std = np.array([100 * r.collision_rate_std for r in rows])
    low = np.minimum(std, rate)  # the bar stops at 0%
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.errorbar(d, rate, yerr=np.vstack([low, std]), marker="o", capsize=3,
                label="collision rate (bars: 1 std over the perturbed maps)")
    ax.set_ylim(bottom=0.0, top=max(5.0, float(np.max(rate + std, initial=0.0)) * 1.15))
    ax.set_xlabel("largest obstacle shift d [m]")
    ax.set_ylabel("queries whose recalled path collides [%]")
    ax.set_title("Obstacles moved by up to +-d (paper Fig. 8)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def environment_of(samples: Any) -> Environment:
    """The :class:`Environment` of a dataset map (its obstacle boxes over the paper's space;
    the boxes of one shape stay grouped, so they move together when perturbed)."""
    boxes = obstacles_of(samples.obstacles)
    groups = tuple(getattr(samples, "obstacle_groups", ()))
    return environment_from_obstacles(boxes, samples.occupancy.width_cells, groups=groups)
