"""Shared figure helpers: a headless pyplot, map backgrounds, and saving (one place for all)."""

from __future__ import annotations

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


def save_figure(fig: Any, path: str | Path, dpi: int = 110, **savefig_kwargs: Any) -> Path:
    """Save ``fig`` to ``path`` (parent folders created) and close it; return the path."""
    plt = pyplot()
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi, **savefig_kwargs)
    finally:
        plt.close(fig)
    return out
