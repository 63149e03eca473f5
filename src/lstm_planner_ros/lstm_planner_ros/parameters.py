"""The planner node's ROS parameters: names, types, descriptors, and their typed config.

Parameters are the edge of the node: :data:`PLANNER_PARAMETERS` says what exists (declared
with descriptors, so ``ros2 param describe`` explains each), and
:func:`planner_settings_from_values` turns a ``{name: value}`` dict into the frozen
:class:`PlannerNodeSettings` (holding the core's :class:`PlannerConfig`), or raises
:class:`ValueError` with the reason a value is rejected. The same function validates the
start-up values and every later ``set_parameters``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from lstm_planner_core.map_limits import MapLimits
from lstm_planner_core.models import MODELS_PACKAGE, choose_model
from lstm_planner_core.occupancy_map import BlockingConfig
from lstm_planner_core.planner import PlannerConfig
from lstm_planner_core.symmetric_recall import MAX_ATTEMPTS
from lstm_planner_ros.plan_service import DEFAULT_MAX_QUEUED

PACKAGE = "lstm_planner_ros"
# The checkpoint file inside a model directory (lstm_planner_core.checkpoint.MODEL_FILE).
MODEL_FILE = "model.pt"


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter.

    Attributes:
        name: parameter name.
        type: rcl_interfaces ParameterType constant.
        description: what it means, with its unit.
        read_only: only settable at start-up (needs a model reload).
        float_range / int_range: (low, high), inclusive, shown by ``ros2 param describe``.
        constraints: extra human-readable constraint text.
    """

    name: str
    type: int
    description: str
    read_only: bool = False
    float_range: tuple[float, float] | None = None
    int_range: tuple[int, int] | None = None
    constraints: str = ""

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor this parameter is declared with."""
        desc = ParameterDescriptor(name=self.name, type=self.type,
                                   description=self.description, read_only=self.read_only,
                                   additional_constraints=self.constraints)
        if self.float_range is not None:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.float_range[0]), to_value=float(self.float_range[1]),
                step=0.0)]
        if self.int_range is not None:
            desc.integer_range = [IntegerRange(from_value=int(self.int_range[0]),
                                               to_value=int(self.int_range[1]), step=1)]
        return desc


PLANNER_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("model_path", ParameterType.PARAMETER_STRING,
                  "Model directory (holding model.pt) loaded once at start-up; empty means the "
                  "shipped model installed in share/lstm_planner_models/.", read_only=True),
    ParameterSpec("device", ParameterType.PARAMETER_STRING,
                  "Torch device of the network's map encoder: cpu, cuda, cuda:N or auto (recall "
                  "itself runs on the CPU).", read_only=True,
                  constraints="one of cpu, cuda, cuda:N, auto"),
    ParameterSpec("torch_threads", ParameterType.PARAMETER_INTEGER,
                  "Torch intra-op threads of this process (0: torch's default, one per core). "
                  "1 keeps latency steady on a shared CPU.", read_only=True,
                  int_range=(0, 256)),
    ParameterSpec("goal_tolerance", ParameterType.PARAMETER_DOUBLE,
                  "Recall stops once a node is within this distance of the goal, which is then "
                  "joined (metres).", float_range=(0.0, 100.0), constraints="> 0"),
    ParameterSpec("max_recall_steps", ParameterType.PARAMETER_INTEGER,
                  "Most nodes the network may recall before the query counts as not reached; 0 "
                  "= the number the model was trained and evaluated with (its checkpoint's).",
                  int_range=(0, 100_000)),
    ParameterSpec("network_attempts", ParameterType.PARAMETER_INTEGER,
                  "Recalls per query at most before the search: while the network's path "
                  "collides, "
                  "the query is recalled again on the mirrored or rotated map (1..8; 1 = one "
                  "recall).", int_range=(1, MAX_ATTEMPTS)),
    ParameterSpec("coarse_route", ParameterType.PARAMETER_BOOL,
                  "The scale-free network follows the map's coarse route (its block graph's "
                  "cost-to-go) instead of steering for the goal alone; the paper's network "
                  "ignores it."),
    ParameterSpec("robot_radius", ParameterType.PARAMETER_DOUBLE,
                  "Obstacles are inflated by this radius before checking paths (metres).",
                  float_range=(0.0, 100.0)),
    ParameterSpec("occupied_threshold", ParameterType.PARAMETER_INTEGER,
                  "A map cell with occupancy >= this (0..100) is an obstacle.",
                  int_range=(0, 100)),
    ParameterSpec("unknown_is_obstacle", ParameterType.PARAMETER_BOOL,
                  "Whether unknown (-1) map cells are obstacles."),
    ParameterSpec("repair_enabled", ParameterType.PARAMETER_BOOL,
                  "The guarantee: a query the network does not answer with a free, near-optimal "
                  "path is answered by the complete grid search (NO_VALID_PATH then means no "
                  "path exists); off: the network alone (NO_VALID_PATH when its path collides)."),
    ParameterSpec("repair_time_budget", ParameterType.PARAMETER_DOUBLE,
                  "Wall-time budget of the complete search per query (seconds); TIMEOUT past it.",
                  float_range=(0.0, 3600.0), constraints="> 0"),
    ParameterSpec("shortcut_network_paths", ParameterType.PARAMETER_BOOL,
                  "Pull the network's collision-free paths tight under the check (off: keep the "
                  "clearance it learned from its teacher); search paths are always pulled."),
    ParameterSpec("network_mode", ParameterType.PARAMETER_STRING,
                  "When the network is asked before the search: auto (where a probe of the map "
                  "shows it near-optimal and cheaper than searching), always, or off.",
                  constraints="one of auto, always, off"),
    ParameterSpec("use_default_start", ParameterType.PARAMETER_BOOL,
                  "Use default_start as the start until a pose arrives on initialpose (so a "
                  "goal alone yields a plan); off rejects goals before any initialpose."),
    ParameterSpec("default_start", ParameterType.PARAMETER_DOUBLE_ARRAY,
                  "[x, y] start in the map frame used until an initialpose arrives (metres).",
                  constraints="two finite numbers"),
    ParameterSpec("max_map_cells", ParameterType.PARAMETER_INTEGER,
                  "Maps (on 'map' or in a plan_path request) with more cells (width * height) "
                  "are refused with INVALID_MAP before they are copied; so are resolutions "
                  "below 1 mm/cell.", int_range=(1, 2**31 - 1)),
    ParameterSpec("max_queued_requests", ParameterType.PARAMETER_INTEGER,
                  "plan_path calls waiting or being planned at once at most; a call beyond it "
                  "is answered at once with OVERLOADED (sizes the executor's threads).",
                  read_only=True, int_range=(1, 1024)),
)


@dataclass(frozen=True)
class PlannerNodeSettings:
    """Everything the planner node is configured with, validated.

    Attributes:
        model_path: the model directory to load (resolved; never empty).
        planner: the core planner's configuration.
        default_start_xy: the start used before any initialpose, or None when disabled.
        torch_threads: torch intra-op threads (0: torch's default).
        map_limits: the maps accepted on ``map`` and in plan_path requests.
        max_queued_requests: plan_path calls waiting or being planned at once at most.
    """

    model_path: str
    planner: PlannerConfig
    default_start_xy: tuple[float, float] | None
    torch_threads: int = 1
    map_limits: MapLimits = MapLimits()
    max_queued_requests: int = DEFAULT_MAX_QUEUED


def share_dir(package: str = PACKAGE) -> Path | None:
    """``package``'s installed share directory (default: this one's), or None when ament_index
    does not know it."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, OSError, ValueError):
        return None


def models_share_dir() -> Path | None:
    """The installed share directory of the shipped models' package (lstm_planner_models)."""
    return share_dir(MODELS_PACKAGE)


def default_model_path() -> str:
    """The shipped model installed in share/lstm_planner_models/, chosen by the core's one rule
    (:func:`lstm_planner_core.models.choose_model`: ``scale_free`` once its metrics show it
    beating ``general`` on real maps, else ``general`` once its metrics show it beating
    ``paper`` on unseen maps, else ``paper``, also when absent, so the start-up error says where
    it looked)."""
    share = models_share_dir()
    return str(choose_model(share if share is not None else Path("share") / MODELS_PACKAGE).path)


def model_load_hint(given: str, resolved: str) -> str:
    """What a start-up error adds when the model cannot be loaded: where the node looked and
    how to point it elsewhere.

    Args:
        given: the model_path parameter as set ("" = the shipped default).
        resolved: the directory the node tried to load.
    """
    if given.strip():
        where = f"model_path is set to '{given}'"
    else:
        share = models_share_dir()
        where = ("model_path is empty, so the node looked for the shipped model in "
                 + (f"'{share}'" if share is not None else
                    f"the share directory of package {MODELS_PACKAGE}, which is not installed "
                    "in any prefix of AMENT_PREFIX_PATH (build it with colcon and source "
                    "install/setup.bash)"))
    return (f"{where}; tried '{resolved}'. Point model_path at a directory holding model.pt: "
            "--ros-args -p model_path:=/path/to/model, or model_path in the params file "
            "(config/planner.yaml)")


def default_values() -> dict[str, Any]:
    """The declared default of every parameter (the core's PlannerConfig defaults)."""
    core = PlannerConfig()
    return {
        "model_path": "",
        "device": str(core.device),
        "torch_threads": 1,
        "goal_tolerance": float(core.goal_tolerance_m),
        "max_recall_steps": int(core.max_recall_steps or 0),
        "network_attempts": int(core.network_attempts),
        "coarse_route": bool(core.coarse_route),
        "robot_radius": float(core.blocking.robot_radius_m),
        "occupied_threshold": int(core.blocking.occupied_threshold),
        "unknown_is_obstacle": bool(core.blocking.unknown_is_obstacle),
        "repair_enabled": bool(core.repair),
        "repair_time_budget": float(core.repair_time_budget_s),
        "shortcut_network_paths": bool(core.shortcut_network),
        "network_mode": str(core.network_mode.value),
        "use_default_start": True,
        "default_start": [-0.75, 0.75],
        "max_map_cells": int(MapLimits().max_map_cells),
        "max_queued_requests": DEFAULT_MAX_QUEUED,
    }


def planner_settings_from_values(values: Mapping[str, Any],
                                 base: PlannerConfig | None = None) -> PlannerNodeSettings:
    """Validate parameter values and build the node's typed settings.

    Ranges are checked here with the parameter's own name in the reason; the core's config
    classes then check everything again (e.g. the device string).

    Args:
        values: every parameter of :data:`PLANNER_PARAMETERS` by name.
        base: the PlannerConfig whose other fields are kept (defaults when None).

    Raises:
        ValueError: the reason the first invalid value is rejected.
    """
    goal_tolerance = finite_value(values, "goal_tolerance")
    if goal_tolerance <= 0.0:
        raise ValueError(f"goal_tolerance must be > 0 m, got {goal_tolerance}")
    budget = finite_value(values, "repair_time_budget")
    if budget <= 0.0:
        raise ValueError(f"repair_time_budget must be > 0 s, got {budget}")
    radius = finite_value(values, "robot_radius")
    if radius < 0.0:
        raise ValueError(f"robot_radius must be >= 0 m, got {radius}")
    steps = int(values["max_recall_steps"])
    if steps < 0:
        raise ValueError(f"max_recall_steps must be >= 0 (0: the model's), got {steps}")
    threshold = int(values["occupied_threshold"])
    if not 0 <= threshold <= 100:
        raise ValueError(f"occupied_threshold must be in 0..100, got {threshold}")
    device = str(values["device"]).strip()
    threads = int(values["torch_threads"])
    if threads < 0:
        raise ValueError(f"torch_threads must be >= 0, got {threads}")
    start = [float(v) for v in values["default_start"]]
    if len(start) != 2 or not all(math.isfinite(v) for v in start):
        raise ValueError(f"default_start must be two finite numbers [x, y], got {start}")
    max_cells = int(values["max_map_cells"])
    if max_cells < 1:
        raise ValueError(f"max_map_cells must be >= 1, got {max_cells}")
    limits = MapLimits(max_map_cells=max_cells)
    model_path = str(values["model_path"]).strip() or default_model_path()
    try:
        blocking = BlockingConfig(occupied_threshold=threshold,
                                  unknown_is_obstacle=bool(values["unknown_is_obstacle"]),
                                  robot_radius_m=radius)
        # A name: PlannerConfig turns it into a NetworkMode (or rejects it).
        network_mode: Any = str(values["network_mode"]).strip()
        planner = replace(base if base is not None else PlannerConfig(),
                          goal_tolerance_m=goal_tolerance, max_recall_steps=steps or None,
                          network_attempts=int(values["network_attempts"]),
                          coarse_route=bool(values["coarse_route"]),
                          blocking=blocking, repair=bool(values["repair_enabled"]),
                          repair_time_budget_s=budget, device=device,
                          shortcut_network=bool(values["shortcut_network_paths"]),
                          network_mode=network_mode, map_limits=limits)
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from exc
    default_start = (start[0], start[1]) if bool(values["use_default_start"]) else None
    queued = int(values["max_queued_requests"])
    if queued < 1:
        raise ValueError(f"max_queued_requests must be >= 1, got {queued}")
    return PlannerNodeSettings(model_path=model_path, planner=planner,
                               default_start_xy=default_start, torch_threads=threads,
                               map_limits=limits,
                               max_queued_requests=queued)


def finite_value(values: Mapping[str, Any], name: str) -> float:
    """values[name] as a finite float, else ValueError."""
    value = float(values[name])
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def parameter_values(node: Node, specs: Iterable[ParameterSpec],
                     overrides: Iterable[Parameter] | None = None) -> dict[str, Any]:
    """The current values of ``specs``' parameters on ``node``, with ``overrides`` (a change
    being validated) applied to those among them."""
    values = {spec.name: node.get_parameter(spec.name).value for spec in specs}
    for param in overrides or []:
        if param.name in values:
            values[param.name] = param.value
    return values
