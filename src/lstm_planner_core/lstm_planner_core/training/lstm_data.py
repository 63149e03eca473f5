"""The path LSTM's training data: every map's image, CAE code, clearance field and expert
paths in the network frame, the seeded held-out split, and the augmentation copies.

``mirror_augment`` / ``augment`` add every map and path under symmetries of the square
(:mod:`lstm_planner_core.symmetry`): the image is transformed alike and re-encoded by the CAE,
and a collision-free path stays collision-free (the grid maps onto itself cell by cell). The
held-out queries are never transformed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
import torch
from scipy import ndimage

from lstm_planner_core.frames import NetworkFrame
from lstm_planner_core.networks import CAE
from lstm_planner_core.occupancy_map import OccupancyMap
from lstm_planner_core.symmetry import SYMMETRY
from lstm_planner_core.training.recipe import LSTMTrainConfig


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


def _batch_codes(data: LSTMData, maps: torch.Tensor, encoder: CAE | None) -> torch.Tensor:
    """Codes ``[B, 108]`` of the maps ``maps [B]``: stored, or encoded now (with gradients)
    by a fine-tuned ``encoder`` from ``data.images`` (each distinct map encoded once)."""
    if encoder is None:
        return data.codes[maps]
    unique, inverse = torch.unique(maps, return_inverse=True)
    device = next(encoder.parameters()).device
    images = torch.from_numpy(data.images[unique.cpu().numpy()]).to(device)
    return encoder.encode(images)[inverse]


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


__all__ = ["LSTMData", "MapSamplesLike", "clearance_field", "mirror_image", "mirror_points",
           "prepare_lstm_data"]
