"""Recall under the square's symmetries (``symmetric_recall``): one attempt is the plain recall,
later attempts are the mirrored recall mirrored back, the check chooses, and the planner and
the evaluation use it alike."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lstm_planner_core.evaluate import anywhere_queries, evaluate_queries, paths_free_world
from lstm_planner_core.planner import (
    LearnedPlanner,
    NetworkProposer,
    PlannerConfig,
    PlannerConfigError,
)
from lstm_planner_core.planner_types import PathSource, PlanStatus
from lstm_planner_core.recall import RecallConfig, Recaller
from lstm_planner_core.symmetric_recall import (
    MAX_ATTEMPTS,
    PROPOSAL_ORDER,
    SymmetricContexts,
    check_attempts,
    recall_until_free,
)
from lstm_planner_core.symmetry import SYMMETRIES

from lstm_fixtures import TINY_RESIDUAL, fake_samples, random_model

VIEW = dataclasses.replace(TINY_RESIDUAL, patch_size=5, patch_hidden=12)
RECALL = RecallConfig(goal_threshold=0.1, max_steps=12)


def _setup(config, seed: int = 0, n: int = 16):
    recaller = Recaller(random_model(config, seed=seed), RECALL)
    rng = np.random.default_rng(seed)
    image = (rng.random((100, 100)) > 0.8).astype(np.float32)
    return recaller, image, rng.uniform(-0.9, 0.9, (n, 2)), rng.uniform(-0.9, 0.9, (n, 2))


def test_the_order_holds_every_symmetry_once_identity_first():
    assert PROPOSAL_ORDER[0].name == "identity"
    assert sorted(s.name for s in PROPOSAL_ORDER) == sorted(s.name for s in SYMMETRIES)
    assert MAX_ATTEMPTS == 8


@pytest.mark.parametrize("config", [TINY_RESIDUAL, VIEW], ids=["code-only", "local-view"])
def test_one_attempt_is_the_plain_recall(config):
    recaller, image, starts, goals = _setup(config)
    calls = []

    def is_free(batch, rows):
        calls.append(rows.copy())
        return np.zeros(len(rows), dtype=bool)

    out = recall_until_free(recaller, SymmetricContexts(recaller, image), starts, goals,
                            is_free, 1)
    plain = recaller.recall_batch(starts, goals, contexts=recaller.context(image=image))
    assert np.array_equal(out.paths.paths, plain.paths, equal_nan=True)
    assert np.array_equal(out.paths.lengths, plain.lengths)
    assert len(calls) == 1 and np.array_equal(calls[0], np.arange(len(starts)))
    assert not out.free.any() and (out.attempt == 0).all() and (out.recalls == 1).all()


@pytest.mark.parametrize("config", [TINY_RESIDUAL, VIEW], ids=["code-only", "local-view"])
def test_a_later_attempt_is_the_mirrored_recall_mirrored_back(config):
    recaller, image, starts, goals = _setup(config, seed=1)
    rejected = {0, 3, 5}                      # these queries' first paths "collide"
    rounds = []

    def is_free(batch, rows):
        rounds.append(rows.copy())
        if len(rounds) == 1:
            return np.array([r not in rejected for r in rows.tolist()])
        return np.ones(len(rows), dtype=bool)

    out = recall_until_free(recaller, SymmetricContexts(recaller, image), starts, goals,
                            is_free, MAX_ATTEMPTS)
    assert len(rounds) == 2 and rounds[1].tolist() == sorted(rejected)
    assert out.free.all()
    assert out.attempt.tolist() == [1 if i in rejected else 0 for i in range(len(starts))]
    assert out.recalls.tolist() == [2 if i in rejected else 1 for i in range(len(starts))]
    mirror = PROPOSAL_ORDER[1]
    rows = np.array(sorted(rejected))
    direct = recaller.recall_batch(mirror.points(starts[rows]), mirror.points(goals[rows]),
                                   contexts=recaller.context(image=mirror.image(image)))
    back = mirror.inverse().points(direct.paths)
    assert np.array_equal(out.paths.paths[rows], back, equal_nan=True)
    assert np.array_equal(out.paths.lengths[rows], direct.lengths)
    # The ends come back exactly: start first, goal last.
    for i in rows.tolist():
        path = out.paths.path(i)
        assert np.array_equal(path[0], starts[i]) and np.array_equal(path[-1], goals[i])


def test_no_free_attempt_keeps_the_first_path():
    recaller, image, starts, goals = _setup(TINY_RESIDUAL, seed=2, n=5)
    out = recall_until_free(recaller, SymmetricContexts(recaller, image), starts, goals,
                            lambda batch, rows: np.zeros(len(rows), dtype=bool), 3)
    plain = recaller.recall_batch(starts, goals, contexts=recaller.context(image=image))
    assert np.array_equal(out.paths.paths, plain.paths, equal_nan=True)
    assert not out.free.any() and (out.attempt == 0).all() and (out.recalls == 3).all()


@pytest.mark.parametrize("bad", [0, MAX_ATTEMPTS + 1, True, 1.5, "2"])
def test_attempts_out_of_range_are_refused(bad):
    with pytest.raises(ValueError, match="attempts"):
        check_attempts(bad)
    with pytest.raises(PlannerConfigError, match="network_attempts"):
        PlannerConfig(network_attempts=bad)


def test_more_attempts_only_add_free_paths():
    """On real maps and queries anywhere, with the exact check (an untrained network: it heads
    off in one direction, so the mirrored recalls differ a lot): every query free with one
    attempt keeps that very path, more become free, and the chosen paths are free exactly when
    reported so."""
    recaller = Recaller(random_model(TINY_RESIDUAL, seed=0), RECALL)
    for i, sample in enumerate(fake_samples(n=2)):
        starts, goals = anywhere_queries(sample.occupancy, 60, seed=i)
        one = evaluate_queries(recaller, sample.occupancy, starts, goals)
        many = evaluate_queries(recaller, sample.occupancy, starts, goals, attempts=MAX_ATTEMPTS)
        assert (many.success >= one.success).all()
        assert many.success.sum() > one.success.sum()
        kept = one.success
        assert np.array_equal(many.paths.paths[kept], one.paths.paths[kept], equal_nan=True)
        free = paths_free_world(sample.occupancy, many.paths.paths, many.paths.lengths)
        assert np.array_equal(free, many.success)
        assert one.evaluation.mean_recalls == 1.0
        assert 1.0 < many.evaluation.mean_recalls <= MAX_ATTEMPTS


def test_the_planner_tries_the_symmetries_before_repair():
    """Network-only planning with 8 attempts keeps every path one attempt finds free and finds
    more; batch and single queries agree; the paths are the network's."""
    model = random_model(TINY_RESIDUAL, seed=0)
    occ = fake_samples(n=2)[0].occupancy
    starts, goals = anywhere_queries(occ, 30, seed=7)
    results = {}
    for attempts in (1, MAX_ATTEMPTS):
        config = PlannerConfig(network_attempts=attempts, goal_tolerance_m=0.1,
                               max_recall_steps=12)
        planner = LearnedPlanner(NetworkProposer(model, config), config)
        results[attempts] = planner.plan_batch(occ, starts, goals, allow_repair=False)
        again = [planner.plan(occ, s, g, allow_repair=False) for s, g in zip(starts, goals)]
        for a, b in zip(results[attempts], again):
            assert a.status == b.status and np.array_equal(a.path_m, b.path_m)
    ok_one = np.array([r.status == PlanStatus.SUCCESS for r in results[1]])
    ok_many = np.array([r.status == PlanStatus.SUCCESS for r in results[MAX_ATTEMPTS]])
    assert (ok_many >= ok_one).all() and ok_many.sum() > ok_one.sum()
    assert all(r.source == PathSource.NETWORK for r in results[MAX_ATTEMPTS] if r.ok)
    for i in np.flatnonzero(ok_one).tolist():
        assert np.array_equal(results[1][i].path_m, results[MAX_ATTEMPTS][i].path_m)


def test_the_planner_keeps_the_contexts_it_made():
    config = PlannerConfig(network_attempts=MAX_ATTEMPTS)
    planner = LearnedPlanner(NetworkProposer(random_model(TINY_RESIDUAL), config), config)
    occ = fake_samples(n=2)[0].occupancy
    planner.plan(occ, [-0.75, 0.75], [0.75, -0.75], allow_repair=False)
    contexts = planner.map_context(occ).extras["recall_contexts"]
    assert isinstance(contexts, SymmetricContexts)
    assert contexts.get(0) is contexts.get(0)          # made once per map and symmetry
