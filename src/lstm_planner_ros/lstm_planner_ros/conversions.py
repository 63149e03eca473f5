"""Every conversion between ROS messages and lstm_planner_core types lives in this module.

The nodes stay thin: they receive a message, convert it here (getting a core object or a
:class:`ConversionError` with a one-line reason), call the core, and convert the answer back
here. Nothing in this module keeps state. The dataset-builder's conversions import the core's
dataset module lazily, so the planner node does not load the dataset stack.

Conventions (REP 103, nav_msgs/OccupancyGrid): grid row 0 is the smallest y, data is row-major
``[height, width]``; the map origin is the world pose of the corner of cell (0, 0) and must
have zero yaw (the core map type has no rotation).
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose, PoseStamped, PoseWithCovarianceStamped, Quaternion
from nav_msgs.msg import MapMetaData, OccupancyGrid, Path

from lstm_planner_core.map_limits import MapLimits
from lstm_planner_core.occupancy_map import MapError, OccupancyMap
from lstm_planner_core.planner_types import PlanResult, PlanStatus
from lstm_planner_msgs.action import BuildDataset
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros.errors import LstmPlannerRosError

if TYPE_CHECKING:  # the dataset stack (OMPL) is imported only by the builder's conversions
    from lstm_planner_core.dataset import BuildProgress, BuildSummary, DatasetConfig

# The frame a map with an empty header.frame_id is taken to be in.
DEFAULT_MAP_FRAME = "map"
# How far (radians, and in quaternion components) an origin may be from zero yaw / level.
_ORIGIN_YAW_TOLERANCE = 1e-6
_UNIT_QUATERNION_TOLERANCE = 1e-3


class ConversionError(LstmPlannerRosError, ValueError):
    """A message that cannot become a core object; ``code`` is the PlanPath error code."""

    def __init__(self, message: str, code: int = PlanPath.Response.INVALID_INPUT) -> None:
        super().__init__(message)
        self.code = int(code)


# --- maps ----------------------------------------------------------------------------------

def occupancy_map_from_msg(msg: OccupancyGrid,
                           limits: MapLimits | None = None) -> OccupancyMap:
    """The core map of an OccupancyGrid, validated.

    Args:
        msg: the message.
        limits: size, resolution and extent limits, checked before the grid is copied
            (None: the defaults of :class:`MapLimits`).

    Raises:
        ConversionError (code INVALID_MAP): empty grid, more cells than the limits allow,
            ``len(data) != width * height``, non-finite or non-positive resolution or one
            outside the limits, non-finite origin or an extent beyond the limits, an origin
            with non-zero yaw (or roll/pitch, or a non-unit quaternion), or values outside
            -1..100.
    """
    info = msg.info
    width, height = int(info.width), int(info.height)
    code = PlanPath.Response.INVALID_MAP
    limits = limits if limits is not None else MapLimits()
    if width <= 0 or height <= 0:
        raise ConversionError(f"map is empty ({width}x{height} cells)", code)
    try:
        limits.check_size(width, height)
    except MapError as exc:
        raise ConversionError(str(exc), code) from exc
    if len(msg.data) != width * height:
        raise ConversionError(
            f"map data has {len(msg.data)} cells but width*height = {width}*{height} = "
            f"{width * height}", code)
    # The field is float32: take the shortest decimal that round-trips it (0.02, not
    # 0.0199999995...), so a map's extent is what its publisher meant.
    resolution = float(str(np.float32(info.resolution))) if math.isfinite(info.resolution) \
        else float(info.resolution)
    if not math.isfinite(resolution) or resolution <= 0.0:
        raise ConversionError(f"map resolution must be finite and > 0 m/cell, got {resolution}",
                              code)
    origin = info.origin
    ox, oy = float(origin.position.x), float(origin.position.y)
    if not (math.isfinite(ox) and math.isfinite(oy)):
        raise ConversionError(f"map origin must be finite, got ({ox}, {oy})", code)
    try:
        limits.check_geometry(width, height, resolution, (ox, oy))
    except MapError as exc:
        raise ConversionError(str(exc), code) from exc
    try:
        yaw = yaw_from_quaternion(origin.orientation, planar_only=True)
    except ConversionError as exc:
        raise ConversionError(f"map origin orientation: {exc}", code) from exc
    if abs(yaw) > _ORIGIN_YAW_TOLERANCE:
        raise ConversionError(
            f"map origin yaw must be 0 (rotated maps are not supported), got {yaw:.6g} rad",
            code)
    grid = np.frombuffer(_as_bytes(msg.data), dtype=np.int8).reshape(height, width)
    frame_id = msg.header.frame_id or DEFAULT_MAP_FRAME
    try:
        return OccupancyMap(grid.copy(), resolution, (ox, oy), frame_id)
    except MapError as exc:
        raise ConversionError(f"invalid map: {exc}", code) from exc


def occupancy_map_to_msg(occupancy: OccupancyMap, stamp: Time | None = None) -> OccupancyGrid:
    """An OccupancyGrid (header, info, row-major data) of a core map."""
    msg = OccupancyGrid()
    msg.header.frame_id = occupancy.frame_id
    if stamp is not None:
        msg.header.stamp = stamp
        msg.info.map_load_time = stamp
    msg.info = _map_info(occupancy, msg.info)
    msg.data = array.array("b", np.ascontiguousarray(occupancy.grid, dtype=np.int8).tobytes())
    return msg


def _map_info(occupancy: OccupancyMap, info: MapMetaData) -> MapMetaData:
    """Fill the metadata of ``occupancy`` into ``info`` (keeps map_load_time)."""
    info.resolution = float(occupancy.resolution_m)
    info.width = occupancy.width_cells
    info.height = occupancy.height_cells
    info.origin = Pose()
    info.origin.position.x = float(occupancy.origin_xy_m[0])
    info.origin.position.y = float(occupancy.origin_xy_m[1])
    return info


def is_empty_map(msg: OccupancyGrid) -> bool:
    """Whether an OccupancyGrid is the 'no map given' placeholder (zero width or height)."""
    return int(msg.info.width) == 0 or int(msg.info.height) == 0


def _as_bytes(data: Sequence[int]) -> bytes:
    """The int8 payload of OccupancyGrid.data (array.array('b') or any int sequence)."""
    if isinstance(data, array.array) and data.typecode == "b":
        return data.tobytes()
    values = np.asarray(data)
    if values.size and (values.min() < -128 or values.max() > 127):
        raise ConversionError("map data values must fit int8",
                              PlanPath.Response.INVALID_MAP)
    return values.astype(np.int8).tobytes()


# --- poses ---------------------------------------------------------------------------------

def xy_from_pose(pose: Pose) -> np.ndarray:
    """float64 ``[2]`` position (x, y) of a pose.

    Raises:
        ConversionError (INVALID_INPUT): x or y is NaN or infinite.
    """
    xy = np.array([pose.position.x, pose.position.y], dtype=np.float64)
    if not np.isfinite(xy).all():
        raise ConversionError(f"position must be finite, got ({xy[0]}, {xy[1]})")
    return xy


def xy_from_pose_stamped(msg: PoseStamped | PoseWithCovarianceStamped) -> tuple[np.ndarray, str]:
    """Position ``[2]`` and frame id of a PoseStamped or PoseWithCovarianceStamped.

    The frame id is returned as given ("" when empty; see :func:`check_frame`).
    """
    pose = msg.pose.pose if isinstance(msg, PoseWithCovarianceStamped) else msg.pose
    return xy_from_pose(pose), msg.header.frame_id


def check_frame(frame_id: str, map_frame: str, what: str) -> None:
    """Accept ``frame_id`` if it is empty (meaning the map's frame) or equals ``map_frame``.

    Raises:
        ConversionError (TF_ERROR): another frame; there is no tf2 here to transform it.
    """
    if frame_id and frame_id != map_frame:
        raise ConversionError(
            f"{what} is in frame '{frame_id}' but the map is in '{map_frame}'; poses must be "
            f"given in the map's frame (no tf2 transform is done)", PlanPath.Response.TF_ERROR)


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """The quaternion of a rotation by ``yaw`` radians about +z."""
    q = Quaternion()
    q.z = math.sin(0.5 * yaw)
    q.w = math.cos(0.5 * yaw)
    return q


def yaw_from_quaternion(q: Quaternion, planar_only: bool = False) -> float:
    """The yaw (radians, about +z) of a unit quaternion.

    Args:
        q: the orientation.
        planar_only: raise if the rotation has a roll or pitch component.

    Raises:
        ConversionError: non-finite or non-unit quaternion, or roll/pitch with planar_only.
    """
    comps = (float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(c) for c in comps):
        raise ConversionError(f"quaternion must be finite, got {comps}")
    norm = math.sqrt(sum(c * c for c in comps))
    if abs(norm - 1.0) > _UNIT_QUATERNION_TOLERANCE:
        raise ConversionError(f"quaternion must be unit length, got norm {norm:.6g}")
    x, y, z, w = (c / norm for c in comps)
    if planar_only and (abs(x) > _ORIGIN_YAW_TOLERANCE or abs(y) > _ORIGIN_YAW_TOLERANCE):
        raise ConversionError("rotation must be about z only (no roll or pitch)")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


# --- paths ---------------------------------------------------------------------------------

def path_yaws(path_m: np.ndarray) -> np.ndarray:
    """float64 ``[T]``: the heading of each pose along a polyline ``[T, 2]``.

    Pose i faces along segment i -> i+1; the last pose keeps the last segment's heading. A
    zero-length segment keeps the heading before it (0 when there is none).
    """
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    count = path.shape[0]
    yaws = np.zeros(count)
    if count < 2:
        return yaws
    delta = np.diff(path, axis=0)
    seg = np.arctan2(delta[:, 1], delta[:, 0])
    moving = np.hypot(delta[:, 0], delta[:, 1]) > 0.0
    last = 0.0
    for i in range(count - 1):
        if moving[i]:
            last = float(seg[i])
        yaws[i] = last
    yaws[count - 1] = last
    # A leading zero-length stretch takes the first real heading.
    first_moving = np.flatnonzero(moving)
    if first_moving.size:
        yaws[:first_moving[0]] = seg[first_moving[0]]
    return yaws


def path_to_msg(path_m: np.ndarray, frame_id: str, stamp: Time) -> Path:
    """A nav_msgs/Path of world points ``[T, 2]`` with orientations along the path.

    Every pose and the path carry ``frame_id`` (the map's frame) and ``stamp``.
    """
    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    poses = []
    for (x, y), yaw in zip(path.tolist(), path_yaws(path).tolist()):
        pose = PoseStamped()
        pose.header.frame_id = frame_id
        pose.header.stamp = stamp
        pose.pose.position.x = x
        pose.pose.position.y = y
        pose.pose.orientation.z = math.sin(0.5 * yaw)
        pose.pose.orientation.w = math.cos(0.5 * yaw)
        poses.append(pose)
    msg.poses = poses
    return msg


def path_from_msg(msg: Path) -> np.ndarray:
    """float64 ``[T, 2]`` positions of a nav_msgs/Path (``[0, 2]`` when empty)."""
    if not msg.poses:
        return np.zeros((0, 2))
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses],
                    dtype=np.float64)


# --- results -------------------------------------------------------------------------------

def duration_from_seconds(seconds: float) -> Duration:
    """A builtin_interfaces/Duration of a non-negative number of seconds."""
    total_ns = max(0, int(round(float(seconds) * 1e9)))
    return Duration(sec=total_ns // 1_000_000_000, nanosec=total_ns % 1_000_000_000)


def seconds_from_duration(duration: Duration) -> float:
    """Seconds of a builtin_interfaces/Duration."""
    return float(duration.sec) + 1e-9 * float(duration.nanosec)


def status_name(code: int) -> str:
    """The PlanPath constant name of an error code (e.g. 404 -> 'GOAL_OUTSIDE_MAP')."""
    for name, value in _error_codes().items():
        if value == code:
            return name
    return f"CODE_{code}"


def _error_codes() -> dict[str, int]:
    """The PlanPath.Response error-code constants by name (upper-case int class attributes)."""
    cls = PlanPath.Response
    return {name: int(getattr(cls, name)) for name in dir(cls)
            if name.isupper() and isinstance(getattr(cls, name, None), int)}


def error_code_of(status: PlanStatus) -> int:
    """The PlanPath error code of a core status (SUCCESS -> NONE; the values are equal)."""
    return int(status)


def plan_result_to_response(result: PlanResult, frame_id: str, stamp: Time,
                            response: PlanPath.Response | None = None) -> PlanPath.Response:
    """Fill a PlanPath response from a core result.

    On success the path holds the result's points (start first, goal last) in ``frame_id``;
    on failure it is empty (but stamped and framed) and error_msg says why.
    """
    out = response if response is not None else PlanPath.Response()
    out.error_code = error_code_of(result.status)
    out.error_msg = result.message if not result.ok else ""
    out.planning_time = duration_from_seconds(result.planning_time_s)
    out.source = result.source.value if (result.ok and result.source is not None) else ""
    points = result.path_m if result.ok else np.zeros((0, 2))
    out.path = path_to_msg(points, frame_id, stamp)
    return out


def error_response(code: int, message: str, frame_id: str, stamp: Time,
                   response: PlanPath.Response | None = None) -> PlanPath.Response:
    """A PlanPath response for a request refused before planning (empty path)."""
    out = response if response is not None else PlanPath.Response()
    out.error_code = int(code)
    out.error_msg = message
    out.planning_time = Duration()
    out.source = ""
    out.path = path_to_msg(np.zeros((0, 2)), frame_id, stamp)
    return out


# --- dataset building ----------------------------------------------------------------------

@dataclass(frozen=True)
class DatasetBuildRequest:
    """The typed form of a BuildDataset goal.

    Attributes:
        dataset_name: the dataset's relative name inside the builder's data root (not yet
            checked; see :mod:`lstm_planner_ros.dataset_goals`).
        config: the core's build configuration.
        num_random_maps: random maps to build on; 0 means the maps received on ``map``.
    """

    dataset_name: str
    config: DatasetConfig
    num_random_maps: int


def dataset_request_from_goal(goal: BuildDataset.Goal) -> DatasetBuildRequest:
    """Validate a BuildDataset goal into a core build configuration (as the CLI builds it).

    Raises:
        ConversionError: empty dataset_name, unknown teacher, or a value the core rejects.
    """
    from lstm_planner_core.dataset import DatasetConfig
    from lstm_planner_core.expert import ExpertConfig, Teacher, default_clearance_m
    dataset_name = goal.dataset_name.strip()
    if not dataset_name:
        raise ConversionError("dataset_name is empty")
    try:
        teacher = Teacher(goal.teacher.strip() or Teacher.RRT_PAPER.value)
    except ValueError as exc:
        names = ", ".join(t.value for t in Teacher)
        raise ConversionError(f"unknown teacher {goal.teacher!r} (one of {names})") from exc
    try:
        expert = ExpertConfig(teacher=teacher, clearance_m=default_clearance_m(teacher))
        config = DatasetConfig(pairs_per_map=int(goal.pairs_per_map), expert=expert,
                               seed=int(goal.seed), workers=int(goal.workers))
    except (TypeError, ValueError) as exc:
        raise ConversionError(str(exc)) from exc
    return DatasetBuildRequest(dataset_name, config, int(goal.num_random_maps))


def progress_to_feedback(progress: BuildProgress) -> BuildDataset.Feedback:
    """BuildDataset feedback of a core BuildProgress (eta -1 while unknown)."""
    eta = float(progress.eta_s)
    return BuildDataset.Feedback(
        maps_done=int(progress.maps_done), maps_total=int(progress.maps_total),
        paths_done=int(progress.paths_done),
        paths_per_second=float(progress.paths_per_second) if math.isfinite(
            progress.paths_per_second) else 0.0,
        eta_seconds=eta if math.isfinite(eta) else -1.0)


def summary_to_result(summary: BuildSummary) -> BuildDataset.Result:
    """BuildDataset result of a core BuildSummary."""
    return BuildDataset.Result(success=bool(summary.ok), maps=int(summary.maps),
                               paths_attempted=int(summary.paths_attempted),
                               paths_kept=int(summary.paths_kept),
                               dataset_path=str(summary.output_dir), message=summary.message)


# --- Nav2 (nav2_msgs/action/ComputePathToPose; nav2_msgs is optional, so types are passed) ---

# PlanPath's codes 400..408 are Nav2's ComputePathToPose codes 200..208 (same order).
_PLAN_PATH_TO_NAV2_OFFSET = 200


def nav2_error_code(code: int, result_type: Any) -> int:
    """The ComputePathToPose error code of a PlanPath error code / core PlanStatus value
    (``result_type``: the generated ComputePathToPose.Result class).

    NONE stays NONE; UNKNOWN..NO_VALID_PATH map one to one; lstm-planner's own codes
    (INVALID_MAP, INVALID_INPUT, NO_MAP), which Nav2 has not, become UNKNOWN.
    """
    code = int(code)
    if code == PlanPath.Response.NONE:
        return int(result_type.NONE)
    if PlanPath.Response.UNKNOWN <= code <= PlanPath.Response.NO_VALID_PATH:
        return code - _PLAN_PATH_TO_NAV2_OFFSET
    return int(result_type.UNKNOWN)


def nav2_status_name(code: int, result_type: Any) -> str:
    """The ComputePathToPose constant name of an error code (e.g. 204 -> 'GOAL_OUTSIDE_MAP')."""
    for name in dir(result_type):
        if name.isupper() and getattr(result_type, name) == code:
            return name
    return f"CODE_{code}"


def compute_path_result(result_type: Any, code: int, message: str, path_m: np.ndarray,
                        frame_id: str, stamp: Time, planning_time_s: float):
    """A ComputePathToPose.Result: the path (framed, stamped; empty unless NONE), the time,
    the Nav2 error code and its message."""
    out = result_type()
    out.error_code = int(code)
    out.error_msg = message
    out.planning_time = duration_from_seconds(planning_time_s)
    points = path_m if code == result_type.NONE else np.zeros((0, 2))
    out.path = path_to_msg(points, frame_id, stamp)
    return out
