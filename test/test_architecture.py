"""Layering rules of the design: the core never touches ROS; messages convert in one module;
one error base class per package; no import cycle in the core; modules of one idea each."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE_DIR = ROOT / "src" / "lstm_planner_core" / "lstm_planner_core"
ROS_DIR = ROOT / "src" / "lstm_planner_ros" / "lstm_planner_ros"
MAX_MODULE_LINES = 600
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
    files = sorted(CORE_DIR.rglob("*.py"))
    assert files
    offenders = {f.name: sorted(_imported_modules(f) & set(ROS_MODULES)) for f in files}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_dependencies_point_from_ros_to_core_only():
    # The ROS package depends on the core and the msgs, never the reverse.
    msgs_dir = ROOT / "src" / "lstm_planner_msgs"
    assert not list(msgs_dir.rglob("*.py"))
    core_files = CORE_DIR.rglob("*.py")
    assert not any("lstm_planner_ros" in _imported_modules(f) for f in core_files)


def _module_name(path: Path, package_dir: Path) -> str:
    parts = list(path.relative_to(package_dir.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _top_level_imports(path: Path, package: str) -> set[str]:
    """The package modules ``path`` imports when it is imported (not in functions, not under
    ``if TYPE_CHECKING``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith(package))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.startswith(package):
            found.add(node.module)
            # `from pkg.sub import module` imports pkg.sub.module when that is a module.
            found.update(f"{node.module}.{a.name}" for a in node.names)
    return found


def test_no_import_cycle_among_core_modules():
    modules = {_module_name(p, CORE_DIR): p for p in CORE_DIR.rglob("*.py")}
    graph = {name: {m for m in _top_level_imports(path, "lstm_planner_core") if m in modules
                    and m != name}
             for name, path in modules.items()}
    # A package's __init__ importing its own sub-modules is not a cycle of concepts.
    for name in graph:
        graph[name] = {m for m in graph[name] if not name.startswith(m + ".")
                       and not m.startswith(name + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(name: str) -> None:
        state[name] = 1
        stack.append(name)
        for dep in sorted(graph[name]):
            if state.get(dep) == 1:
                pytest.fail("import cycle: " + " -> ".join(stack[stack.index(dep):] + [dep]))
            if dep not in state:
                visit(dep)
        stack.pop()
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)


@pytest.mark.parametrize("package_dir, base", [(CORE_DIR, "LstmPlannerError"),
                                               (ROS_DIR, "LstmPlannerRosError")])
def test_every_error_class_derives_from_the_package_base(package_dir, base):
    errors: dict[str, list[str]] = {}
    for path in package_dir.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and node.name.endswith(("Error", "Exception")):
                errors[f"{path.name}:{node.name}"] = [
                    b.id if isinstance(b, ast.Name) else getattr(b, "attr", "?")
                    for b in node.bases]
    assert errors
    ours = {key.split(":")[1] for key in errors} | {base}
    orphans = {k: v for k, v in errors.items() if k.split(":")[1] != base and not set(v) & ours}
    assert orphans == {}


def test_no_module_is_longer_than_the_limit():
    files = [p for d in (CORE_DIR, ROS_DIR) for p in d.rglob("*.py")]
    long = {str(p.relative_to(ROOT)): n for p in files
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert long == {}


def test_every_module_is_described_in_the_architecture_doc():
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    missing = []
    for package_dir in (CORE_DIR, ROS_DIR):
        for path in sorted(package_dir.rglob("*.py")):
            if path.name == "__init__.py":
                continue
            rel = path.relative_to(package_dir)
            named = path.name in text or f"`{path.stem}`" in text
            if len(rel.parts) > 1:
                named = named and f"`{rel.parts[0]}/`" in text
            if not named:
                missing.append(str(rel))
    assert missing == []
