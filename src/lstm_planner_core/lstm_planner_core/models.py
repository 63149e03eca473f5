"""Which shipped model plans by default: the one place that decides (CLI and ROS node alike).

Shipped models belong to the data package ``lstm_planner_models`` (``src/lstm_planner_models/
<name>/``, linked from the checkout's ``models/<name>``), which installs them to
``share/lstm_planner_models/<name>/``; each is a directory with ``model.pt``, ``MODEL_CARD.md``
and ``metrics.json``. A model becomes the default only once its own ``metrics.json`` proves it
better than the model it replaces, on figures measured on the same queries for both (its
``baseline`` holds the other model's):

1. ``models/scale_free`` (the scale-free recall network, :mod:`lstm_planner_core.scale_free`)
   replaces ``models/general`` (issue 17's rule) when, network only at the planner's attempts,
   it solves more of the real benchmark maps' scenario queries (mean over the maps) and no fewer
   of the unseen paper-like 100 x 100 maps' queries, Cs -> Cg and for any start and goal::

    {"movingai_summary": {"solved_8_mean": 1.0, ...},
     "paper_like_heldout": {"network_only_success": 1.0, ...},
     "paper_like_heldout_anywhere": {"network_only_success": 1.0, ...},
     "baseline": {"model": "models/general", "movingai_summary": {"solved_8_mean": 0.29},
                  "paper_like_heldout": {"network_only_success": 0.97}, ...}}

2. else ``models/general`` (trained on many varied maps, ``scripts/train_general.sh``)
   replaces ``models/paper`` (issue 6's rule) when its mean per-map success on unseen maps,
   Cs -> Cg, is higher than the paper model's::

    {"unseen": {"mean_success_rate": 0.97, ...},
     "baseline": {"model": "models/paper", "unseen": {"mean_success_rate": 0.2, ...}}}

The paper protocol's own 10 maps (``table3_paper_maps``) are reported in the reason but do not
decide: ``models/paper`` stays for that protocol. A missing, unreadable or incomplete
``metrics.json`` keeps the model it would replace (so a half-finished training run never
becomes the default by accident).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from lstm_planner_core.checkpoint import MODEL_FILE

MODELS_PACKAGE = "lstm_planner_models"
"""The package whose share directory holds the shipped models (one directory per model)."""
GENERAL = "general"
PAPER = "paper"
SCALE_FREE = "scale_free"
SHIPPED_MODEL_NAMES = (GENERAL, PAPER, SCALE_FREE)
"""Shipped models; :func:`choose_model` says which is the default."""
METRICS_FILE = "metrics.json"
"""Machine-readable figures of a shipped model (written by scripts/train_general.sh)."""
PROMOTION_METRIC = ("unseen", "mean_success_rate")
"""The figure compared: mean per-map network-only success on unseen maps, Cs -> Cg."""
PAPER_MAPS_METRIC = ("table3_paper_maps", "mean_success_rate")
"""Reported with the choice: mean per-map success on the paper protocol's 10 maps (Table 3)."""
REAL_MAPS_METRIC = ("movingai_summary", "solved_8_mean")
"""Scale-free over general, must be higher: mean per-map network-only success on the real
benchmark maps' scenario queries at the planner's attempts."""
PAPER_LIKE_METRICS = (("paper_like_heldout", "network_only_success"),
                      ("paper_like_heldout_anywhere", "network_only_success"))
"""Scale-free over general, must be no lower: network-only success on the unseen paper-like
maps at the planner's attempts, Cs -> Cg and for any start and goal."""


@dataclass(frozen=True)
class ModelChoice:
    """The default model and why.

    Attributes:
        path: the chosen model directory (it may not exist when nothing is shipped).
        name: ``scale_free``, ``general`` or ``paper``.
        reason: one line, for logs.
    """

    path: Path
    name: str
    reason: str


def _metric(data: object, keys: tuple[str, ...]) -> float | None:
    for key in keys:
        if not isinstance(data, dict) or key not in data:
            return None
        data = data[key]
    if isinstance(data, bool) or not isinstance(data, (int, float)) or not math.isfinite(data):
        return None
    return float(data)


def _own_and_baseline(data: object, metric: tuple[str, ...]) -> tuple[float, float] | None:
    """``metric`` of the general model and of its baseline in one metrics.json, or None."""
    own = _metric(data, metric)
    base = _metric(data, ("baseline",) + metric)
    return None if own is None or base is None else (own, base)


def general_beats_paper(general_dir: Path) -> tuple[bool, str]:
    """Whether ``general_dir``'s model.pt exists and its metrics.json shows it beating the
    paper model on unseen maps (see the module docstring), and the reason."""
    data, why_not = _metrics_of(general_dir)
    if why_not:
        return False, why_not
    pair = _own_and_baseline(data, PROMOTION_METRIC)
    if pair is None:
        name = ".".join(PROMOTION_METRIC)
        return False, f"{general_dir / METRICS_FILE} lacks {name} or baseline.{name}"
    own, base = pair
    if own <= base:
        return False, f"general {100 * own:.2f}% <= paper {100 * base:.2f}% on unseen maps"
    reason = f"general {100 * own:.2f}% > paper {100 * base:.2f}% on unseen maps"
    paper_maps = _own_and_baseline(data, PAPER_MAPS_METRIC)
    if paper_maps is not None:
        reason += (f" ({100 * paper_maps[0]:.2f}% vs {100 * paper_maps[1]:.2f}% on the paper "
                   "protocol's maps, which models/paper keeps serving)")
    return True, reason


def scale_free_beats_general(scale_free_dir: Path) -> tuple[bool, str]:
    """Whether ``scale_free_dir``'s model.pt exists and its metrics.json shows it beating the
    general model on the real benchmark maps and no worse on paper-like maps (see the module
    docstring), and the reason."""
    data, why_not = _metrics_of(scale_free_dir)
    if why_not:
        return False, why_not
    metrics = (REAL_MAPS_METRIC,) + PAPER_LIKE_METRICS
    found = [_own_and_baseline(data, metric) for metric in metrics]
    pairs = [pair for pair in found if pair is not None]
    if len(pairs) < len(metrics):
        name = ".".join(metrics[found.index(None)])
        return False, f"{scale_free_dir / METRICS_FILE} lacks {name} or baseline.{name}"
    real, paper_like = pairs[0], pairs[1:]
    figures = (f"scale_free {100 * real[0]:.2f}% vs general {100 * real[1]:.2f}% on the real "
               "benchmark maps, " + " and ".join(f"{100 * own:.2f}% vs {100 * base:.2f}%"
                                                 for own, base in paper_like)
               + " on paper-like maps (Cs -> Cg, any start and goal)")
    if real[0] <= real[1]:
        return False, f"not better on the real maps: {figures}"
    if any(own < base for own, base in paper_like):
        return False, f"worse on paper-like maps: {figures}"
    return True, figures


def _metrics_of(model_dir: Path) -> tuple[object, str]:
    """The parsed metrics.json of a shipped model directory, or why there is none usable."""
    if not (model_dir / MODEL_FILE).is_file():
        return None, f"no {MODEL_FILE} in {model_dir}"
    try:
        return json.loads((model_dir / METRICS_FILE).read_text(encoding="utf-8")), ""
    except (OSError, ValueError) as exc:
        return None, f"no readable {METRICS_FILE} in {model_dir} ({exc})"


def choose_model(models_root: Path) -> ModelChoice:
    """The default model under one ``models`` directory: ``scale_free`` when it beats
    ``general`` (:func:`scale_free_beats_general`), else ``general`` when it beats ``paper``
    (:func:`general_beats_paper`), else ``paper`` (also when that does not exist, so the
    caller's error names where it looked)."""
    scale_free = models_root / SCALE_FREE
    general = models_root / GENERAL
    ok, why_scale_free = scale_free_beats_general(scale_free)
    if ok:
        return ModelChoice(scale_free, SCALE_FREE, why_scale_free)
    general_ok, why_general = general_beats_paper(general)
    if general_ok:
        return ModelChoice(general, GENERAL, f"{why_general}; {why_scale_free}")
    return ModelChoice(models_root / PAPER, PAPER, why_general)


def installed_models_roots(ament_prefix_path: str | None = None) -> list[Path]:
    """``share/lstm_planner_models`` of every install prefix on ``AMENT_PREFIX_PATH`` (in its
    order) that has one: where a colcon install keeps the shipped models. Read from the
    environment (as ament_index does), so the core needs nothing of ROS."""
    value = os.environ.get("AMENT_PREFIX_PATH", "") if ament_prefix_path is None \
        else ament_prefix_path
    roots = []
    for prefix in value.split(os.pathsep):
        root = Path(prefix) / "share" / MODELS_PACKAGE
        if prefix and root.is_dir() and root not in roots:
            roots.append(root)
    return roots


def default_model_roots() -> list[Path]:
    """Where :func:`default_model_dir` looks, in order: ``./models``, the ``models`` of the
    source checkout this module lives in, then the installed ``share/lstm_planner_models``."""
    roots = [Path.cwd() / "models", Path(__file__).resolve().parents[3] / "models"]
    return roots + [r for r in installed_models_roots() if r not in roots]


def default_model_dir(roots: list[Path] | None = None) -> Path:
    """The default shipped model directory.

    Args:
        roots: ``models`` directories searched in order; default: :func:`default_model_roots`.
            The first root whose choice (:func:`choose_model`) exists as a directory decides;
            when none does, ``<first root>/paper`` (so the caller's error names it).
    """
    if roots is None:
        roots = default_model_roots()
    for root in roots:
        choice = choose_model(root)
        if choice.path.is_dir():
            return choice.path
    return roots[0] / PAPER


__all__ = ["ModelChoice", "SHIPPED_MODEL_NAMES", "METRICS_FILE", "PROMOTION_METRIC",
           "PAPER_MAPS_METRIC", "REAL_MAPS_METRIC", "PAPER_LIKE_METRICS",
           "general_beats_paper", "scale_free_beats_general", "choose_model",
           "MODELS_PACKAGE", "installed_models_roots", "default_model_roots",
           "default_model_dir"]
