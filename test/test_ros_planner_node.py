"""planner_node end to end over real DDS: the node runs as a subprocess from install/.

Needs ``make build`` (the node runs from install/lstm_planner_ros/lib/lstm_planner_ros/). The
model is an untrained tiny CAE + LSTM: its paths are poor, the planner's complete search
makes them valid, which is what the node must publish. ROS traffic is isolated by conftest.py
(localhost discovery, a per-run domain id and log directory).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import spin_until
from lstm_planner_ros.node_process import NodeProcess, RosoutWatcher, installed_executable
from lstm_planner_ros.qos import MAP_QOS, PLAN_QOS, POSE_QOS
from lstm_planner_ros.tiny_model import write_tiny_model

# These tests run install/: fail at once when it does not carry the sources (conftest.py).
pytestmark = pytest.mark.usefixtures("fresh_install")
ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
PARAMS_FILE = INSTALL / "lstm_planner_ros" / "share" / "lstm_planner_ros" / "config" / \
    "planner.yaml"
R = PlanPath.Response
START = (-0.75, 0.75)
GOAL = (0.8, -0.8)
BLOCKING = BlockingConfig()  # the node's defaults: threshold 65, unknown blocked, radius 0
TIMEOUT = 15.0


def paper_map() -> OccupancyMap:
    """[-1, 1]^2 m, 0.02 m cells, a block in the middle that the straight line crosses."""
    grid = np.zeros((100, 100), dtype=np.int8)
    grid[35:65, 35:65] = 100
    return OccupancyMap(grid, 0.02, (-1.0, -1.0), "map")


def other_map() -> OccupancyMap:
    """Another geometry: 60x40 cells of 0.05 m at origin (2, 3), a wall with a gap."""
    grid = np.zeros((40, 60), dtype=np.int8)
    grid[0:30, 28:32] = 100
    return OccupancyMap(grid, 0.05, (2.0, 3.0), "map")


def clutter_map() -> OccupancyMap:
    """200x200 cells of 0.01 m, a fifth of them blocked at random (seeded), corners kept free:
    the straight line and the untrained network's paths collide, only the search solves it
    (expanding hundreds of cells, so a starved budget runs out)."""
    rng = np.random.default_rng(3)
    grid = np.where(rng.random((200, 200)) < 0.2, 100, 0).astype(np.int8)
    grid[:6, :6] = 0
    grid[-6:, -6:] = 0
    return OccupancyMap(grid, 0.01, (-1.0, -1.0), "map")


CLUTTER_START, CLUTTER_GOAL = (-0.98, -0.98), (0.98, 0.98)


@pytest.fixture(scope="module")
def driver() -> Iterator[Node]:
    """The test's own rclpy node."""
    rclpy.init()
    node = Node("planner_test_driver")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny untrained model directory."""
    return write_tiny_model(tmp_path_factory.mktemp("model"))


@pytest.fixture(scope="module")
def rosout(driver: Node) -> RosoutWatcher:
    """/rosout lines of both planner nodes."""
    return RosoutWatcher(driver, ["planner_node", "planner_node2"])


@pytest.fixture(scope="module")
def map_pub(driver: Node):
    """A latched map published *before* any planner node starts."""
    pub = driver.create_publisher(OccupancyGrid, "map", MAP_QOS)
    pub.publish(conv.occupancy_map_to_msg(paper_map()))
    return pub


@pytest.fixture(scope="module")
def nodes(driver: Node, rosout: RosoutWatcher, map_pub, model_dir: Path,
          tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[NodeProcess, NodeProcess]]:
    """Two planner nodes: the main one, and planner_node2 on renamed topics without a map."""
    logs = tmp_path_factory.mktemp("logs")
    exe = installed_executable(INSTALL, "planner_node")
    main = NodeProcess(exe, ["--ros-args", "--params-file", str(PARAMS_FILE),
                             "-p", f"model_path:={model_dir}"], logs / "planner_node.log")
    second = NodeProcess(exe, ["--ros-args", "-r", "__node:=planner_node2",
                               "-p", f"model_path:={model_dir}",
                               "-p", "use_default_start:=false",
                               "-p", "goal_tolerence:=0.1",  # a typo: warned about
                               *[arg for name in ("map", "goal_pose", "initialpose", "plan",
                                                  "plan_path")
                                 for arg in ("-r", f"{name}:={name}2")]],
                         logs / "planner_node2.log")
    try:
        for proc, service in ((main, "plan_path"), (second, "plan_path2")):
            client = driver.create_client(PlanPath, service)
            if not client.wait_for_service(timeout_sec=90.0):
                pytest.fail(f"{service} never came up:\n{proc.output()}")
            driver.destroy_client(client)
        # The main node must hold the latched map before a test asks it to plan on '/map'
        # (a test run alone, or first, would otherwise race the map's delivery).
        if not rosout.wait_for("map received", TIMEOUT, 0, "planner_node"):
            pytest.fail(f"planner_node never received the latched map:\n{main.output()}")
        yield main, second
    finally:
        # Close every node before asserting, so that one failure never leaks the other.
        statuses = [(proc, proc.close()) for proc in (main, second)]
        for proc, status in statuses:
            assert status == 0, f"node did not exit cleanly ({status}):\n{proc.output()}"


class Topics:
    """Publishers of a planner node's inputs and a collector of its plans."""

    def __init__(self, driver: Node, suffix: str = "") -> None:
        self.driver = driver
        self.plans: list[PathMsg] = []
        self.goal = driver.create_publisher(PoseStamped, f"goal_pose{suffix}", POSE_QOS)
        self.start = driver.create_publisher(PoseWithCovarianceStamped, f"initialpose{suffix}",
                                             POSE_QOS)
        self.plan_sub = driver.create_subscription(PathMsg, f"plan{suffix}", self.plans.append,
                                                   PLAN_QOS)
        matched = spin_until(driver, lambda: (self.goal.get_subscription_count() > 0
                                              and self.start.get_subscription_count() > 0
                                              and self.plan_sub.get_publisher_count() > 0),
                             TIMEOUT)
        assert matched, "planner node topics never matched"

    def send_start(self, xy, frame: str = "map") -> None:
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = frame
        msg.pose.pose.position.x, msg.pose.pose.position.y = xy
        self.start.publish(msg)

    def send_goal(self, xy, frame: str = "map") -> None:
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self.driver.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = xy
        self.goal.publish(msg)

    def wait_plan(self, count: int) -> PathMsg | None:
        spin_until(self.driver, lambda: len(self.plans) >= count, TIMEOUT)
        return self.plans[count - 1] if len(self.plans) >= count else None


@pytest.fixture(scope="module")
def topics(driver: Node, nodes) -> Topics:
    return Topics(driver)


def call(driver: Node, request: PlanPath.Request, service: str = "plan_path") -> R:
    client = driver.create_client(PlanPath, service)
    try:
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        future = client.call_async(request)
        assert spin_until(driver, future.done, TIMEOUT), "no answer from plan_path"
        return future.result()
    finally:
        driver.destroy_client(client)


def request(start=START, goal=GOAL, occupancy: OccupancyMap | None = None,
            frame: str = "map", allow_repair: bool = True) -> PlanPath.Request:
    req = PlanPath.Request(allow_repair=allow_repair)
    for pose, xy in ((req.start, start), (req.goal, goal)):
        pose.header.frame_id = frame
        pose.pose.position.x, pose.pose.position.y = xy
    if occupancy is not None:
        req.map = conv.occupancy_map_to_msg(occupancy)
    return req


def assert_valid_path(path: PathMsg, occupancy: OccupancyMap, start, goal) -> None:
    pts = conv.path_from_msg(path)
    assert len(pts) >= 2
    assert path.header.frame_id == occupancy.frame_id
    assert path.header.stamp.sec > 0, "plan is not stamped"
    assert all(p.header.frame_id == occupancy.frame_id for p in path.poses)
    assert np.allclose(pts[0], start) and np.allclose(pts[-1], goal)
    assert path_is_free_m(occupancy, pts, BLOCKING), "published path collides"
    for pose, nxt in zip(path.poses, path.poses[1:]):  # orientation along the path
        yaw = conv.yaw_from_quaternion(pose.pose.orientation)
        heading = math.atan2(nxt.pose.position.y - pose.pose.position.y,
                             nxt.pose.position.x - pose.pose.position.x)
        assert math.isclose(math.remainder(yaw - heading, 2 * math.pi), 0.0, abs_tol=1e-6)


def good_request_works(driver: Node) -> None:
    answer = call(driver, request())
    assert answer.error_code == R.NONE, answer.error_msg
    assert_valid_path(answer.path, paper_map(), START, GOAL)


# --- topics ----------------------------------------------------------------------------------

def test_latched_map_and_goal_pose_give_a_collision_free_plan(driver, topics, rosout):
    assert rosout.wait_for("map received: 100x100", TIMEOUT, name="planner_node")
    topics.send_start(START)
    assert rosout.wait_for("start set to (-0.750, 0.750)", TIMEOUT, name="planner_node")
    topics.send_goal(GOAL)
    plan = topics.wait_plan(1)
    assert plan is not None, "no plan for a good goal"
    assert_valid_path(plan, paper_map(), START, GOAL)


def test_bad_topic_inputs_are_logged_and_the_next_goal_works(driver, topics, rosout):
    since = rosout.mark()
    topics.send_goal((math.nan, 0.5))
    assert rosout.wait_for("goal refused [INVALID_INPUT]", TIMEOUT, since, "planner_node")
    topics.send_goal(GOAL, frame="odom")
    assert rosout.wait_for("goal refused [TF_ERROR]", TIMEOUT, since, "planner_node")
    topics.send_goal((5.0, 5.0))
    assert rosout.wait_for("goal refused [GOAL_OUTSIDE_MAP]", TIMEOUT, since, "planner_node")
    topics.send_goal((0.0, 0.0))
    assert rosout.wait_for("goal refused [GOAL_OCCUPIED]", TIMEOUT, since, "planner_node")
    topics.send_start(START, frame="odom")
    assert rosout.wait_for("start rejected [TF_ERROR]", TIMEOUT, since, "planner_node")
    # A broken map on `map` is refused and the previous map stays in use.
    bad = conv.occupancy_map_to_msg(other_map())
    bad.data = bad.data[:-1]
    broken = driver.create_publisher(OccupancyGrid, "map", MAP_QOS)
    broken.publish(bad)
    assert rosout.wait_for("map rejected [INVALID_MAP]", TIMEOUT, since, "planner_node")
    driver.destroy_publisher(broken)
    count = len(topics.plans)
    topics.send_goal(GOAL)
    plan = topics.wait_plan(count + 1)
    assert plan is not None, "node stopped serving after bad input"
    assert_valid_path(plan, paper_map(), START, GOAL)


def test_no_map_and_no_start_are_answered(driver, nodes, rosout):
    second = Topics(driver, "2")
    assert rosout.wait_for("unknown parameter(s) ignored: goal_tolerence", TIMEOUT,
                           name="planner_node2")
    since = rosout.mark()
    second.send_goal(GOAL)
    assert rosout.wait_for("goal refused [NO_MAP]", TIMEOUT, since, "planner_node2")
    answer = call(driver, request(), "plan_path2")
    assert answer.error_code == R.NO_MAP and "no map" in answer.error_msg
    map2 = driver.create_publisher(OccupancyGrid, "map2", MAP_QOS)
    map2.publish(conv.occupancy_map_to_msg(paper_map()))
    assert rosout.wait_for("map received: 100x100", TIMEOUT, since, "planner_node2")
    second.send_goal(GOAL)
    assert rosout.wait_for("goal refused [INVALID_INPUT]: no start yet", TIMEOUT, since,
                           "planner_node2")
    second.send_start(START)
    assert rosout.wait_for("start set", TIMEOUT, since, "planner_node2")
    second.send_goal(GOAL)
    plan = second.wait_plan(1)
    assert plan is not None
    assert_valid_path(plan, paper_map(), START, GOAL)


# --- service ---------------------------------------------------------------------------------

def test_service_round_trip_on_latest_and_given_map(driver, nodes):
    answer = call(driver, request())
    assert answer.error_code == R.NONE, answer.error_msg
    assert answer.source in ("direct", "network", "search")
    assert conv.seconds_from_duration(answer.planning_time) > 0.0
    assert_valid_path(answer.path, paper_map(), START, GOAL)
    occ = other_map()
    start, goal = (2.2, 3.2), (4.7, 3.2)
    answer = call(driver, request(start, goal, occ, frame=""))
    assert answer.error_code == R.NONE, answer.error_msg
    assert_valid_path(answer.path, occ, start, goal)


def _short_data(req: PlanPath.Request) -> None:
    req.map.data = req.map.data[:-1]


def _zero_resolution(req: PlanPath.Request) -> None:
    req.map.info.resolution = 0.0


def _nan_goal(req: PlanPath.Request) -> None:
    req.goal.pose.position.x = math.nan


@pytest.mark.parametrize("make, code", [
    (lambda: _mutated(_short_data), R.INVALID_MAP),
    (lambda: _mutated(_zero_resolution), R.INVALID_MAP),
    (lambda: _mutated(_nan_goal), R.INVALID_INPUT),
    (lambda: request(goal=(3.0, 0.0)), R.GOAL_OUTSIDE_MAP),
    (lambda: request(start=(-3.0, 0.0)), R.START_OUTSIDE_MAP),
    (lambda: request(goal=(0.0, 0.0)), R.GOAL_OCCUPIED),
    (lambda: request(start=(0.0, 0.0)), R.START_OCCUPIED),
    (lambda: request(frame="odom"), R.TF_ERROR),
], ids=["short-data", "zero-resolution", "nan-goal", "goal-outside", "start-outside",
        "goal-occupied", "start-occupied", "wrong-frame"])
def test_bad_service_request_gets_code_and_log_then_good_one_works(driver, nodes, rosout,
                                                                   make, code):
    since = rosout.mark()
    answer = call(driver, make())
    assert answer.error_code == code, (answer.error_code, answer.error_msg)
    assert answer.error_msg
    assert len(answer.path.poses) == 0
    assert rosout.wait_for(f"[{conv.status_name(code)}]", TIMEOUT, since, "planner_node")
    good_request_works(driver)


def _mutated(mutate) -> PlanPath.Request:
    req = request(occupancy=paper_map())
    mutate(req)
    return req


def clutter_request(allow_repair: bool = True) -> PlanPath.Request:
    return request(CLUTTER_START, CLUTTER_GOAL, clutter_map(), allow_repair=allow_repair)


def assert_search_solves_clutter(driver: Node) -> None:
    """The clutter query, answered by the complete search (the guarantee at work)."""
    answer = call(driver, clutter_request())
    assert answer.error_code == R.NONE, answer.error_msg
    assert answer.source == "search"
    assert_valid_path(answer.path, clutter_map(), CLUTTER_START, CLUTTER_GOAL)


def test_allow_repair_false_leaves_the_query_to_the_network_alone(driver, nodes):
    # The same query twice: with the guarantee the search solves it; with allow_repair false
    # only the (untrained) network may answer, and its path collides.
    assert_search_solves_clutter(driver)
    answer = call(driver, clutter_request(allow_repair=False))
    assert answer.error_code == R.NO_VALID_PATH, (answer.error_code, answer.error_msg)
    assert "repair off" in answer.error_msg and "collides" in answer.error_msg
    assert len(answer.path.poses) == 0 and answer.source == ""


# --- parameters ------------------------------------------------------------------------------

def _set(driver: Node, name: str, value: ParameterValue):
    client = driver.create_client(SetParameters, "/planner_node/set_parameters")
    try:
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        future = client.call_async(SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=value)]))
        assert spin_until(driver, future.done, TIMEOUT)
        return future.result().results[0]
    finally:
        driver.destroy_client(client)


def _get(driver: Node, name: str) -> ParameterValue:
    client = driver.create_client(GetParameters, "/planner_node/get_parameters")
    try:
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        future = client.call_async(GetParameters.Request(names=[name]))
        assert spin_until(driver, future.done, TIMEOUT)
        return future.result().values[0]
    finally:
        driver.destroy_client(client)


def _double(v: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)


def _bool(v: bool) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)


@pytest.fixture
def keep_parameter(driver: Node, nodes) -> Iterator[Callable[[str], None]]:
    """``keep_parameter(name)`` saves the node's value of ``name``; it is set back after the
    test (the nodes serve the whole module)."""
    saved: dict[str, ParameterValue] = {}

    def keep(name: str) -> None:
        saved.setdefault(name, _get(driver, name))

    yield keep
    for name, value in saved.items():
        result = _set(driver, name, value)
        assert result.successful, f"could not restore {name}: {result.reason}"


def test_a_starved_repair_budget_makes_the_next_plan_time_out(driver, keep_parameter):
    # A parameter change must reach the planner: with 1 ns for the search, the query only
    # the search solves comes back TIMEOUT; with the budget back, it is solved again.
    assert_search_solves_clutter(driver)
    keep_parameter("repair_time_budget")
    assert _set(driver, "repair_time_budget", _double(1e-9)).successful
    answer = call(driver, clutter_request())
    assert answer.error_code == R.TIMEOUT, (answer.error_code, answer.error_msg)
    assert "within 1e-09 s" in answer.error_msg
    assert len(answer.path.poses) == 0
    assert _set(driver, "repair_time_budget", _double(1.0)).successful
    assert_search_solves_clutter(driver)


def test_repair_enabled_set_to_false_turns_the_guarantee_off(driver, keep_parameter):
    # ros2 param set /planner_node repair_enabled false: the network alone answers, so the
    # query only the search solves is NO_VALID_PATH (the request's allow_repair is true: it
    # leaves the choice to the parameter); set back to true, the search solves it again.
    keep_parameter("repair_enabled")
    assert _set(driver, "repair_enabled", _bool(False)).successful
    answer = call(driver, clutter_request())
    assert answer.error_code == R.NO_VALID_PATH, (answer.error_code, answer.error_msg)
    assert "repair off" in answer.error_msg
    assert _set(driver, "repair_enabled", _bool(True)).successful
    assert_search_solves_clutter(driver)


def test_invalid_parameter_rejected_with_reason_valid_one_applied(driver, nodes):
    result = _set(driver, "goal_tolerance", _double(-1.0))
    assert not result.successful and result.reason
    result = _set(driver, "max_recall_steps",
                  ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=-1))
    assert not result.successful and result.reason
    result = _set(driver, "model_path",
                  ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="/x"))
    assert not result.successful  # read-only: needs a restart
    result = _set(driver, "repair_time_budget", _double(0.4))
    assert result.successful, result.reason
    good_request_works(driver)


# --- start-up --------------------------------------------------------------------------------

def test_refuses_to_start_without_a_usable_model_or_with_bad_parameters(tmp_path: Path):
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "model.pt").write_bytes(b"not a checkpoint")
    exe = installed_executable(INSTALL, "planner_node")
    cases = {
        "missing": (["-p", f"model_path:={tmp_path / 'nope'}"], "cannot load the model"),
        "corrupt": (["-p", f"model_path:={corrupt}"], "cannot load the model"),
        "bad-param": (["-p", f"model_path:={corrupt}", "-p", "goal_tolerance:=-1.0"],
                      "invalid parameter"),
    }
    procs = {name: NodeProcess(exe, ["--ros-args", "-r", f"__node:=refusing_{i}", *args],
                               tmp_path / f"{name}.log")
             for i, (name, (args, _)) in enumerate(cases.items())}
    try:
        for name, proc in procs.items():
            status = proc.wait_exit(30.0)
            out = proc.output()
            assert status == 1, f"{name}: exit {status}\n{out}"
            assert cases[name][1] in out and "not starting" in out, f"{name}:\n{out}"
    finally:
        for proc in procs.values():
            proc.close()


# --- the console commands --------------------------------------------------------------------

def _command(name: str, *args: str, timeout_s: float = 60.0):
    import subprocess
    exe = installed_executable(INSTALL, name)
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=timeout_s)


def test_send_goal_and_plan_client_commands(nodes, tmp_path):
    import json
    out = tmp_path / "plan.json"
    done = _command("send_goal", "--start", *map(str, START), "--goal", *map(str, GOAL),
                    "--json", str(out), "--quiet")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "plan:" in done.stdout
    poses = json.loads(out.read_text())["poses"]
    pts = np.array([[p["x"], p["y"]] for p in poses])
    assert path_is_free_m(paper_map(), pts, BLOCKING)
    refused = _command("send_goal", "--goal", "0.0", "0.0", "--quiet")
    assert refused.returncode == 3 and "GOAL_OCCUPIED" in refused.stderr
    answer = _command("plan_client", "--start", *map(str, START), "--goal", *map(str, GOAL))
    assert answer.returncode == 0 and answer.stdout.startswith("NONE (0)"), answer.stdout
    bad = _command("plan_client", "--start", *map(str, START), "--goal", "9", "9")
    assert bad.returncode == 3 and "GOAL_OUTSIDE_MAP" in bad.stdout


def test_map_publisher_latches_a_map_file(driver, tmp_path):
    from lstm_planner_core.map_io import save_map
    occ = other_map()
    save_map(occ, tmp_path / "m.yaml")
    proc = NodeProcess(installed_executable(INSTALL, "map_publisher"),
                       [str(tmp_path / "m.yaml"), "--ros-args", "-r", "map:=map3"],
                       tmp_path / "map_publisher.log")
    try:
        got: list[OccupancyGrid] = []
        driver.create_subscription(OccupancyGrid, "map3", got.append, MAP_QOS)
        assert spin_until(driver, lambda: bool(got), TIMEOUT), proc.output()
        back = conv.occupancy_map_from_msg(got[0])
        assert np.array_equal(back.grid, occ.grid) and back.origin_xy_m == occ.origin_xy_m
        assert back.resolution_m == occ.resolution_m
    finally:
        assert proc.close() == 0, proc.output()
