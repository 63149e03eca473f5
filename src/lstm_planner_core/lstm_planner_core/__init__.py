"""lstm_planner_core: the ROS-free core of lstm-planner (no rclpy import anywhere).

The public API, in the manner of nav2_simple_commander's ``BasicNavigator``::

    from lstm_planner_core import LearnedPlanner, PlannerConfig, load_map

    planner = LearnedPlanner.from_model_dir("models/scale_free", PlannerConfig())
    result = planner.plan(load_map("map.yaml"), (0.5, 0.5), (3.0, 2.0))
    if result.ok:
        print(result.source.value, result.path_m)      # float64 [T, 2], metres
    else:
        print(result.status.name, result.message)

The names are imported on first use, so ``import lstm_planner_core`` stays cheap (torch is
loaded only with the planner).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_PUBLIC = {
    "LearnedPlanner": "lstm_planner_core.planner",
    "PlannerConfig": "lstm_planner_core.planner_config",
    "NetworkMode": "lstm_planner_core.planner_config",
    "PlanResult": "lstm_planner_core.planner_types",
    "PlanStatus": "lstm_planner_core.planner_types",
    "PathSource": "lstm_planner_core.planner_types",
    "OccupancyMap": "lstm_planner_core.occupancy_map",
    "BlockingConfig": "lstm_planner_core.occupancy_map",
    "load_map": "lstm_planner_core.map_io",
    "save_map": "lstm_planner_core.map_io",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> Any:
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'lstm_planner_core' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
