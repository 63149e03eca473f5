"""Exact collision checking on tiny hand-made grids, with exact expected answers."""

import numpy as np
import pytest

from lstm_planner_core.collision import (
    path_is_free_m,
    points_blocked,
    polyline_blocked,
    segments_blocked,
)
from lstm_planner_core.occupancy_map import OccupancyMap


def _mask(rows: list[str]) -> np.ndarray:
    """A blocked mask from text, top line = highest row (as drawn); '#' blocked, '.' free."""
    return np.array([[c == "#" for c in line] for line in reversed(rows)], dtype=bool)


def _blocked(mask, p0, p1) -> bool:
    return bool(segments_blocked(mask, np.array([p0], float), np.array([p1], float))[0])


def test_segment_inside_free_cell_is_free():
    mask = _mask(["..", ".."])
    assert not _blocked(mask, (0.2, 0.2), (0.8, 0.7))


def test_segment_through_blocked_cell_is_blocked():
    mask = _mask(["...", ".#.", "..."])
    assert _blocked(mask, (0.5, 1.5), (2.5, 1.5))
    assert not _blocked(mask, (0.5, 0.5), (2.5, 0.5))


def test_thin_diagonal_clip_of_a_cell_is_caught():
    # The segment cuts the top-left corner of cell (1, 1) by a 0.07 x 0.04 cell sliver that
    # coarse point sampling misses.
    mask = _mask(["...", ".#.", "..."])
    assert _blocked(mask, (0.9, 1.9), (1.1, 2.02))
    assert not _blocked(mask, (0.9, 1.95), (1.1, 2.07))


def test_passing_exactly_through_a_corner_touches_all_four_cells():
    # Free diagonal cells (0,0) and (1,1); (1,0) blocked: the corner (1,1) touches it.
    mask = _mask(["..", ".#"])  # cell (1, 0) blocked
    assert _blocked(mask, (0.5, 0.5), (1.5, 1.5))  # passes the corner (1, 1) of cell (1, 0)
    assert not _blocked(mask, (0.5, 0.6), (1.4, 1.5))
    mask2 = _mask([".#", ".."])  # cell (1, 1) blocked
    assert _blocked(mask2, (0.5, 0.5), (1.0, 1.0))  # ends on the corner of (1, 1)
    assert not _blocked(mask2, (0.5, 0.5), (0.99, 0.99))


def test_segment_along_a_grid_line_touches_both_sides():
    mask = _mask(["#.", ".."])  # cell (0, 1) blocked
    assert _blocked(mask, (0.2, 1.0), (1.8, 1.0))  # runs on the line y = 1
    assert not _blocked(mask, (0.2, 0.9), (1.8, 0.9))


def test_outside_grid_and_non_finite_are_blocked():
    mask = _mask(["..", ".."])
    assert _blocked(mask, (0.5, 0.5), (2.5, 0.5))
    assert _blocked(mask, (0.5, 0.5), (-0.1, 0.5))
    assert _blocked(mask, (0.5, 0.5), (np.nan, 0.5))
    assert _blocked(mask, (0.5, 0.5), (1e9, 0.5))


def test_point_checks():
    mask = _mask(["..", "#."])  # cell (0, 0) blocked
    got = points_blocked(mask, np.array([[0.5, 0.5], [1.5, 1.5], [1.0, 1.0], [1.5, 0.5],
                                         [np.inf, 0.0]]))
    assert got.tolist() == [True, False, True, False, True]


def test_polyline_reports_each_segment():
    mask = _mask(["...", ".#.", "..."])
    path = np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 2.5], [0.5, 0.5]])
    assert polyline_blocked(mask, path).tolist() == [False, False, True]


def test_vectorised_equals_dense_sampling_on_random_segments():
    rng = np.random.default_rng(3)
    mask = rng.random((40, 30)) < 0.08
    p0 = rng.uniform(0, [30, 40], size=(2000, 2))
    p1 = p0 + rng.normal(scale=6.0, size=(2000, 2))
    got = segments_blocked(mask, p0, p1)
    t = np.linspace(0.0, 1.0, 4001)
    pts = p0[:, None, :] + t[None, :, None] * (p1 - p0)[:, None, :]
    cells = np.floor(pts).astype(int)
    outside = ((cells < 0) | (cells >= [30, 40])).any(axis=2)
    inside = np.clip(cells, 0, [29, 39])
    sampled = (outside | mask[inside[..., 1], inside[..., 0]]).any(axis=1)
    # Dense sampling can only miss hits (slivers), never invent them.
    assert not (sampled & ~got).any()
    assert (got & ~sampled).sum() <= 0.01 * len(got)


def test_world_path_check_uses_resolution_and_origin():
    grid = np.zeros((10, 10), np.int8)
    grid[5, 5] = 100  # the cell spanning x in [0.5, 0.6), y in [0.5, 0.6) with origin (0, 0)
    occ = OccupancyMap(grid, 0.1, (0.0, 0.0))
    assert not path_is_free_m(occ, np.array([[0.05, 0.55], [0.95, 0.55]]))
    assert path_is_free_m(occ, np.array([[0.05, 0.45], [0.95, 0.45]]))
    shifted = OccupancyMap(grid, 0.1, (-1.0, -1.0))
    assert path_is_free_m(shifted, np.array([[0.05, 0.55], [0.95, 0.55]])) is False  # outside
    assert not path_is_free_m(shifted, np.array([[-0.95, -0.45], [-0.05, -0.45]]))


def test_mismatched_shapes_raise():
    with pytest.raises(ValueError):
        segments_blocked(np.zeros((2, 2), bool), np.zeros((3, 2)), np.zeros((2, 2)))
