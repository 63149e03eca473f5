"""`lstm-planner maps ...` and `lstm-planner dataset ...`: outputs, and one-line errors."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lstm_planner_core.cli import main
from lstm_planner_core.cli_maps import load_environment, read_map_dir
from lstm_planner_core.dataset import load_dataset
from lstm_planner_core.environments import Environment, generate_environment

ROOT = Path(__file__).resolve().parents[1]


def test_maps_generate_writes_map_server_files_sidecars_and_a_sheet(tmp_path, capsys):
    out = tmp_path / "maps"
    assert main(["maps", "generate", "--out", str(out), "--count", "2", "--seed", "5",
                 "--png", str(out / "sheet.png")]) == 0
    assert (out / "map_00.pgm").exists() and (out / "sheet.png").stat().st_size > 1000
    for i in range(2):
        env = load_environment(out / f"map_{i:02d}.yaml")
        ref = generate_environment(5 + i)
        assert isinstance(env, Environment) and env.seed == 5 + i
        assert np.array_equal(env.occupancy.grid >= 65, ref.occupancy.grid >= 65)
        assert env.obstacles == ref.obstacles
    assert len(read_map_dir(out)) == 2
    assert main(["maps", "show", str(out), "--png", str(tmp_path / "s.png")]) == 0
    assert "wrote" in capsys.readouterr().out


def test_shipped_paper_maps_match_their_documented_seeds():
    maps = read_map_dir(ROOT / "models" / "paper" / "maps")
    assert len(maps) == 10
    for i, env in enumerate(maps):
        assert env.seed == i
        assert np.array_equal(env.occupancy.grid >= 65, generate_environment(i).occupancy.grid
                              >= 65)


def test_dataset_build_and_info(tmp_path, capsys):
    out = tmp_path / "ds"
    argv = ["dataset", "build", "--out", str(out), "--random", "1", "--pairs", "12",
            "--teacher", "shortest_clearance", "--filter", "resample", "--nodes", "9",
            "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    assert "paths kept" in capsys.readouterr().out
    (sample,) = load_dataset(out)
    assert sample.paths.shape[1:] == (9, 2)
    assert main(["dataset", "info", str(out)]) == 0
    assert "shortest_clearance" in capsys.readouterr().out


@pytest.mark.parametrize("argv, needle", [
    (["dataset", "build", "--out", "{tmp}/d", "--maps", "{tmp}/nowhere"], "does not exist"),
    (["dataset", "build", "--out", "{tmp}/d", "--maps", "{tmp}"], "no map YAML"),
    (["dataset", "build", "--out", "{tmp}/d", "--maps", "{tmp}/bad"], "resolution"),
    (["dataset", "info", "{tmp}/none"], "cannot read dataset manifest"),
])
def test_user_errors_are_one_line_with_exit_code_2(tmp_path, capsys, argv, needle):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "m.yaml").write_text("image: m.pgm\n")
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("argv", [
    ["dataset", "build", "--out", "x", "--random", "2", "--pairs", "-3"],
    ["dataset", "build", "--out", "x", "--random", "2", "--teacher", "a_star"],
    ["dataset", "build", "--out", "x"],
    ["maps", "generate", "--out", "x", "--count", "zero"],
])
def test_bad_arguments_exit_2_with_usage(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_console_entry_has_no_traceback_for_an_unreadable_map(tmp_path):
    (tmp_path / "m.yaml").write_text(": not yaml : [")
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from lstm_planner_core.cli import main;"
            " sys.exit(main(sys.argv[2:]))")
    proc = subprocess.run([sys.executable, "-c", code, str(ROOT / "src" / "lstm_planner_core"),
                           "dataset", "build", "--out", str(tmp_path / "d"), "--maps",
                           str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "error:" in proc.stderr
