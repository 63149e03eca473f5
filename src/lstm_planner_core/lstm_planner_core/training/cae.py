"""CAE training (the paper's phase 1): random environment images, MSE reconstruction.

Thousands of random environment images from the paper's generator (cheap, cached in the run's
directory), Adam, mini-batch 200; every epoch validated on held-out images. The run ends with
a PNG of held-out images beside their reconstructions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from lstm_planner_core.checkpoint import (
    KIND_CAE,
    MODEL_FILE,
    CheckpointError,
    Provenance,
    cae_checkpoint_dict,
    cae_from_dict,
    read_checkpoint,
    save_checkpoint,
)
from lstm_planner_core.environments import generate_environment
from lstm_planner_core.networks import CAE, ConfigError, set_torch_threads
from lstm_planner_core.plotting import pyplot, save_figure
from lstm_planner_core.training.curves import _plot_now, _progress, write_learning_curve
from lstm_planner_core.training.recipe import CAETrainConfig, train_config_to_dict
from lstm_planner_core.training.runs import (
    LAST_FILE,
    TrainResult,
    _epoch_generator,
    _optimizer_and_schedule,
    _restore,
    _resume_state,
    _seed_all,
)

CAE_IMAGE_SEED_BASE = 10_000_000
"""Random CAE training maps use generator seeds from here on (far from dataset map seeds)."""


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


__all__ = ["CAE_IMAGE_SEED_BASE", "cae_images", "train_cae"]
