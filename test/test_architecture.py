"""Layering rules of the design: the core never touches ROS; messages convert in one module."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROS_MODULES = ("rclpy", "nav_msgs", "geometry_msgs", "std_msgs", "lstm_planner_msgs",
               "builtin_interfaces", "rcl_interfaces")


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_core_imports_nothing_of_ros():
    files = sorted((ROOT / "src" / "lstm_planner_core" / "lstm_planner_core").rglob("*.py"))
    assert files
    offenders = {f.name: sorted(_imported_modules(f) & set(ROS_MODULES)) for f in files}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_dependencies_point_from_ros_to_core_only():
    # The ROS package depends on the core and the msgs, never the reverse.
    msgs_dir = ROOT / "src" / "lstm_planner_msgs"
    assert not list(msgs_dir.rglob("*.py"))
    core_files = (ROOT / "src" / "lstm_planner_core" / "lstm_planner_core").rglob("*.py")
    assert not any("lstm_planner_ros" in _imported_modules(f) for f in core_files)
