"""Message <-> core conversions of lstm_planner_ros (no DDS traffic, fast)."""

from __future__ import annotations

import array
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid

from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.planner_types import PathSource, PlanResult, PlanStatus
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.conversions import ConversionError

R = PlanPath.Response


def _grid_msg(width: int = 4, height: int = 3, resolution: float = 0.5,
              origin: tuple[float, float] = (-1.0, 2.0), frame: str = "map") -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = frame
    msg.info.width, msg.info.height, msg.info.resolution = width, height, resolution
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.data = array.array("b", (np.arange(width * height) % 101).astype(np.int8).tobytes())
    return msg


def test_grid_to_map_keeps_layout_resolution_origin_frame():
    msg = _grid_msg(frame="world")
    occ = conv.occupancy_map_from_msg(msg)
    assert occ.grid.shape == (3, 4)  # rows = y = height, cols = x = width
    assert occ.grid[1, 2] == 1 * 4 + 2  # row-major
    assert occ.resolution_m == 0.5 and occ.origin_xy_m == (-1.0, 2.0)
    assert occ.frame_id == "world"


def test_grid_round_trip_and_empty_frame_defaults_to_map():
    grid = np.array([[0, 100, -1], [50, 0, 0]], dtype=np.int8)
    occ = OccupancyMap(grid, 0.05, (1.5, -2.0), "odom")
    back = conv.occupancy_map_from_msg(conv.occupancy_map_to_msg(occ))
    assert np.array_equal(back.grid, grid) and back.origin_xy_m == (1.5, -2.0)
    assert back.frame_id == "odom" and back.resolution_m == pytest.approx(0.05)
    msg = _grid_msg(frame="")
    assert conv.occupancy_map_from_msg(msg).frame_id == "map"


def test_grid_accepts_plain_int_lists():
    msg = _grid_msg(width=2, height=1)
    msg.data = [0, 100]
    assert conv.occupancy_map_from_msg(msg).grid.tolist() == [[0, 100]]


@pytest.mark.parametrize("mutate, needle", [
    (lambda m: setattr(m, "data", m.data[:-1]), r"width\*height"),
    (lambda m: setattr(m.info, "resolution", 0.0), "resolution"),
    (lambda m: setattr(m.info, "resolution", math.nan), "resolution"),
    (lambda m: setattr(m.info, "resolution", -0.1), "resolution"),
    (lambda m: setattr(m.info, "width", 0), "empty"),
    (lambda m: setattr(m.info.origin.position, "x", math.inf), "origin"),
    (lambda m: (setattr(m.info.origin.orientation, "z", math.sin(0.25)),
                setattr(m.info.origin.orientation, "w", math.cos(0.25))), "yaw"),
    (lambda m: (setattr(m.info.origin.orientation, "x", 1.0),
                setattr(m.info.origin.orientation, "w", 0.0)), "roll or pitch"),
    (lambda m: setattr(m.info.origin.orientation, "w", 0.0), "unit"),
    (lambda m: setattr(m, "data", array.array("b", [101] * len(m.data))), "values"),
])
def test_bad_grids_raise_invalid_map_with_reason(mutate, needle):
    msg = _grid_msg()
    mutate(msg)
    with pytest.raises(ConversionError, match=needle) as info:
        conv.occupancy_map_from_msg(msg)
    assert info.value.code == R.INVALID_MAP


def test_poses_to_xy_and_frame_checks():
    goal = PoseStamped()
    goal.header.frame_id = "map"
    goal.pose.position.x, goal.pose.position.y = 0.8, -0.8
    xy, frame = conv.xy_from_pose_stamped(goal)
    assert xy.tolist() == [0.8, -0.8] and frame == "map"
    start = PoseWithCovarianceStamped()
    start.pose.pose.position.x = -0.5
    xy, frame = conv.xy_from_pose_stamped(start)
    assert xy.tolist() == [-0.5, 0.0] and frame == ""
    conv.check_frame("", "map", "goal")
    conv.check_frame("map", "map", "goal")
    with pytest.raises(ConversionError, match="frame 'odom'") as info:
        conv.check_frame("odom", "map", "goal")
    assert info.value.code == R.TF_ERROR
    goal.pose.position.y = math.nan
    with pytest.raises(ConversionError, match="finite") as info:
        conv.xy_from_pose_stamped(goal)
    assert info.value.code == R.INVALID_INPUT


def test_path_message_frames_stamps_and_orientations():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    stamp = Time(sec=12, nanosec=34)
    msg = conv.path_to_msg(pts, "map", stamp)
    assert msg.header.frame_id == "map" and msg.header.stamp == stamp
    assert len(msg.poses) == 5
    assert all(p.header.frame_id == "map" and p.header.stamp == stamp for p in msg.poses)
    yaws = [conv.yaw_from_quaternion(p.pose.orientation) for p in msg.poses]
    assert yaws == pytest.approx([0.0, 0.0, math.pi / 2, math.pi, math.pi])
    assert np.array_equal(conv.path_from_msg(msg), pts)
    assert len(conv.path_to_msg(np.zeros((0, 2)), "map", stamp).poses) == 0


def test_yaw_quaternion_round_trip():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        assert conv.yaw_from_quaternion(conv.yaw_to_quaternion(yaw)) == pytest.approx(yaw)


def test_every_core_status_has_the_same_srv_code():
    codes = conv._error_codes()
    for status in PlanStatus:
        name = "NONE" if status is PlanStatus.SUCCESS else status.name
        assert codes[name] == int(status), status
    assert conv.status_name(R.NO_MAP) == "NO_MAP"


def test_plan_result_to_response():
    ok = PlanResult(PlanStatus.SUCCESS, np.array([[0.0, 0.0], [0.5, 0.5]]), PathSource.SEARCH,
                    0.0125)
    resp = conv.plan_result_to_response(ok, "map", Time(sec=1))
    assert resp.error_code == R.NONE and resp.error_msg == "" and resp.source == "search"
    assert conv.seconds_from_duration(resp.planning_time) == pytest.approx(0.0125)
    assert len(resp.path.poses) == 2 and resp.path.header.frame_id == "map"
    bad = PlanResult(PlanStatus.NO_VALID_PATH, np.array([[0.0, 0.0], [0.5, 0.5]]), None, 0.2,
                     "colliding")
    resp = conv.plan_result_to_response(bad, "map", Time(sec=1))
    assert resp.error_code == R.NO_VALID_PATH and resp.error_msg == "colliding"
    assert len(resp.path.poses) == 0 and resp.source == ""
    err = conv.error_response(R.NO_MAP, "no map", "map", Time(sec=1))
    assert err.error_code == R.NO_MAP and len(err.path.poses) == 0


def test_float32_resolution_is_read_as_the_decimal_meant():
    occ = conv.occupancy_map_from_msg(_grid_msg(width=100, height=100, resolution=0.02,
                                                origin=(-1.0, -1.0)))
    assert occ.resolution_m == 0.02 and occ.extent_m[1] == 1.0


def test_dataset_goal_feedback_and_result_conversions(tmp_path):
    from lstm_planner_core.dataset import BuildProgress, BuildSummary
    from lstm_planner_core.expert import Teacher
    from lstm_planner_msgs.action import BuildDataset
    goal = BuildDataset.Goal(dataset_name="runs/a", num_random_maps=3, pairs_per_map=7,
                             teacher="", seed=5, workers=2)
    req = conv.dataset_request_from_goal(goal)
    assert req.dataset_name == "runs/a" and req.num_random_maps == 3
    assert req.config.pairs_per_map == 7 and req.config.seed == 5 and req.config.workers == 2
    assert req.config.expert.teacher is Teacher.RRT_PAPER
    goal.teacher = "shortest_clearance"
    assert conv.dataset_request_from_goal(goal).config.expert.teacher is \
        Teacher.SHORTEST_CLEARANCE
    for field, value, needle in (("teacher", "nope", "unknown teacher"),
                                 ("dataset_name", "  ", "dataset_name"),
                                 ("pairs_per_map", 0, "pairs_per_map")):
        bad = BuildDataset.Goal(dataset_name="a")
        setattr(bad, field, value)
        with pytest.raises(ConversionError, match=needle):
            conv.dataset_request_from_goal(bad)
    fb = conv.progress_to_feedback(BuildProgress(1, 3, 40, 12.5, math.inf))
    assert (fb.maps_done, fb.maps_total, fb.paths_done) == (1, 3, 40)
    assert fb.paths_per_second == 12.5 and fb.eta_seconds == -1.0
    res = conv.summary_to_result(BuildSummary(True, False, 3, 21, 18, 18 / 21, tmp_path, "ok"))
    assert res.success and res.maps == 3 and res.paths_attempted == 21 and res.paths_kept == 18
    assert res.dataset_path == str(tmp_path) and res.message == "ok"
