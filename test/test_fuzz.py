"""Property-based fuzzing (hypothesis) of the three entry points hostile input reaches.

- message conversion: any OccupancyGrid / pose / path becomes a core object or a
  ConversionError (with a PlanPath code), nothing else;
- map loading: any map_server YAML + image bytes becomes an OccupancyMap or a MapError;
- planning: ``LearnedPlanner.plan`` on any small map and any start and goal returns a typed
  result that is never UNKNOWN (UNKNOWN means an internal exception was caught), and a
  SUCCESS path is collision-free.

Each runs a small, fast profile by default and 10 000 cases (``slow``; ``make test-all``).
Derandomized: the same cases every run.
"""

from __future__ import annotations

import array
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
from hypothesis import HealthCheck, given, settings, strategies as st
from nav_msgs.msg import OccupancyGrid
from PIL import Image

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import BlockingConfig, MapError, OccupancyMap
from lstm_planner_core.planner import LearnedPlanner, PlannerConfig
from lstm_planner_core.planner_types import PlanStatus
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.tiny_model import write_tiny_model

from reference_check import reference_path_free

FAST_CASES = 150
SLOW_CASES = 10_000
CODES = {int(getattr(PlanPath.Response, n)) for n in dir(PlanPath.Response) if n.isupper()
         and isinstance(getattr(PlanPath.Response, n), int)}


def _settings(cases: int):
    return settings(max_examples=cases, deadline=None, derandomize=True, database=None,
                    suppress_health_check=list(HealthCheck))


float32s = st.floats(width=32)
any_floats = st.floats(allow_nan=True, allow_infinity=True)
sizes = st.one_of(st.integers(0, 40), st.sampled_from([2**16, 2**31, 2**32 - 1]))


@st.composite
def grids(draw):
    msg = OccupancyGrid()
    msg.header.frame_id = draw(st.sampled_from(["", "map", "odom"]))
    width, height = draw(sizes), draw(sizes)
    msg.info.width, msg.info.height = width, height
    msg.info.resolution = draw(st.one_of(float32s, st.sampled_from([0.05, 1e-45, 1e-3])))
    origin = msg.info.origin
    origin.position.x, origin.position.y = draw(any_floats), draw(any_floats)
    q = draw(st.one_of(st.just((0.0, 0.0, 0.0, 1.0)),
                       st.tuples(any_floats, any_floats, any_floats, any_floats)))
    origin.orientation.x, origin.orientation.y, origin.orientation.z, origin.orientation.w = q
    cells = width * height if width * height <= 1600 else draw(st.integers(0, 64))
    if draw(st.booleans()):
        cells = draw(st.integers(0, 1700))
    values = draw(st.binary(min_size=min(cells, 1700), max_size=min(cells, 1700)))
    if draw(st.booleans()):  # mostly valid occupancy values
        values = bytes(b % 102 if b < 204 else 255 for b in values)
    msg.data = array.array("b", values)
    return msg


@st.composite
def poses(draw):
    pose = PoseStamped()
    pose.header.frame_id = draw(st.sampled_from(["", "map", "base_link"]))
    pose.pose.position.x, pose.pose.position.y = draw(any_floats), draw(any_floats)
    return pose


def _check_conversion(grid: OccupancyGrid, pose: PoseStamped, path: list) -> None:
    try:
        occupancy = conv.occupancy_map_from_msg(grid)
        assert isinstance(occupancy, OccupancyMap)
        assert occupancy.grid.size == grid.info.width * grid.info.height
    except conv.ConversionError as exc:
        assert exc.code in CODES and str(exc)
    try:
        xy, frame = conv.xy_from_pose_stamped(pose)
        conv.check_frame(frame, "map", "pose")
        assert np.isfinite(xy).all()
    except conv.ConversionError as exc:
        assert exc.code in CODES
    try:
        conv.yaw_from_quaternion(grid.info.origin.orientation)
    except conv.ConversionError:
        pass
    points = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    msg = conv.path_to_msg(points, "map", Time())
    assert len(msg.poses) == points.shape[0]
    assert np.allclose(conv.path_from_msg(msg).reshape(-1, 2), points)


paths = st.lists(st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)), max_size=20)
COUNTS: dict[str, int] = {}


def _count(name: str) -> None:
    COUNTS[name] = COUNTS.get(name, 0) + 1


def _conversion_test(cases: int):
    @_settings(cases)
    @given(grid=grids(), pose=poses(), path=paths)
    def run(grid, pose, path):
        _count(f"conversion{cases}")
        _check_conversion(grid, pose, path)
    return run


def test_fuzz_message_conversion():
    _conversion_test(FAST_CASES)()


@pytest.mark.slow
def test_fuzz_message_conversion_10000():
    _conversion_test(SLOW_CASES)()
    print(f"FIGURE fuzz message conversion: {COUNTS.get(f'conversion{SLOW_CASES}')} cases, "
          "0 uncaught exceptions")


# ---------------------------------------------------------------------- map loading

yaml_scalars = st.one_of(
    st.sampled_from(["0.05", "1e-300", "1e-45", ".nan", ".inf", "-0.05", "0", "abc", "[]",
                     "{}", "1e400", "0.001", "1000", "''", "null", "[1, 2]", "!!binary YQ=="]),
    st.floats(allow_nan=False, allow_infinity=False).map(repr))
origins = st.one_of(
    st.sampled_from(["[0, 0, 0]", "[-1, -1, 0]", "[0, 0, 0.5]", "[0, 0]", "5", "[a, b, c]",
                     "[1e300, 0, 0]", "[.nan, 0, 0]", "[]", "null"]),
    st.tuples(st.floats(-1e9, 1e9), st.floats(-1e9, 1e9)).map(lambda t: f"[{t[0]}, {t[1]}, 0]"))


@st.composite
def map_files(draw):
    keys = {"image": draw(st.sampled_from(["map.pgm", "map.png", "missing.pgm", "[a]", "''",
                                           "map.yaml", "/dev/null"])),
            "resolution": draw(yaml_scalars), "origin": draw(origins)}
    for key, values in (("mode", ["trinary", "scale", "raw", "bogus", "[1]"]),
                        ("negate", ["0", "1", "2", "x", "1.5"]),
                        ("occupied_thresh", ["0.65", "0.1", "2", "-1", ".nan", "x"]),
                        ("free_thresh", ["0.25", "0.9", "-0.5", ".inf", "x"])):
        if draw(st.booleans()):
            keys[key] = draw(st.sampled_from(values))
    for key in draw(st.lists(st.sampled_from(sorted(keys)), max_size=2)):
        keys.pop(key, None)  # missing keys
    text = "\n".join(f"{k}: {v}" for k, v in keys.items()) + "\n"
    if draw(st.integers(0, 9)) == 0:
        text = draw(st.one_of(st.text(max_size=80), st.just("[" * 300 + "]" * 300),
                              st.just("[" * 40000)))
    kind = draw(st.sampled_from(["pgm", "png", "garbage", "header_only", "truncated"]))
    width, height = draw(st.integers(1, 30)), draw(st.integers(1, 30))
    pixels = np.frombuffer(draw(st.binary(min_size=width * height, max_size=width * height)),
                           dtype=np.uint8)
    return text, kind, width, height, pixels.reshape(height, width), draw(
        st.binary(max_size=64)), draw(st.sampled_from([100, 30000, 20000 * 20000 // 30000]))


def _write_map(directory: Path, spec) -> Path:
    text, kind, width, height, pixels, junk, big = spec
    image = Image.fromarray(pixels, mode="L")
    if kind == "pgm":
        image.save(directory / "map.pgm")
    elif kind == "png":
        image.save(directory / "map.png")
    elif kind == "garbage":
        (directory / "map.pgm").write_bytes(junk)
    elif kind == "header_only":
        (directory / "map.pgm").write_bytes(f"P5\n{big} {big}\n255\n".encode() + junk)
    else:
        (directory / "map.pgm").write_bytes(f"P5\n{width} {height}\n255\n".encode() + junk)
    if not (directory / "map.png").exists():
        image.save(directory / "map.png")
    path = directory / "map.yaml"
    path.write_bytes(text.encode("utf-8", errors="surrogatepass"))
    return path


def _map_loading_test(cases: int):
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)

        @_settings(cases)
        @given(spec=map_files())
        def run(spec):
            _count(f"maps{cases}")
            for stale in directory.iterdir():
                stale.unlink()
            path = _write_map(directory, spec)
            try:
                occupancy = load_map(path)
                assert isinstance(occupancy, OccupancyMap)
            except MapError as exc:
                assert str(exc)
        run()


def test_fuzz_map_loading():
    _map_loading_test(FAST_CASES)


@pytest.mark.slow
def test_fuzz_map_loading_10000():
    _map_loading_test(SLOW_CASES)
    print(f"FIGURE fuzz map loading: {COUNTS.get(f'maps{SLOW_CASES}')} cases, 0 uncaught "
          "exceptions")


# ---------------------------------------------------------------------- planning

_PLANNER: list[LearnedPlanner] = []


def _planner() -> LearnedPlanner:
    if not _PLANNER:
        model = write_tiny_model(Path(tempfile.mkdtemp(prefix="fuzz-model-")))
        config = PlannerConfig(repair_time_budget_s=0.05,
                               network_attempts=2)
        _PLANNER.append(LearnedPlanner.from_model_dir(model, config))
    return _PLANNER[0]


coordinates = st.one_of(st.floats(-3.0, 3.0), any_floats,
                        st.sampled_from([0.0, 1e308, -1e308, 1e-320]))


@st.composite
def queries(draw):
    width, height = draw(st.integers(1, 24)), draw(st.integers(1, 24))
    density = draw(st.sampled_from([0.0, 0.1, 0.3, 0.7, 1.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    grid = np.where(rng.random((height, width)) < density, 100, 0).astype(np.int8)
    if draw(st.booleans()):
        grid[rng.random((height, width)) < 0.1] = -1
    resolution = draw(st.sampled_from([0.001, 0.02, 0.05, 0.5, 10.0]))
    origin = (draw(st.floats(-100, 100)), draw(st.floats(-100, 100)))
    occupancy = OccupancyMap(grid, resolution, origin)
    x0, x1, y0, y1 = occupancy.extent_m

    def point():
        if draw(st.integers(0, 4)) == 0:
            return [draw(coordinates), draw(coordinates)]
        return [draw(st.floats(x0, x1)), draw(st.floats(y0, y1))]

    return occupancy, point(), point(), draw(st.booleans())


def _planning_test(cases: int):
    planner = _planner()

    @_settings(cases)
    @given(query=queries())
    def run(query):
        _count(f"plan{cases}")
        occupancy, start, goal, repair = query
        result = planner.plan(occupancy, start, goal, allow_repair=repair)
        assert isinstance(result.status, PlanStatus)
        assert result.status is not PlanStatus.UNKNOWN, result.message
        assert math.isfinite(result.planning_time_s)
        if result.ok:
            assert path_is_free_m(occupancy, result.path_m, BlockingConfig())
            assert reference_path_free(occupancy, result.path_m, BlockingConfig())
    run()


def test_fuzz_planning():
    _planning_test(FAST_CASES)


@pytest.mark.slow
def test_fuzz_planning_10000():
    _planning_test(SLOW_CASES)
    print(f"FIGURE fuzz planning: {COUNTS.get(f'plan{SLOW_CASES}')} cases, 0 uncaught "
          "exceptions (no UNKNOWN status)")


def test_fuzzing_poses_outside_the_msg_types_cannot_be_built():
    # The message types themselves bound what can arrive: a float64 field takes any float.
    pose = Pose()
    pose.position.x = float("nan")
    with pytest.raises(conv.ConversionError):
        conv.xy_from_pose(pose)
