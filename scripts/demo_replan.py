#!/usr/bin/env python3
"""Demo: an obstacle moves across the active path a few times a second; the node replans.

    scripts/with_env.sh python scripts/demo_replan.py --out out/replan      # models/paper

Starts planner_node from install/ (``make build`` first) on a paper map (the paper's random
environment ``--env``) with the robot's pose on ``amcl_pose`` and one goal on ``goal_pose``.
Then a square obstacle sweeps across the first path at its half-way point, one step every
``1 / --rate`` seconds, each step published as a new latched map. Whenever the obstacle
lands on the path being followed, the node replans and publishes on ``plan``; the script
checks every new path on its map and draws each step (map, obstacle, the path in force) into
one PNG strip, replans in colour. Prints one line per step.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from lstm_planner_core.environments import generate_environment
from lstm_planner_core.plotting import draw_occupancy, pyplot, save_figure

from replan_rig import ReplanRig, fail, is_free, pick_model

ROBOT = (-0.75, 0.75)
GOAL = (0.8, -0.8)


def sweep_maps(base, path_m: np.ndarray, steps: int, half_cells: int, reach_m: float):
    """(map, obstacle centre) pairs: a square obstacle stepping across ``path_m`` at its
    half-way point, perpendicular to it, from ``-reach_m`` to ``+reach_m``."""
    seg = np.hypot(*np.diff(path_m, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    half = 0.5 * along[-1]
    k = int(np.clip(np.searchsorted(along, half) - 1, 0, len(seg) - 1))
    mid = np.array([np.interp(half, along, path_m[:, i]) for i in (0, 1)])
    tangent = (path_m[k + 1] - path_m[k]) / max(seg[k], 1e-9)
    across = np.array([-tangent[1], tangent[0]])
    out = []
    for offset in np.linspace(-reach_m, reach_m, steps):
        centre = mid + offset * across
        col, row = np.floor(base.world_to_cell(centre)).astype(int)
        grid = base.grid.copy()
        grid[max(row - half_cells, 0):row + half_cells,
             max(col - half_cells, 0):col + half_cells] = 100
        out.append((base.with_grid(grid), centre))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="model directory (default: models/paper)")
    parser.add_argument("--env", type=int, default=0, help="paper random environment seed")
    parser.add_argument("--steps", type=int, default=12, help="obstacle positions")
    parser.add_argument("--rate", type=float, default=4.0, help="obstacle steps per second")
    parser.add_argument("--obstacle-cells", type=int, default=12,
                        help="edge of the moving square obstacle (cells)")
    parser.add_argument("--reach", type=float, default=0.35,
                        help="the sweep's reach either side of the path (m)")
    parser.add_argument("--out", default="out/replan", help="output directory")
    args = parser.parse_args()

    base = generate_environment(args.env).occupancy
    model, model_desc = pick_model(args.model, Path("/tmp"))
    half_m = 0.5 * args.obstacle_cells * base.resolution_m
    rig = ReplanRig(model, base, ROBOT)
    frames: list[tuple[object, np.ndarray, np.ndarray, bool, float]] = []
    bad = 0
    try:
        rig.send_goal(GOAL)
        first = rig.wait_plan(1)
        if first is None:
            return fail(f"no plan for the goal:\n{rig.node.output()[-3000:]}")
        path = first[1]
        maps = sweep_maps(base, path, args.steps, args.obstacle_cells // 2, args.reach)
        for step, (occupancy, centre) in enumerate(maps):
            count = len(rig.plans)
            tick = time.perf_counter()
            sent = rig.publish_map(occupancy)
            collides = not is_free(occupancy, path)
            rig.settle(max(0.0, 1.0 / args.rate - (time.perf_counter() - tick)))
            replanned = len(rig.plans) > count
            latency = float("nan")
            if replanned:
                latency = 1e3 * (rig.plans[count][0] - sent)
                path = rig.wait_plan(len(rig.plans))[1]
                if not is_free(occupancy, path):
                    bad += 1
            verdict = (f"replanned in {latency:.1f} ms" if replanned else
                       "path blocked, no replan" if collides else "path still free")
            print(f"step {step:2d}: obstacle {'on' if collides else 'off'} the path; {verdict}")
            frames.append((occupancy, centre, path.copy(), replanned, latency))
    finally:
        rig.close()

    plt = pyplot()
    cols = min(6, len(frames))
    rows = -(-len(frames) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.4 * cols, 2.5 * rows), squeeze=False)
    for ax, (occupancy, centre, points, replanned, latency) in zip(axes.ravel(), frames):
        draw_occupancy(ax, occupancy)
        ax.add_patch(plt.Rectangle(centre - half_m, 2 * half_m, 2 * half_m, fill=False,
                                   ec="tab:orange", lw=1.5))
        ax.plot(points[:, 0], points[:, 1], "-", color="tab:red" if replanned else "tab:blue",
                lw=1.8)
        ax.plot(*ROBOT, "go", ms=4)
        ax.plot(*GOAL, "r*", ms=7)
        ax.set_title(f"replan {latency:.0f} ms" if replanned else "kept", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes.ravel()[len(frames):]:
        ax.axis("off")
    fig.suptitle(f"obstacle sweeping across the path at {args.rate:g} Hz ({model_desc}); "
                 "red: replanned path", fontsize=9)
    out = save_figure(fig, Path(args.out) / "replan_strip.png")
    replans = sum(1 for f in frames if f[3])
    print(f"{replans} replans over {len(frames)} steps, {bad} colliding; strip: {out}")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
