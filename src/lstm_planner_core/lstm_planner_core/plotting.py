"""Shared figure helpers: a headless pyplot, map backgrounds, and saving (one place for all)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from lstm_planner_core.occupancy_map import OccupancyMap


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def draw_occupancy(ax: Any, occupancy: OccupancyMap, blocked: np.ndarray | None = None) -> None:
    """Draw a map in world metres: free white, unknown grey, occupied (or ``blocked``) black.

    Args:
        ax: a matplotlib Axes.
        occupancy: the map; its extent sets the axes' coordinates.
        blocked: optional bool ``[rows, cols]`` mask to draw instead of the raw occupancy
            (e.g. the inflated mask a planner used).
    """
    x0, x1, y0, y1 = occupancy.extent_m
    if blocked is None:
        shade = np.where(occupancy.grid >= 50, 0.0, 1.0)
    else:
        shade = np.where(blocked, 0.15, 1.0)
    shade = np.where(occupancy.grid < 0, np.minimum(shade, 0.6), shade)
    ax.imshow(shade, origin="lower", extent=(x0, x1, y0, y1), cmap="gray", vmin=0.0, vmax=1.0,
              interpolation="nearest")


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 110,
                **savefig_kwargs: Any) -> Path:
    """Save ``fig`` to ``path`` (parent folders created) and close it; return the path."""
    plt = pyplot()
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi, **savefig_kwargs)
    finally:
        plt.close(fig)
    return out


def benchmark_figure(names: list[str], latencies_ms: list[list[float]],
                     success_pct: list[float], length_ratios: list[list[float]], title: str,
                     length_target: float | None = None) -> Any:
    """The benchmark's three panels, one row of methods each, readable without the code.

    Methods run down the y axis (horizontal boxes and bars, so long names never overlap);
    latency on a log axis; every reference line is in the legend.

    Args:
        names: method names, top to bottom.
        latencies_ms: per method, its single-query latencies (milliseconds).
        success_pct: per method, success on solvable queries (percent).
        length_ratios: per method, path length / shortest path of its solved queries.
        title: the figure's title (maps, queries, model).
        length_target: drawn as a labelled dashed line on the length panel when given.

    Returns:
        the matplotlib Figure (save it with :func:`save_figure`).
    """
    plt = pyplot()
    count = len(names)
    rows = list(range(count, 0, -1))  # first method on top
    fig, axes = plt.subplots(1, 3, figsize=(15, 1.6 + 0.62 * max(count, 3)), sharey=True)

    def boxes(ax: Any, data: list[list[float]]) -> None:
        # A method with one distinct value (or none) still gets a visible mark.
        clean = [[v for v in d if np.isfinite(v)] or [np.nan] for d in data]
        ax.boxplot(clean, positions=rows, vert=False, widths=0.55, showfliers=False,
                   medianprops={"color": "black", "lw": 1.6})

    boxes(axes[0], latencies_ms)
    axes[0].set_xscale("log")
    for y, data in zip(rows, latencies_ms):
        finite = [v for v in data if np.isfinite(v)]
        if finite:
            median = float(np.median(finite))
            axes[0].text(median, y + 0.3, f"median {median:.2f} ms", ha="center", va="bottom",
                         fontsize=7)
    axes[0].set_xlabel("single-query latency [ms] (log scale; box: quartiles, whiskers: "
                       "1.5 IQR)", fontsize=8)
    axes[0].set_title("latency (lower is better)", fontsize=10)
    axes[1].barh(rows, success_pct, height=0.55, color="tab:green")
    for y, value in zip(rows, success_pct):
        axes[1].text(min(value, 100.0) - 1.0, y, f"{value:.1f}%", va="center", ha="right",
                     fontsize=8, color="white")
    axes[1].set_xlim(0, 100)
    axes[1].set_xlabel("success on solvable queries [%] (exact check)", fontsize=8)
    axes[1].set_title("success (higher is better)", fontsize=10)
    boxes(axes[2], length_ratios)
    axes[2].axvline(1.0, color="grey", lw=1, label="shortest path (1.0)")
    if length_target is not None:
        axes[2].axvline(length_target, color="red", ls="--", lw=1,
                        label=f"target: median <= {length_target:g}x shortest")
    axes[2].set_xlabel("path length / shortest path", fontsize=8)
    axes[2].set_title("path length (lower is better)", fontsize=10)
    axes[2].legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2,
                   frameon=False)
    axes[0].set_yticks(rows)
    axes[0].set_yticklabels(names, fontsize=9)
    axes[0].set_ylim(0.4, count + 0.6)
    for ax in axes:
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def save_benchmark_png(report: Any, path: str | Path, length_target: float = 1.05) -> Path:
    """:func:`benchmark_figure` of a ``benchmark.BenchmarkReport`` (read by attribute: ``stats``
    per method with ``success_rate_solvable``; ``runs`` per method with ``time_s``, ``solved``,
    ``length_m``, ``shortest_m``; ``map_names``, ``config.queries_per_map``, ``model``),
    saved to ``path``."""
    names = list(report.stats)
    latencies = [[r.time_s * 1e3 for r in report.runs[n]] for n in names]
    success = [100.0 * report.stats[n].success_rate_solvable for n in names]
    ratios = [[r.length_m / r.shortest_m for r in report.runs[n]
               if r.solved and np.isfinite(r.shortest_m) and r.shortest_m > 0] for n in names]
    title = (f"lstm-planner benchmark: {len(report.map_names)} maps x "
             f"{report.config.queries_per_map} queries, model {report.model}")
    fig = benchmark_figure(names, latencies, success, ratios, title, length_target)
    return save_figure(fig, path)


__all__ = ["pyplot", "draw_occupancy", "save_figure", "benchmark_figure", "save_benchmark_png"]
