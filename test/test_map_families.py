"""The procedural map families: determinism, values, connectivity, sizes, and the CLI."""

import json

import numpy as np
import pytest
from scipy import ndimage

from lstm_planner_core import cli
from lstm_planner_core.environments import environment_preset, generate_environment
from lstm_planner_core.map_families import (
    MIN_FREE_FRACTION,
    MapFamilyError,
    MazeConfig,
    RoomsConfig,
    SlamConfig,
    default_config,
    family_names,
    generate,
)
from lstm_planner_core.map_family_tools import (
    connect_regions,
    grid_edges,
    near,
    random_spanning_tree,
    rect_mask,
)
from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import OccupancyMap

FAMILIES = family_names()
FOUR = ndimage.generate_binary_structure(2, 1)


def free_components(occupancy: OccupancyMap) -> np.ndarray:
    """Sizes of the 4-connected free regions of a map, largest first."""
    labels, count = ndimage.label(occupancy.grid == 0, structure=FOUR)
    return np.sort(np.bincount(labels.ravel())[1:])[::-1]


def test_family_names_cover_the_issue():
    assert set(FAMILIES) == {"rooms", "corridors", "warehouse", "maze", "clutter", "city",
                             "cave", "slam"}
    for name in FAMILIES:
        config = default_config(name)
        with pytest.raises(AttributeError):  # frozen
            config.__setattr__(next(iter(vars(config))), None)


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_map_other_seed_other_map(family):
    a = generate(family, 7, 96, 0.05)
    b = generate(family, 7, 96, 0.05)
    c = generate(family, 8, 96, 0.05)
    assert np.array_equal(a.grid, b.grid)
    assert not np.array_equal(a.grid, c.grid)


def test_families_differ_for_one_seed():
    grids = [generate(f, 3, 64, 0.05).grid for f in FAMILIES]
    for i in range(len(grids)):
        for j in range(i + 1, len(grids)):
            assert not np.array_equal(grids[i], grids[j])


@pytest.mark.parametrize("family", FAMILIES)
def test_shape_dtype_values_size_and_resolution(family):
    occupancy = generate(family, 1, (40, 70), 0.1, origin_xy_m=(-2.0, 3.0))
    assert occupancy.grid.shape == (70, 40)  # rows = height (y), cols = width (x)
    assert occupancy.grid.dtype == np.int8
    assert occupancy.resolution_m == 0.1
    assert occupancy.origin_xy_m == (-2.0, 3.0)
    values = set(np.unique(occupancy.grid).tolist())
    assert values <= {-1, 0, 100}
    assert 0 in values and 100 in values
    if family == "slam":
        assert -1 in values
    else:
        assert -1 not in values


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("size, resolution", [(32, 0.05), (48, 0.02), (300, 0.05),
                                              (256, 0.1), (400, 0.02)])
def test_one_large_connected_free_region(family, size, resolution):
    for seed in range(3):
        occupancy = generate(family, seed, size, resolution)
        sizes = free_components(occupancy)
        assert sizes.size == 1, f"{family} seed {seed}: {sizes.size} free regions"
        assert sizes[0] >= MIN_FREE_FRACTION * size * size


@pytest.mark.parametrize("seed", range(4))
def test_slam_maps_have_unknown_outside_and_walls_between(seed):
    occupancy = generate("slam", seed, 160, 0.05)
    grid = occupancy.grid
    assert np.count_nonzero(grid == -1) > 0.05 * grid.size
    # Walls seen from the explored region are thin: every occupied cell lies near free space.
    near_free = ndimage.maximum_filter((grid == 0).view(np.uint8), size=9) > 0
    assert np.all(near_free[grid == 100])


def test_resolution_scales_metric_features():
    # Fixed 0.4 m corridors: 8 cells at 0.05 m, 4 cells at 0.1 m.
    config = MazeConfig(corridor_width_m=(0.4, 0.4), wall_thickness_m=(0.1, 0.1),
                        styles=("kruskal",))
    fine = generate("maze", 0, 200, 0.05, config)
    coarse = generate("maze", 0, 200, 0.1, config)
    # Corridor runs along a row: the free run lengths across the corridors.
    assert _modal_run(fine.grid == 0) == 8
    assert _modal_run(coarse.grid == 0) == 4


def _modal_run(free: np.ndarray) -> int:
    """The most common length of vertical free runs (a corridor's width, in cells)."""
    column = np.concatenate([[False], free[:, free.shape[1] // 2 + 1], [False]]).astype(int)
    edges = np.flatnonzero(np.diff(column))
    runs = edges[1::2] - edges[::2]
    return int(np.bincount(runs).argmax())


def test_spanning_tree_connects_the_grid():
    a, b, _ = grid_edges(30, 20)
    tree = random_spanning_tree(600, a, b, np.random.default_rng(0))
    assert tree.sum() == 599
    graph = np.zeros((600, 600), bool)
    graph[a[tree], b[tree]] = True
    from scipy.sparse.csgraph import connected_components
    assert connected_components(graph, directed=False)[0] == 1


def test_rect_mask_matches_slicing():
    rng = np.random.default_rng(1)
    r0, c0 = rng.integers(-5, 40, 30), rng.integers(-5, 50, 30)
    r1, c1 = r0 + rng.integers(0, 12, 30), c0 + rng.integers(0, 12, 30)
    want = np.zeros((40, 50), bool)
    for a, b, c, d in zip(r0, c0, r1, c1):
        want[max(a, 0):max(c, 0), max(b, 0):max(d, 0)] = True
    assert np.array_equal(rect_mask((40, 50), r0, c0, r1, c1), want)


def test_connect_regions_tunnels_big_regions_only():
    free = np.zeros((60, 80), bool)
    free[5:20, 5:20] = True      # largest
    free[40:55, 50:62] = True    # big: gets a tunnel
    free[2:4, 70:72] = True      # 4 cells: left alone
    joined = connect_regions(free, np.random.default_rng(0), min_cells=20, half_width=1)
    labels, count = ndimage.label(joined, structure=FOUR)
    assert count == 2 and labels[10, 10] == labels[45, 55] != labels[3, 70]
    assert np.all(joined[free])


def test_near_is_a_chebyshev_dilation():
    mask = np.random.default_rng(2).random((30, 40)) < 0.05
    for reach in (1, 3):
        want = ndimage.maximum_filter(mask.view(np.uint8), size=2 * reach + 1) > 0
        assert np.array_equal(near(mask, reach), want)


@pytest.mark.parametrize("call", [
    lambda: generate("castle", 0, 64, 0.05),
    lambda: generate("rooms", 0, 16, 0.05),
    lambda: generate("rooms", 0, (64, 5000), 0.05),
    lambda: generate("rooms", 0, 64, 0.0),
    lambda: generate("rooms", -1, 64, 0.05),
    lambda: generate("rooms", 0, 64.5, 0.05),
    lambda: generate("rooms", 0, 64, 0.05, config=SlamConfig()),
    lambda: RoomsConfig(room_side_m=(3.0, 1.0)),
    lambda: MazeConfig(styles=("dfs",)),
])
def test_bad_requests_raise(call):
    with pytest.raises(MapFamilyError):
        call()
    assert issubclass(MapFamilyError, ValueError)  # the CLI prints it as a one-line error


def test_cli_writes_loadable_maps_and_a_sheet(tmp_path, capsys):
    out = tmp_path / "maps"
    png = tmp_path / "sheet.png"
    code = cli.main(["maps", "generate", "--family", "all", "--size-cells", "48",
                     "--resolution", "0.1", "--count", "2", "--seed", "5", "--out", str(out),
                     "--png", str(png), "--quiet"])
    assert code == 0
    assert png.stat().st_size > 10_000
    for family in FAMILIES:
        for i in range(2):
            loaded = load_map(out / f"{family}_{i:02d}.yaml")
            want = generate(family, 5 + i, 48, 0.1)
            assert loaded.resolution_m == pytest.approx(0.1)
            assert np.array_equal(loaded.grid, want.grid)  # trinary PGM keeps -1/0/100
            side = json.loads((out / f"{family}_{i:02d}.family.json").read_text())
            assert side["family"] == family and side["seed"] == 5 + i
    assert "wrote 16 maps" in capsys.readouterr().out


def test_cli_without_family_is_the_paper_generator(tmp_path):
    assert cli.main(["maps", "generate", "--out", str(tmp_path), "--count", "2",
                     "--quiet"]) == 0
    for i in range(2):
        want = generate_environment(i, environment_preset("paper", size_cells=100))
        assert np.array_equal(load_map(tmp_path / f"map_{i:02d}.yaml").grid,
                              want.occupancy.grid)
    assert cli.main(["maps", "generate", "--out", str(tmp_path), "--resolution", "0.05"]) == 2
    assert cli.main(["maps", "generate", "--out", str(tmp_path), "--family", "maze",
                     "--preset", "paper"]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("family", FAMILIES)
def test_largest_maps_generate(family):
    occupancy = generate(family, 0, 2000, 0.05)
    assert occupancy.grid.shape == (2000, 2000)
    assert free_components(occupancy).size == 1
