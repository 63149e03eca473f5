"""A training run's learning curve (CSV and PNG, rewritten every epoch) and progress bars."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, Sequence

from lstm_planner_core.plotting import pyplot, save_figure

CURVE_CSV = "learning_curve.csv"
CURVE_PNG = "learning_curve.png"


def write_learning_curve(history: list[dict[str, float]], out_dir: Path, title: str,
                         panels: Sequence[tuple[str, Sequence[str]]], png: bool = True) -> None:
    """Rewrite ``learning_curve.csv`` and (with ``png``) ``learning_curve.png`` (Agg)."""
    if not history:
        return
    keys = list(history[0].keys())
    tmp = out_dir / f".{CURVE_CSV}.tmp"
    with open(tmp, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(history)
    os.replace(tmp, out_dir / CURVE_CSV)
    if not png:
        return
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.6), squeeze=False)
    epochs = [row["epoch"] for row in history]
    for ax, (ylabel, names) in zip(axes[0], panels):
        for name in names:
            if name in history[0]:
                ax.plot(epochs, [row[name] for row in history], label=name)
        ax.set_xlabel("epoch")
        ax.set_ylabel(ylabel)
        if "loss" in ylabel or "error" in ylabel:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, out_dir / CURVE_PNG)


def _plot_now(epoch: int, epochs: int, every: int) -> bool:
    return (epoch + 1) % every == 0 or epoch + 1 == epochs


def _progress(iterable: Any, enabled: bool, **kwargs: Any) -> Any:
    if not enabled:
        return iterable
    from tqdm import tqdm
    return tqdm(iterable, dynamic_ncols=True, leave=False, **kwargs)


__all__ = ["CURVE_CSV", "CURVE_PNG", "write_learning_curve"]
