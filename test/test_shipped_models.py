"""The shipped models' quality floors (network only, the exact check) and the planner's
recorded outputs: a change that makes the models or the planner worse, or changes a path,
fails here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core.environments import environment_preset, generate_environment
from lstm_planner_core.evaluate import evaluate_queries, random_queries
from lstm_planner_core.map_io import load_map
from lstm_planner_core.planner import LearnedPlanner, PlannerConfig
from lstm_planner_core.recall import Recaller, model_recall_config

from plan_digest import plan_digest
from reference_check import ReferenceGrid

ROOT = Path(__file__).resolve().parents[1]
PAPER_MAPS = sorted((ROOT / "models" / "paper" / "maps").glob("map_*.yaml"))


def recaller(name: str) -> Recaller:
    planner = LearnedPlanner.from_model_dir(ROOT / "models" / name, PlannerConfig())
    model = planner.proposer.model
    return Recaller(model, model_recall_config(model))


@pytest.mark.parametrize("name,floor", [("paper", 0.97), ("general", 0.85)])
def test_network_only_success_on_the_paper_maps(name: str, floor: float) -> None:
    rec = recaller(name)
    rates = []
    for k, path in enumerate(PAPER_MAPS):
        starts, goals = random_queries(60, seed=1000 + k)
        run = evaluate_queries(rec, load_map(path), starts, goals, name=path.stem, attempts=8)
        rates.append(run.evaluation.success_rate)
    assert np.mean(rates) >= floor, rates


def test_general_plans_maps_it_never_saw() -> None:
    """models/general on unseen maps of the varied generator (seeds no training set used)."""
    rec = recaller("general")
    rates = []
    for seed in range(31_000_000, 31_000_006):
        env = generate_environment(seed, environment_preset("varied"))
        starts, goals = random_queries(60, seed=seed)
        run = evaluate_queries(rec, env.occupancy, starts, goals, attempts=8)
        rates.append(run.evaluation.success_rate)
    assert np.mean(rates) >= 0.85, rates
    # models/paper knows its maps, not these: the general model must be the better one here.
    paper = recaller("paper")
    paper_rates = []
    for seed in range(31_000_000, 31_000_006):
        env = generate_environment(seed, environment_preset("varied"))
        starts, goals = random_queries(60, seed=seed)
        paper_rates.append(evaluate_queries(paper, env.occupancy, starts, goals,
                                            attempts=8).evaluation.success_rate)
    assert np.mean(rates) > np.mean(paper_rates) + 0.2


# The search's answers to the 500 queries below (sha256 of statuses, sources and path bytes).
# A deliberate change of the planner's answers updates it, with the reason in the commit.
RECORDED_SEARCH = "b83ff027fbc927f3"


def paper_queries(k: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(k)
    return rng.uniform(-1.0, 1.0, (n, 2)), rng.uniform(-1.0, 1.0, (n, 2))


def test_planner_outputs_are_recorded_and_reproducible_bit_for_bit() -> None:
    """500 queries on the paper maps from two planners, batched and one by one: the same
    bytes, and the same as recorded."""
    planners = [LearnedPlanner.from_model_dir(ROOT / "models" / "general", PlannerConfig())
                for _ in range(2)]
    fingerprints = []
    for planner in planners:
        results = []
        for k, path in enumerate(PAPER_MAPS):
            occ = load_map(path)
            starts, goals = paper_queries(k, 50)
            batch = planner.plan_batch(occ, starts, goals)
            ref = ReferenceGrid.of_map(occ)
            assert all(ref.path_free(r.path_m) for r in batch if r.ok)
            singles = [planner.plan(occ, s, g) for s, g in zip(starts[:10], goals[:10])]
            assert plan_digest(batch[:10]) == plan_digest(singles)
            results += batch
        fingerprints.append(plan_digest(results))
        assert sum(r.ok for r in results) > 300
    assert fingerprints[0] == fingerprints[1]
    assert fingerprints[0] == RECORDED_SEARCH


def test_network_paths_are_reproducible_bit_for_bit() -> None:
    runs = []
    for _ in range(2):
        planner = LearnedPlanner.from_model_dir(ROOT / "models" / "general", PlannerConfig())
        occ = load_map(PAPER_MAPS[0])
        starts, goals = paper_queries(0, 30)
        runs.append(plan_digest(planner.plan_batch(occ, starts, goals, allow_repair=False)))
    assert runs[0] == runs[1]


def test_the_planner_recalls_with_the_models_own_settings() -> None:
    """Deployed = evaluated: the step limit is the checkpoint's unless the config sets one."""
    for name in ("paper", "general"):
        planner = LearnedPlanner.from_model_dir(ROOT / "models" / name, PlannerConfig())
        model = planner.proposer.model
        assert planner.proposer.max_steps == model_recall_config(model).max_steps
        mine = LearnedPlanner.from_model_dir(ROOT / "models" / name,
                                             PlannerConfig(max_recall_steps=7))
        assert mine.proposer.max_steps == 7


def test_the_scale_free_model_keeps_its_floor_on_unseen_family_maps() -> None:
    """models/scale_free, network only at the planner's 8 attempts and steering for the goal
    alone (no coarse route), on unseen 200-cell family maps (seeds of the evaluation, above
    every training seed): its recorded 100%, 100% and 100% with margin (run 5 had 100%, 100%
    and 85%; the version before the action mask 95%, 100% and 30%), and a mean well above
    models/general's 55% on the same queries."""
    from lstm_planner_core.evaluate_families import FamilyEvalConfig, evaluate_families
    from lstm_planner_core.scale_free.attempts import SymmetricScaleFree

    planner = LearnedPlanner.from_model_dir(ROOT / "models" / "scale_free",
                                            PlannerConfig(coarse_route=False))
    assert isinstance(planner.proposer, SymmetricScaleFree)
    config = FamilyEvalConfig(families=("cave", "warehouse", "clutter"), maps_per_family=1,
                              size_cells=200, pairs=20, attempts=(8,))
    rates = {r.family: r.results[0].solved_rate for r in evaluate_families(planner, config)}
    assert rates["cave"] >= 0.9 and rates["warehouse"] >= 0.9 and rates["clutter"] >= 0.8
    assert np.mean(list(rates.values())) >= 0.9


def test_the_scale_free_model_following_the_coarse_route_solves_rooms_and_mazes() -> None:
    """The same network following the map's coarse route (the planner's default): on unseen
    rooms and maze maps, where steering for the goal alone gets lost behind doors, at least
    90% at 8 attempts (recorded: 100% on every family map), and more than without the route
    on the same queries."""
    from lstm_planner_core.evaluate_families import FamilyEvalConfig, evaluate_families

    config = FamilyEvalConfig(families=("rooms", "maze"), maps_per_family=1, size_cells=128,
                              pairs=20, attempts=(8,))
    rates = {}
    for route in (True, False):
        planner = LearnedPlanner.from_model_dir(ROOT / "models" / "scale_free",
                                                PlannerConfig(coarse_route=route))
        assert (planner.proposer.coarse_route is not None) == route
        rates[route] = {r.family: r.results[0].solved_rate
                        for r in evaluate_families(planner, config)}
    assert min(rates[True].values()) >= 0.9, rates
    assert np.mean(list(rates[True].values())) > np.mean(list(rates[False].values())), rates


def test_the_scale_free_model_following_the_coarse_route_solves_with_one_recall() -> None:
    """One recall along the coarse route, on unseen 128-cell rooms, maze and clutter maps: at
    least 90% each (recorded: 100% on all three; run 5, before the mixed-resolution data, had
    95%, 100% and 70%)."""
    from lstm_planner_core.evaluate_families import FamilyEvalConfig, evaluate_families

    planner = LearnedPlanner.from_model_dir(ROOT / "models" / "scale_free", PlannerConfig())
    config = FamilyEvalConfig(families=("rooms", "maze", "clutter"), maps_per_family=1,
                              size_cells=128, pairs=20, attempts=(1,))
    rates = {r.family: r.results[0].solved_rate for r in evaluate_families(planner, config)}
    assert min(rates.values()) >= 0.9, rates
