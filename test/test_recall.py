"""Section 3.4 recall: stops at the goal, batched equals single, deterministic, fast path."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from lstm_planner_core.checkpoint import load_model
from lstm_planner_core.evaluate import evaluate_queries, measure_latency, paths_free_world
from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.recall import RecallConfig, Recaller, RecallError, model_recall_config

from lstm_fixtures import (
    TINY_LSTM,
    TINY_RECALL,
    TINY_RESIDUAL,
    fake_samples,
    random_model,
    tiny_trained_model,
)

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    return tiny_trained_model(tmp_path_factory.getbasetemp())


@pytest.fixture(scope="module")
def maps():
    return fake_samples(n=60, seed=0)


def test_recall_stops_at_the_goal(trained, maps):
    recaller = Recaller(trained, TINY_RECALL)
    ms = maps[0]
    ctx = recaller.context_for_map(ms.occupancy)
    for i in range(10):
        res = recaller.recall(ctx, ms.starts[i], ms.goals[i])
        assert res.reached_goal and 1 <= res.steps < TINY_RECALL.max_steps
        assert res.path.shape == (res.steps + 2, 2)
        np.testing.assert_array_equal(res.path[0], ms.starts[i].astype(np.float64))
        np.testing.assert_array_equal(res.path[-1], ms.goals[i].astype(np.float64))
        # the last recalled node is within the threshold, none before it is
        dist = np.linalg.norm(res.path[1:-1] - res.path[-1], axis=1)
        assert dist[-1] <= TINY_RECALL.goal_threshold
        assert (dist[:-1] > TINY_RECALL.goal_threshold).all()
    # dropping the final node: the goal replaces it
    res2 = Recaller(trained, RecallConfig(goal_threshold=0.1, max_steps=12,
                                          keep_final_node=False)).recall(ctx, ms.starts[0],
                                                                         ms.goals[0])
    assert res2.path.shape[0] == recaller.recall(ctx, ms.starts[0], ms.goals[0]).path.shape[0] - 1


def test_step_limit_and_start_at_goal():
    model = random_model(TINY_RESIDUAL)
    with torch.no_grad():
        model.lstm.head.weight.zero_()
        model.lstm.head.bias.zero_()                  # the network never moves
    recaller = Recaller(model, RecallConfig(goal_threshold=0.05, max_steps=5))
    ctx = recaller.context(np.zeros((100, 100), np.float32))
    res = recaller.recall(ctx, [-0.8, 0.8], [0.8, -0.8])
    assert not res.reached_goal and res.steps == 5 and res.path.shape == (7, 2)
    np.testing.assert_array_equal(res.path[-1], [0.8, -0.8])       # the goal is joined anyway
    res = recaller.recall(ctx, [0.5, 0.5], [0.52, 0.5])
    assert res.reached_goal and res.steps == 0 and res.path.shape == (2, 2)


@pytest.mark.parametrize("dtype,tol,hypotheses", [("float32", 1e-6, 1), ("float64", 1e-12, 1),
                                                  ("float32", 1e-6, 3)])
def test_batched_equals_single(dtype, tol, hypotheses):
    model = random_model(dataclasses.replace(TINY_RESIDUAL, hypotheses=hypotheses), seed=3)
    recaller = Recaller(model, RecallConfig(goal_threshold=0.2, max_steps=15, dtype=dtype))
    rng = np.random.default_rng(1)
    images = (rng.random((2, 100, 100)) > 0.9).astype(np.float32)
    ctxs = [recaller.context(img) for img in images]
    starts, goals = rng.uniform(-1, 1, (40, 2)), rng.uniform(-1, 1, (40, 2))
    which = rng.integers(0, 2, 40)
    batch = recaller.recall_batch(starts, goals, contexts=[ctxs[w] for w in which], chunk=16)
    codes = np.stack([ctxs[w].code for w in which])
    by_codes = recaller.recall_batch(starts, goals, codes=codes)
    assert len(batch) == 40
    for i in range(40):
        one = recaller.recall(ctxs[which[i]], starts[i], goals[i])
        assert one.steps == batch.steps[i] and one.reached_goal == batch.reached_goal[i]
        np.testing.assert_allclose(batch.path(i), one.path, atol=tol, rtol=0)
        np.testing.assert_allclose(by_codes.path(i), one.path, atol=tol, rtol=0)
    assert np.isnan(batch.paths[0, batch.lengths[0]:]).all()
    assert [p.shape[0] for p in batch.as_list()] == batch.lengths.tolist()


@pytest.mark.parametrize("config", [TINY_LSTM, TINY_RESIDUAL,
                                    dataclasses.replace(TINY_RESIDUAL, hypotheses=3)])
def test_engine_matches_the_torch_network(config):
    model = random_model(config, seed=5)
    recaller = Recaller(model, RecallConfig(goal_threshold=1e-9, max_steps=10,
                                            dtype="float64"))
    img = (np.random.default_rng(0).random((100, 100)) > 0.8).astype(np.float32)
    s = np.random.default_rng(1).uniform(-1, 1, (6, 2))
    g = np.random.default_rng(2).uniform(-1, 1, (6, 2))
    res = recaller.recall_batch(s, g, contexts=recaller.context(img))
    with torch.no_grad():
        code = model.cae.encode(torch.from_numpy(img)).expand(6, -1)
        ref = model.lstm.rollout(code, torch.tensor(s, dtype=torch.float32),
                                 torch.tensor(g, dtype=torch.float32), 10).numpy()
    np.testing.assert_allclose(res.paths[:, 1:11], ref, atol=1e-5)


def test_recall_is_deterministic(trained, maps, tmp_path_factory):
    ms = maps[1]
    first = Recaller(trained, TINY_RECALL)
    ctx = first.context_for_map(ms.occupancy)
    a = first.recall(ctx, ms.starts[3], ms.goals[3])
    b = first.recall(ctx, ms.starts[3], ms.goals[3])
    reloaded = load_model(tmp_path_factory.getbasetemp() / "tiny_model")
    again = Recaller(reloaded, TINY_RECALL)
    c = again.recall(again.context_for_map(ms.occupancy), ms.starts[3], ms.goals[3])
    assert np.array_equal(a.path, b.path) and np.array_equal(a.path, c.path)


def test_trained_model_paths_are_collision_free(trained, maps):
    recaller = Recaller(trained, model_recall_config(trained))
    assert recaller.config == TINY_RECALL              # the checkpoint remembers its recall
    for ms in maps:
        run = evaluate_queries(recaller, ms.occupancy, ms.starts[:30], ms.goals[:30])
        assert run.evaluation.success_rate >= 0.9
        ok = paths_free_world(ms.occupancy, run.paths.paths, run.paths.lengths)
        assert np.array_equal(ok, run.success)


def test_recall_world_keeps_exact_endpoints(trained, maps):
    recaller = Recaller(trained, TINY_RECALL)
    ms = maps[0]
    ctx = recaller.context_for_map(ms.occupancy)
    assert isinstance(ctx.frame, NetworkFrame)
    start, goal = np.array([-0.71234567, 0.81]), np.array([0.6, -0.7])
    res = recaller.recall_world(ctx, start, goal)
    assert np.array_equal(res.path[0], start) and np.array_equal(res.path[-1], goal)


def test_bad_inputs_raise():
    recaller = Recaller(random_model())
    ctx = recaller.context(np.zeros((100, 100), np.float32))
    with pytest.raises(RecallError):
        recaller.recall(ctx, [0.0, 0.0, 0.0], [1.0, 1.0])
    with pytest.raises(RecallError):
        recaller.recall_batch(np.zeros((3, 2)), np.zeros((2, 2)), contexts=ctx)
    with pytest.raises(RecallError):
        recaller.context(np.zeros((50, 50), np.float32))
    with pytest.raises(RecallError):
        recaller.recall_batch(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(RecallError):
        recaller.recall_world(ctx, [0.0, 0.0], [1.0, 1.0])      # no frame
    with pytest.raises(RecallError):
        RecallConfig(goal_threshold=0.0)
    with pytest.raises(RecallError):
        model_recall_config(random_model(), threshold=0.1)


def test_latency_measurement_runs(trained, maps):
    res = measure_latency(Recaller(trained, TINY_RECALL), maps[0].occupancy, queries=20,
                          batch_size=50)
    assert res.single_ms_median > 0 and res.batch_us_per_query > 0 and res.mean_steps >= 1
