"""The training recipes: the typed configs of CAE and LSTM training, and their YAML files.

:class:`CAETrainConfig` and :class:`LSTMTrainConfig` are frozen and validated; a YAML recipe
(``cae:`` and ``lstm:`` sections, optionally ``extends:`` another recipe) becomes a
:class:`TrainingRecipe` through :func:`load_recipe`, and a config goes back to plain data with
:func:`train_config_to_dict` (recorded in every checkpoint).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import torch
import yaml

from lstm_planner_core.devices import device_name, valid_device
from lstm_planner_core.environments import EnvironmentConfig, environment_config_from_dict
from lstm_planner_core.networks import CAEConfig, ConfigError, PathLSTMConfig, config_from_dict
from lstm_planner_core.occupancy_map import BlockingConfig
from lstm_planner_core.recall import RecallConfig
from lstm_planner_core.symmetry import AUGMENTATIONS, SYMMETRY, SquareSymmetry, augmentation
from lstm_planner_core.validate import require_int


@dataclass(frozen=True)
class CAETrainConfig:
    """How the CAE is trained (defaults: the paper's recipe where it gives one).

    Attributes:
        model: the CAE architecture.
        num_images: random environment images to train on.
        val_images: further images for validation.
        epochs: passes over the training images.
        batch_size: mini-batch (200).
        learning_rate: Adam's step size.
        seed: seeds the weights, the shuffling and the image seeds' offset.
        environment: the random map generator's settings.
        num_threads: torch intra-op threads (the machine's cores are shared).
        plot_every: redraw the learning-curve PNG every this many epochs (and at the end).
    """

    model: CAEConfig = CAEConfig()
    num_images: int = 5000
    val_images: int = 500
    epochs: int = 60
    batch_size: int = 200
    learning_rate: float = 1e-3
    seed: int = 0
    environment: EnvironmentConfig = EnvironmentConfig()
    num_threads: int = 2
    plot_every: int = 1

    def __post_init__(self) -> None:
        _positive(self, ("num_images", "val_images", "epochs", "batch_size", "num_threads",
                         "plot_every"))
        if not self.learning_rate > 0:
            raise ConfigError(f"learning_rate must be > 0, got {self.learning_rate}")


@dataclass(frozen=True)
class LSTMTrainConfig:
    """How the path LSTM is trained (defaults: the paper's recipe, closed loop, no extras).

    Attributes:
        model: the LSTM architecture.
        epochs, batch_size, learning_rate: Adam training (batch 200 in the paper).
        lr_schedule: ``constant`` or ``cosine`` (to ``min_lr_factor * learning_rate``).
        min_lr_factor: the cosine schedule's floor, relative.
        grad_clip: clip the gradient's global norm to this (0 = off).
        teacher_forcing_start: initial probability of feeding the true node (0 = closed loop).
        teacher_forcing_epochs: epochs over which that probability falls linearly to 0.
        feedback_noise_std: std of Gaussian noise on fed-back nodes (network units).
        detach_feedback: stop gradients through fed-back nodes (the paper: full BPTT).
        mirror_augment: add every map and path mirrored across y = -x (kept for recipes
            written before ``augment``; the same as ``augment: mirror_y_neg_x``).
        augment: ``none``, ``mirror_y_neg_x`` or ``dihedral`` (all 8 symmetries of the
            square); combined with ``mirror_augment`` the larger set is used.
        finetune_encoder: train the CAE encoder with the LSTM (default off: frozen codes).
        encoder_learning_rate: Adam's step size for the encoder when fine-tuned (follows the
            same schedule as ``learning_rate``).
        device: ``cpu``, ``cuda``, ``cuda:N`` or ``auto`` (cuda when available).
        collision_weight: weight of the collision-aware hinge term (0 = off).
        collision_margin: clearance (network units) below which a point is penalised.
        collision_samples: points sampled per recalled segment for that term.
        score_weight: with a multi-hypothesis head (``hypotheses > 1``), weight of the
            cross-entropy that teaches the scores which hypothesis won (the nearest to the
            expert's node, which is also the one fed back while training).
        extra_goal_steps: train this many steps past each path's end with the goal as the
            target (0 in the paper), so that recall homes in on the goal and stops.
        val_fraction: share of each map's queries held out for validation.
        val_max_queries: at most this many held-out queries per map.
        val_cross_queries: per map, this many more validation queries that pair a held-out
            start with another held-out query's goal (seeded, drawn once): the collision-free
            rate needs no expert path, so it is measured on many more queries than the held-out
            paths alone (one map's 1% of misses is invisible in 175 queries). 0 = off.
        blocking: how map values become blocked cells (image and validation checks).
        recall: recall settings used by the validation.
        seed: seeds everything.
        num_threads: torch intra-op threads.
        plot_every: redraw the learning-curve PNG every this many epochs (and at the end).
    """

    model: PathLSTMConfig = PathLSTMConfig()
    epochs: int = 100
    batch_size: int = 200
    learning_rate: float = 1e-3
    lr_schedule: str = "constant"
    min_lr_factor: float = 0.05
    grad_clip: float = 0.0
    teacher_forcing_start: float = 0.0
    teacher_forcing_epochs: int = 0
    feedback_noise_std: float = 0.0
    detach_feedback: bool = False
    mirror_augment: bool = False
    augment: str = "none"
    finetune_encoder: bool = False
    encoder_learning_rate: float = 1e-4
    device: str = "cpu"
    collision_weight: float = 0.0
    collision_margin: float = 0.02
    collision_samples: int = 4
    score_weight: float = 0.01
    extra_goal_steps: int = 0
    val_fraction: float = 0.05
    val_max_queries: int = 300
    val_cross_queries: int = 0
    blocking: BlockingConfig = BlockingConfig()
    recall: RecallConfig = RecallConfig()
    seed: int = 0
    num_threads: int = 2
    plot_every: int = 1

    def __post_init__(self) -> None:
        _positive(self, ("epochs", "batch_size", "collision_samples", "num_threads",
                         "val_max_queries", "plot_every"))
        if self.lr_schedule not in ("constant", "cosine"):
            raise ConfigError(f"lr_schedule must be constant or cosine, got {self.lr_schedule!r}")
        if not self.learning_rate > 0:
            raise ConfigError(f"learning_rate must be > 0, got {self.learning_rate}")
        if not 0.0 <= self.teacher_forcing_start <= 1.0:
            raise ConfigError("teacher_forcing_start must be in [0, 1]")
        if not 0.0 < self.val_fraction < 1.0:
            raise ConfigError(f"val_fraction must be in (0, 1), got {self.val_fraction}")
        if self.augment not in AUGMENTATIONS:
            raise ConfigError(f"augment must be one of {tuple(AUGMENTATIONS)}, "
                              f"got {self.augment!r}")
        if not self.encoder_learning_rate > 0:
            raise ConfigError(f"encoder_learning_rate must be > 0, "
                              f"got {self.encoder_learning_rate}")
        if not valid_device(self.device):
            raise ConfigError(f"device must be cpu, cuda, cuda:N or auto, got {self.device!r}")
        for name in ("feedback_noise_std", "collision_weight", "collision_margin", "grad_clip",
                     "min_lr_factor", "teacher_forcing_epochs", "extra_goal_steps",
                     "score_weight", "val_cross_queries"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")

    @property
    def symmetries(self) -> tuple[SquareSymmetry, ...]:
        """The non-identity symmetries whose copies of the data are trained on."""
        chosen = augmentation(self.augment)
        if self.mirror_augment and SYMMETRY["mirror_y_neg_x"] not in chosen:
            chosen = augmentation("mirror_y_neg_x")
        return chosen

    def teacher_forcing(self, epoch: int) -> float:
        """Teacher-forcing probability at (0-based) ``epoch``."""
        if self.teacher_forcing_epochs <= 0:
            return 0.0
        return self.teacher_forcing_start * max(0.0, 1.0 - epoch / self.teacher_forcing_epochs)


def resolve_device(name: str) -> torch.device:
    """The torch device of a config's ``device`` (``auto``: cuda when available, else cpu).

    Raises:
        ConfigError: cuda asked for but not available.
    """
    name = device_name(name)
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device {name!r} asked for, but torch sees no CUDA device")
    return torch.device(name)


def _positive(cfg: Any, names: Sequence[str]) -> None:
    for name in names:
        require_int(getattr(cfg, name), name, ConfigError)


_NESTED = {"model": None, "environment": EnvironmentConfig, "blocking": BlockingConfig,
           "recall": RecallConfig}


def train_config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """A :class:`CAETrainConfig` or :class:`LSTMTrainConfig` from a plain (YAML) dict."""
    if not isinstance(data, dict):
        raise ConfigError(f"{cls.__name__} needs a mapping, got {type(data).__name__}")
    values = dict(data)
    model_cls = CAEConfig if cls is CAETrainConfig else PathLSTMConfig
    for key, sub_cls in _NESTED.items():
        if key in values and isinstance(values[key], dict):
            if sub_cls is EnvironmentConfig:  # may name a preset (paper, varied)
                try:
                    values[key] = environment_config_from_dict(values[key])
                except ValueError as exc:
                    raise ConfigError(f"bad environment: {exc}") from exc
                continue
            values[key] = config_from_dict(model_cls if sub_cls is None else sub_cls,
                                           values[key])
    try:
        return config_from_dict(cls, values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"bad {cls.__name__}: {exc}") from exc


def train_config_to_dict(config: Any) -> dict[str, Any]:
    """Plain-data form of a training config (nested configs as dicts, tuples as lists)."""
    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, tuple):
            return [plain(v) for v in value]
        return value
    return plain(config)


@dataclass(frozen=True)
class TrainingRecipe:
    """A YAML recipe: ``cae:`` and ``lstm:`` sections, either may be absent (defaults)."""

    cae: CAETrainConfig = CAETrainConfig()
    lstm: LSTMTrainConfig = LSTMTrainConfig()
    name: str = ""


def _merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``over`` laid on it, mappings merged key by key (other values replaced)."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def _recipe_data(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A recipe file's mapping, with the recipe it ``extends`` (a path relative to it) merged
    underneath."""
    if path.resolve() in seen:
        raise ConfigError(f"{path}: recipes extend each other in a circle")
    text = path.read_text(encoding="utf-8")
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the recipe must be a mapping")
    unknown = sorted(set(data) - {"cae", "lstm", "name", "description", "extends"})
    if unknown:
        raise ConfigError(f"{path}: unknown sections {unknown}")
    base = data.pop("extends", None)
    if base is None:
        return data
    base_data = _recipe_data(path.parent / str(base), seen + (path.resolve(),))
    base_data.pop("name", None)
    base_data.pop("description", None)
    return _merged(base_data, data)


def load_recipe(path: str | Path) -> TrainingRecipe:
    """Read a YAML recipe (see ``models/configs/paper.yaml``).

    A recipe may say ``extends: other.yaml`` (relative to itself): that recipe's settings,
    with this one's laid on top key by key (``models/configs/general_finetune.yaml``).

    Raises:
        ConfigError: unknown sections or keys, bad values, a circle of ``extends``.
        OSError: unreadable file.
    """
    data = _recipe_data(Path(path))
    return TrainingRecipe(cae=train_config_from_dict(CAETrainConfig, data.get("cae") or {}),
                          lstm=train_config_from_dict(LSTMTrainConfig, data.get("lstm") or {}),
                          name=str(data.get("name", Path(path).stem)))


__all__ = ["CAETrainConfig", "LSTMTrainConfig", "TrainingRecipe", "load_recipe",
           "resolve_device", "train_config_from_dict", "train_config_to_dict"]
