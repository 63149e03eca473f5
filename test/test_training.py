"""Training: overfitting, closed loop, mirror augmentation, collision term, resume, CLI."""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest
import torch

from lstm_planner_core import cli
from lstm_planner_core.checkpoint import (
    CheckpointError,
    cae_checkpoint_dict,
    load_model,
    read_checkpoint,
    save_checkpoint,
)
from lstm_planner_core.collision import segments_blocked
from lstm_planner_core.dataset import DatasetConfig, build_dataset, manifest_hash
from lstm_planner_core.devices import valid_device
from lstm_planner_core.environments import (
    GOAL_REGION,
    START_REGION,
    Box,
    environment_from_obstacles,
    generate_environment,
)
from lstm_planner_core.expert import ExpertConfig, Teacher
from lstm_planner_core.networks import CAE, CAEConfig, ConfigError, PathLSTM
from lstm_planner_core.planner_config import PlannerConfig, PlannerConfigError
from lstm_planner_core.training import (
    CAETrainConfig,
    LSTMTrainConfig,
    _collision_term,
    clearance_field,
    load_recipe,
    lstm_loss,
    mirror_image,
    mirror_points,
    prepare_lstm_data,
    train_cae,
    train_lstm,
)

from lstm_fixtures import (
    TINY_RESIDUAL,
    FakeMapSamples,
    fake_samples,
    overfit_one_batch,
    tiny_cae_checkpoint,
    tiny_cae_model,
    tiny_config,
)

torch.set_num_threads(1)


def _cells(points_net):
    """Network coordinates -> cell coordinates of the 100x100 network image."""
    return (np.asarray(points_net) + 1.0) / 0.02


def test_lstm_overfits_one_small_batch():
    _, first, last = overfit_one_batch(tiny_config(model=TINY_RESIDUAL), steps=150)
    assert last < first / 20


def test_mirror_keeps_regions_and_collisions_exact():
    env = generate_environment(7)
    image = env.image()                                  # paper map: network frame = world
    mirrored = mirror_image(image)
    rng = np.random.default_rng(0)
    # Cs and Cg map onto themselves
    for region in (START_REGION, GOAL_REGION):
        p = mirror_points(region.sample(rng, 200))
        assert ((p[:, 0] >= region.x_min) & (p[:, 0] <= region.x_max)
                & (p[:, 1] >= region.y_min) & (p[:, 1] <= region.y_max)).all()
    # every segment collides on the mirrored map iff it collides on the original
    a, b = rng.uniform(-1, 1, (3000, 2)), rng.uniform(-1, 1, (3000, 2))
    hit = segments_blocked(image > 0.5, _cells(a), _cells(b))
    hit_m = segments_blocked(mirrored > 0.5, _cells(mirror_points(a)), _cells(mirror_points(b)))
    assert hit.any() and (~hit).any()
    np.testing.assert_array_equal(hit, hit_m)
    np.testing.assert_array_equal(mirror_image(mirrored), image)          # an involution


def test_mirrored_training_paths_are_collision_free():
    samples = fake_samples(n=20)
    data = prepare_lstm_data(samples, CAE().eval(), tiny_config(mirror_augment=True))
    n_maps = len(samples)
    assert data.images.shape[0] == 2 * n_maps
    for i in range(data.paths.shape[0]):
        m = int(data.map_index[i])
        path = data.paths[i, :int(data.lengths[i])].numpy()
        blocked = data.images[m] > 0.5
        assert not segments_blocked(blocked, _cells(path[:-1]), _cells(path[1:])).any()
    assert int((data.map_index >= n_maps).sum()) == int((data.map_index < n_maps).sum())


def test_collision_term_penalises_paths_through_obstacles():
    image = np.zeros((100, 100), np.float32)
    image[40:60, 40:60] = 1.0                            # box [-0.2, 0.2]^2
    fields = torch.from_numpy(clearance_field(image))[None, None]
    assert float(fields[0, 0, 50, 50]) < 0 < float(fields[0, 0, 10, 10])
    mask = torch.ones(1, 2, dtype=torch.bool)
    through = torch.tensor([[[0.0, 0.0], [0.8, -0.8]]])
    around = torch.tensor([[[-0.8, -0.8], [0.8, -0.8]]])
    start = torch.tensor([[-0.8, 0.8]])
    assert float(_collision_term(through, start, mask, fields, 0.0, 8)) > 0.01
    assert float(_collision_term(around, start, mask, fields, 0.0, 8)) == 0.0


def test_clearance_field_counts_the_map_border_as_an_obstacle():
    field = clearance_field(np.zeros((100, 100), np.float32))    # an empty map
    cell = 0.02
    assert field[50, 0] == pytest.approx(0.5 * cell)             # the cell at the border
    assert field[50, 50] == pytest.approx(49.5 * cell)
    assert field[0, 0] == pytest.approx(0.5 * cell) and (field > 0).all()


def test_cross_validation_queries_pair_held_out_starts_with_other_goals():
    samples = fake_samples(n=40)
    cae = tiny_cae_model()
    plain = prepare_lstm_data(samples, cae, tiny_config())
    crossed = prepare_lstm_data(samples, cae, tiny_config(val_cross_queries=50))
    for (starts, goals, _), (p_starts, p_goals), (c_starts, c_goals) in zip(
            plain.val, plain.val_free, crossed.val_free):
        v = starts.shape[0]
        assert np.array_equal(p_starts, starts) and np.array_equal(p_goals, goals)
        assert c_starts.shape == c_goals.shape == (v + 50, 2)
        assert np.array_equal(c_starts[:v], starts) and np.array_equal(c_goals[:v], goals)
        start_of = {tuple(s): i for i, s in enumerate(starts)}
        goal_of = {tuple(g): i for i, g in enumerate(goals)}
        pairs = [(start_of[tuple(s)], goal_of[tuple(g)]) for s, g in zip(c_starts[v:],
                                                                          c_goals[v:])]
        assert all(i != j for i, j in pairs)                 # a start with another's goal
    again = prepare_lstm_data(samples, cae, tiny_config(val_cross_queries=50))
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(again.val_free, crossed.val_free))


def test_train_lstm_writes_a_loadable_run_and_resumes_identically(tmp_path):
    samples = fake_samples(n=30)
    cae = tiny_cae_checkpoint()
    config = tiny_config(epochs=2, model=TINY_RESIDUAL, teacher_forcing_start=0.5,
                         teacher_forcing_epochs=2, feedback_noise_std=0.01,
                         mirror_augment=True, collision_weight=0.5, extra_goal_steps=1,
                         lr_schedule="cosine", grad_clip=1.0)
    full = train_lstm(samples, cae, config, tmp_path / "full", data_manifest="m1",
                      progress=False, command="test")
    assert len(full.history) == 2
    for key in ("val_node_error", "val_free_rate", "val_min_free_rate", "train_node_mse",
                "train_collision"):
        assert key in full.history[-1]
    for name in ("model.pt", "last.pt", "learning_curve.csv", "learning_curve.png"):
        assert (tmp_path / "full" / name).is_file()
    model = load_model(tmp_path / "full")
    assert model.data_manifest == "m1" and model.lstm.config == TINY_RESIDUAL
    assert model.provenance.train_config["mirror_augment"] is True

    one = dataclasses.replace(config, epochs=1)
    train_lstm(samples, cae, one, tmp_path / "part", data_manifest="m1", progress=False)
    resumed = train_lstm(samples, cae, config, tmp_path / "part",
                         resume=tmp_path / "part" / "last.pt", data_manifest="m1",
                         progress=False)
    assert [h["epoch"] for h in resumed.history] == [1, 2]
    a = read_checkpoint(tmp_path / "full" / "last.pt")["state_dict"]
    b = read_checkpoint(tmp_path / "part" / "last.pt")["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(CheckpointError, match="trained on data"):
        train_lstm(samples, cae, config, tmp_path / "part",
                   resume=tmp_path / "part" / "last.pt", data_manifest="other", progress=False)


def test_train_cae_on_given_images(tmp_path):
    images = np.stack([generate_environment(100 + i).image() for i in range(24)])
    config = CAETrainConfig(model=CAEConfig(output_activation="linear"), num_images=20,
                            val_images=4, epochs=2, batch_size=8, num_threads=1)
    res = train_cae(config, tmp_path, images=images, progress=False)
    assert len(res.history) == 2 and res.history[-1]["val_mse"] < res.history[0]["train_mse"]
    for name in ("model.pt", "last.pt", "learning_curve.csv", "learning_curve.png",
                 "reconstructions.png"):
        assert (tmp_path / name).is_file()
    assert read_checkpoint(tmp_path / "model.pt", kind="cae")["config"]["output_activation"] \
        == "linear"


def test_recipes_parse_and_reject_unknown_keys(tmp_path):
    paper = load_recipe("models/configs/paper.yaml")
    assert paper.lstm.model.hidden_size == 120 and paper.lstm.batch_size == 200
    assert paper.cae.model.strides == (1, 3, 5) and paper.lstm.teacher_forcing_start == 0.0
    assert paper.lstm == dataclasses.replace(LSTMTrainConfig(), epochs=paper.lstm.epochs)
    improved = load_recipe("models/configs/improved.yaml")
    assert improved.lstm.mirror_augment and improved.lstm.model.output_mode == "residual"
    bad = tmp_path / "bad.yaml"
    bad.write_text("lstm:\n  epochz: 3\n")
    with pytest.raises(ConfigError, match="epochz"):
        load_recipe(bad)
    with pytest.raises(ConfigError):
        LSTMTrainConfig(lr_schedule="step")


def test_a_recipe_extends_another_key_by_key(tmp_path):
    general = load_recipe("models/configs/general.yaml")
    tune = load_recipe("models/configs/general_finetune.yaml")
    assert tune.name == "general_finetune"
    assert tune.lstm.model == general.lstm.model            # the same network, for --init
    assert tune.lstm == dataclasses.replace(general.lstm, epochs=6, learning_rate=0.0005,
                                            teacher_forcing_start=0.0, collision_weight=10.0)
    assert tune.cae == general.cae
    (tmp_path / "a.yaml").write_text("extends: b.yaml\nlstm:\n  epochs: 2\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n")
    with pytest.raises(ConfigError, match="circle"):
        load_recipe(tmp_path / "a.yaml")


@pytest.mark.parametrize("name, usable", [
    ("cpu", True), ("auto", True), ("cuda", True), ("cuda:0", True), ("cuda:12", True),
    ("cuda:", False), ("gpu", False), ("CPU", False), ("cpu\n", False), ("cuda:-1", False),
    ("cuda:\u00b2", False)])
def test_training_and_the_planner_accept_the_same_device_names(name, usable):
    assert valid_device(name) is usable
    if usable:
        assert LSTMTrainConfig(device=name).device == PlannerConfig(device=name).device == name
        return
    with pytest.raises(ConfigError, match="device"):
        LSTMTrainConfig(device=name)
    with pytest.raises(PlannerConfigError, match="device"):
        PlannerConfig(device=name)


def test_cli_train_cae(tmp_path, capsys):
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text("cae:\n  num_images: 8\n  val_images: 2\n  epochs: 1\n  batch_size: 4\n"
                      "  num_threads: 1\n")
    code = cli.main(["train", "cae", "--config", str(recipe), "--out", str(tmp_path / "run"),
                     "--no-progress"])
    assert code == 0 and (tmp_path / "run" / "model.pt").is_file()
    assert (tmp_path / "run" / "recipe.yaml").is_file()
    assert "CAE: best val MSE" in capsys.readouterr().out
    assert cli.main(["train", "lstm", "--data", str(tmp_path / "nodata"), "--out",
                     str(tmp_path / "x")]) == 2


def test_cli_train_lstm_on_several_datasets(tmp_path, capsys):
    dirs = []
    for k, box in enumerate((Box(-0.2, -0.6, 0.2, 0.6), Box(-0.6, -0.2, 0.6, 0.2))):
        occ = environment_from_obstacles((box,)).occupancy
        cfg = DatasetConfig(pairs_per_map=6, pair_sampling="anywhere", node_filter="resample",
                            resample_nodes=6, workers=1, seed=k,
                            expert=ExpertConfig(teacher=Teacher.SHORTEST_CLEARANCE))
        build_dataset(tmp_path / f"d{k}", cfg, maps=[occ], show_progress_bar=False)
        dirs.append(str(tmp_path / f"d{k}"))
    torch.manual_seed(0)
    save_checkpoint(cae_checkpoint_dict(CAE().eval()), tmp_path / "cae.pt")
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text("lstm:\n  model: {code_hidden: 8, path_hidden: 8, hidden_size: 8,\n"
                      "    patch_size: 3, patch_hidden: 4, output_mode: residual}\n"
                      "  epochs: 1\n  batch_size: 4\n"
                      "  val_fraction: 0.2\n  num_threads: 1\n")
    assert cli.main(["train", "lstm", "--config", str(recipe), "--data", *dirs, "--cae",
                     str(tmp_path / "cae.pt"), "--out", str(tmp_path / "run"),
                     "--no-progress"]) == 0
    assert "LSTM: best val free rate" in capsys.readouterr().out
    model = load_model(tmp_path / "run")
    assert model.lstm.config.patch_size == 3
    both = "+".join(manifest_hash(d) for d in dirs)
    assert model.data_manifest == hashlib.sha256(both.encode()).hexdigest()

    def fine_tune(text: str, name: str) -> int:
        """Fine-tune the run with the recipe ``text`` into ``name``: the exit status."""
        (tmp_path / f"{name}.yaml").write_text(text)
        return cli.main(["train", "lstm", "--config", str(tmp_path / f"{name}.yaml"), "--data",
                         *dirs, "--init", str(tmp_path / "run" / "model.pt"), "--out",
                         str(tmp_path / name), "--no-progress"])

    # Fine-tuning starts from those weights (and that run's CAE): zero epochs of it would be
    # the same network; one epoch at a tiny rate stays close to it.
    tune = recipe.read_text().replace("batch_size: 4", "batch_size: 4\n  learning_rate: 1.0e-9")
    assert fine_tune(tune, "tuned") == 0
    tuned = load_model(tmp_path / "tuned")
    for name, value in model.lstm.state_dict().items():
        assert torch.allclose(tuned.lstm.state_dict()[name], value, atol=1e-6)
    # A recipe that adds the cell offset input grows the network: it starts as the one
    # before (the new inputs' weights zero).
    assert fine_tune(tune.replace("patch_hidden: 4", "patch_hidden: 4, patch_offset: true"),
                     "grown") == 0
    grown = load_model(tmp_path / "grown").lstm.patch_branch.weight.detach()
    assert grown.shape == (4, 11)                          # 3 x 3 cells and the offset
    assert float(grown[:, 9:].abs().max()) < 1e-6
    torch.testing.assert_close(grown[:, :9], model.lstm.patch_branch.weight, atol=1e-6, rtol=0)
    # Steps from the cell's centre take the weights as they are.
    assert fine_tune(tune.replace("output_mode: residual", "output_mode: cell"), "cell") == 0
    assert load_model(tmp_path / "cell").lstm.config.output_mode == "cell"
    # Any other change of the network is refused.
    assert fine_tune(recipe.read_text().replace("patch_size: 3", "patch_size: 5"), "bad") != 0
    assert fine_tune(tune.replace("output_mode: residual", "output_mode: absolute"),
                     "bad_mode") != 0


def test_hypotheses_head_learns_both_routes_where_a_single_output_averages_them():
    # One centre block; every query has two expert paths, around either side of it.
    boxes = (Box(-0.3, -0.3, 0.3, 0.3),)
    env = environment_from_obstacles(boxes)
    rng = np.random.default_rng(0)
    s, g = START_REGION.sample(rng, 12), GOAL_REGION.sample(rng, 12)
    corners = [np.array([0.75, 0.75]), np.array([-0.75, -0.75])]
    paths = np.concatenate([np.stack([s, (s + c) / 2, np.broadcast_to(c, s.shape), (c + g) / 2,
                                      g], axis=1) for c in corners]).astype(np.float32)
    sample = FakeMapSamples(env.occupancy, boxes, np.concatenate([s, s]).astype(np.float32),
                            np.concatenate([g, g]).astype(np.float32), paths)
    miss = {}
    for k in (1, 2):
        model = dataclasses.replace(TINY_RESIDUAL, hypotheses=k)
        config = tiny_config(model=model, val_fraction=0.05)
        data = prepare_lstm_data([sample], CAE().eval(), config)
        torch.manual_seed(0)
        lstm = PathLSTM(model)
        opt = torch.optim.Adam(lstm.parameters(), lr=1e-2)
        idx = torch.arange(data.paths.shape[0])
        for _ in range(300):
            loss, parts = lstm_loss(lstm, data, idx, config, 0.0, None)
            opt.zero_grad()
            loss.backward()
            opt.step()
        assert ("score_ce" in parts) == (k > 1)
        with torch.no_grad():
            nodes = lstm.rollout(data.codes[data.map_index], data.paths[:, 0],
                                 data.paths[:, 4], 4).numpy()
        corner_node = nodes[:, 1]       # recalled node 2: the corner of the route taken
        miss[k] = np.min([np.linalg.norm(corner_node - c, axis=1) for c in corners], axis=0)
    assert np.median(miss[1]) > 0.5     # the average of the two routes: into the block
    assert np.median(miss[2]) < 0.2     # one route or the other
