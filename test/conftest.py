"""Test-wide set-up: ROS traffic isolated to this machine and this run, core importable.

- ROS_DOMAIN_ID: this session holds its own id in 1..101 (test/ros_domains.py) for as long as
  it runs, so two sessions never share one; a test that needs a second, empty domain asks the
  ``spare_domain_id`` fixture. An id inherited from the environment is not used: the tests'
  nodes must not meet a user's nodes.
- ``fresh_install``: node tests run the installed executables, so a module that does uses this
  fixture (``pytestmark = pytest.mark.usefixtures("fresh_install")``) and fails with "install/
  is stale: run make build" when install/ does not carry the sources under test.
"""

import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

# test/ is on sys.path (pytest imports this conftest with its directory prepended).
from install_freshness import stale_files, stale_message
from ros_domains import DomainLease, acquire_domain

ROOT = Path(__file__).resolve().parents[1]

# Tests exercise the sources (node tests run install/, checked by ``fresh_install``).
for pkg in ("lstm_planner_core", "lstm_planner_ros"):
    path = str(ROOT / "src" / pkg)
    if path not in sys.path:
        sys.path.insert(0, path)

# Held until this process exits (the kernel drops the lock then, however it ends).
SESSION_DOMAIN: DomainLease = acquire_domain()

# Isolate ROS traffic before anything can call rclpy.init() (also when pytest is run directly,
# without scripts/with_env.sh).
os.environ["ROS_DOMAIN_ID"] = str(SESSION_DOMAIN.domain_id)
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="lstm-planner-roslog-"))
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(ROOT / "test" / "fastdds_profile.xml"))


@pytest.fixture
def spare_domain_id() -> Iterator[int]:
    """Another domain id held for one test: a domain where none of this session's nodes run."""
    with acquire_domain(SESSION_DOMAIN.domain_id + 1) as lease:
        yield lease.domain_id


@pytest.fixture(scope="session")
def fresh_install() -> None:
    """Fail when install/ differs from the sources (the node tests would test old code)."""
    stale = stale_files(ROOT)
    if stale:
        pytest.fail(stale_message(stale), pytrace=False)
