"""The 8 symmetries of the square (dihedral group D4) on network-frame images and points.

The network frame is ``[-1, 1]^2`` seen as a ``N x N`` image with rows = y (row 0 at the
smallest y) and cols = x (:mod:`lstm_planner_core.frames`). Its cells are symmetric about the
origin, so every symmetry of the square maps the grid onto itself cell by cell: a polyline is
collision-free on an image exactly when its transformed polyline is collision-free on the
transformed image. Each symmetry is a signed permutation of the coordinates::

    (x, y) -> (sign_x * p[0], sign_y * p[1]),  p = (y, x) if swap else (x, y)

and transforms an image by a transpose (``swap``) and flips of the columns (``sign_x < 0``) and
rows (``sign_y < 0``). Training uses them as augmentations (``LSTMTrainConfig.augment``):
``mirror_y_neg_x`` is the mirror across y = -x that keeps the paper's start region Cs and goal
region Cg in place; ``dihedral`` is all 7 non-identity symmetries (for start and goal anywhere).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SquareSymmetry:
    """One symmetry of the square ``[-1, 1]^2`` (see the module docstring).

    Attributes:
        name: e.g. ``rot90`` (counter-clockwise) or ``mirror_y_neg_x``.
        swap: exchange x and y first.
        sign_x, sign_y: then negate the new x / y when -1 (each +1 or -1).
    """

    name: str
    swap: bool
    sign_x: int
    sign_y: int

    def __post_init__(self) -> None:
        if self.sign_x not in (-1, 1) or self.sign_y not in (-1, 1):
            raise ValueError(f"signs must be +1 or -1, got {self.sign_x}, {self.sign_y}")

    def points(self, points: np.ndarray) -> np.ndarray:
        """Transformed points ``[..., 2]`` (network frame; same dtype as the input)."""
        p = np.asarray(points)
        if p.ndim == 0 or p.shape[-1] != 2:
            raise ValueError(f"points must have shape [..., 2], got {p.shape}")
        x, y = (p[..., 1], p[..., 0]) if self.swap else (p[..., 0], p[..., 1])
        return np.stack([self.sign_x * x, self.sign_y * y], axis=-1).astype(p.dtype, copy=False)

    def image(self, image: np.ndarray) -> np.ndarray:
        """Transformed images ``[..., N, N]`` (rows = y; a contiguous copy, same dtype)."""
        img = np.asarray(image)
        if img.ndim < 2 or img.shape[-1] != img.shape[-2]:
            raise ValueError(f"images must be square [..., N, N], got {img.shape}")
        if self.swap:
            img = np.swapaxes(img, -1, -2)
        if self.sign_x < 0:
            img = img[..., :, ::-1]
        if self.sign_y < 0:
            img = img[..., ::-1, :]
        return np.ascontiguousarray(img)

    def inverse(self) -> "SquareSymmetry":
        """The symmetry that undoes this one."""
        if not self.swap:
            return self
        return _BY_SIGNS[(True, self.sign_y, self.sign_x)]


SYMMETRIES: tuple[SquareSymmetry, ...] = (
    SquareSymmetry("identity", False, 1, 1),
    SquareSymmetry("rot90", True, -1, 1),
    SquareSymmetry("rot180", False, -1, -1),
    SquareSymmetry("rot270", True, 1, -1),
    SquareSymmetry("flip_x", False, -1, 1),
    SquareSymmetry("flip_y", False, 1, -1),
    SquareSymmetry("mirror_y_x", True, 1, 1),
    SquareSymmetry("mirror_y_neg_x", True, -1, -1),
)
"""All 8, the identity first."""

_BY_SIGNS = {(s.swap, s.sign_x, s.sign_y): s for s in SYMMETRIES}
SYMMETRY = {s.name: s for s in SYMMETRIES}
"""The symmetries by name."""

AUGMENTATIONS: dict[str, tuple[SquareSymmetry, ...]] = {
    "none": (),
    "mirror_y_neg_x": (SYMMETRY["mirror_y_neg_x"],),
    "dihedral": SYMMETRIES[1:],
}
"""The augmentation choices: the non-identity symmetries each adds a copy of the data for."""


def augmentation(name: str) -> tuple[SquareSymmetry, ...]:
    """The symmetries of augmentation ``name`` (:data:`AUGMENTATIONS`).

    Raises:
        ValueError: unknown name.
    """
    if name not in AUGMENTATIONS:
        raise ValueError(f"augment must be one of {tuple(AUGMENTATIONS)}, got {name!r}")
    return AUGMENTATIONS[name]


__all__ = ["SquareSymmetry", "SYMMETRIES", "SYMMETRY", "AUGMENTATIONS", "augmentation"]
