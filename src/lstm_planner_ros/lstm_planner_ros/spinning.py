"""Spinning a node's executor until Ctrl-C or shutdown, quietly.

rclpy's signal handler shuts the context down from the signal; an executor that is just then
building its wait set raises ``RCLError`` ("failed to initialize wait set: the given context is
not valid") instead of ``ExternalShutdownException`` (a known race of rclpy's deferred signal
handling). That is a normal end, not an error: it is treated as shutdown when the context is
no longer ok, and re-raised otherwise.

Stopping on SIGINT has two routes: rclpy's signal handler chains to Python's (which raises
``KeyboardInterrupt`` in the main thread) and wakes the executor from a helper thread that shuts
the context down. Both are made dependable here:

- a node started in the background of a non-interactive shell (``node & ... kill -INT $!``, as
  scripts and launchers do) inherits SIGINT *ignored*, so Python installs no handler of its own;
  :func:`stop_on_sigint` restores it;
- the executor waits at most :data:`WAKE_PERIOD_S` at a time, so a pending ``KeyboardInterrupt``
  is raised within that time even if the helper thread's wake-up is missed (a rare lost SIGINT
  on a loaded machine left a node spinning for good).
"""

from __future__ import annotations

import signal

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, ShutdownException

try:
    from rclpy._rclpy_pybind11 import RCLError
except ImportError:  # pragma: no cover - other rclpy builds
    RCLError = RuntimeError


# The longest wait of the executor between two chances for Python to act on a signal.
WAKE_PERIOD_S = 0.5


def spin_until_shutdown(executor: Executor) -> None:
    """Spin ``executor`` until Ctrl-C or an external shutdown (see the module docstring)."""
    try:
        while rclpy.ok(context=executor.context):
            executor.spin_once(timeout_sec=WAKE_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException, ShutdownException):
        pass
    except RCLError:
        if rclpy.ok(context=executor.context):
            raise


def stop_on_sigint() -> None:
    """Make SIGINT stop this process as Ctrl-C does, even if it was started with SIGINT ignored
    (see the module docstring). Call it before ``rclpy.init``, from the main thread."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
