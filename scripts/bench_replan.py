#!/usr/bin/env python3
"""Benchmark replanning latency: a map whose obstacle now sits on the active path -> the new
path on ``plan``, measured from the map's publication (target p50 <= 20 ms on a paper map).

    scripts/with_env.sh python scripts/bench_replan.py                     # models/paper
    scripts/with_env.sh python scripts/bench_replan.py --model DIR --trials 50 --env 0 1 2 3

Starts planner_node from install/ (``make build`` first) with ``replan_min_interval:=0``,
publishes a paper map (``--env N``: models/paper/maps/map_NN, the paper's random environment
N, 100x100 cells of 0.02 m) and the robot's pose on ``amcl_pose``, and sends one goal on
``goal_pose`` (Cs -> Cg). Each trial then
publishes the base map plus a square obstacle on a point of the active path (a different point
each time) and times the publication until the replanned path arrives on ``plan``; each new
path is checked collision-free on its map. The baseline, in the same run and on the same maps:
a fresh goal_pose goal after each trial (what the node answers when asked again; the map's
transfer not included). Also reported: the node's own figure (map arrival -> publish, from
its log line).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

from lstm_planner_core.environments import generate_environment

from replan_rig import ReplanRig, fail, is_free, obstacle_on_path, pick_model

ROBOT = (-0.75, 0.75)
GOAL = (0.8, -0.8)
_NODE_FIGURE = re.compile(r"published ([0-9.]+) ms after its arrival")


def percentiles(values_ms: list[float]) -> dict[str, float]:
    ms = np.asarray(values_ms, dtype=np.float64)
    return {"p50_ms": float(np.percentile(ms, 50)), "p95_ms": float(np.percentile(ms, 95)),
            "mean_ms": float(ms.mean()), "max_ms": float(ms.max()), "n": int(ms.size)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="model directory (default: models/paper)")
    parser.add_argument("--env", type=int, nargs="+", default=[0],
                        help="paper maps (models/paper/maps/map_NN = environment seed NN)")
    parser.add_argument("--trials", type=int, default=100, help="trials per map")
    parser.add_argument("--warmup", type=int, default=5, help="untimed trials first")
    parser.add_argument("--obstacle-cells", type=int, default=8,
                        help="edge of the moved square obstacle (cells)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="extra planner_node parameter (repeatable), e.g. "
                             "replan_network_attempts:=0")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args()

    bases = [generate_environment(env).occupancy for env in args.env]
    model, model_desc = pick_model(args.model, Path("/tmp"))
    rig = ReplanRig(model, bases[0], ROBOT,
                    [arg for param in args.param for arg in ("-p", param)])
    replan_ms: list[float] = []
    fresh_ms: list[float] = []
    collided = skipped = missed = 0
    rng = np.random.default_rng(0)
    timed = 0
    try:
        for base in bases:
            rig.publish_map(base)
            rig.settle(0.5)              # a replan of the previous map's path may come first
            count = len(rig.plans)
            rig.send_goal(GOAL)
            first = rig.wait_plan(count + 1)
            if first is None:
                return fail(f"no plan for the first goal:\n{rig.node.output()[-3000:]}")
            active = first[1]
            for _ in range(args.trials):
                moved = obstacle_on_path(base, active, float(rng.uniform(0.3, 0.7)),
                                         args.obstacle_cells // 2,
                                         [np.array(ROBOT), np.array(GOAL)])
                if moved is None or is_free(moved, active):
                    skipped += 1
                    continue
                count = len(rig.plans)
                sent = rig.publish_map(moved)
                got = rig.wait_plan(count + 1)
                if got is None:
                    missed += 1            # e.g. the goal became unreachable
                    continue
                arrived, path = got
                if not (is_free(moved, path) and np.allclose(path[[0, -1]], [ROBOT, GOAL])):
                    collided += 1
                # Baseline: the same goal asked again on the same map.
                sent_goal = rig.send_goal(GOAL)
                fresh = rig.wait_plan(count + 2)
                timed += 1
                if timed > args.warmup:
                    replan_ms.append(1e3 * (arrived - sent))
                    if fresh is not None:
                        fresh_ms.append(1e3 * (fresh[0] - sent_goal))
                active = fresh[1] if fresh is not None else path
        rig.settle(0.3)
        node_ms = [float(m.group(1)) for line in rig.rosout.lines
                   if (m := _NODE_FIGURE.search(line.msg))][args.warmup:]
    finally:
        rig.close()
    if not replan_ms:
        return fail("no replans were timed")
    names = ", ".join(f"map_{env:02d}" for env in args.env)
    report = {"model": model_desc, "map": f"paper maps {names}", "params": args.param,
              "map_to_replanned_path": percentiles(replan_ms),
              "node_map_arrival_to_publish": percentiles(node_ms) if node_ms else None,
              "baseline_goal_pose_to_plan": percentiles(fresh_ms) if fresh_ms else None,
              "replans_colliding": collided, "trials_skipped": skipped,
              "maps_without_replan": missed}
    print(f"model: {model_desc}; map: {report['map']}; params: {args.param}; replans "
          f"colliding or misplaced: {collided}; skipped trials: {skipped}; maps without a "
          f"replan: {missed}")
    for key in ("map_to_replanned_path", "node_map_arrival_to_publish",
                "baseline_goal_pose_to_plan"):
        row = report[key]
        if row:
            print(f"  {key:28s} p50 {row['p50_ms']:7.2f} ms  p95 {row['p95_ms']:7.2f} ms  "
                  f"mean {row['mean_ms']:7.2f} ms  max {row['max_ms']:7.2f} ms  (n={row['n']})")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return 0 if collided == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
