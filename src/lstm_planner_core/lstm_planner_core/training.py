"""Training of the CAE and the path LSTM (the paper's phases 1 and 3), resumable and seeded.

CAE (``train_cae``): thousands of random environment images from the paper's generator (cheap,
cached in the output directory), MSE reconstruction, Adam, mini-batch 200.

LSTM (``train_lstm``): closed-loop training as the paper's section 3.3: each recalled node is
fed back as the next input, the squared node error is accumulated over the whole path and
back-propagated through time (BPTT), Adam, mini-batch 200. Options, all off in the paper's
recipe and each recorded in the checkpoint:

- scheduled teacher forcing: at epoch ``e`` each fed-back node is replaced by the true node with
  probability ``teacher_forcing_start * max(0, 1 - e / teacher_forcing_epochs)``, so training
  moves from teacher forcing to the pure closed loop of recall;
- ``feedback_noise_std``: Gaussian noise on the fed-back nodes (robustness to recall drift);
- ``mirror_augment``: every map and path also mirrored across the line y = -x in the network
  frame, ``(x, y) -> (-y, -x)``; this maps the paper's start region Cs and goal region Cg onto
  themselves, the image is transformed alike (``image[::-1, ::-1].T``) and re-encoded by the
  CAE, and a collision-free path stays collision-free (the grid maps onto itself cell by cell);
- ``augment``: ``none``, ``mirror_y_neg_x`` (the same as ``mirror_augment``) or ``dihedral``:
  every map and path also under all 7 other symmetries of the square (rotations by 90 degrees
  and mirrors, :mod:`lstm_planner_core.symmetry`), for data with start and goal anywhere;
- ``finetune_encoder``: the CAE's encoder is trained with the LSTM (its own learning rate
  ``encoder_learning_rate``); the codes are recomputed from the images for every batch and the
  fine-tuned CAE is the one embedded in the checkpoints (off: the CAE stays frozen, codes are
  computed once, as the paper);
- ``device``: ``cpu``, ``cuda``, ``cuda:N`` or ``auto`` for the LSTM (and encoder) training;
  validation recalls on the CPU as deployed; random draws are made on the CPU, so a run's
  draws do not depend on the device;
- ``collision_weight``: a collision-aware term, the hinge ``relu(margin - clearance)`` of points
  sampled along every recalled segment, clearance from a signed distance field of the map
  image, sampled bilinearly;
- ``lr_schedule: cosine`` and ``grad_clip``.

Every epoch is validated on held-out queries (a seeded split per map, never mirrored):
closed-loop node error (mean distance between recalled and expert nodes, network units) and the
collision-free rate of the recalled paths (recall as deployed, exact check on the full-resolution
map via :mod:`lstm_planner_core.collision`). A learning-curve CSV and PNG are rewritten every
epoch; ``last.pt`` holds the full resume state, ``model.pt`` the best model so far (the most
collision-free validation paths, then the lowest node error), loadable with
:func:`lstm_planner_core.checkpoint.load_model`.

Determinism: the weights are seeded with ``seed``; shuffling, teacher-forcing draws and noise
of epoch ``e`` come from a generator seeded with ``(seed, e)``, so a resumed run repeats the
uninterrupted one.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence

import numpy as np
import torch
import torch.nn.functional as F
import yaml
from scipy import ndimage

from lstm_planner_core.checkpoint import (KIND_CAE, KIND_LSTM, MODEL_FILE, CheckpointError,
                                          PathModel, Provenance, cae_checkpoint_dict,
                                          cae_from_dict, lstm_checkpoint_dict, read_checkpoint,
                                          save_checkpoint)
from lstm_planner_core.environments import (EnvironmentConfig, environment_config_from_dict,
                                            generate_environment)
from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.networks import (CAE, CAEConfig, ConfigError, PathLSTM, PathLSTMConfig,
                                        carry_weights, config_from_dict, set_torch_threads)
from lstm_planner_core.occupancy_map import BlockingConfig, OccupancyMap
from lstm_planner_core.plotting import pyplot, save_figure
from lstm_planner_core.recall import RecallConfig, Recaller
from lstm_planner_core.symmetry import AUGMENTATIONS, SYMMETRY, SquareSymmetry, augmentation

LAST_FILE = "last.pt"
CURVE_CSV = "learning_curve.csv"
CURVE_PNG = "learning_curve.png"
CAE_IMAGE_SEED_BASE = 10_000_000
"""Random CAE training maps use generator seeds from here on (far from dataset map seeds)."""


# --------------------------------------------------------------------------------------------
# Configuration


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
        if not _valid_device(self.device):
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


def _valid_device(name: str) -> bool:
    if name in ("cpu", "cuda", "auto"):
        return True
    return name.startswith("cuda:") and name[5:].isdigit()


def resolve_device(name: str) -> torch.device:
    """The torch device of a config's ``device`` (``auto``: cuda when available, else cpu).

    Raises:
        ConfigError: cuda asked for but not available.
    """
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device {name!r} asked for, but torch sees no CUDA device")
    return torch.device(name)


def _positive(cfg: Any, names: Sequence[str]) -> None:
    for name in names:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")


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


# --------------------------------------------------------------------------------------------
# Shared helpers


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced.

    Attributes:
        out_dir: the run's directory.
        model_path: the best model's checkpoint (``model.pt``).
        last_path: the resume checkpoint (``last.pt``).
        history: one dict of figures per epoch.
        best: the best epoch's figures.
    """

    out_dir: Path
    model_path: Path
    last_path: Path
    history: list[dict[str, float]]
    best: dict[str, float]


def _seed_all(seed: int, device: torch.device | None = None) -> None:
    torch.manual_seed(seed)
    if device is not None and device.type == "cuda":
        # cuBLAS needs this workspace setting to be deterministic; some CUDA kernels (e.g. the
        # backward of grid_sample) have no deterministic variant: warn instead of failing.
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.use_deterministic_algorithms(True, warn_only=True)
    else:
        torch.use_deterministic_algorithms(True)


def _epoch_generator(seed: int, epoch: int) -> torch.Generator:
    gen = torch.Generator()
    gen.manual_seed(int(seed) * 100_003 + int(epoch) + 1)
    return gen


def write_learning_curve(history: list[dict[str, float]], out_dir: Path, title: str,
                         panels: Sequence[tuple[str, Sequence[str]]], png: bool = True) -> None:
    """Rewrite ``learning_curve.csv`` and (with ``png``) ``learning_curve.png`` (Agg)."""
    if not history:
        return
    keys = list(history[0].keys())
    tmp = out_dir / f".{CURVE_CSV}.tmp"
    with open(tmp, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(history)
    os.replace(tmp, out_dir / CURVE_CSV)
    if not png:
        return
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.6), squeeze=False)
    epochs = [row["epoch"] for row in history]
    for ax, (ylabel, names) in zip(axes[0], panels):
        for name in names:
            if name in history[0]:
                ax.plot(epochs, [row[name] for row in history], label=name)
        ax.set_xlabel("epoch")
        ax.set_ylabel(ylabel)
        if "loss" in ylabel or "error" in ylabel:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, out_dir / CURVE_PNG)


def _plot_now(epoch: int, epochs: int, every: int) -> bool:
    return (epoch + 1) % every == 0 or epoch + 1 == epochs


def _progress(iterable: Any, enabled: bool, **kwargs: Any) -> Any:
    if not enabled:
        return iterable
    from tqdm import tqdm
    return tqdm(iterable, dynamic_ncols=True, leave=False, **kwargs)


def _optimizer_and_schedule(params: Any, lr: float, epochs: int, schedule: str,
                            min_factor: float) -> tuple[torch.optim.Optimizer, Any]:
    opt = torch.optim.Adam(params, lr=lr)
    if schedule == "cosine":
        lam: Callable[[int], float] = lambda e: min_factor + (1 - min_factor) * 0.5 * (
            1 + math.cos(math.pi * min(e, epochs) / max(1, epochs)))
    else:
        lam = lambda e: 1.0  # noqa: E731
    return opt, torch.optim.lr_scheduler.LambdaLR(opt, lam)


def _restart_schedule(sched: Any, epoch: int) -> None:
    """Put a LambdaLR at ``epoch`` of *this* run's schedule (the resumed run may have another
    epoch count than the one that wrote the checkpoint)."""
    sched.last_epoch = epoch
    for group, base, lam in zip(sched.optimizer.param_groups, sched.base_lrs, sched.lr_lambdas):
        group["lr"] = base * lam(epoch)


def _resume_state(resume_path: str | Path | None, kind: str) -> dict[str, Any] | None:
    if resume_path is None:
        return None
    data = read_checkpoint(resume_path, "cpu", kind=kind)
    if not data.get("resume"):
        raise CheckpointError(f"{resume_path} holds no resume state (use the run's {LAST_FILE})")
    return data


def _restore(state: dict[str, Any] | None, model: torch.nn.Module, opt: Any, sched: Any
             ) -> tuple[list[dict[str, float]], dict[str, float], int]:
    """Load a resume state into model, optimiser and schedule.

    Returns:
        (history so far, best metrics so far, first epoch to run); empty and 0 for a fresh run.
    """
    if state is None:
        return [], {}, 0
    model.load_state_dict(state["state_dict"])
    opt.load_state_dict(state["resume"]["optimizer"])
    start_epoch = int(state["resume"]["epoch"]) + 1
    _restart_schedule(sched, start_epoch)
    return list(state["resume"]["history"]), dict(state["resume"]["best"]), start_epoch


# --------------------------------------------------------------------------------------------
# CAE


def cae_images(config: CAETrainConfig, cache_dir: Path | None = None,
               progress: bool = False) -> np.ndarray:
    """float32 ``[num_images + val_images, 100, 100]`` random environment images (cached)."""
    n = config.num_images + config.val_images
    base = CAE_IMAGE_SEED_BASE + config.seed * 1_000_000
    key = f"images_{base}_{n}_{config.environment.digest()}.npz"
    if cache_dir is not None and (cache_dir / key).is_file():
        with np.load(cache_dir / key) as data:
            return data["images"]
    images = np.stack([generate_environment(base + i, config.environment).image()
                       for i in _progress(range(n), progress, desc="maps")])
    size = config.model.image_size
    if images.shape[1:] != (size, size):
        raise ConfigError(f"the generator makes {images.shape[1:]} images, the CAE takes "
                          f"{size}x{size}")
    if cache_dir is not None:
        np.savez_compressed(cache_dir / key, images=images)
    return images


def train_cae(config: CAETrainConfig, out_dir: str | Path, resume: str | Path | None = None,
              progress: bool = True, command: str | None = None,
              images: np.ndarray | None = None, log_epochs: bool = True) -> TrainResult:
    """Train the CAE on random environment images; writes checkpoints and curves to out_dir.

    Args:
        config: the recipe.
        out_dir: the run's directory (created).
        resume: a ``last.pt`` to continue from.
        progress: show tqdm bars.
        command: the command line recorded in the checkpoints (default: ``sys.argv``).
        images: optional float32 ``[N, 100, 100]`` images instead of generated ones (the last
            ``val_images`` are the validation set).
        log_epochs: print one line of figures per epoch (the run's log).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    set_torch_threads(config.num_threads)
    _seed_all(config.seed)
    imgs = cae_images(config, out, progress) if images is None else np.asarray(images,
                                                                             np.float32)
    if imgs.shape[0] <= config.val_images:
        raise ConfigError(f"{imgs.shape[0]} images are too few for {config.val_images} "
                          "validation images")
    train_x = torch.from_numpy(imgs[:-config.val_images])
    val_x = torch.from_numpy(imgs[-config.val_images:])
    model = CAE(config.model)
    opt, sched = _optimizer_and_schedule(model.parameters(), config.learning_rate,
                                         config.epochs, "constant", 1.0)
    history, best, start_epoch = _restore(_resume_state(resume, KIND_CAE), model, opt, sched)
    train_dict = train_config_to_dict(config)
    for epoch in range(start_epoch, config.epochs):
        model.train()
        gen = _epoch_generator(config.seed, epoch)
        perm = torch.randperm(train_x.shape[0], generator=gen)
        total, count = 0.0, 0
        bar = _progress(range(0, perm.numel(), config.batch_size), progress,
                        desc=f"cae {epoch + 1}/{config.epochs}")
        for lo in bar:
            x = train_x[perm[lo:lo + config.batch_size]]
            loss = F.mse_loss(model(x), x)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * x.shape[0]
            count += x.shape[0]
        sched.step()
        model.eval()
        with torch.no_grad():
            recon = torch.cat([model(val_x[i:i + 500]) for i in range(0, val_x.shape[0], 500)])
            val_mse = float(F.mse_loss(recon, val_x))
            val_acc = float(((recon > 0.5) == (val_x > 0.5)).float().mean())
        row = {"epoch": epoch + 1, "train_mse": total / max(count, 1), "val_mse": val_mse,
               "val_pixel_accuracy": val_acc}
        history.append(row)
        is_best = not best or val_mse < best["val_mse"]
        if is_best:
            best = dict(row)
        provenance = Provenance.now(train_dict, command)
        resume_state = {"optimizer": opt.state_dict(), "epoch": epoch, "history": history,
                        "best": best}
        save_checkpoint(cae_checkpoint_dict(model, row, "", provenance, resume_state),
                        out / LAST_FILE)
        if is_best:
            save_checkpoint(cae_checkpoint_dict(model, best, "", provenance), out / MODEL_FILE)
        write_learning_curve(history, out, "CAE", [("MSE loss", ("train_mse", "val_mse")),
                                                   ("pixel accuracy", ("val_pixel_accuracy",))],
                             png=_plot_now(epoch, config.epochs, config.plot_every))
        if log_epochs:
            print(f"cae epoch {epoch + 1}: train {row['train_mse']:.5f} val {val_mse:.5f} "
                  f"acc {val_acc:.4f}", flush=True)
    if not (out / MODEL_FILE).is_file():
        raise CheckpointError(f"no epoch was trained into {out} (epochs={config.epochs})")
    _write_reconstructions(cae_from_dict(read_checkpoint(out / MODEL_FILE, kind=KIND_CAE)).model,
                           imgs[-min(4, config.val_images):], out / "reconstructions.png")
    return TrainResult(out_dir=out, model_path=out / MODEL_FILE, last_path=out / LAST_FILE,
                       history=history, best=best)


def _write_reconstructions(model: CAE, images: np.ndarray, path: Path) -> None:
    """Fig. 5-like PNG: held-out images (top row) and their reconstructions (bottom row),
    each row labelled, obstacles dark."""
    plt = pyplot()
    with torch.no_grad():
        recon = model(torch.from_numpy(images)).numpy()
    fig, axes = plt.subplots(2, images.shape[0], figsize=(2.4 * images.shape[0] + 0.6, 5.4),
                             squeeze=False)
    for i in range(images.shape[0]):
        for row, img in enumerate((images[i], recon[i])):
            ax = axes[row][i]
            ax.imshow(img, origin="lower", cmap="gray_r", vmin=0, vmax=1)
            ax.set_xticks([])
            ax.set_yticks([])
    axes[0][0].set_ylabel("map image (input)", fontsize=9)
    axes[1][0].set_ylabel("CAE reconstruction", fontsize=9)
    fig.suptitle("CAE: held-out map images and their reconstructions from the 108-number code",
                 fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.95))
    save_figure(fig, path, dpi=100)


# --------------------------------------------------------------------------------------------
# LSTM data


class MapSamplesLike(Protocol):
    """What training needs of one map's samples (``dataset.MapSamples`` fits)."""

    occupancy: OccupancyMap
    starts: np.ndarray
    goals: np.ndarray
    paths: np.ndarray


def mirror_image(image: np.ndarray) -> np.ndarray:
    """An image ``[..., N, N]`` (rows = y) mirrored across y = -x: ``image[::-1, ::-1].T``."""
    return SYMMETRY["mirror_y_neg_x"].image(image)


def mirror_points(points: np.ndarray) -> np.ndarray:
    """Points ``[..., 2]`` (network frame) mirrored across y = -x: ``(x, y) -> (-y, -x)``."""
    return SYMMETRY["mirror_y_neg_x"].points(points)


def clearance_field(image: np.ndarray) -> np.ndarray:
    """Signed clearance float32 ``[N, N]`` of a network image (network units per cell).

    Positive in free cells (distance from the cell centre to the nearest blocked cell's edge
    or the map's border, approximately: outside the map counts as blocked, as in the exact
    check), negative inside obstacles.
    """
    blocked = np.asarray(image) > 0.5
    cell = 2.0 / blocked.shape[0]
    ringed = np.pad(blocked, 1, constant_values=True)
    outside = ndimage.distance_transform_edt(~ringed)[1:-1, 1:-1] - 0.5
    inside = ndimage.distance_transform_edt(blocked) - 0.5 if blocked.any() else 0.0
    return (np.where(blocked, -inside, outside) * cell).astype(np.float32)


@dataclass(frozen=True, eq=False)
class LSTMData:
    """Training and validation tensors of the LSTM (network frame).

    Attributes:
        images: float32 ``[M, 100, 100]`` map images (the originals, then one block of
            transformed copies per augmentation symmetry).
        image_tensor: ``images`` as a tensor (shares their memory on the CPU; on the training
            device), the local view's input.
        codes: float32 ``[M, 108]`` their CAE codes.
        clearance: float32 ``[M, 1, 100, 100]`` signed clearance fields.
        map_index: int64 ``[N]`` map of each training path.
        paths: float32 ``[N, T_max + extra_goal_steps, 2]`` training paths, padded by
            repeating the goal.
        lengths: int64 ``[N]`` nodes per path (start and goal included).
        val: per original map, the held-out ``(starts [V, 2], goals [V, 2], paths [V, T, 2])``
            in the network frame.
        val_free: per original map, the ``(starts [W, 2], goals [W, 2])`` (network frame) whose
            recalled paths give the collision-free rate: the held-out pairs, then
            ``val_cross_queries`` cross pairs.
        occupancies: per original map, the full-resolution map (validation checks).
        frames: per original map, its network frame.
    """

    images: np.ndarray
    image_tensor: torch.Tensor
    codes: torch.Tensor
    clearance: torch.Tensor
    map_index: torch.Tensor
    paths: torch.Tensor
    lengths: torch.Tensor
    val: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    val_free: list[tuple[np.ndarray, np.ndarray]]
    occupancies: list[OccupancyMap]
    frames: list[NetworkFrame]


def prepare_lstm_data(samples: Sequence[MapSamplesLike], cae: CAE,
                      config: LSTMTrainConfig) -> LSTMData:
    """Images, codes, paths (network frame) and the held-out split of every map.

    Raises:
        ValueError: a map without paths, or paths of the wrong shape.
    """
    if not samples:
        raise ValueError("no maps to train on")
    rng = np.random.default_rng(config.seed)
    images, train_paths, train_maps, val, val_free, occs, frames = [], [], [], [], [], [], []
    for m, ms in enumerate(samples):
        paths_m = np.asarray(ms.paths, dtype=np.float64)
        if paths_m.ndim != 3 or paths_m.shape[2] != 2 or paths_m.shape[1] < 2:
            raise ValueError(f"map {m}: paths must be [N, T >= 2, 2], got {paths_m.shape}")
        n = paths_m.shape[0]
        if n < 2:
            raise ValueError(f"map {m}: needs at least 2 paths, has {n}")
        frame = NetworkFrame.for_map(ms.occupancy)
        frames.append(frame)
        occs.append(ms.occupancy)
        images.append(frame.image(ms.occupancy.blocked(config.blocking)))
        net = frame.world_to_net(paths_m)
        order = rng.permutation(n)
        n_val = min(config.val_max_queries, max(1, int(round(n * config.val_fraction))))
        v, t = order[:n_val], order[n_val:]
        val.append((net[v, 0].copy(), net[v, -1].copy(), net[v].copy()))
        # Own generator: the cross pairs leave the split (and the paths trained on) unchanged.
        val_free.append(_free_rate_queries(net[v, 0], net[v, -1], config.val_cross_queries,
                                           np.random.default_rng([config.seed, m, 1])))
        train_paths.append(net[t])
        train_maps.append(np.full(t.size, m))
    n_maps = len(samples)
    for k, sym in enumerate(config.symmetries, start=1):
        images += [sym.image(img) for img in images[:n_maps]]
        train_paths += [sym.points(p) for p in train_paths[:n_maps]]
        train_maps += [tm + k * n_maps for tm in train_maps[:n_maps]]
    t_max = max(p.shape[1] for p in train_paths) + config.extra_goal_steps
    padded, lengths = [], []
    for p in train_paths:
        pad = np.repeat(p[:, -1:], t_max - p.shape[1], axis=1)
        padded.append(np.concatenate([p, pad], axis=1))
        lengths.append(np.full(p.shape[0], p.shape[1]))
    # C-contiguous: the local view indexes the flattened images every step (a strided array
    # would be copied whole each time).
    image_arr = np.ascontiguousarray(np.stack(images), dtype=np.float32)
    with torch.no_grad():
        codes = cae.eval().encode(torch.from_numpy(image_arr)).float()
    clearance = torch.from_numpy(np.stack([clearance_field(i) for i in image_arr])[:, None])
    return LSTMData(images=image_arr, image_tensor=torch.from_numpy(image_arr), codes=codes,
                    clearance=clearance,
                    map_index=torch.from_numpy(np.concatenate(train_maps).astype(np.int64)),
                    paths=torch.from_numpy(np.concatenate(padded).astype(np.float32)),
                    lengths=torch.from_numpy(np.concatenate(lengths).astype(np.int64)),
                    val=val, val_free=val_free, occupancies=occs, frames=frames)


def _free_rate_queries(starts: np.ndarray, goals: np.ndarray, cross: int,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The held-out pairs ``[V, 2]`` and ``cross`` pairs of a start with another pair's goal.

    Starts and goals are drawn independently (Cs and Cg, or free points anywhere), so a start
    with another query's goal is a query of the same distribution.
    """
    v = starts.shape[0]
    if cross == 0 or v < 2:
        return starts.copy(), goals.copy()
    i = rng.integers(0, v, cross)
    j = (i + rng.integers(1, v, cross)) % v                      # another query's goal
    return np.concatenate([starts, starts[i]]), np.concatenate([goals, goals[j]])


# --------------------------------------------------------------------------------------------
# LSTM training


def _collision_term(pred: torch.Tensor, starts: torch.Tensor, mask: torch.Tensor,
                    fields: torch.Tensor, margin: float, samples: int) -> torch.Tensor:
    """Mean hinge ``relu(margin - clearance)`` over points along the recalled segments.

    Args:
        pred: ``[B, S, 2]`` recalled nodes; starts ``[B, 2]``; mask bool ``[B, S]``.
        fields: ``[B, 1, N, N]`` clearance fields of each query's map.
    """
    nodes = torch.cat([starts[:, None], pred], dim=1)
    t = (torch.arange(samples, dtype=pred.dtype, device=pred.device) + 1) / samples  # (0, 1]
    a, b = nodes[:, :-1, None], nodes[:, 1:, None]                        # [B, S, 1, 2]
    pts = a + (b - a) * t[None, None, :, None]                            # [B, S, K, 2]
    grid = pts.reshape(pts.shape[0], -1, 1, 2)
    clear = F.grid_sample(fields, grid, mode="bilinear", padding_mode="border",
                          align_corners=False)[:, 0, :, 0].reshape(pts.shape[:3])
    outside = F.relu(pts.abs() - 1.0).sum(-1)
    hinge = F.relu(margin - clear) + outside
    w = mask[..., None].to(pred.dtype).expand_as(hinge)
    return (hinge * w).sum() / w.sum().clamp_min(1.0)


def _batch_codes(data: LSTMData, maps: torch.Tensor, encoder: CAE | None) -> torch.Tensor:
    """Codes ``[B, 108]`` of the maps ``maps [B]``: stored, or encoded now (with gradients)
    by a fine-tuned ``encoder`` from ``data.images`` (each distinct map encoded once)."""
    if encoder is None:
        return data.codes[maps]
    unique, inverse = torch.unique(maps, return_inverse=True)
    device = next(encoder.parameters()).device
    images = torch.from_numpy(data.images[unique.cpu().numpy()]).to(device)
    return encoder.encode(images)[inverse]


_LOSER_SHARE = 0.05
"""Relaxed winner-takes-all: weight of the mean error of all hypotheses, next to the winner's."""


def lstm_loss(lstm: PathLSTM, data: LSTMData, idx: torch.Tensor, config: LSTMTrainConfig,
              tf_prob: float, gen: torch.Generator | None, encoder: CAE | None = None
              ) -> tuple[torch.Tensor, dict[str, float]]:
    """Closed-loop loss of the training paths ``idx``: accumulated squared node error (+ terms).

    ``encoder``: the CAE being fine-tuned (codes computed from the images, with gradients), or
    None for the stored codes. Random draws are made on the CPU with ``gen``, then moved to the
    data's device. Returns the loss and its parts (``node_mse``, ``collision``).
    """
    device = data.paths.device
    idx = idx.to(device)
    lengths = data.lengths[idx]
    extra = config.extra_goal_steps
    steps = int(lengths.max()) - 1 + extra
    paths = data.paths[idx, :steps + 1]
    codes = _batch_codes(data, data.map_index[idx], encoder)
    starts, targets = paths[:, 0], paths[:, 1:]
    goals = paths[torch.arange(paths.shape[0], device=device), lengths - 1]
    mask = torch.arange(steps, device=device)[None, :] < (lengths[:, None] - 1 + extra)  # [B, S]
    teacher = teacher_mask = noise = None
    if tf_prob > 0:
        teacher = targets
        teacher_mask = (torch.rand(mask.shape, generator=gen) < tf_prob).to(device)
    if config.feedback_noise_std > 0:
        noise = (torch.randn(targets.shape, generator=gen)
                 * config.feedback_noise_std).to(device)
    multi = lstm.config.hypotheses > 1
    pred, points, scores = lstm.rollout_hypotheses(
        codes, starts, goals, steps, teacher=teacher, teacher_mask=teacher_mask,
        feedback_noise=noise, detach_feedback=config.detach_feedback,
        choose_by=targets if multi else None, images=data.image_tensor,
        image_index=data.map_index[idx])
    sq = ((pred - targets) ** 2).sum(-1)
    node_mse = (sq * mask).sum() / mask.sum().clamp_min(1)
    loss = node_mse
    parts = {"node_mse": float(node_mse.detach())}
    if multi:
        # Relaxed winner-takes-all: the losers get a small share, so none is left untrained.
        all_sq = ((points - targets[:, :, None]) ** 2).sum(-1)                  # [B, S, K]
        loss = loss + _LOSER_SHARE * (all_sq.mean(-1) * mask).sum() / mask.sum().clamp_min(1)
        winner = all_sq.detach().argmin(-1)                                     # [B, S]
        ce = F.cross_entropy(scores.reshape(-1, scores.shape[-1]), winner.reshape(-1),
                             reduction="none").reshape(winner.shape)
        score_loss = (ce * mask).sum() / mask.sum().clamp_min(1)
        loss = loss + config.score_weight * score_loss
        parts["score_ce"] = float(score_loss.detach())
    if config.collision_weight > 0:
        fields = data.clearance[data.map_index[idx]]
        col = _collision_term(pred, starts, mask, fields, config.collision_margin,
                              config.collision_samples)
        loss = loss + config.collision_weight * col
        parts["collision"] = float(col.detach())
    return loss, parts


def validate_lstm(model: PathModel, data: LSTMData, config: LSTMTrainConfig) -> dict[str, float]:
    """Closed-loop node error and collision-free rate on the held-out queries.

    ``val_node_error``: mean distance (network units) between the nodes recalled for the
    expert's node count and the expert's nodes; ``val_free_rate``: share of recalled paths
    (recall as deployed, goal joined) that touch no blocked cell of the full-resolution map;
    ``val_min_free_rate``: the worst map's collision-free rate; ``val_reached_rate``: share that
    came within the goal threshold. The rates are over ``data.val_free`` (the held-out pairs,
    and the cross pairs of ``val_cross_queries``).
    """
    from lstm_planner_core.evaluate import paths_free_world
    lstm = model.lstm.eval()
    device = data.codes.device
    recaller = Recaller(model, config.recall)
    errs, free, reached = [], [], []
    for m, (starts, goals, paths) in enumerate(data.val):
        steps = paths.shape[1] - 1
        with torch.no_grad():
            codes = data.codes[m:m + 1].expand(starts.shape[0], -1)
            pred = lstm.rollout(codes, torch.from_numpy(starts).float().to(device),
                                torch.from_numpy(goals).float().to(device),
                                steps, images=data.image_tensor[m:m + 1]
                                ).double().cpu().numpy()
        errs.append(np.linalg.norm(pred - paths[:, 1:], axis=-1).mean(axis=1))
        free_starts, free_goals = data.val_free[m]
        context = recaller.context(code=data.codes[m].cpu().numpy(), image=data.images[m])
        res = recaller.recall_batch(free_starts, free_goals, contexts=context)
        world = data.frames[m].net_to_world(res.paths)
        free.append(paths_free_world(data.occupancies[m], world, res.lengths, config.blocking))
        reached.append(res.reached_goal)
    return {"val_node_error": float(np.concatenate(errs).mean()),
            "val_free_rate": float(np.concatenate(free).mean()),
            "val_min_free_rate": float(min(f.mean() for f in free)),
            "val_reached_rate": float(np.concatenate(reached).mean())}


def _data_to(data: LSTMData, device: torch.device) -> LSTMData:
    """``data`` with its tensors on ``device`` (the same object's tensors on the CPU)."""
    return dataclasses.replace(data, image_tensor=data.image_tensor.to(device),
                               codes=data.codes.to(device),
                               clearance=data.clearance.to(device),
                               map_index=data.map_index.to(device),
                               paths=data.paths.to(device), lengths=data.lengths.to(device))


def _encode_all(cae: CAE, images: np.ndarray, chunk: int = 500) -> torch.Tensor:
    """Codes float32 ``[M, 108]`` of images ``[M, 100, 100]`` (no gradients, CAE's device)."""
    device = next(cae.parameters()).device
    with torch.no_grad():
        return torch.cat([cae.encode(torch.from_numpy(images[i:i + chunk]).to(device)).float()
                          for i in range(0, images.shape[0], chunk)])


def finetuned_cae_dict(cae: CAE, base: dict[str, Any], data_manifest: str) -> dict[str, Any]:
    """The CAE checkpoint dict ``base`` with the fine-tuned weights of ``cae``.

    Its config and provenance (the CAE's own training) are kept; ``metrics`` gains
    ``finetuned_with_lstm: True`` and ``data_manifest`` names the LSTM data it was tuned on.
    """
    out = {k: v for k, v in base.items() if k != "resume"}
    out["state_dict"] = {k: v.detach().cpu().clone() for k, v in cae.state_dict().items()}
    out["metrics"] = {**dict(base.get("metrics", {})), "finetuned_with_lstm": True}
    out["data_manifest"] = data_manifest
    return out


def _better(row: dict[str, float], best: dict[str, float]) -> bool:
    if not best:
        return True
    if row["val_free_rate"] != best["val_free_rate"]:
        return row["val_free_rate"] > best["val_free_rate"]
    return row["val_node_error"] < best["val_node_error"]


class OneProcess:
    """The training loop's parallel hooks for one process (the default).

    :class:`lstm_planner_core.training_ddp.DDPContext` has the same members for
    torch.distributed: ``prepare`` wraps the trained modules, ``loss`` computes a global
    batch's loss (each rank its share), ``is_writer`` says which process writes files and
    ``barrier`` waits for the others.
    """

    is_writer = True

    def prepare(self, lstm: PathLSTM, encoder: CAE | None) -> None:
        """Nothing to wrap in one process."""

    def loss(self, lstm: PathLSTM, encoder: CAE | None, data: LSTMData, idx: torch.Tensor,
             config: LSTMTrainConfig, tf_prob: float, gen: torch.Generator
             ) -> tuple[torch.Tensor, dict[str, float]]:
        """The loss of the batch ``idx`` and its parts (:func:`lstm_loss`)."""
        return lstm_loss(lstm, data, idx, config, tf_prob, gen, encoder)

    def barrier(self) -> None:
        """Nothing to wait for in one process."""


def train_lstm(samples: Sequence[MapSamplesLike], cae_checkpoint: dict[str, Any],
               config: LSTMTrainConfig, out_dir: str | Path,
               resume: str | Path | None = None, data_manifest: str = "",
               progress: bool = True, command: str | None = None,
               log_epochs: bool = True, init: str | Path | None = None,
               parallel: OneProcess | None = None) -> TrainResult:
    """Train the path LSTM in closed loop on the maps' expert paths.

    Args:
        samples: per map its occupancy and expert paths (``dataset.load_dataset``).
        cae_checkpoint: the CAE's checkpoint dict (:func:`checkpoint.read_checkpoint`); it is
            embedded in every LSTM checkpoint. On resume the embedded one is used.
        config: the recipe.
        out_dir: the run's directory (created).
        resume: a ``last.pt`` to continue from.
        data_manifest: the dataset's manifest hash, recorded (and checked on resume).
        progress: tqdm bars.
        command: the command line recorded in the checkpoints.
        log_epochs: print one line of figures per epoch (the run's log).
        init: fine-tune: start from the weights of this LSTM checkpoint (a ``model.pt`` of the
            same architecture, or one the recipe changes as
            :func:`~lstm_planner_core.networks.carry_weights` allows) with a fresh optimiser
            and schedule; ignored on resume (the resumed run started from it already).
        parallel: the parallel hooks (default :class:`OneProcess`); for torch.distributed use
            :func:`lstm_planner_core.training_ddp.train_lstm_ddp`. Only the writer process
            validates and writes checkpoints, curves and the log.

    Raises:
        CheckpointError: an unusable CAE / resume / init checkpoint, or resuming on other
            data.
        ConfigError: ``init`` has another architecture than ``config.model`` (beyond what
            :func:`~lstm_planner_core.networks.carry_weights` allows).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    par = parallel or OneProcess()
    set_torch_threads(config.num_threads)
    device = resolve_device(config.device)
    _seed_all(config.seed, device)
    state = _resume_state(resume, KIND_LSTM)
    if state is not None:
        if state.get("data_manifest", "") != data_manifest:
            raise CheckpointError(f"{resume} was trained on data {state.get('data_manifest')!r},"
                                  f" not {data_manifest!r}")
        cae_checkpoint = state["cae"]
    cae = cae_from_dict(cae_checkpoint).model
    if cae.config.code_size != config.model.code_size:
        raise ConfigError(f"the CAE makes {cae.config.code_size}-d codes, the LSTM config "
                          f"expects {config.model.code_size}")
    data = _data_to(prepare_lstm_data(samples, cae, config), device)
    lstm = PathLSTM(config.model)
    if init is not None and state is None:
        start = read_checkpoint(init, "cpu", kind=KIND_LSTM)
        lstm.load_state_dict(carry_weights(
            start["state_dict"], config_from_dict(PathLSTMConfig, start["config"]),
            config.model))
    lstm = lstm.to(device)
    encoder = cae.to(device) if config.finetune_encoder else None
    groups: list[dict[str, Any]] = [{"params": list(lstm.parameters())}]
    if encoder is not None:
        groups.append({"params": list(encoder.encoder.parameters()),
                       "lr": config.encoder_learning_rate})
    trained = [p for g in groups for p in g["params"]]
    par.prepare(lstm, encoder)
    opt, sched = _optimizer_and_schedule(groups, config.learning_rate,
                                         config.epochs, config.lr_schedule, config.min_lr_factor)
    history, best, start_epoch = _restore(state, lstm, opt, sched)
    train_dict = train_config_to_dict(config)
    n = data.paths.shape[0]
    for epoch in range(start_epoch, config.epochs):
        lstm.train()
        gen = _epoch_generator(config.seed, epoch)
        tf_prob = config.teacher_forcing(epoch)
        perm = torch.randperm(n, generator=gen)
        sums: dict[str, float] = {}
        batches = 0
        bar = _progress(range(0, n, config.batch_size), progress,
                        desc=f"lstm {epoch + 1}/{config.epochs}")
        for lo in bar:
            loss, parts = par.loss(lstm, encoder, data, perm[lo:lo + config.batch_size],
                                   config, tf_prob, gen)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(trained, config.grad_clip)
            opt.step()
            for key, value in parts.items():
                sums[key] = sums.get(key, 0.0) + value
            batches += 1
        lr = float(opt.param_groups[0]["lr"])
        sched.step()
        if encoder is not None:
            data = dataclasses.replace(data, codes=_encode_all(encoder, data.images))
            cae_checkpoint = finetuned_cae_dict(encoder, cae_checkpoint, data_manifest)
        if not par.is_writer:
            continue
        model = PathModel(cae=cae, lstm=lstm.eval(), metrics={}, data_manifest=data_manifest,
                          provenance=Provenance())
        row = {"epoch": epoch + 1, "lr": lr, "teacher_forcing": tf_prob}
        row.update({f"train_{k}": v / max(batches, 1) for k, v in sums.items()})
        row.update(validate_lstm(model, data, config))
        history.append(row)
        is_best = _better(row, best)
        if is_best:
            best = dict(row)
        provenance = Provenance.now(train_dict, command)
        resume_state = {"optimizer": opt.state_dict(), "epoch": epoch, "history": history,
                        "best": best}
        save_checkpoint(lstm_checkpoint_dict(lstm, cae_checkpoint, row, data_manifest,
                                             provenance, resume_state), out / LAST_FILE)
        if is_best:
            save_checkpoint(lstm_checkpoint_dict(lstm, cae_checkpoint, best, data_manifest,
                                                 provenance), out / MODEL_FILE)
        write_learning_curve(history, out, "path LSTM",
                             [("loss", ("train_node_mse", "train_collision")),
                              ("node error", ("val_node_error",)),
                              ("rate", ("val_free_rate", "val_min_free_rate",
                                        "val_reached_rate"))],
                             png=_plot_now(epoch, config.epochs, config.plot_every))
        if log_epochs:
            print(f"lstm epoch {epoch + 1}: " + " ".join(
                f"{k} {v:.5g}" for k, v in row.items() if k != "epoch"), flush=True)
    par.barrier()  # the writer's last checkpoint is written before any process returns
    if par.is_writer and not (out / MODEL_FILE).is_file():
        raise CheckpointError(f"no epoch was trained into {out} (epochs={config.epochs})")
    return TrainResult(out_dir=out, model_path=out / MODEL_FILE, last_path=out / LAST_FILE,
                       history=history, best=best)


__all__ = ["CAETrainConfig", "LSTMTrainConfig", "TrainingRecipe", "TrainResult", "LSTMData",
           "load_recipe", "train_cae", "train_lstm", "prepare_lstm_data", "lstm_loss",
           "validate_lstm", "mirror_image", "mirror_points", "clearance_field", "cae_images",
           "finetuned_cae_dict", "resolve_device", "OneProcess",
           "train_config_from_dict", "train_config_to_dict", "write_learning_curve",
           "MapSamplesLike"]
