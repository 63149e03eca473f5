"""Test-wide set-up: ROS traffic isolated to this machine and this run, core importable."""

import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Isolate ROS traffic before anything can call rclpy.init() (also when pytest is run directly,
# without scripts/with_env.sh).
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="lstm-planner-roslog-"))
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(ROOT / "test" / "fastdds_profile.xml"))

# Tests exercise the sources (the install tree carries the same files after `colcon build`).
for pkg in ("lstm_planner_core", "lstm_planner_ros"):
    path = str(ROOT / "src" / pkg)
    if path not in sys.path:
        sys.path.insert(0, path)
