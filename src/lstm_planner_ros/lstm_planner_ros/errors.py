"""The one base class of every error this package raises on purpose.

``except LstmPlannerRosError`` catches what the nodes and tools report (messages that cannot
be converted, a node that cannot start, a dataset goal that cannot be served); the concrete
classes also derive from the built-in error they stand for.
"""

from __future__ import annotations


class LstmPlannerRosError(Exception):
    """Base class of the errors lstm_planner_ros raises."""
