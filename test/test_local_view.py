"""The local view (``PathLSTMConfig.patch_size``): exact cells on hand-made images, the recall
engines against the torch network, the image a context must keep, training and checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from lstm_planner_core.checkpoint import load_model
from lstm_planner_core.networks import (
    ConfigError,
    PathLSTM,
    PathLSTMConfig,
    carry_weights,
    cell_centres,
    cell_offsets,
    local_patches,
)
from lstm_planner_core.recall import RecallConfig, Recaller, RecallError
from lstm_planner_core.training import train_lstm

from lstm_fixtures import (
    TINY_RESIDUAL,
    fake_samples,
    overfit_one_batch,
    random_model,
    tiny_cae_checkpoint,
    tiny_config,
)

torch.set_num_threads(1)

VIEW = dataclasses.replace(TINY_RESIDUAL, patch_size=5, patch_hidden=12)
VIEW_OFFSET = dataclasses.replace(VIEW, patch_offset=True)
VIEW_CELL = dataclasses.replace(VIEW, output_mode="cell")


def test_patch_cells_on_a_hand_made_image():
    n = 10                                                # cells of 0.2 network units
    image = torch.arange(n * n, dtype=torch.float32).reshape(1, n, n) + 2.0   # no 0s, no 1s
    points = torch.tensor([[0.05, -0.15],                 # column 5, row 4
                           [-1.0, -1.0],                  # the corner cell (0, 0)
                           [0.99, 0.99]])                 # the far corner (9, 9)
    patches = local_patches(image, points, 3).reshape(3, 3, 3)
    assert torch.equal(patches[0], image[0, 3:6, 4:7])   # rows = y, columns = x
    corner = torch.ones(3, 3)
    corner[1:, 1:] = image[0, :2, :2]                     # outside the map reads blocked
    assert torch.equal(patches[1], corner)
    far = torch.ones(3, 3)
    far[:2, :2] = image[0, 8:, 8:]
    assert torch.equal(patches[2], far)
    # Several images: each point reads its own.
    two = torch.stack([image[0], -image[0]])
    both = local_patches(two, points[:2], 1, image_index=torch.tensor([1, 0]))
    assert both.tolist() == [[-image[0, 4, 5].item()], [image[0, 0, 0].item()]]
    with pytest.raises(ValueError, match="image_index"):
        local_patches(two, points, 1)


def test_cell_offsets_on_hand_made_points():
    n = 10                                                # cells of 0.2 network units
    points = torch.tensor([[0.05, -0.15],                 # column 5 at 0.25, row 4 at 0.25
                           [-1.0, -1.0],                  # the corner cell's corner
                           [0.19, 0.21]])                 # column 5 at 0.95, row 6 at 0.05
    expected = [[-0.25, -0.25], [-0.5, -0.5], [0.45, -0.45]]
    torch.testing.assert_close(cell_offsets(points, n), torch.tensor(expected), atol=1e-5,
                               rtol=0)
    centres = [[0.1, -0.1], [-0.9, -0.9], [0.1, 0.3]]
    torch.testing.assert_close(cell_centres(points, n), torch.tensor(centres), atol=1e-6,
                               rtol=0)


def _steady_model(config: PathLSTMConfig, step: tuple[float, float]):
    """A model whose every output is ``step`` (the head's weights zero, its bias ``step``)."""
    model = random_model(config, seed=0)
    with torch.no_grad():
        model.lstm.head.weight.zero_()
        model.lstm.head.bias.copy_(torch.tensor(step))
    return model


def test_cell_steps_stay_on_a_one_cell_passage_where_residual_steps_drift_off():
    # A vertical passage one cell wide (column 50: x in [0, 0.02)), and a step down it whose
    # x is off by a fifth of a cell (the noise of a network's output).
    image = np.ones((100, 100), np.float32)
    image[:, 50] = 0.0
    start, goal = np.array([[0.002, 0.9]]), np.array([[0.01, -0.9]])   # never reached
    x = {}
    for mode in ("residual", "cell"):
        model = _steady_model(dataclasses.replace(VIEW, output_mode=mode), (0.004, -0.06))
        recaller = Recaller(model, RecallConfig(goal_threshold=1e-9, max_steps=20))
        path = recaller.recall(recaller.context(image), start[0], goal[0]).path
        x[mode] = path[1:-1, 0]                                # the recalled nodes (not the goal)
    np.testing.assert_allclose(x["cell"], 0.014, atol=1e-6)   # the centre line + 0.004
    assert x["residual"].max() > 0.02                          # out of the passage


def test_cell_steps_pass_the_gradient_straight_through_the_centre():
    # Zero weights and a constant step: every node is its cell's centre + step, and moving the
    # start moves it one for one in the backward pass (as a residual step would), though the
    # forward value stays on the centre.
    model = _steady_model(VIEW_CELL, (0.03, -0.05))
    image = torch.zeros(1, 100, 100)
    starts = torch.tensor([[0.1234, -0.4321]], requires_grad=True)
    nodes = model.lstm.rollout(torch.zeros(1, 108), starts, torch.zeros(1, 2), 3, images=image)
    expected = cell_centres(starts, 100) + torch.tensor([0.03, -0.05])
    torch.testing.assert_close(nodes[0, 0], expected[0], atol=1e-6, rtol=0)
    nodes[0, 2].sum().backward()
    torch.testing.assert_close(starts.grad, torch.ones(1, 2))


def test_config_rejects_an_even_or_negative_patch():
    for size in (2, -1):
        with pytest.raises(ConfigError, match="patch_size"):
            PathLSTMConfig(patch_size=size)
    with pytest.raises(ConfigError, match="patch_offset"):
        PathLSTMConfig(patch_offset=True)                 # no local view to add it to
    with pytest.raises(ConfigError, match="cell"):
        PathLSTMConfig(output_mode="cell")                # no cells to step from
    lstm = PathLSTM(VIEW)
    assert lstm.patch_branch.in_features == 25
    assert lstm.cells[0].input_size == VIEW.code_hidden + VIEW.path_hidden + VIEW.patch_hidden
    assert PathLSTM(VIEW_OFFSET).patch_branch.in_features == 27


def test_weights_carry_over_to_a_network_with_the_offset_input_or_cell_steps():
    model = random_model(VIEW, seed=3)
    grown = PathLSTM(VIEW_OFFSET)
    grown.load_state_dict(carry_weights(model.lstm.state_dict(), VIEW, VIEW_OFFSET))
    assert torch.equal(grown.patch_branch.weight[:, 25:], torch.zeros(12, 2))
    grown_model = dataclasses.replace(model, lstm=grown.eval())
    images, starts, goals, _ = _maps_and_queries(2, 12)
    config = RecallConfig(goal_threshold=1e-9, max_steps=8)
    paths = []
    for m in (model, grown_model):
        recaller = Recaller(m, config)
        paths.append(recaller.recall_batch(starts, goals,
                                           contexts=recaller.context(images[0])).paths)
    np.testing.assert_array_equal(paths[0], paths[1])
    # The offset input is read: other weights on it give other paths.
    with torch.no_grad():
        grown.patch_branch.weight[:, 25:] = 1.0
    recaller = Recaller(grown_model, config)
    moved = recaller.recall_batch(starts, goals, contexts=recaller.context(images[0])).paths
    assert not np.allclose(moved, paths[0])
    # Steps from the cell's centre carry the weights as they are: the first node moves by
    # the start's offset from its cell's centre, at most half a cell.
    cell = PathLSTM(VIEW_CELL)
    cell.load_state_dict(carry_weights(model.lstm.state_dict(), VIEW, VIEW_CELL))
    recaller = Recaller(dataclasses.replace(model, lstm=cell.eval()), config)
    first = recaller.recall_batch(starts, goals, contexts=recaller.context(images[0])).paths
    shift = first[:, 1] - paths[0][:, 1]
    np.testing.assert_allclose(shift, cell_centres(torch.tensor(starts, dtype=torch.float32),
                                                   100).numpy() - starts, atol=1e-5)
    assert np.abs(shift).max() <= 0.01 + 1e-6
    # Anything else is refused.
    for other in (dataclasses.replace(VIEW_OFFSET, patch_hidden=13),
                  dataclasses.replace(VIEW, patch_size=3),
                  dataclasses.replace(VIEW, output_mode="absolute")):
        with pytest.raises(ConfigError, match="only adding patch_offset"):
            carry_weights(model.lstm.state_dict(), VIEW, other)
    with pytest.raises(ConfigError, match="only adding patch_offset"):
        carry_weights(grown.state_dict(), VIEW_OFFSET, VIEW)       # no shrinking either
    with pytest.raises(ConfigError, match="only adding patch_offset"):
        carry_weights(cell.state_dict(), VIEW_CELL, VIEW)          # nor back to residual


def _maps_and_queries(seed: int, n: int):
    rng = np.random.default_rng(seed)
    images = (rng.random((3, 100, 100)) > 0.7).astype(np.float32)
    return images, rng.uniform(-1, 1, (n, 2)), rng.uniform(-1, 1, (n, 2)), rng.integers(0, 3, n)


@pytest.mark.parametrize("view", [VIEW, VIEW_OFFSET, VIEW_CELL],
                         ids=["cells", "cells+offset", "steps from cells"])
@pytest.mark.parametrize("dtype,tol", [("float64", 1e-5), ("float32", 2e-5)])
def test_engine_matches_the_torch_network_over_several_maps(dtype, tol, view):
    model = random_model(dataclasses.replace(view, hypotheses=2), seed=4)
    recaller = Recaller(model, RecallConfig(goal_threshold=1e-9, max_steps=10, dtype=dtype,
                                            engine="numpy"))
    images, starts, goals, which = _maps_and_queries(0, 30)
    contexts = [recaller.context(img) for img in images]
    res = recaller.recall_batch(starts, goals, contexts=[contexts[w] for w in which])
    with torch.no_grad():
        codes = model.cae.encode(torch.from_numpy(images))[torch.from_numpy(which)]
        ref = model.lstm.rollout(codes, torch.tensor(starts, dtype=torch.float32),
                                 torch.tensor(goals, dtype=torch.float32), 10,
                                 images=torch.from_numpy(images),
                                 image_index=torch.from_numpy(which)).numpy()
    np.testing.assert_allclose(res.paths[:, 1:11], ref, atol=tol, rtol=0)
    # One query at a time gives the batch's paths.
    for i in range(0, 30, 7):
        one = recaller.recall(contexts[which[i]], starts[i], goals[i])
        np.testing.assert_allclose(one.path, res.path(i), atol=1e-6, rtol=0)


def test_the_view_changes_the_path_where_the_map_near_the_node_changes():
    model = random_model(VIEW, seed=1)
    recaller = Recaller(model, RecallConfig(goal_threshold=1e-9, max_steps=3))
    image = np.zeros((100, 100), np.float32)
    ctx = recaller.context(image)
    blocked_near = image.copy()
    blocked_near[49:52, 49:52] = 1.0                      # around the start (0, 0) only
    near = recaller.context(code=ctx.code, image=blocked_near)    # the same code
    a = recaller.recall(ctx, [0.0, 0.0], [0.5, 0.5]).path
    b = recaller.recall(near, [0.0, 0.0], [0.5, 0.5]).path
    assert not np.allclose(a, b)


def test_a_model_with_a_view_needs_the_map_image():
    recaller = Recaller(random_model(VIEW), RecallConfig(max_steps=3))
    code = recaller.context(np.zeros((100, 100), np.float32)).code
    with pytest.raises(RecallError, match="image"):
        recaller.context(code=code)
    with pytest.raises(RecallError, match="contexts"):
        recaller.recall_batch(np.zeros((2, 2)), np.ones((2, 2)), codes=code)
    plain = Recaller(random_model(TINY_RESIDUAL), RecallConfig(max_steps=3))
    assert plain.context(np.zeros((100, 100), np.float32)).image is None   # not kept


def test_training_with_a_view_fits_a_batch_and_round_trips(tmp_path):
    samples = fake_samples(n=12)
    config = tiny_config(model=VIEW, extra_goal_steps=1, collision_weight=1.0)
    lstm, first, last = overfit_one_batch(config, steps=100, samples=samples)
    assert last < first / 10
    assert float(lstm.patch_branch.weight.grad.abs().sum()) > 0     # the view is trained
    train_lstm(samples, tiny_cae_checkpoint(), dataclasses.replace(config, epochs=1),
               tmp_path, progress=False, command="test")
    loaded = load_model(tmp_path)
    assert loaded.lstm.config == VIEW
    assert 0.0 <= loaded.metrics["val_free_rate"] <= 1.0       # validated with the view
