"""The CAE (Table 1) and path LSTM (Table 2) architectures, and self-describing checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lstm_planner_core.checkpoint import (
    FORMAT_VERSION,
    MODEL_FILE,
    CheckpointError,
    Provenance,
    cae_checkpoint_dict,
    load_cae,
    load_model,
    lstm_checkpoint_dict,
    read_checkpoint,
    save_checkpoint,
)
from lstm_planner_core.networks import (
    CAE,
    CODE_SIZE,
    CAEConfig,
    ConfigError,
    PathLSTM,
    PathLSTMConfig,
    config_from_dict,
)

from lstm_fixtures import TINY_LSTM, random_model

torch.set_num_threads(1)


def test_cae_matches_table1_shapes():
    cae = CAE()
    assert cae.config.feature_sizes == (100, 96, 31, 6)
    assert cae.code_shape == (3, 6, 6)
    images = torch.rand(5, 100, 100)
    codes = cae.encode(images)
    assert codes.shape == (5, CODE_SIZE) == (5, 108)
    assert cae.decode(codes).shape == (5, 100, 100)
    assert cae(images).shape == (5, 100, 100)
    assert cae.encode(images[0]).shape == (1, 108)          # one [100, 100] image
    convs = [m for m in cae.encoder if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [12, 6, 3]
    assert [c.stride for c in convs] == [(1, 1), (3, 3), (5, 5)]
    assert all(c.kernel_size == (5, 5) and c.bias is None for c in convs)
    deconvs = [m for m in cae.decoder if isinstance(m, torch.nn.ConvTranspose2d)]
    assert [d.output_padding for d in deconvs] == [(1, 1), (1, 1), (0, 0)]
    assert isinstance(cae.decoder[-1], torch.nn.ReLU)               # paper: ReLU throughout
    assert isinstance(CAE(CAEConfig(output_activation="linear")).decoder[-1],
                      torch.nn.Identity)
    for p in cae.parameters():
        assert float(p.detach().abs().max()) <= 0.1


def test_cae_rejects_bad_input_and_config():
    with pytest.raises(ValueError, match="100"):
        CAE().encode(torch.rand(2, 64, 64))
    with pytest.raises(ConfigError):
        CAEConfig(output_activation="softmax")
    with pytest.raises(ConfigError):
        CAEConfig(channels=(12, 6), strides=(1, 3, 5))


def test_path_lstm_matches_table2_shapes():
    lstm = PathLSTM()
    cfg = lstm.config
    assert (cfg.code_size, cfg.hidden_size, cfg.num_layers) == (108, 120, 2)
    assert all("bias" not in name for name, _ in lstm.named_parameters())
    assert lstm.code_branch.in_features == 108 and lstm.path_branch.in_features == 4
    assert lstm.cells[0].input_size == cfg.code_hidden + cfg.path_hidden
    assert lstm.head.out_features == 2
    for p in lstm.parameters():
        assert float(p.detach().abs().max()) <= 0.1
    codes = torch.rand(3, 108)
    out = lstm.rollout(codes, torch.zeros(3, 2), torch.ones(3, 2), steps=7)
    assert out.shape == (3, 7, 2)
    feat = lstm.code_features(codes)
    nxt, state = lstm.step(feat, torch.zeros(3, 2), torch.ones(3, 2), lstm.initial_state(3, feat))
    assert nxt.shape == (3, 2) and len(state.h) == 2 and state.h[0].shape == (3, 120)


def test_residual_output_adds_previous_node():
    torch.manual_seed(0)
    lstm = PathLSTM(PathLSTMConfig(output_mode="residual"))
    with torch.no_grad():
        lstm.head.weight.zero_()
        out = lstm.rollout(torch.rand(2, 108), torch.tensor([[0.3, -0.2], [0.1, 0.1]]),
                           torch.zeros(2, 2), steps=3)
    assert torch.equal(out[:, 2], torch.tensor([[0.3, -0.2], [0.1, 0.1]]))


def test_config_from_dict_round_trip_and_unknown_keys():
    cfg = PathLSTMConfig(hidden_size=64, output_mode="residual")
    assert config_from_dict(PathLSTMConfig, cfg.to_dict()) == cfg
    assert config_from_dict(CAEConfig, CAEConfig().to_dict()) == CAEConfig()
    with pytest.raises(ConfigError, match="unknown"):
        config_from_dict(PathLSTMConfig, {"hidden": 3})


def test_cae_overfits_one_small_batch():
    torch.manual_seed(0)
    cae = CAE(CAEConfig(output_activation="linear"))
    images = torch.zeros(8, 100, 100)
    rng = np.random.default_rng(0)
    for img in images:                        # a few rectangles each, like the environments
        for _ in range(4):
            x, y = rng.integers(0, 70, size=2)
            w, h = rng.integers(8, 30, size=2)
            img[y:y + h, x:x + w] = 1.0
    opt = torch.optim.Adam(cae.parameters(), lr=5e-3)
    first = None
    for _ in range(150):
        loss = torch.nn.functional.mse_loss(cae(images), images)
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < first / 3


def _tiny_lstm_dict():
    model = random_model(TINY_LSTM)
    cae = cae_checkpoint_dict(model.cae, metrics={"val_mse": 0.1})
    return model, lstm_checkpoint_dict(model.lstm, cae, {"val_free_rate": 0.5}, "abc123",
                                       Provenance.now({"epochs": 3}, "unit test"))


def test_checkpoint_round_trip(tmp_path):
    model, data = _tiny_lstm_dict()
    save_checkpoint(data, tmp_path / MODEL_FILE)
    loaded = load_model(tmp_path)                        # a directory holding model.pt
    assert loaded.lstm.config == TINY_LSTM and loaded.data_manifest == "abc123"
    assert loaded.metrics == {"val_free_rate": 0.5}
    assert loaded.provenance.command == "unit test"
    assert loaded.provenance.train_config == {"epochs": 3}
    assert not loaded.lstm.training and not loaded.cae.training
    codes = torch.rand(4, 108)
    s, g = torch.rand(4, 2), torch.rand(4, 2)
    with torch.no_grad():
        assert torch.equal(model.lstm.rollout(codes, s, g, 5), loaded.lstm.rollout(codes, s, g, 5))
        img = torch.rand(2, 100, 100)
        assert torch.equal(model.cae.encode(img), loaded.cae.encode(img))
    cae = load_cae(tmp_path / MODEL_FILE)                # the embedded CAE
    assert cae.metrics == {"val_mse": 0.1}
    assert read_checkpoint(tmp_path / MODEL_FILE, map_location="cpu")["format_version"] == \
        FORMAT_VERSION
    assert not list(tmp_path.glob("*.tmp"))              # atomic write left nothing behind


def test_checkpoint_errors(tmp_path):
    model, data = _tiny_lstm_dict()
    good = save_checkpoint(data, tmp_path / "good.pt")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_model(tmp_path / "missing.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="not a checkpoint of this project") as info:
        load_model(tmp_path / "garbage.pt")
    assert "weights_only" not in str(info.value)
    (tmp_path / "truncated.pt").write_bytes(good.read_bytes()[:500])
    with pytest.raises(CheckpointError):
        load_model(tmp_path / "truncated.pt")
    save_checkpoint(cae_checkpoint_dict(model.cae), tmp_path / "cae.pt")
    with pytest.raises(CheckpointError, match="expected 'path_lstm'"):
        load_model(tmp_path / "cae.pt")
    torch.save({**data, "format_version": 99}, tmp_path / "future.pt")
    with pytest.raises(CheckpointError, match="format version 99"):
        load_model(tmp_path / "future.pt")
    bad_cfg = {**data, "config": {**data["config"], "hidden_size": 7}}
    torch.save(bad_cfg, tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match="does not fit"):
        load_model(tmp_path / "mismatch.pt")
    torch.save({"weights": np.zeros(3).tolist()}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not an lstm-planner checkpoint"):
        load_model(tmp_path / "foreign.pt")
