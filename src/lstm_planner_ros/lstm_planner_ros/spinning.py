"""Spinning a node's executor until Ctrl-C or shutdown, quietly.

rclpy's signal handler shuts the context down from the signal; an executor that is just then
building its wait set raises ``RCLError`` ("failed to initialize wait set: the given context is
not valid") instead of ``ExternalShutdownException`` (a known race of rclpy's deferred signal
handling). That is a normal end, not an error: it is treated as shutdown when the context is
no longer ok, and re-raised otherwise.
"""

from __future__ import annotations

import rclpy
from rclpy.executors import Executor, ExternalShutdownException

try:
    from rclpy._rclpy_pybind11 import RCLError
except ImportError:  # pragma: no cover - other rclpy builds
    RCLError = RuntimeError


def spin_until_shutdown(executor: Executor) -> None:
    """``executor.spin()`` until Ctrl-C or an external shutdown (see the module docstring)."""
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok(context=executor.context):
            raise
