"""The stock ROS 2 Jazzy recipe: a workspace holding only copies of ``src/*`` builds with colcon,
and its planner_node starts with the shipped default model and plans a goal.

The workspace is made exactly as the README says (``mkdir -p WS/src && cp -r src/* WS/src/``),
built with ``colcon build`` (the venv as the ROS prefix, as everywhere on this machine), and its
nodes run with an environment that knows nothing of this checkout: no repository install tree
on any path, the working directory inside the workspace, no parameters given. A goal sent on
``goal_pose`` must come back on ``plan`` as a collision-free path from the default start to the
goal. The CLI of the workspace (``lstm-planner plan`` without ``--model``) must find the shipped
model too. Slow (a colcon build of the interface package): ``make test-all`` runs it.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
from rclpy.node import Node

from lstm_planner_core.collision import path_is_free_m
from lstm_planner_core.map_io import load_map
from lstm_planner_core.occupancy_map import BlockingConfig
from lstm_planner_ros import conversions as conv
from lstm_planner_ros.node_process import NodeProcess, RosoutWatcher, installed_executable
from lstm_planner_ros.qos import MAP_QOS, PLAN_QOS, POSE_QOS

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / ".venv"
START = (-0.75, 0.75)  # the node's default start (use_default_start)
GOAL = (0.8, -0.8)
TIMEOUT_S = 60.0


def _clean_env(workspace: Path) -> dict[str, str]:
    """The environment of a shell in which only the venv and the workspace were sourced.

    Every variable that could lead to this checkout (its install tree, its sources) is dropped;
    ROS isolation (domain id, localhost discovery, log dir, DDS profile) is kept from the test.
    """
    keep = ("HOME", "USER", "LANG", "LC_ALL", "TMPDIR", "ROS_DOMAIN_ID",
            "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "FASTRTPS_DEFAULT_PROFILES_FILE",
            "CC", "XDG_CACHE_HOME")
    env = {k: os.environ[k] for k in keep if k in os.environ}
    env["PATH"] = f"{VENV / 'bin'}:/usr/local/bin:/usr/bin:/bin"
    env["VIRTUAL_ENV"] = str(VENV)
    env["AMENT_PREFIX_PATH"] = str(VENV)
    env["CMAKE_PREFIX_PATH"] = str(VENV)
    env["PYTHONUNBUFFERED"] = "1"
    env["WS"] = str(workspace)
    return env


def _sourced_env(workspace: Path) -> dict[str, str]:
    """_clean_env after ``source WS/install/setup.bash`` (read back from a bash)."""
    env = _clean_env(workspace)
    out = subprocess.run(["bash", "-c", '. "$WS/install/setup.bash" && env -0'], env=env,
                         check=True, capture_output=True).stdout
    sourced = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    assert str(ROOT / "install") not in sourced.get("AMENT_PREFIX_PATH", "")
    return sourced


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A colcon workspace made from copies of src/* only, built."""
    ws = tmp_path_factory.mktemp("ws")
    env = _clean_env(ws)
    # The README's recipe, with WS for ~/ws.
    subprocess.run(["bash", "-c", 'mkdir -p "$WS/src" && cp -r src/* "$WS/src/"'], cwd=ROOT,
                   env=env, check=True)
    assert not (ws / "models").exists() and not (ws / "src" / "models").exists()
    # Here only: tell CMake the venv's interpreter (a stock Jazzy install has its own).
    build = subprocess.run(
        ["colcon", "build", "--event-handlers", "console_cohesion-", "console_stderr-",
         "--cmake-args", f"-DPython3_EXECUTABLE={VENV / 'bin' / 'python3'}"],
        cwd=ws, env=env, capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return ws


@pytest.fixture(scope="module")
def driver() -> Iterator[Node]:
    """The test's own rclpy node."""
    rclpy.init()
    node = Node("copied_workspace_driver")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def test_copied_workspace_installs_the_shipped_models(workspace: Path):
    share = workspace / "install" / "lstm_planner_models" / "share" / "lstm_planner_models"
    for name in ("scale_free", "general", "paper"):
        assert (share / name / "model.pt").is_file()
        assert (share / name / "model.pt").stat().st_size == \
            (ROOT / "models" / name / "model.pt").stat().st_size
    assert (share / "paper" / "maps" / "map_00.yaml").is_file()


def test_copied_workspace_planner_node_plans_with_the_default_model(workspace: Path,
                                                                   driver: Node):
    share = workspace / "install" / "lstm_planner_models" / "share" / "lstm_planner_models"
    occupancy = load_map(share / "paper" / "maps" / "map_00.yaml")
    rosout = RosoutWatcher(driver, ["planner_node"])
    plans: list[PathMsg] = []
    driver.create_subscription(PathMsg, "plan", plans.append, PLAN_QOS)
    map_pub = driver.create_publisher(OccupancyGrid, "map", MAP_QOS)
    map_pub.publish(conv.occupancy_map_to_msg(occupancy, driver.get_clock().now().to_msg()))
    goal_pub = driver.create_publisher(PoseStamped, "goal_pose", POSE_QOS)

    exe = installed_executable(workspace / "install", "planner_node")
    with NodeProcess(exe, [], workspace / "planner_node.log",
                     env=_sourced_env(workspace)) as node:
        ready = rosout.wait_for("ready: model", TIMEOUT_S)
        assert ready is not None, node.output()[-3000:]
        # The default is the shipped scale-free model, from the workspace's own install.
        assert str(share / "scale_free") in ready.msg, ready.msg
        goal = PoseStamped()
        goal.header.frame_id = "map"
        goal.pose.position.x, goal.pose.position.y = GOAL
        goal.pose.orientation.w = 1.0
        deadline = driver.get_clock().now().nanoseconds + int(TIMEOUT_S * 1e9)
        while not plans and driver.get_clock().now().nanoseconds < deadline:
            goal_pub.publish(goal)
            rclpy.spin_once(driver, timeout_sec=1.0)
        assert plans, node.output()[-3000:]
    path = np.array([[p.pose.position.x, p.pose.position.y] for p in plans[0].poses])
    assert plans[0].header.frame_id == "map" and len(path) >= 2
    assert math.dist(path[0], START) < 1e-6 and math.dist(path[-1], GOAL) < 1e-6
    assert path_is_free_m(occupancy, path, BlockingConfig())


def test_copied_workspace_cli_finds_the_shipped_model(workspace: Path):
    share = workspace / "install" / "lstm_planner_models" / "share" / "lstm_planner_models"
    exe = installed_executable(workspace / "install", "lstm-planner", "lstm_planner_core")
    res = subprocess.run([str(exe), "plan", "--map", str(share / "paper" / "maps" /
                                                         "map_00.yaml"),
                          "--start", *map(str, START), "--goal", *map(str, GOAL)],
                         cwd=workspace, env=_sourced_env(workspace), capture_output=True,
                         text=True, timeout=300)
    # Only the workspace's share/lstm_planner_models can have supplied the model: the working
    # directory has no models/ and the installed core lies outside any checkout.
    assert res.returncode == 0, res.stderr[-3000:]
    record = json.loads(res.stdout.splitlines()[0])
    assert record["status"] == "SUCCESS" and record["path"][0] == list(START)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q", "-m", "slow"]))
