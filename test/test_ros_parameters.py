"""planner_node parameters: declared defaults, the installed YAML, validation reasons (no DDS)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from lstm_planner_core.planner import PlannerConfig
from lstm_planner_ros.nav2_params import (
    NAV2_PARAMETERS,
    Nav2Settings,
    nav2_default_values,
    nav2_settings_from_values,
)
from lstm_planner_ros.parameters import (
    PLANNER_PARAMETERS,
    default_model_path,
    default_values,
    planner_settings_from_values,
)

YAML = Path(__file__).resolve().parents[1] / "src" / "lstm_planner_ros" / "config" / \
    "planner.yaml"


def test_yaml_lists_every_parameter_with_the_declared_default():
    values = yaml.safe_load(YAML.read_text())["planner_node"]["ros__parameters"]
    assert set(values) == {spec.name for spec in (*PLANNER_PARAMETERS, *NAV2_PARAMETERS)}
    defaults = {**default_values(), **nav2_default_values()}
    for name, value in values.items():
        assert value == defaults[name] and type(value) is type(defaults[name]), name


def test_defaults_build_the_core_default_config():
    settings = planner_settings_from_values(default_values())
    assert settings.planner == PlannerConfig()
    assert settings.model_path == default_model_path()
    assert "share" in settings.model_path or "models" in settings.model_path
    assert settings.default_start_xy == (-0.75, 0.75)


@pytest.mark.parametrize("name, value, needle", [
    ("goal_tolerance", 0.0, "goal_tolerance"),
    ("goal_tolerance", float("nan"), "goal_tolerance"),
    ("max_recall_steps", -1, "max_recall_steps"),
    ("network_mode", "sometimes", "network_mode"),
    ("network_attempts", 0, "network_attempts"),
    ("network_attempts", 9, "network_attempts"),
    ("robot_radius", -0.1, "robot_radius"),
    ("occupied_threshold", 101, "occupied_threshold"),
    ("repair_time_budget", 0.0, "repair_time_budget"),
    ("device", "tpu", "device"),
    ("default_start", [1.0], "default_start"),
    ("torch_threads", -1, "torch_threads"),
])
def test_invalid_values_are_rejected_with_a_reason(name, value, needle):
    values = dict(default_values(), **{name: value})
    with pytest.raises(ValueError, match=needle):
        planner_settings_from_values(values)


def test_values_reach_the_core_config():
    values = dict(default_values(), goal_tolerance=0.1, max_recall_steps=7, robot_radius=0.03,
                  occupied_threshold=50, unknown_is_obstacle=False, repair_enabled=False,
                  repair_time_budget=0.25, use_default_start=False, model_path="/m",
                  network_attempts=3)
    s = planner_settings_from_values(values)
    assert (s.planner.goal_tolerance_m, s.planner.max_recall_steps) == (0.1, 7)
    assert s.planner.network_attempts == 3
    assert s.planner.blocking.robot_radius_m == 0.03
    assert s.planner.blocking.occupied_threshold == 50
    assert not s.planner.blocking.unknown_is_obstacle and not s.planner.repair
    assert s.planner.repair_time_budget_s == 0.25
    assert s.default_start_xy is None and s.model_path == "/m"


def test_descriptors_carry_type_description_and_ranges():
    for spec in PLANNER_PARAMETERS:
        desc = spec.descriptor()
        assert desc.name == spec.name and desc.type == spec.type and desc.description
    by_name = {spec.name: spec.descriptor() for spec in PLANNER_PARAMETERS}
    assert by_name["occupied_threshold"].integer_range[0].to_value == 100
    assert by_name["model_path"].read_only and by_name["device"].read_only


def test_default_model_is_general_only_once_it_beats_paper(tmp_path, monkeypatch):
    import json

    from lstm_planner_core.checkpoint import MODEL_FILE as CORE_MODEL_FILE
    from lstm_planner_ros import parameters
    assert parameters.MODEL_FILE == CORE_MODEL_FILE
    share = tmp_path / "share"
    monkeypatch.setattr(parameters, "models_share_dir", lambda: share)
    assert default_model_path() == str(share / "paper")  # nothing installed
    general = share / "general"
    general.mkdir(parents=True)
    (share / "paper").mkdir(parents=True)
    (general / "model.pt").write_bytes(b"x")
    assert default_model_path() == str(share / "paper")  # no metrics: not proven
    (general / "metrics.json").write_text(json.dumps(
        {"unseen": {"mean_success_rate": 0.9},
         "table3_paper_maps": {"mean_success_rate": 0.96},
         "baseline": {"unseen": {"mean_success_rate": 0.2},
                      "table3_paper_maps": {"mean_success_rate": 0.96}}}))
    assert default_model_path() == str(general)


def test_model_load_hint_says_where_it_looked_and_how_to_set_model_path(tmp_path, monkeypatch):
    from lstm_planner_ros import parameters
    given = parameters.model_load_hint("/no/such/model", "/no/such/model")
    assert "model_path is set to '/no/such/model'" in given
    assert "-p model_path:=" in given and "params file" in given
    monkeypatch.setattr(parameters, "models_share_dir", lambda: None)
    default = parameters.model_load_hint("", "share/lstm_planner_models/paper")
    assert "lstm_planner_models" in default and "AMENT_PREFIX_PATH" in default
    assert "tried 'share/lstm_planner_models/paper'" in default
    monkeypatch.setattr(parameters, "models_share_dir", lambda: tmp_path)
    assert f"'{tmp_path}'" in parameters.model_load_hint("", str(tmp_path / "paper"))


def test_nav2_defaults_and_invalid_values():
    assert nav2_settings_from_values(nav2_default_values()) == Nav2Settings()
    for name, value in (("map_wait_timeout", -1.0), ("start_escape_max_distance", 0.0),
                        ("replan_min_interval", float("nan")), ("costmap_blocking_cost", 0),
                        ("robot_pose_topic", " ")):
        with pytest.raises(ValueError, match=name):
            nav2_settings_from_values(dict(nav2_default_values(), **{name: value}))
