"""The native kernels (recall loop, cell-walk check) against their Python references, and the
fallback where they cannot be built."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from lstm_planner_core import native
from lstm_planner_core.cell_walk import CellWalkChecker
from lstm_planner_core.recall import RecallConfig, Recaller, RecallError

from lstm_fixtures import TINY_LSTM, TINY_RESIDUAL, random_model

torch.set_num_threads(1)

# CI and the dev machines have gcc; a machine without a C compiler runs the Python fallback,
# which the last tests here simulate.
pytestmark = pytest.mark.skipif(not native.available(), reason="no C compiler here")

CONFIGS = [
    TINY_LSTM,                                                           # no bias, absolute
    TINY_RESIDUAL,
    dataclasses.replace(TINY_RESIDUAL, hypotheses=3),
    # 4H = 40: gate rows padded to the kernel's chunk of 16; 1 and 3 layers; other branches
    dataclasses.replace(TINY_RESIDUAL, hidden_size=10, num_layers=1, branch_activation="relu"),
    dataclasses.replace(TINY_LSTM, hidden_size=10, num_layers=3, path_hidden=7,
                        branch_activation="sigmoid", hypotheses=2),
    dataclasses.replace(TINY_RESIDUAL, branch_activation="linear"),
    # the local view: its branch padded (20 -> 32), and a one-layer net (the head reads the
    # hidden state after a path + view input)
    dataclasses.replace(TINY_RESIDUAL, patch_size=5, patch_hidden=20),
    dataclasses.replace(TINY_LSTM, num_layers=1, patch_size=3, patch_hidden=16, hypotheses=2),
    # with the cell offset inputs (27 inputs: not a multiple of anything)
    dataclasses.replace(TINY_RESIDUAL, patch_size=5, patch_hidden=20, patch_offset=True),
    # steps from the previous node's cell centre
    dataclasses.replace(TINY_RESIDUAL, patch_size=3, patch_hidden=16, output_mode="cell",
                        hypotheses=2),
]


def _queries(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    image = (rng.random((100, 100)) > 0.85).astype(np.float32)
    return image, rng.uniform(-1, 1, (n, 2)), rng.uniform(-1, 1, (n, 2))


@pytest.mark.parametrize("config", CONFIGS)
def test_native_recall_matches_numpy_and_torch(config):
    model = random_model(config, seed=7)
    recall = RecallConfig(goal_threshold=1e-9, max_steps=10)
    ref = Recaller(model, dataclasses.replace(recall, engine="numpy"))
    fast = Recaller(model, dataclasses.replace(recall, engine="native"))
    assert (ref.engine, fast.engine) == ("numpy", "native")
    image, starts, goals = _queries(21, seed=1)    # 21: a full block of 16 and a partial one
    starts[:3] = [[-1.0, -1.0], [0.999, 0.0], [0.0, 1.3]]   # views over the border
    ctx = ref.context(image)
    a = ref.recall_batch(starts, goals, contexts=ctx)
    b = fast.recall_batch(starts, goals, contexts=ctx)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    np.testing.assert_allclose(b.paths, a.paths, atol=2e-5, rtol=0)
    with torch.no_grad():
        code = model.cae.encode(torch.from_numpy(image)).expand(21, -1)
        torch_nodes = model.lstm.rollout(code, torch.tensor(starts, dtype=torch.float32),
                                         torch.tensor(goals, dtype=torch.float32), 10,
                                         images=torch.from_numpy(image)[None]).numpy()
    np.testing.assert_allclose(b.paths[:, 1:11], torch_nodes, atol=2e-5)


@pytest.mark.parametrize("config", [TINY_RESIDUAL, CONFIGS[4], CONFIGS[6]])
def test_native_batch_equals_single_bit_for_bit(config):
    model = random_model(config, seed=3)
    recaller = Recaller(model, RecallConfig(goal_threshold=0.2, max_steps=15, engine="native"))
    rng = np.random.default_rng(2)
    images = (rng.random((2, 100, 100)) > 0.9).astype(np.float32)
    ctxs = [recaller.context(img) for img in images]
    starts, goals = rng.uniform(-1, 1, (21, 2)), rng.uniform(-1, 1, (21, 2))
    goals[4] = starts[4]                                 # already at the goal: 0 steps
    which = rng.integers(0, 2, 21)
    batch = recaller.recall_batch(starts, goals, contexts=[ctxs[w] for w in which])
    one_map = recaller.recall_batch(starts, goals, contexts=ctxs[0])
    assert batch.steps[4] == 0 and batch.reached_goal[4]
    assert 0 < batch.reached_goal.sum() < 21            # some stop early, some run out
    for i in range(21):
        single = recaller.recall(ctxs[which[i]], starts[i], goals[i])
        assert single.steps == batch.steps[i]
        assert np.array_equal(single.path, batch.path(i))
        assert np.array_equal(recaller.recall(ctxs[0], starts[i], goals[i]).path,
                              one_map.path(i))
    again = recaller.recall_batch(starts, goals, contexts=[ctxs[w] for w in which])
    assert np.array_equal(np.nan_to_num(again.paths), np.nan_to_num(batch.paths))


def test_queries_stream_through_the_block_in_any_order():
    """Finished queries hand their slot to the next one: with many queries of mixed lengths,
    the paths do not depend on the order (nor on which slot a query ran in)."""
    model = random_model(TINY_RESIDUAL, seed=3)
    recaller = Recaller(model, RecallConfig(goal_threshold=0.3, max_steps=25, engine="native"))
    image, starts, goals = _queries(120, seed=5)
    goals[::7] = starts[::7]                             # some at the goal: 0 steps
    ctx = recaller.context(image)
    batch = recaller.recall_batch(starts, goals, contexts=ctx)
    assert len(set(batch.steps.tolist())) > 5            # lengths from 0 to max_steps
    order = np.random.default_rng(0).permutation(120)
    shuffled = recaller.recall_batch(starts[order], goals[order], contexts=ctx)
    assert np.array_equal(shuffled.steps, batch.steps[order])
    assert np.array_equal(np.nan_to_num(shuffled.paths), np.nan_to_num(batch.paths[order]))


def _random_segments(n: int, rng: np.random.Generator, rows: int, cols: int):
    a = rng.uniform(-1.0, [cols + 1.0, rows + 1.0], (n, 2))
    b = a + rng.normal(0.0, 4.0, (n, 2))
    k = n // 3     # on grid lines and through grid corners, where the tolerance decides
    a[:k], b[:k] = np.round(a[:k] * 2) / 2, np.round(b[:k] * 2) / 2
    b[k:k + 50] = a[k:k + 50]                            # zero length
    b[k + 50:k + 100, 0] = a[k + 50:k + 100, 0]          # vertical
    return a, b


def test_native_cell_walk_gives_the_python_verdicts():
    rng = np.random.default_rng(4)
    blocked = rng.random((37, 51)) < 0.15
    checker = CellWalkChecker(blocked, 0.05, (-1.0, 2.0))
    assert checker._native is not None
    a, b = _random_segments(20_000, rng, 37, 51)
    python = np.array([checker.segment_blocked(*p, *q) for p, q in zip(a.tolist(), b.tolist())])
    assert 0.2 < python.mean() < 0.95
    assert np.array_equal(checker.segments_blocked_batch(a, b), python)
    python_points = np.array([checker.point_blocked(x, y) for x, y in a.tolist()])
    assert np.array_equal(checker.points_blocked_batch(a), python_points)


def test_without_the_native_library_everything_falls_back_to_python(monkeypatch):
    rng = np.random.default_rng(5)
    blocked = rng.random((20, 30)) < 0.2
    with_native = CellWalkChecker(blocked, 0.1, (0.0, 0.0))
    model = random_model(TINY_RESIDUAL, seed=1)
    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "_LIB_ERROR", "simulated: no compiler")
    assert not native.available()
    python_only = CellWalkChecker(blocked, 0.1, (0.0, 0.0))
    assert python_only._native is None
    a, b = _random_segments(3000, rng, 20, 30)
    assert np.array_equal(python_only.segments_blocked_batch(a, b),
                          with_native.segments_blocked_batch(a, b))
    assert np.array_equal(python_only.points_blocked_batch(a), with_native.points_blocked_batch(a))
    assert Recaller(model, RecallConfig(engine="auto")).engine == "numpy"
    with pytest.raises(RecallError, match="native recall engine is unavailable"):
        Recaller(model, RecallConfig(engine="native"))


def test_a_failing_compiler_is_reported(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "false")
    with pytest.raises(native.NativeUnavailable, match="failed"):
        native.build(tmp_path)


def test_the_build_is_cached_by_content(tmp_path):
    first = native.build(tmp_path)
    mtime = first.stat().st_mtime_ns
    assert native.build(tmp_path) == first and first.stat().st_mtime_ns == mtime
    assert [p.name for p in tmp_path.iterdir()] == [first.name]     # no leftovers


def test_threads_split_the_batch_without_changing_a_path():
    model = random_model(TINY_RESIDUAL, seed=2)
    image, starts, goals = _queries(150, seed=3)
    one = Recaller(model, RecallConfig(goal_threshold=0.2, max_steps=15, engine="native"))
    three = Recaller(model, RecallConfig(goal_threshold=0.2, max_steps=15, engine="native",
                                         threads=3))
    ctx = one.context(image)
    a, b = one.recall_batch(starts, goals, contexts=ctx), three.recall_batch(starts, goals,
                                                                           contexts=ctx)
    assert np.array_equal(a.lengths, b.lengths) and np.array_equal(a.steps, b.steps)
    assert np.array_equal(np.nan_to_num(a.paths), np.nan_to_num(b.paths))
    with pytest.raises(RecallError, match="threads"):
        RecallConfig(threads=0)
