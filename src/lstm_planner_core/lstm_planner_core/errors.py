"""The one base class of every error this package raises on purpose.

``except LstmPlannerError`` catches what the core reports (bad maps, configs, checkpoints,
datasets, recall settings) and nothing else, so a bug elsewhere keeps its traceback. The
concrete classes also derive from the built-in error they stand for (most from ``ValueError``),
so existing ``except ValueError`` code keeps working.
"""

from __future__ import annotations


class LstmPlannerError(Exception):
    """Base class of the errors lstm_planner_core raises."""
