"""MovingAI import and the real-map benchmark, on a tiny hand-written map and scenario."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core.cli import main
from lstm_planner_core.map_io import load_map
from lstm_planner_core.movingai import (
    MovingAIError,
    queries_path,
    read_map,
    read_queries,
    read_scenario,
    write_queries,
)

MAP = """type octile
height 4
width 6
map
......
.@@@@.
.@T...
......
"""
# bucket, map, width, height, start x, start y (from the top), goal x, goal y, optimal length
SCEN = """version 1
0\ttiny.map\t6\t4\t0\t0\t5\t0\t5
0\ttiny.map\t6\t4\t0\t3\t0\t0\t3
0\ttiny.map\t6\t4\t0\t3\t5\t0\t7.41421356
"""


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    (tmp_path / "tiny.map").write_text(MAP, encoding="ascii")
    (tmp_path / "tiny-even-1.scen").write_text(SCEN, encoding="ascii")
    return tmp_path


def test_map_rows_are_flipped_to_rep_103_and_cells_centred(tiny: Path) -> None:
    occ = read_map(tiny / "tiny.map", resolution_m=0.5, origin_xy_m=(1.0, 2.0))
    assert occ.grid.shape == (4, 6) and occ.grid.dtype == np.int8
    # The .map's top row is the largest y: its row 1 ('.@@@@.') is grid row 2.
    assert occ.grid[2].tolist() == [0, 100, 100, 100, 100, 0]
    assert occ.grid[1].tolist() == [0, 100, 100, 0, 0, 0]          # 'T' is an obstacle
    queries = read_scenario(tiny / "tiny-even-1.scen", occ)
    assert len(queries) == 3
    assert np.allclose(queries.starts_m[0], (1.0 + 0.25, 2.0 + 3.5 * 0.5))   # top-left cell
    assert np.allclose(queries.optimal_m, np.array([5, 3, 7.41421356]) * 0.5)


def test_malformed_files_are_refused_with_the_line(tiny: Path) -> None:
    (tiny / "bad.map").write_text("type octile\nheight 3\nwidth 3\nmap\n...\n", "ascii")
    with pytest.raises(MovingAIError, match="3 rows"):
        read_map(tiny / "bad.map")
    occ = read_map(tiny / "tiny.map")
    (tiny / "bad.scen").write_text("version 1\n0\ttiny.map\t6\t4\t0\t9\t5\t0\t5\n", "ascii")
    with pytest.raises(MovingAIError, match="bad.scen:2"):
        read_scenario(tiny / "bad.scen", occ)


def test_queries_csv_round_trip(tiny: Path) -> None:
    occ = read_map(tiny / "tiny.map")
    queries = read_scenario(tiny / "tiny-even-1.scen", occ)
    back = read_queries(write_queries(queries, tiny / "q.csv"))
    for a, b in ((queries.starts_m, back.starts_m), (queries.goals_m, back.goals_m),
                 (queries.optimal_m, back.optimal_m)):
        assert np.array_equal(a, b)


def test_import_then_benchmark_from_the_command_line(tiny: Path, capsys) -> None:
    out = tiny / "imported"
    assert main(["maps", "import", str(tiny / "tiny.map"), "--out", str(out),
                 "--resolution", "0.5"]) == 0
    yaml_path = out / "tiny.yaml"
    assert load_map(yaml_path).grid.tolist() == read_map(tiny / "tiny.map", 0.5).grid.tolist()
    assert queries_path(yaml_path).exists()
    bench = tiny / "bench"
    assert main(["benchmark", "--maps", str(yaml_path), "--queries", "scenario",
                 "--ompl-queries", "2", "--out-dir", str(bench)]) == 0
    rows = json.loads((bench / "benchmark_maps.json").read_text())
    assert len(rows) == 1 and rows[0]["queries"] == 3
    assert rows[0]["valid_rate"] == 1.0 and rows[0]["in_collision"] == 0
    assert rows[0]["rerun_identical"] is True
    assert rows[0]["length_max"] <= 1.0 + 1e-6          # pulled paths: never above the optimum
    assert (bench / "benchmark_maps.png").stat().st_size > 0
    assert "tiny" in (bench / "benchmark_maps.md").read_text()
    # A queries count that is neither a number, 'scenario' nor one file per map is refused.
    assert main(["benchmark", "--maps", str(yaml_path), "--queries", "a.csv", "b.csv"]) == 2
    assert "one CSV per map" in capsys.readouterr().err
