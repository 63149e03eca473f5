"""planner_node as a Nav2 planner, end to end over real DDS: compute_path_to_pose, costmaps,
the robot pose, start escapes and replanning when the map changes.

nav2_msgs is no wheel here: :mod:`nav2_workspace` builds a test package holding just
ComputePathToPose.action (the Jazzy interface) once and reuses it. The client drives the server
the way nav2_simple_commander's ``getPath`` does: an ActionClient on compute_path_to_pose, send
the goal, wait for the result, read ``error_code``. Two planner nodes run from install/ in their
own namespaces: ``/a`` has a latched map from the start; ``/b`` starts without any, for goals
that wait for a map (preemption, cancel, TIMEOUT), and is then given Nav2's inflated costmap.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from rclpy.node import Node
from test_nav2_core import inflated_costmap

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.costmap import CostmapConfig, planning_map_from_costmap
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_msgs.srv import PlanPath
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.cli_common import spin_until
from lstm_planner_ros.node_process import NodeProcess, RosoutWatcher, installed_executable
from lstm_planner_ros.qos import MAP_QOS, PLAN_QOS, POSE_QOS, ROBOT_POSE_QOS
from lstm_planner_ros.tiny_model import write_tiny_model

import nav2_workspace

# These tests run install/: fail at once when it does not carry the sources (conftest.py).
pytestmark = pytest.mark.usefixtures("fresh_install")
ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "install"
START = (-0.75, 0.75)
GOAL = (0.8, -0.8)
BLOCKING = BlockingConfig()
TIMEOUT = 20.0
# /b serves the action under another name (the action_name parameter; -r does not rename it).
ACTIONS = {"a": "/a/compute_path_to_pose", "b": "/b/lstm/compute_path_to_pose"}


def paper_map(block: tuple[slice, slice] = (slice(35, 65), slice(35, 65))) -> OccupancyMap:
    """[-1, 1]^2 m, 0.02 m cells, one block (rows, cols)."""
    grid = np.zeros((100, 100), dtype=np.int8)
    grid[block] = 100
    return OccupancyMap(grid, 0.02, (-1.0, -1.0), "map")


@pytest.fixture(scope="module")
def nav2() -> Any:
    """nav2_msgs.action of the test workspace (built once, then reused)."""
    nav2_workspace.ensure_built()
    return nav2_workspace.import_nav2_msgs()


@pytest.fixture(scope="module")
def driver(nav2) -> Iterator[Node]:
    rclpy.init()
    node = Node("nav2_test_driver")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def rosout(driver: Node) -> RosoutWatcher:
    return RosoutWatcher(driver, ["a.planner_node", "b.planner_node"])


@pytest.fixture(scope="module")
def map_a(driver: Node):
    pub = driver.create_publisher(OccupancyGrid, "/a/map", MAP_QOS)
    pub.publish(conv.occupancy_map_to_msg(paper_map()))
    return pub


@pytest.fixture(scope="module")
def nodes(driver: Node, map_a, nav2, tmp_path_factory) -> Iterator[dict[str, NodeProcess]]:
    """planner_node in /a (with a map) and in /b (without), nav2_msgs importable in both."""
    model = write_tiny_model(tmp_path_factory.mktemp("model"))
    logs = tmp_path_factory.mktemp("logs")
    exe = installed_executable(INSTALL, "planner_node")
    env = nav2_workspace.nav2_environment()
    procs = {
        ns: NodeProcess(exe, ["--ros-args", "-r", f"__ns:=/{ns}", "-p", f"model_path:={model}",
                              *extra], logs / f"{ns}.log", env=env)
        for ns, extra in (("a", ["-p", "replan_min_interval:=0.0"]),
                          ("b", ["-p", "map_wait_timeout:=60.0",
                                 "-p", "action_name:=lstm/compute_path_to_pose"]))}
    try:
        for ns, proc in procs.items():
            client = ActionClient(driver, nav2.ComputePathToPose, ACTIONS[ns])
            if not client.wait_for_server(timeout_sec=90.0):
                pytest.fail(f"{ACTIONS[ns]} never came up:\n{proc.output()}")
            client.destroy()
        yield procs
    finally:
        statuses = [(proc, proc.close()) for proc in procs.values()]
        for proc, status in statuses:
            assert status == 0, f"node did not exit cleanly ({status}):\n{proc.output()}"


class Nav2Client:
    """A compute_path_to_pose client written as nav2_simple_commander's getPath is."""

    def __init__(self, driver: Node, nav2: Any, ns: str) -> None:
        self.driver = driver
        self.action = nav2.ComputePathToPose
        self.client = ActionClient(driver, self.action, ACTIONS[ns])
        assert self.client.wait_for_server(timeout_sec=TIMEOUT)

    def goal(self, goal_xy, start_xy=None, planner_id: str = "", frame: str = "map") -> Any:
        msg = self.action.Goal()
        msg.goal = _pose(goal_xy, frame)
        if start_xy is not None:
            msg.start = _pose(start_xy, frame)
        msg.use_start = start_xy is not None
        msg.planner_id = planner_id
        return msg

    def send(self, msg: Any):
        """Send a goal; its (accepted) handle."""
        future = self.client.send_goal_async(msg)
        assert spin_until(self.driver, future.done, TIMEOUT), "no goal response"
        handle = future.result()
        assert handle.accepted, "goal rejected"
        return handle

    def result(self, handle) -> tuple[int, Any]:
        """Wait for a goal's result: (status, ComputePathToPose.Result)."""
        future = handle.get_result_async()
        assert spin_until(self.driver, future.done, TIMEOUT), "no result"
        answer = future.result()
        return answer.status, answer.result

    def get_path(self, goal_xy, start_xy=None, planner_id: str = "", frame: str = "map"):
        return self.result(self.send(self.goal(goal_xy, start_xy, planner_id, frame)))


def _pose(xy, frame: str = "map") -> PoseStamped:
    pose = PoseStamped()
    pose.header.frame_id = frame
    pose.pose.position.x, pose.pose.position.y = float(xy[0]), float(xy[1])
    pose.pose.orientation.w = 1.0
    return pose


def _set(driver: Node, ns: str, name: str, value: ParameterValue) -> None:
    client = driver.create_client(SetParameters, f"/{ns}/planner_node/set_parameters")
    try:
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        future = client.call_async(SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=value)]))
        assert spin_until(driver, future.done, TIMEOUT)
        result = future.result().results[0]
        assert result.successful, result.reason
    finally:
        driver.destroy_client(client)


def _bool(v: bool) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)


def _int(v: int) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)


def _double(v: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)


class Plans:
    """Collects the paths a node publishes on its ``plan``."""

    def __init__(self, driver: Node, ns: str) -> None:
        self.driver = driver
        self.msgs: list[PathMsg] = []
        self.sub = driver.create_subscription(PathMsg, f"/{ns}/plan", self.msgs.append,
                                              PLAN_QOS)
        assert spin_until(driver, lambda: self.sub.get_publisher_count() > 0, TIMEOUT)

    def wait_other(self, count: int, old: np.ndarray) -> PathMsg | None:
        """The first path after the first ``count`` that differs from ``old``.

        An action result is also published on ``plan`` and may reach this subscriber after
        the result reached the client; the same query gives the same path, so a late copy of
        ``old`` is skipped rather than counted.
        """
        def other() -> PathMsg | None:
            for msg in self.msgs[count:]:
                points = conv.path_from_msg(msg)
                if points.shape != old.shape or not np.allclose(points, old):
                    return msg
            return None

        spin_until(self.driver, lambda: other() is not None, TIMEOUT)
        return other()

    def wait(self, count: int, timeout_s: float = TIMEOUT) -> PathMsg | None:
        spin_until(self.driver, lambda: len(self.msgs) >= count, timeout_s)
        return self.msgs[count - 1] if len(self.msgs) >= count else None


# The robot's pose published on /a/amcl_pose (latched, as AMCL does).
ROBOT = (-0.6, 0.7)


@pytest.fixture(scope="module")
def robot_pub(driver: Node):
    """A publisher of /a/amcl_pose (it publishes nothing until send_robot_pose)."""
    return driver.create_publisher(PoseWithCovarianceStamped, "/a/amcl_pose", ROBOT_POSE_QOS)


def send_robot_pose(driver: Node, client: "Nav2Client", pub) -> None:
    """Publish ROBOT on /a/amcl_pose and wait until use_start: false goals plan from it."""
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = "map"
    msg.pose.pose.position.x, msg.pose.pose.position.y = ROBOT
    pub.publish(msg)

    def from_pose() -> bool:
        _, res = client.get_path(GOAL)
        return res.error_code == client.action.Result.NONE

    assert spin_until(driver, from_pose, TIMEOUT), "use_start false never used the robot pose"


def assert_free_path(points: np.ndarray, occ: OccupancyMap, start, goal) -> None:
    assert len(points) >= 2
    assert np.allclose(points[0], start) and np.allclose(points[-1], goal)
    assert path_is_free_m(occ, points, BLOCKING), "path collides"


def test_the_test_package_has_the_jazzy_interface(nav2):
    action = nav2.ComputePathToPose
    assert list(action.Goal.get_fields_and_field_types().items()) == [
        ("goal", "geometry_msgs/PoseStamped"), ("start", "geometry_msgs/PoseStamped"),
        ("planner_id", "string"), ("use_start", "boolean")]
    assert list(action.Result.get_fields_and_field_types().items()) == [
        ("path", "nav_msgs/Path"), ("planning_time", "builtin_interfaces/Duration"),
        ("error_code", "uint16"), ("error_msg", "string")]
    assert action.Feedback.get_fields_and_field_types() == {}
    codes = {name: getattr(action.Result, name) for name in (
        "NONE", "UNKNOWN", "INVALID_PLANNER", "TF_ERROR", "START_OUTSIDE_MAP",
        "GOAL_OUTSIDE_MAP", "START_OCCUPIED", "GOAL_OCCUPIED", "TIMEOUT", "NO_VALID_PATH")}
    assert list(codes.values()) == [0, *range(200, 209)]
    # The RIHS01 type hash of this definition (fields and types only): a change to the .action
    # that would break wire compatibility with ros-jazzy-nav2-msgs changes it.
    described = json.loads((nav2_workspace.PREFIX / "share" / "nav2_msgs" / "action" /
                            "ComputePathToPose.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in described["type_hashes"]}
    assert hashes["nav2_msgs/action/ComputePathToPose"] == \
        "RIHS01_b11d50c914791956069419b8f4ad441e3c66fcfbd9461f8e87110b77dc6febe9"


# --- /a: the action on a map ------------------------------------------------------------------

def test_valid_goal_gets_a_collision_free_path_also_on_plan(driver, nav2, nodes):
    client = Nav2Client(driver, nav2, "a")
    plans = Plans(driver, "a")
    status, result = client.get_path(GOAL, START, planner_id="GridBased")
    assert status == GoalStatus.STATUS_SUCCEEDED
    assert result.error_code == client.action.Result.NONE, result.error_msg
    points = conv.path_from_msg(result.path)
    assert_free_path(points, paper_map(), START, GOAL)
    assert result.path.header.frame_id == "map" and result.path.header.stamp.sec > 0
    assert conv.seconds_from_duration(result.planning_time) > 0.0
    published = plans.wait(1)     # planner_server publishes every path on `plan` too
    assert published is not None
    assert np.allclose(conv.path_from_msg(published), points)


def test_failures_get_the_right_error_code(driver, nav2, nodes, robot_pub):
    client = Nav2Client(driver, nav2, "a")
    codes = client.action.Result
    cases = [
        ((3.0, 0.0), START, "", codes.GOAL_OUTSIDE_MAP),
        (GOAL, (-3.0, 0.0), "", codes.START_OUTSIDE_MAP),
        ((0.0, 0.0), START, "", codes.GOAL_OCCUPIED),
        (GOAL, (0.0, 0.0), "", codes.START_OCCUPIED),
        (GOAL, START, "NavFn", codes.INVALID_PLANNER),
        (GOAL, None, "", codes.TF_ERROR),      # use_start false, no robot pose yet
    ]
    for goal, start, planner_id, code in cases:
        status, result = client.get_path(goal, start, planner_id)
        assert (status, result.error_code) == (GoalStatus.STATUS_ABORTED, code), \
            (goal, start, planner_id, result.error_code, result.error_msg)
        assert result.error_msg and len(result.path.poses) == 0
    status, result = client.get_path(GOAL, START, frame="odom")
    assert result.error_code == codes.TF_ERROR and "frame" in result.error_msg
    # Once AMCL's pose arrives, use_start: false plans from it.
    send_robot_pose(driver, client, robot_pub)
    status, result = client.get_path(GOAL)
    assert status == GoalStatus.STATUS_SUCCEEDED
    assert_free_path(conv.path_from_msg(result.path), paper_map(), ROBOT, GOAL)


def test_goal_pose_plan_path_and_the_action_share_one_planner(driver, nav2, nodes, rosout):
    client = Nav2Client(driver, nav2, "a")
    plans = Plans(driver, "a")
    _, result = client.get_path(GOAL, START)
    assert result.error_code == client.action.Result.NONE
    service = driver.create_client(PlanPath, "/a/plan_path")
    assert service.wait_for_service(timeout_sec=TIMEOUT)
    req = PlanPath.Request()
    req.start, req.goal = _pose(START), _pose(GOAL)
    future = service.call_async(req)
    assert spin_until(driver, future.done, TIMEOUT)
    assert future.result().error_code == PlanPath.Response.NONE
    count = len(plans.msgs)
    goal_pub = driver.create_publisher(PoseStamped, "/a/goal_pose", POSE_QOS)
    assert spin_until(driver, lambda: goal_pub.get_subscription_count() > 0, TIMEOUT)
    since = rosout.mark()
    goal_pub.publish(_pose(GOAL))
    assert rosout.wait_for("plan published", TIMEOUT, since, "a.planner_node")
    assert plans.wait(count + 1) is not None
    # The same three answers from one process that loaded the model once.
    assert nodes["a"].output().count("loaded model") == 1, nodes["a"].output()


def test_obstacle_moved_onto_the_active_path_is_replanned(driver, nav2, nodes, map_a,
                                                          robot_pub):
    client = Nav2Client(driver, nav2, "a")
    plans = Plans(driver, "a")
    send_robot_pose(driver, client, robot_pub)
    _, result = client.get_path(GOAL)
    assert result.error_code == client.action.Result.NONE, result.error_msg
    active = conv.path_from_msg(result.path)
    count = len(plans.msgs)
    # A map whose obstacle covers a point of the active path (and the old block is gone).
    mid = active[len(active) // 2] if len(active) > 2 else active.mean(axis=0)
    row, col = ((mid - np.array([-1.0, -1.0])) / 0.02).astype(int)
    moved = paper_map((slice(max(row - 6, 0), row + 6), slice(max(col - 6, 0), col + 6)))
    assert not path_is_free_m(moved, active, BLOCKING)
    map_a.publish(conv.occupancy_map_to_msg(moved))
    replan = plans.wait_other(count, active)
    assert replan is not None, f"no replan:\n{nodes['a'].output()[-3000:]}"
    assert_free_path(conv.path_from_msg(replan), moved, ROBOT, GOAL)
    # A map that leaves the new path free: no replan; replanning off: none either.
    count = len(plans.msgs)
    map_a.publish(conv.occupancy_map_to_msg(paper_map((slice(0, 3), slice(0, 3)))))
    _set(driver, "a", "replan_on_map_change", _bool(False))
    map_a.publish(conv.occupancy_map_to_msg(moved.with_grid(np.flipud(moved.grid))))
    assert plans.wait(count + 1, timeout_s=1.5) is None
    _set(driver, "a", "replan_on_map_change", _bool(True))


def test_replans_are_rate_limited_not_dropped(driver, nav2, nodes, map_a, robot_pub):
    client = Nav2Client(driver, nav2, "a")
    plans = Plans(driver, "a")
    send_robot_pose(driver, client, robot_pub)
    map_a.publish(conv.occupancy_map_to_msg(paper_map()))
    _, result = client.get_path(GOAL)
    assert result.error_code == client.action.Result.NONE, result.error_msg
    _set(driver, "a", "replan_min_interval", _double(0.8))
    spin_until(driver, lambda: False, 1.0)   # any replan of the earlier path, and the interval
    count = len(plans.msgs)
    path = conv.path_from_msg(result.path)
    arrivals = []
    for _ in range(2):      # two maps in a row, each blocking the path in force
        mid = path[len(path) // 2] if len(path) > 2 else path.mean(axis=0)
        row, col = ((mid - np.array([-1.0, -1.0])) / 0.02).astype(int)
        moved = paper_map((slice(max(row - 5, 0), row + 5), slice(max(col - 5, 0), col + 5)))
        map_a.publish(conv.occupancy_map_to_msg(moved))
        got = plans.wait(len(plans.msgs) + 1)
        assert got is not None, "a blocked path was not replanned"
        arrivals.append(driver.get_clock().now().nanoseconds * 1e-9)
        path = conv.path_from_msg(got)
        assert path_is_free_m(moved, path, BLOCKING)
    assert len(plans.msgs) == count + 2
    assert arrivals[1] - arrivals[0] >= 0.5, arrivals   # the second waited for the interval
    _set(driver, "a", "replan_min_interval", _double(0.0))


# --- /b: goals waiting for a map, then Nav2's costmap ---------------------------------------

def test_waiting_goal_is_preempted_canceled_or_times_out(driver, nav2, nodes, rosout):
    client = Nav2Client(driver, nav2, "b")
    codes = client.action.Result
    first = client.send(client.goal(GOAL, START))
    assert rosout.wait_for("the goal waits", TIMEOUT, name="b.planner_node")
    second = client.send(client.goal(GOAL, START))
    status, result = client.result(first)        # a new goal aborts the running one
    assert status == GoalStatus.STATUS_ABORTED and "preempted" in result.error_msg
    cancel = second.cancel_goal_async()
    assert spin_until(driver, cancel.done, TIMEOUT)
    assert len(cancel.result().goals_canceling) == 1
    status, _ = client.result(second)
    assert status == GoalStatus.STATUS_CANCELED
    _set(driver, "b", "map_wait_timeout", _double(0.3))
    status, result = client.get_path(GOAL, START)
    assert (status, result.error_code) == (GoalStatus.STATUS_ABORTED, codes.TIMEOUT)
    _set(driver, "b", "map_wait_timeout", _double(60.0))
    waiting = client.send(client.goal(GOAL, START))
    map_b = driver.create_publisher(OccupancyGrid, "/b/map", MAP_QOS)
    map_b.publish(conv.occupancy_map_to_msg(paper_map()))
    status, result = client.result(waiting)      # the map arrives: the waiting goal plans
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_msg
    assert_free_path(conv.path_from_msg(result.path), paper_map(), START, GOAL)


def test_inflated_costmap_escape_and_replanning(driver, nav2, nodes, rosout):
    client = Nav2Client(driver, nav2, "b")
    codes = client.action.Result
    plans = Plans(driver, "b")
    costmap = inflated_costmap()
    on_costmap = planning_map_from_costmap(costmap)
    pub = driver.create_publisher(OccupancyGrid, "/b/global_costmap/costmap", MAP_QOS)
    pub.publish(conv.occupancy_map_to_msg(costmap))
    assert rosout.wait_for("costmap received", TIMEOUT, name="b.planner_node")
    # (-0.25, 0) lies in the map's block but only in the costmap's low-cost inflation.
    goal = (-0.25, 0.0)
    status, result = client.get_path(goal, START)
    assert result.error_code == codes.NONE, result.error_msg
    assert_free_path(conv.path_from_msg(result.path), on_costmap, START, goal)
    # goal_pose goals plan on the costmap too (from initialpose).
    start_pub = driver.create_publisher(PoseWithCovarianceStamped, "/b/initialpose", POSE_QOS)
    goal_pub = driver.create_publisher(PoseStamped, "/b/goal_pose", POSE_QOS)
    assert spin_until(driver, lambda: goal_pub.get_subscription_count() > 0
                      and start_pub.get_subscription_count() > 0, TIMEOUT)
    start_msg = PoseWithCovarianceStamped()
    start_msg.header.frame_id = "map"
    start_msg.pose.pose.position.x, start_msg.pose.pose.position.y = START
    start_pub.publish(start_msg)
    assert rosout.wait_for("start set", TIMEOUT, name="b.planner_node")
    since = rosout.mark()
    count = len(plans.msgs)
    goal_pub.publish(_pose(goal))
    assert rosout.wait_for("plan published", TIMEOUT, since, "b.planner_node")
    topic_plan = plans.wait(count + 1)   # that plan, or a late copy of the action's: the same
    assert topic_plan is not None
    assert_free_path(conv.path_from_msg(topic_plan), on_costmap, START, goal)
    ring = (0.0, -0.125)                           # inscribed: the footprint touches it
    for goal_xy, start_xy, planner_id, code in (
            (ring, START, "", codes.GOAL_OCCUPIED), (GOAL, ring, "", codes.START_OCCUPIED),
            ((0.0, 1.5), START, "", codes.GOAL_OUTSIDE_MAP),
            (GOAL, START, "SmacPlanner", codes.INVALID_PLANNER),
            (GOAL, None, "", codes.TF_ERROR)):   # no robot pose on /b/amcl_pose
        status, result = client.get_path(goal_xy, start_xy, planner_id)
        assert (status, result.error_code) == (GoalStatus.STATUS_ABORTED, code), \
            (goal_xy, start_xy, result.error_code, result.error_msg)
    # Only lethal cells block: the inscribed ring is a goal now.
    _set(driver, "b", "costmap_blocking_cost", _int(100))
    status, result = client.get_path(ring, START)
    assert result.error_code == codes.NONE, result.error_msg
    assert_free_path(conv.path_from_msg(result.path),
                     planning_map_from_costmap(costmap, CostmapConfig(blocking_cost=100)),
                     START, ring)
    _set(driver, "b", "costmap_blocking_cost", _int(99))
    _set(driver, "b", "allow_start_escape", _bool(True))
    status, result = client.get_path(GOAL, ring)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_msg
    assert "escape" in result.error_msg
    points = conv.path_from_msg(result.path)
    assert np.allclose(points[0], ring) and np.allclose(points[-1], GOAL)
    free_from = next(i for i in range(len(points)) if path_is_free_m(on_costmap, points[i:],
                                                                     BLOCKING))
    escape_m = np.hypot(*np.diff(points[:free_from + 1], axis=0).T).sum()
    assert 0 < free_from and escape_m <= 0.06, escape_m
    _set(driver, "b", "allow_start_escape", _bool(False))
    # The costmap's obstacle moves onto the active path: a replan on `plan`.
    status, result = client.get_path(goal, START)
    active = conv.path_from_msg(result.path)
    count = len(plans.msgs)
    mid = active[len(active) // 2] if len(active) > 2 else active.mean(axis=0)
    shift = np.round((mid - np.array([0.0, 0.0])) / 0.02).astype(int)
    grid = np.roll(np.roll(costmap.grid, shift[1], axis=0), shift[0], axis=1)
    moved = costmap.with_grid(grid)
    assert not path_is_free_m(planning_map_from_costmap(moved), active, BLOCKING)
    pub.publish(conv.occupancy_map_to_msg(moved))
    replan = plans.wait_other(count, active)
    assert replan is not None, f"no replan:\n{nodes['b'].output()[-3000:]}"
    assert_free_path(conv.path_from_msg(replan), planning_map_from_costmap(moved), START, goal)


def test_without_nav2_msgs_the_node_says_so_and_invalid_nav2_parameters_refuse(tmp_path):
    model = write_tiny_model(tmp_path / "model")
    exe = installed_executable(INSTALL, "planner_node")
    # This process's environment has no nav2_msgs on its paths (only sys.path has it).
    plain = NodeProcess(exe, ["--ros-args", "-r", "__node:=plain_node", "-p",
                              f"model_path:={model}"], tmp_path / "plain.log")
    refusing = NodeProcess(exe, ["--ros-args", "-r", "__node:=refusing_nav2", "-p",
                                 f"model_path:={model}", "-p", "costmap_blocking_cost:=0"],
                           tmp_path / "refusing.log")
    try:
        status = refusing.wait_exit(60.0)
        out = refusing.output()
        assert status == 1, out
        assert "not starting" in out and "costmap_blocking_cost" in out, out
        deadline = 60.0
        while "ready:" not in plain.output() and deadline > 0 and plain.proc.poll() is None:
            plain.wait_exit(0.2)
            deadline -= 0.2
        out = plain.output()
        assert "compute_path_to_pose not served: nav2_msgs is not importable" in out, out
        assert "ready:" in out, out
    finally:
        refusing.close()
        assert plain.close() == 0, plain.output()
