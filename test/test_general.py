"""Issue 6 (a general model): generator variety, dihedral augmentation, encoder fine-tuning,
evaluation spread, default-model selection. Tiny and fast (seconds)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lstm_planner_core.checkpoint import load_model, read_checkpoint
from lstm_planner_core.cli_maps import load_environment, read_map_dir, save_environment
from lstm_planner_core.collision import segments_blocked
from lstm_planner_core.environments import (
    ENVIRONMENT_PRESETS,
    GOAL_REGION,
    START_REGION,
    WORKSPACE,
    Box,
    EnvironmentConfig,
    environment_config_from_dict,
    environment_preset,
    generate_environment,
    perturb_environment,
    rasterise,
    staircase,
)
from lstm_planner_core.evaluate import MapEvaluation, paths_free_world, success_summary
from lstm_planner_core.models import choose_model, default_model_dir, general_beats_paper
from lstm_planner_core.networks import ConfigError
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.symmetry import SYMMETRIES, SYMMETRY, augmentation
from lstm_planner_core.training import LSTMTrainConfig, prepare_lstm_data, train_lstm

from lstm_fixtures import (
    TINY_RESIDUAL,
    fake_samples,
    tiny_cae_checkpoint,
    tiny_cae_model,
    tiny_config,
)

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
VARIED = ENVIRONMENT_PRESETS["varied"]


def _cells(points_net: np.ndarray) -> np.ndarray:
    return (np.asarray(points_net) + 1.0) / 0.02


# ------------------------------------------------------------------------- generator variety

def test_paper_defaults_unchanged_and_shipped_maps_match():
    assert ENVIRONMENT_PRESETS["paper"] == EnvironmentConfig()
    assert EnvironmentConfig().fingerprint() == {
        "size_cells": 100, "min_obstacles": 4, "max_obstacles": 8, "min_side_m": 0.15,
        "max_side_m": 0.6, "max_straight_fraction": 0.3, "check_pairs": 200, "max_tries": 200}
    maps = read_map_dir(ROOT / "models" / "paper" / "maps")
    assert len(maps) == 10
    for i, env in enumerate(maps):
        ref = generate_environment(i)
        assert env.seed == i and env.groups == () and ref.groups == ()
        assert env.obstacles == ref.obstacles
        assert np.array_equal(env.occupancy.grid >= 65, ref.occupancy.grid >= 65)


def test_varied_generator_is_seeded_in_range_and_keeps_regions_free():
    a, b = generate_environment(5, VARIED), generate_environment(5, VARIED)
    assert a.obstacles == b.obstacles and a.groups == b.groups
    assert np.array_equal(a.occupancy.grid, b.occupancy.grid)
    assert not np.array_equal(a.occupancy.grid, generate_environment(6, VARIED).occupancy.grid)
    occ = a.occupancy
    for seed in range(8):
        env = generate_environment(100 + seed, VARIED)
        assert VARIED.min_obstacles <= len(env.shape_parts()) <= VARIED.max_obstacles
        blocked = env.occupancy.blocked()
        for region in (START_REGION, GOAL_REGION):
            pts = region.sample(np.random.default_rng(seed), 300)
            assert not blocked[tuple(np.floor(occ.world_to_cell(pts)).astype(int)[:, ::-1].T)
                               ].any()


@pytest.mark.parametrize("kind, parts", [("rect", 1), ("L", 2), ("T", 2)])
def test_box_shapes_have_their_parts(kind, parts):
    cfg = EnvironmentConfig(shapes=(kind,), max_tries=400)
    env = generate_environment(3, cfg)
    assert all(len(p) == parts for p in env.shape_parts())


def test_staircase_rasterises_exactly_to_the_continuous_shape():
    res, size = 0.02, 100
    centres = WORKSPACE.x_min + (np.arange(size) + 0.5) * res
    cx, cy = np.meshgrid(centres, centres)
    shapes = [lambda x, y: (x - 0.13) ** 2 + (y + 0.07) ** 2 <= 0.21 ** 2,
              lambda x, y: ((np.abs((x - 0.1) * 0.6 + (y - 0.2) * 0.8) <= 0.3)
                            & (np.abs(-(x - 0.1) * 0.8 + (y - 0.2) * 0.6) <= 0.05))]
    for inside in shapes:
        boxes = staircase(inside, Box(-0.5, -0.5, 0.6, 0.7), size)
        assert len(boxes) > 1
        np.testing.assert_array_equal(rasterise(boxes, size) == 100, inside(cx, cy))


def test_perturbation_moves_each_shape_as_one():
    env = generate_environment(11, VARIED)
    assert env.groups, "the varied map should hold multi-box shapes"
    moved = perturb_environment(env, 0.1, seed=4)
    assert moved.groups == env.groups
    for part in env.shape_parts():
        shifts = {(round(moved.obstacles[i].x_min - env.obstacles[i].x_min, 9),
                   round(moved.obstacles[i].y_min - env.obstacles[i].y_min, 9)) for i in part}
        assert len(shifts) == 1
        dx, dy = shifts.pop()
        assert abs(dx) <= 0.1 and abs(dy) <= 0.1


def test_sidecar_round_trips_groups(tmp_path):
    env = generate_environment(2, VARIED)
    back = load_environment(save_environment(env, tmp_path / "m.yaml"))
    assert back.obstacles == env.obstacles and back.groups == env.groups and back.seed == 2
    assert json.loads((tmp_path / "m.obstacles.json").read_text())["format_version"] == 2
    save_environment(generate_environment(0), tmp_path / "p.yaml")
    side = json.loads((tmp_path / "p.obstacles.json").read_text())
    assert side["format_version"] == 1 and "groups" not in side


def test_presets_from_dicts_and_errors():
    cfg = environment_config_from_dict({"preset": "varied", "max_obstacles": 5})
    assert cfg.shapes == VARIED.shapes and cfg.max_obstacles == 5
    assert environment_config_from_dict({}) == EnvironmentConfig()
    assert cfg.digest() == environment_preset("varied", max_obstacles=5).digest()
    with pytest.raises(ValueError, match="unknown environment preset"):
        environment_preset("nope")
    with pytest.raises(ValueError, match="unknown EnvironmentConfig keys"):
        environment_config_from_dict({"colour": 1})
    with pytest.raises(ValueError, match="shapes"):
        EnvironmentConfig(shapes=("hexagon",))


# ------------------------------------------------------------------- dihedral augmentation

def test_symmetries_round_trip_and_keep_collisions_exact():
    env = generate_environment(7, VARIED)
    image = env.image()                              # paper frame: network frame = world
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-1, 1, (1500, 2)), rng.uniform(-1, 1, (1500, 2))
    hit = segments_blocked(image > 0.5, _cells(a), _cells(b))
    assert hit.any() and (~hit).any()
    assert len({(s.swap, s.sign_x, s.sign_y) for s in SYMMETRIES}) == 8
    for sym in SYMMETRIES:
        inv = sym.inverse()
        np.testing.assert_array_equal(inv.image(sym.image(image)), image)
        np.testing.assert_array_equal(inv.points(sym.points(a)), a)
        hit_t = segments_blocked(sym.image(image) > 0.5, _cells(sym.points(a)),
                                 _cells(sym.points(b)))
        np.testing.assert_array_equal(hit, hit_t)
    np.testing.assert_array_equal(SYMMETRY["rot90"].points(np.array([1.0, 0.0])), [0.0, 1.0])


def test_dihedral_training_paths_are_collision_free_on_their_maps():
    samples = fake_samples(n=12)
    data = prepare_lstm_data(samples, tiny_cae_model(), tiny_config(
        augment="dihedral"))
    n_maps = len(samples)
    assert data.images.shape[0] == 8 * n_maps and len(augmentation("dihedral")) == 7
    for i in range(data.paths.shape[0]):
        m = int(data.map_index[i])
        path = data.paths[i, :int(data.lengths[i])].numpy().astype(np.float64)
        grid = np.where(data.images[m] > 0.5, 100, 0).astype(np.int8)
        occ = OccupancyMap(grid, 0.02, (-1.0, -1.0))                 # the transformed map
        assert paths_free_world(occ, path[None], np.array([len(path)]))[0]


def test_mirror_augment_is_reproduced_by_augment_mirror():
    samples = fake_samples(n=10)
    cae = tiny_cae_model()
    old = prepare_lstm_data(samples, cae, tiny_config(mirror_augment=True))
    new = prepare_lstm_data(samples, cae, tiny_config(augment="mirror_y_neg_x"))
    np.testing.assert_array_equal(old.images, new.images)
    assert torch.equal(old.paths, new.paths) and torch.equal(old.map_index, new.map_index)
    assert tiny_config(mirror_augment=True, augment="dihedral").symmetries == \
        augmentation("dihedral")


@pytest.mark.parametrize("kwargs", [{"augment": "rot45"}, {"device": "tpu"},
                                    {"encoder_learning_rate": 0.0}])
def test_bad_new_options_are_rejected(kwargs):
    with pytest.raises(ConfigError):
        LSTMTrainConfig(**kwargs)


# ---------------------------------------------------------------------- encoder fine-tuning

def test_encoder_finetune_round_trips_through_the_checkpoint(tmp_path):
    samples = fake_samples(n=10)
    cae = tiny_cae_checkpoint()
    tuned = tiny_config(epochs=1, model=TINY_RESIDUAL, finetune_encoder=True,
                        encoder_learning_rate=1e-3)
    train_lstm(samples, cae, tuned, tmp_path / "ft", data_manifest="m", progress=False,
               command="test", log_epochs=False)
    model = load_model(tmp_path / "ft")
    assert model.provenance.train_config["finetune_encoder"] is True
    assert model.provenance.train_config["encoder_learning_rate"] == 1e-3
    raw = read_checkpoint(tmp_path / "ft")["cae"]
    assert raw["metrics"]["finetuned_with_lstm"] is True and raw["data_manifest"] == "m"
    sd = model.cae.state_dict()
    assert not torch.equal(sd["encoder.0.weight"], cae["state_dict"]["encoder.0.weight"])
    assert torch.equal(sd["decoder.0.weight"], cae["state_dict"]["decoder.0.weight"])

    frozen = tiny_config(epochs=1, model=TINY_RESIDUAL)
    train_lstm(samples, cae, frozen, tmp_path / "fr", progress=False, log_epochs=False)
    kept = load_model(tmp_path / "fr")
    assert kept.provenance.train_config["finetune_encoder"] is False
    assert all(torch.equal(v, cae["state_dict"][k]) for k, v in kept.cae.state_dict().items())


# --------------------------------------------------------------- evaluation spread, default

def test_success_summary_reports_min_median_mean():
    rows = [MapEvaluation(f"m{i}", 100, rate, 1.0, 1.0, 5.0, 0.0)
            for i, rate in enumerate((0.5, 0.9, 1.0, 0.7))]
    s = success_summary(rows)
    assert (s.map_count, s.queries) == (4, 400)
    assert s.min_success_rate == 0.5 and s.median_success_rate == pytest.approx(0.8)
    assert s.mean_success_rate == pytest.approx(0.775) and s.max_success_rate == 1.0
    with pytest.raises(ValueError):
        success_summary([])


def _metrics(path: Path, own: float, base: float, own_paper: float = 0.96,
             base_paper: float = 0.965) -> None:
    path.write_text(json.dumps({
        "unseen": {"mean_success_rate": own},
        "table3_paper_maps": {"mean_success_rate": own_paper},
        "baseline": {"unseen": {"mean_success_rate": base},
                     "table3_paper_maps": {"mean_success_rate": base_paper}}}))


def test_default_model_is_general_only_when_it_beats_paper(tmp_path):
    root = tmp_path / "models"
    (root / "paper").mkdir(parents=True)
    assert choose_model(root).name == "paper"
    general = root / "general"
    general.mkdir()
    assert choose_model(root).name == "paper"                      # no model.pt
    (general / "model.pt").write_bytes(b"x")
    assert choose_model(root).name == "paper"                      # no metrics.json
    (general / "metrics.json").write_text("{not json")
    assert choose_model(root).name == "paper"
    _metrics(general / "metrics.json", 0.5, 0.6)
    choice = choose_model(root)
    assert choice.name == "paper" and "<=" in choice.reason
    (general / "metrics.json").write_text(json.dumps({"unseen": {"mean_success_rate": 0.9}}))
    choice = choose_model(root)                                    # no baseline figure
    assert choice.name == "paper" and "baseline.unseen" in choice.reason
    # Better on unseen maps: the default (issue 6's rule), even though far worse on the paper's
    # own maps, which models/paper keeps serving; the reason says so.
    _metrics(general / "metrics.json", 0.16, 0.13, own_paper=0.18, base_paper=0.97)
    choice = choose_model(root)
    assert choice.path == general and "18.00% vs 97.00%" in choice.reason
    _metrics(general / "metrics.json", 0.97, 0.2)
    assert choose_model(root).path == general
    assert default_model_dir([tmp_path / "nowhere", root]) == general
    assert default_model_dir([tmp_path / "nowhere"]) == tmp_path / "nowhere" / "paper"


def test_model_card_reports_one_recall_and_attempts(tmp_path, monkeypatch):
    """scripts/general_model_card.py on hand-made evaluation summaries: both sets of figures
    reach metrics.json and the card, each with its own targets."""
    import importlib.util
    import sys

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("general_model_card",
                                                  root / "scripts" / "general_model_card.py")
    card = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(card)

    def summary(out: Path, key: str, mean: float, attempts: int, queries: int = 10_000) -> None:
        out.mkdir(parents=True)
        payload = {"attempts": attempts, "map_count": 20, "queries": queries,
                   "min_success_rate": mean - 0.1, "median_success_rate": mean,
                   "mean_success_rate": mean, "pooled_success_rate": mean}
        (out / "summary.json").write_text(json.dumps({key: payload}))

    work = tmp_path / "work"
    for where, scale in (("eval", 1.0), ("eval_baseline", 0.2)):
        for name, key, one, many in (("unseen", "unseen", 0.8, 0.97),
                                     ("unseen_varied", "unseen", 0.7, 0.96),
                                     ("unseen_varied_anywhere", "unseen_anywhere", 0.75, 0.92),
                                     ("table3_paper_maps", "table3", 0.9, 0.95)):
            summary(work / where / name, key, one * scale, 1)
            summary(work / where / (name + "_attempts"), key, many * scale, 8)
    (work / "eval" / "perturb_attempts").mkdir(parents=True)
    (work / "eval" / "perturb_attempts" / "summary.json").write_text(json.dumps({"perturb": {
        "attempts": 8, "map_index": 0, "rows": [
            {"max_shift_m": 0.1, "maps": 2, "queries": 10, "collision_rate": 0.005,
             "collision_rate_std": 0.0}]}}))
    model = tmp_path / "general"
    model.mkdir()
    (model / "model.pt").write_bytes(b"x")
    monkeypatch.setattr(sys, "argv", ["card", "--work", str(work), "--model", str(model)])
    assert card.main() == 0
    metrics = json.loads((model / "metrics.json").read_text())
    assert metrics["unseen"]["mean_success_rate"] == 0.8
    assert metrics["unseen_attempts"]["attempts"] == 8
    targets = metrics["targets"]
    assert targets["unseen_same_generator_cs_cg_mean >= 0.95"]["met"] is False
    assert targets["unseen_same_generator_cs_cg_mean >= 0.95 [8 attempts]"]["met"] is True
    assert targets["perturb_0.1m_collision <= 0.01"]["met"] is None          # not measured
    assert targets["perturb_0.1m_collision <= 0.01 [8 attempts]"]["met"] is True
    text = (model / "MODEL_CARD.md").read_text()
    assert "| unseen, varied generator, Cs -> Cg, 8 attempts | 20 | 10000 |" in text
    assert "96.00%" in text and "up to 8 attempts" in text
    ok, reason = general_beats_paper(model)           # what the card's metrics.json decides
    assert ok and "80.00% > paper 16.00%" in reason
