"""`lstm-planner plan`: JSON Lines out, every status processed, one-line errors for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core import cli
from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.map_io import load_map, save_map
from lstm_planner_core.occupancy_map import OccupancyMap


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained tiny CAE + LSTM model directory (seeded)."""
    import torch

    from lstm_planner_core.checkpoint import (
        MODEL_FILE,
        Provenance,
        cae_checkpoint_dict,
        lstm_checkpoint_dict,
        save_checkpoint,
    )
    from lstm_planner_core.networks import CAE, CAEConfig, PathLSTM, PathLSTMConfig
    torch.manual_seed(1)
    prov = Provenance(command="test", versions={"torch": str(torch.__version__)})
    lstm = PathLSTM(PathLSTMConfig(code_hidden=8, path_hidden=8, hidden_size=12,
                                   output_mode="residual", init_range=0.05))
    out = tmp_path_factory.mktemp("model")
    save_checkpoint(lstm_checkpoint_dict(lstm, cae_checkpoint_dict(CAE(CAEConfig()),
                                                                   provenance=prov),
                                         provenance=prov), out / MODEL_FILE)
    return out


@pytest.fixture(scope="module")
def map_yaml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A SLAM-like 0.05 m map with a wall (gap at the top) and a non-zero origin."""
    grid = np.zeros((60, 80), dtype=np.int8)
    grid[0:45, 38:42] = 100
    occ = OccupancyMap(grid, 0.05, (-2.0, -1.5))
    return save_map(occ, tmp_path_factory.mktemp("map") / "wall.yaml")


def run_cli(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    code = cli.main(["plan", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_single_query_to_stdout(capsys: pytest.CaptureFixture, model_dir: Path,
                                map_yaml: Path) -> None:
    code, out, err = run_cli(capsys, "--map", str(map_yaml), "--model", str(model_dir),
                             "--start", "-1.5", "-1.0", "--goal", "1.5", "-1.0")
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1
    record = json.loads(lines[0])
    assert set(record) == {"status", "source", "path", "planning_time_s"}
    assert record["status"] == "SUCCESS" and record["source"] in ("direct", "network",
                                                                 "search")
    path = np.array(record["path"])
    assert path[0].tolist() == [-1.5, -1.0] and path[-1].tolist() == [1.5, -1.0]
    assert path_is_free_m(load_map(map_yaml), path)
    assert record["planning_time_s"] > 0


def test_query_file_in_order_with_every_status(capsys: pytest.CaptureFixture, tmp_path: Path,
                                               model_dir: Path, map_yaml: Path) -> None:
    queries = tmp_path / "q.csv"
    queries.write_text("start_x,start_y,goal_x,goal_y\n"
                       "-1.5,-1.0,1.5,-1.0\n"       # solvable
                       "-9.0,0.0,1.5,-1.0\n"        # start outside
                       "-1.5,-1.0,0.0,-1.0\n"       # goal in the wall
                       "nan,0.0,1.5,-1.0\n"         # not finite
                       "-1.5,1.2,1.5,1.2\n")        # above the wall
    out_file = tmp_path / "sub" / "out.jsonl"
    png = tmp_path / "plan.png"
    code, out, err = run_cli(capsys, "--map", str(map_yaml), "--model", str(model_dir),
                             "--queries", str(queries), "--out", str(out_file),
                             "--png", str(png))
    assert code == 0 and out == ""
    records = [json.loads(line) for line in out_file.read_text().splitlines()]
    assert [r["status"] for r in records] == ["SUCCESS", "START_OUTSIDE_MAP", "GOAL_OCCUPIED",
                                              "INVALID_INPUT", "SUCCESS"]
    assert records[1]["source"] is None and records[1]["path"] == []
    assert "query 1: START_OUTSIDE_MAP" in err and "query 2: GOAL_OCCUPIED" in err
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"


def test_no_repair_returns_the_network_path(capsys: pytest.CaptureFixture, model_dir: Path,
                                            map_yaml: Path) -> None:
    code, out, _ = run_cli(capsys, "--map", str(map_yaml), "--model", str(model_dir),
                           "--start", "-1.5", "-1.0", "--goal", "1.5", "-1.0", "--no-repair")
    record = json.loads(out)
    assert code == 0
    # The untrained network cannot cross the wall: its own path comes back, not a repair.
    assert record["status"] == "NO_VALID_PATH" and record["source"] is None
    assert len(record["path"]) >= 2 and record["path"][0] == [-1.5, -1.0]


@pytest.mark.parametrize("args,message", [
    (["--start", "0", "0"], "--start and --goal go together"),
    (["--start", "0", "0", "--goal", "1", "1", "--queries", "q.csv"], "not both"),
    ([], "give --start"),
    (["--queries", "/nonexistent/q.csv"], "cannot read queries"),
    (["--start", "0", "0", "--goal", "1", "1", "--model", "/nonexistent/model"],
     "model not found"),
])
def test_bad_arguments_give_one_error_line(capsys: pytest.CaptureFixture, map_yaml: Path,
                                           args: list[str], message: str) -> None:
    code, out, err = run_cli(capsys, "--map", str(map_yaml), *args)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err


def test_unreadable_map_and_bad_csv(capsys: pytest.CaptureFixture, tmp_path: Path,
                                    model_dir: Path, map_yaml: Path) -> None:
    code, _, err = run_cli(capsys, "--map", str(tmp_path / "none.yaml"), "--start", "0", "0",
                           "--goal", "1", "1", "--model", str(model_dir))
    assert code == 2 and "cannot read map file" in err and len(err.splitlines()) == 1
    bad = tmp_path / "bad.csv"
    for text, message in (("x,y\n1,2\n", "missing start_x"),
                          ("start_x,start_y,goal_x,goal_y\n1,2,three,4\n", "bad.csv:2"),
                          ("start_x,start_y,goal_x,goal_y\n", "no queries")):
        bad.write_text(text)
        code, _, err = run_cli(capsys, "--map", str(map_yaml), "--queries", str(bad),
                               "--model", str(model_dir))
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "model.pt").write_bytes(b"not a checkpoint")
    code, _, err = run_cli(capsys, "--map", str(map_yaml), "--start", "0", "0", "--goal",
                           "1", "1", "--model", str(corrupt))
    assert code == 2 and "cannot load the model" in err and len(err.strip().splitlines()) == 1


def test_benchmark_smoke(capsys: pytest.CaptureFixture, tmp_path: Path, model_dir: Path,
                         map_yaml: Path) -> None:
    """`lstm-planner benchmark` runs every method and writes its four outputs (not timed)."""
    out_dir = tmp_path / "bench"
    code = cli.main(["benchmark", "--model", str(model_dir), "--maps", str(map_yaml),
                     "--queries", "3", "--pairs", "free", "--repeats", "2",
                     "--rrt-star-time", "0.01", "--out-dir", str(out_dir)])
    out, err = capsys.readouterr()
    assert code == 0, err
    table = (out_dir / "benchmark.md").read_text()
    for method in ("network only", "guarantee", "RRT-Connect", "paper refinement", "RRT*"):
        assert method in table and method in out
    record = json.loads((out_dir / "benchmark.json").read_text())
    assert record["stats"]["learned (guarantee)"]["success_rate_solvable"] == 1.0
    log = (out_dir / "benchmark.log").read_text().splitlines()
    assert log[0].startswith("OMPL version") and "5 planners" in log
    assert log.count(".") == 5 and (out_dir / "benchmark.png").stat().st_size > 1000
