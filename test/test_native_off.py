"""The planner, a node and the CLI again with the native kernels off (LSTM_PLANNER_NATIVE=0).

The C kernels (recall, cell walk, grid search) are accelerators of Python code that must keep
the same contract where no compiler is found. The default suite runs with them on, so here a
subset runs again in a pytest of its own with ``LSTM_PLANNER_NATIVE=0`` in its environment:
the core in that process, and the planner node it starts (which inherits the environment), use
the Python code. Its conftest runs it on a ROS domain of its own.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OFF = {"LSTM_PLANNER_NATIVE": "0"}

SUBSET = (
    "test/test_planner.py",
    "test/test_ros_planner_node.py::test_service_round_trip_on_latest_and_given_map",
    ("test/test_ros_planner_node.py::"
     "test_allow_repair_false_leaves_the_query_to_the_network_alone"),
    "test/test_cli_plan.py::test_single_query_to_stdout",
    "test/test_cli_plan.py::test_query_file_in_order_with_every_status",
)
# Asserts the C search's expansion counts: the Python search is A* where the C one is jump
# point search, so it expands more cells and the network policy's probe decides otherwise.
DIFFERS = (("test/test_planner.py::"
            "test_auto_mode_skips_a_network_that_does_not_pay_and_says_why"),)


def test_the_switch_turns_the_native_kernels_off():
    probe = ("from lstm_planner_core import native\n"
             "try:\n    native.library()\nexcept native.NativeUnavailable as exc:\n"
             "    print('off:', exc)\nelse:\n    print('on')\n")
    env = dict(os.environ, **OFF,
               PYTHONPATH=os.pathsep.join([str(ROOT / "src" / "lstm_planner_core"),
                                           os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120, env=env, check=False)
    assert out.stdout.strip() == "off: turned off by LSTM_PLANNER_NATIVE=0", out.stderr


@pytest.mark.usefixtures("fresh_install")  # the node runs the installed core
def test_planner_node_and_cli_pass_with_the_native_kernels_off():
    res = subprocess.run([sys.executable, "-m", "pytest", "-q",
                          *SUBSET, *[arg for test in DIFFERS for arg in ("--deselect", test)]],
                         cwd=ROOT, capture_output=True, text=True, timeout=280,
                         env=dict(os.environ, **OFF), check=False)
    tail = res.stdout[-4000:] + res.stderr[-2000:]
    assert res.returncode == 0, tail
    passed = re.search(r"(\d+) passed", res.stdout)
    assert passed and int(passed.group(1)) >= 40, tail  # the subset ran, not a rename's empty
