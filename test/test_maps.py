"""The occupancy map type, map_server I/O and the random environment generator."""

import numpy as np
import pytest
import yaml
from PIL import Image

from lstm_planner_core.collision import segments_blocked
from lstm_planner_core.environments import (
    GOAL_REGION,
    START_REGION,
    WORKSPACE,
    Box,
    EnvironmentConfig,
    generate_environment,
    perturb_environment,
)
from lstm_planner_core.map_io import MapFileConfig, load_map, save_map
from lstm_planner_core.occupancy_map import BlockingConfig, MapError, OccupancyMap


def test_world_cell_round_trip_with_origin():
    occ = OccupancyMap(np.zeros((20, 30), np.int8), 0.05, (-1.0, 2.0))
    pts = np.array([[-1.0, 2.0], [0.49, 2.99], [-0.2, 2.5]])
    assert np.allclose(occ.cell_to_world(occ.world_to_cell(pts)), pts)
    assert occ.world_to_cell(np.array([-0.975, 2.025])).tolist() == pytest.approx([0.5, 0.5])
    assert occ.contains(pts).tolist() == [True, True, True]
    assert occ.contains(np.array([[0.5, 2.5], [-1.01, 2.5]])).tolist() == [False, False]
    assert occ.extent_m == pytest.approx((-1.0, 0.5, 2.0, 3.0))


def test_blocked_threshold_unknown_and_inflation():
    grid = np.zeros((7, 7), np.int8)
    grid[3, 3] = 70
    grid[0, 0] = -1
    grid[6, 6] = 50
    occ = OccupancyMap(grid, 0.1)
    mask = occ.blocked(BlockingConfig(occupied_threshold=65))
    assert mask.sum() == 2 and mask[3, 3] and mask[0, 0]
    assert occ.blocked(BlockingConfig(occupied_threshold=50)).sum() == 3
    assert occ.blocked(BlockingConfig(unknown_is_obstacle=False)).sum() == 1
    inflated = occ.blocked(BlockingConfig(unknown_is_obstacle=False, robot_radius_m=0.1))
    assert inflated.sum() == 5  # the cell and its 4 edge neighbours (diagonals at 0.141 m)
    assert inflated[2, 3] and inflated[3, 4] and not inflated[2, 2]


@pytest.mark.parametrize("kwargs", [
    {"grid": np.zeros((0, 3), np.int8), "resolution_m": 0.1},
    {"grid": np.zeros((3, 3), np.int8), "resolution_m": 0.0},
    {"grid": np.zeros((3, 3), np.int8), "resolution_m": float("nan")},
    {"grid": np.full((3, 3), 101, np.int16), "resolution_m": 0.1},
    {"grid": np.zeros((3, 3), np.float32), "resolution_m": 0.1},
    {"grid": np.zeros((3, 3), np.int8), "resolution_m": 0.1, "origin_xy_m": (np.inf, 0.0)},
])
def test_invalid_maps_raise(kwargs):
    with pytest.raises(MapError):
        OccupancyMap(**kwargs)


def test_map_server_round_trip_trinary(tmp_path):
    rng = np.random.default_rng(0)
    grid = rng.choice(np.array([-1, 0, 100], np.int8), size=(13, 21))
    occ = OccupancyMap(grid, 0.05, (-3.0, 1.5))
    path = save_map(occ, tmp_path / "m.yaml")
    back = load_map(path)
    assert np.array_equal(back.grid, grid)
    assert back.resolution_m == 0.05 and back.origin_xy_m == (-3.0, 1.5)
    meta = yaml.safe_load(path.read_text())
    assert meta["image"] == "m.pgm" and meta["mode"] == "trinary"
    # Row 0 of the image is the top of the map (largest y), as map_server expects.
    pixels = np.asarray(Image.open(tmp_path / "m.pgm"))
    assert pixels[0, 0] == {-1: 205, 0: 254, 100: 0}[int(grid[-1, 0])]


def test_map_server_round_trip_raw_keeps_every_value(tmp_path):
    grid = np.arange(-1, 101, dtype=np.int8).reshape(6, 17)
    occ = OccupancyMap(grid, 0.1)
    back = load_map(save_map(occ, tmp_path / "raw.yaml", MapFileConfig(mode="raw")))
    assert np.array_equal(back.grid, grid)


def test_map_server_negate_and_scale(tmp_path):
    pixels = np.array([[0, 128, 255]], np.uint8)
    Image.fromarray(pixels, mode="L").save(tmp_path / "img.png")
    meta = {"image": "img.png", "resolution": 0.1, "origin": [0, 0, 0], "negate": 1,
            "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
    (tmp_path / "a.yaml").write_text(yaml.safe_dump(meta))
    assert load_map(tmp_path / "a.yaml").grid.tolist() == [[0, -1, 100]]
    meta.update(negate=0, mode="scale")
    (tmp_path / "b.yaml").write_text(yaml.safe_dump(meta))
    scaled = load_map(tmp_path / "b.yaml").grid.tolist()[0]
    assert scaled[0] == 100 and scaled[2] == 0 and 0 < scaled[1] < 100


def test_map_loading_errors_are_clear(tmp_path):
    with pytest.raises(MapError, match="cannot read map file"):
        load_map(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("image: nope.pgm\nresolution: 0.1\norigin: [0, 0, 0.5]\n")
    with pytest.raises(MapError, match="yaw"):
        load_map(tmp_path / "bad.yaml")
    (tmp_path / "noimg.yaml").write_text("image: nope.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="cannot read map image"):
        load_map(tmp_path / "noimg.yaml")
    (tmp_path / "nokey.yaml").write_text("resolution: 0.1\n")
    with pytest.raises(MapError, match="image"):
        load_map(tmp_path / "nokey.yaml")


def test_generator_keeps_start_and_goal_regions_free_and_is_seeded():
    config = EnvironmentConfig()
    for seed in range(5):
        env = generate_environment(seed, config)
        occ = env.occupancy
        assert occ.grid.shape == (100, 100) and occ.resolution_m == pytest.approx(0.02)
        assert occ.origin_xy_m == (-1.0, -1.0)
        for region in (START_REGION, GOAL_REGION):
            pts = region.sample(np.random.default_rng(seed), 500)
            cells = np.floor(occ.world_to_cell(pts)).astype(int).clip(0, 99)
            assert not occ.blocked()[cells[:, 1], cells[:, 0]].any()
            assert not any(box.overlaps(region) for box in env.obstacles)
        assert config.min_obstacles <= len(env.obstacles) <= config.max_obstacles
    a, b = generate_environment(7), generate_environment(7)
    assert np.array_equal(a.occupancy.grid, b.occupancy.grid) and a.obstacles == b.obstacles
    assert not np.array_equal(a.occupancy.grid, generate_environment(8).occupancy.grid)


def test_generator_rejects_degenerate_maps():
    config = EnvironmentConfig(max_straight_fraction=0.3)
    env = generate_environment(11, config)
    rng = np.random.default_rng(0)
    s, g = START_REGION.sample(rng, 400), GOAL_REGION.sample(rng, 400)
    occ = env.occupancy
    free = ~segments_blocked(occ.blocked(), occ.world_to_cell(s), occ.world_to_cell(g))
    assert free.mean() < 0.4
    impossible = EnvironmentConfig(min_obstacles=0, max_obstacles=0, max_tries=3)
    with pytest.raises(RuntimeError, match="non-degenerate"):
        generate_environment(0, impossible)


def test_perturbation_moves_each_obstacle_within_bounds():
    env = generate_environment(1)
    moved = perturb_environment(env, 0.1, seed=5)
    assert len(moved.obstacles) == len(env.obstacles)
    shifts = [(m.x_min - o.x_min, m.y_min - o.y_min) for o, m in zip(env.obstacles,
                                                                   moved.obstacles)]
    assert all(abs(dx) <= 0.1 + 1e-12 and abs(dy) <= 0.1 + 1e-12 for dx, dy in shifts)
    assert any(dx != 0 for dx, _ in shifts)
    for box in moved.obstacles:
        assert not box.overlaps(START_REGION) and not box.overlaps(GOAL_REGION)
        assert WORKSPACE.x_min <= box.x_min and box.x_max <= WORKSPACE.x_max
    same = perturb_environment(env, 0.1, seed=5)
    assert np.array_equal(same.occupancy.grid, moved.occupancy.grid)
    assert perturb_environment(env, 0.0, seed=5).obstacles == env.obstacles
    assert isinstance(moved.obstacles[0], Box)
