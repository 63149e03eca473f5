"""World <-> network frame: identity on the paper's maps, round trips, max-pooled images."""

from __future__ import annotations

import numpy as np
import pytest

from lstm_planner_core.environments import generate_environment
from lstm_planner_core.frames import NET_SIZE_CELLS, FrameError, NetworkFrame
from lstm_planner_core.occupancy_map import OccupancyMap

# (rows, cols, resolution, origin): non-square, odd, non-zero origins, SLAM-like 0.05 m maps.
GEOMETRIES = [
    (100, 100, 0.02, (-1.0, -1.0)),
    (200, 384, 0.05, (-10.0, -5.025)),
    (384, 200, 0.05, (3.7, -12.3)),
    (37, 51, 0.1, (0.0, 0.0)),
    (101, 99, 0.03, (-1.5, 2.25)),
    (250, 250, 0.04, (-5.0, -5.0)),
    (7, 3, 1.0, (100.0, -200.0)),
    (1000, 999, 0.01, (-4.0, 1.0)),
]


def _random_map(rows: int, cols: int, res: float, origin: tuple[float, float],
                rng: np.random.Generator, density: float = 0.02) -> OccupancyMap:
    grid = np.where(rng.random((rows, cols)) < density, 100, 0).astype(np.int8)
    return OccupancyMap(grid, res, origin)


def _reference_image(frame: NetworkFrame, blocked: np.ndarray) -> np.ndarray:
    """Brute force: a network cell is blocked iff a map cell (or padding) overlaps it with
    positive area, computed from the cells' world rectangles in exact rational arithmetic."""
    n, side = frame.net_size_cells, frame.side_cells
    rows, cols = blocked.shape
    pad_x, pad_y = frame.pad_cells
    out = np.zeros((n, n), dtype=np.float32)
    for jy in range(n):
        for jx in range(n):
            # Window-cell interval of network cell j is [j * side / n, (j + 1) * side / n);
            # window cell i overlaps it iff i < (j + 1) * side / n and i + 1 > j * side / n.
            xs = [i for i in range(side) if i * n < (jx + 1) * side and (i + 1) * n > jx * side]
            ys = [i for i in range(side) if i * n < (jy + 1) * side and (i + 1) * n > jy * side]
            hit = False
            for wy in ys:
                for wx in xs:
                    mx, my = wx - pad_x, wy - pad_y
                    if not (0 <= mx < cols and 0 <= my < rows) or blocked[my, mx]:
                        hit = True
            out[jy, jx] = float(hit)
    return out


def test_paper_map_is_identity() -> None:
    env = generate_environment(seed=3)
    frame = NetworkFrame.for_map(env.occupancy)
    assert frame.centre_xy_m == (0.0, 0.0)
    assert frame.half_side_m == 1.0
    pts = np.random.default_rng(0).uniform(-1.0, 1.0, size=(500, 2))
    assert np.array_equal(frame.world_to_net(pts), pts)
    assert np.array_equal(frame.net_to_world(pts), pts)
    blocked = env.occupancy.blocked()
    image = frame.image(blocked)
    assert image.dtype == np.float32 and image.shape == (NET_SIZE_CELLS, NET_SIZE_CELLS)
    assert np.array_equal(image, blocked.astype(np.float32))
    assert np.array_equal(image, env.image())


@pytest.mark.parametrize("rows,cols,res,origin", GEOMETRIES)
def test_round_trip_and_window(rows: int, cols: int, res: float,
                               origin: tuple[float, float]) -> None:
    occ = OccupancyMap(np.zeros((rows, cols), dtype=np.int8), res, origin)
    frame = NetworkFrame.for_map(occ)
    rng = np.random.default_rng(rows * 7 + cols)
    x_min, x_max, y_min, y_max = occ.extent_m
    pts = np.stack([rng.uniform(x_min, x_max, 300), rng.uniform(y_min, y_max, 300)], axis=1)
    net = frame.world_to_net(pts)
    # Every map point lies inside the normalised square, and the round trip is exact to ~ulp.
    assert np.all(np.abs(net) <= 1.0 + 1e-12)
    scale_m = 1.0 + max(abs(origin[0]), abs(origin[1])) + frame.half_side_m
    np.testing.assert_allclose(frame.net_to_world(net), pts, rtol=0, atol=1e-12 * scale_m)
    back = frame.world_to_net(frame.net_to_world(net))
    np.testing.assert_allclose(back, net, rtol=0, atol=1e-12)
    # Shapes [..., 2] are kept.
    assert frame.world_to_net(pts.reshape(3, 100, 2)).shape == (3, 100, 2)
    # The longer side spans exactly [-1, 1]; the map is centred in the window.
    corners = frame.world_to_net(np.array([[x_min, y_min], [x_max, y_max]]))
    long_axis = 0 if cols >= rows else 1
    np.testing.assert_allclose(corners[:, long_axis], [-1.0, 1.0], atol=1e-12)
    short = corners[:, 1 - long_axis]
    np.testing.assert_allclose(short[0] + short[1], 0.0,
                               atol=2.0 / max(rows, cols) + 1e-12)  # centred to one cell
    assert frame.net_cell_m == pytest.approx(max(rows, cols) * res / NET_SIZE_CELLS)
    assert frame.length_to_world(frame.length_to_net(0.37)) == pytest.approx(0.37)


@pytest.mark.parametrize("rows,cols,res,origin", GEOMETRIES[:7])
def test_image_is_exact_max_pool(rows: int, cols: int, res: float,
                                 origin: tuple[float, float]) -> None:
    rng = np.random.default_rng(rows + 1000 * cols)
    occ = _random_map(rows, cols, res, origin, rng)
    frame = NetworkFrame.for_map(occ)
    blocked = occ.blocked()
    image = frame.image(blocked)
    assert image.dtype == np.float32 and image.shape == (NET_SIZE_CELLS, NET_SIZE_CELLS)
    assert np.array_equal(image, _reference_image(frame, blocked))


@pytest.mark.parametrize("rows,cols,res,origin", GEOMETRIES)
def test_no_obstacle_vanishes(rows: int, cols: int, res: float,
                              origin: tuple[float, float]) -> None:
    """Every point of every blocked map cell lands in a blocked network cell."""
    rng = np.random.default_rng(rows * cols)
    grid = np.zeros((rows, cols), dtype=np.int8)
    cells = np.stack([rng.integers(0, rows, 25), rng.integers(0, cols, 25)], axis=1)
    grid[cells[:, 0], cells[:, 1]] = 100  # single-cell obstacles: the easiest to lose
    occ = OccupancyMap(grid, res, origin)
    frame = NetworkFrame.for_map(occ)
    image = frame.image(occ.blocked())
    offsets = np.array([[0.5, 0.5], [0.01, 0.01], [0.99, 0.01], [0.01, 0.99], [0.99, 0.99]])
    for row, col in cells:
        world = occ.cell_to_world(np.array([col, row]) + offsets)
        net = frame.world_to_net(world)
        idx = np.floor((net + 1.0) / 2.0 * NET_SIZE_CELLS).astype(int)
        idx = np.clip(idx, 0, NET_SIZE_CELLS - 1)
        assert np.all(image[idx[:, 1], idx[:, 0]] == 1.0)


def test_padding_is_blocked_and_free_map_stays_free() -> None:
    occ = OccupancyMap(np.zeros((200, 384), dtype=np.int8), 0.05, (-3.0, 2.0))
    frame = NetworkFrame.for_map(occ)
    image = frame.image(occ.blocked())
    # 200 of 384 rows are map: network rows fully inside the map are free, padding blocked.
    free_rows = np.flatnonzero(image.sum(axis=1) == 0)
    blocked_rows = np.flatnonzero(image.sum(axis=1) == NET_SIZE_CELLS)
    assert free_rows.size + blocked_rows.size == NET_SIZE_CELLS
    assert 50 <= free_rows.size <= 53
    assert np.all(np.diff(free_rows) == 1)  # one band, centred
    assert abs(free_rows[0] - (NET_SIZE_CELLS - 1 - free_rows[-1])) <= 1
    # Points of the map fall in free network cells.
    pts = np.array([[-3.0 + 0.5 * 384 * 0.05, 2.0 + 0.5 * 200 * 0.05], [-2.9, 2.1], [15.0, 11.8]])
    idx = np.floor((frame.world_to_net(pts) + 1.0) * NET_SIZE_CELLS / 2).astype(int)
    assert np.all(image[idx[:, 1], idx[:, 0]] == 0.0)


def test_small_map_is_upsampled() -> None:
    grid = np.zeros((10, 10), dtype=np.int8)
    grid[3, 7] = 100
    occ = OccupancyMap(grid, 0.2, (-1.0, -1.0))
    frame = NetworkFrame.for_map(occ)
    image = frame.image(occ.blocked())
    expected = np.zeros((100, 100), dtype=np.float32)
    expected[30:40, 70:80] = 1.0
    assert np.array_equal(image, expected)


def test_bad_inputs_raise_clear_errors() -> None:
    occ = OccupancyMap(np.zeros((20, 30), dtype=np.int8), 0.1)
    frame = NetworkFrame.for_map(occ)
    with pytest.raises(FrameError, match="shape"):
        frame.image(np.zeros((30, 20), dtype=bool))
    with pytest.raises(FrameError, match=r"\[\.\.\., 2\]"):
        frame.world_to_net(np.zeros((4, 3)))
    with pytest.raises(FrameError):
        frame.net_to_world(np.float64(1.0))
    with pytest.raises(FrameError):
        NetworkFrame.for_map(occ, net_size_cells=0)
    # The frame is a frozen value: equal geometries give equal frames.
    assert NetworkFrame.for_map(occ.with_grid(np.full((20, 30), 100))) == frame
