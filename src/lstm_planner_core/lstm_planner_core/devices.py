"""Torch device names in configs: ``cpu``, ``cuda``, ``cuda:N`` or ``auto``.

The one parser of the device names that the training recipes and the planner's config accept.
Checking a name needs no torch (the planner's config imports none); resolving ``auto`` does.
"""

from __future__ import annotations

import re

_DEVICE_PATTERN = re.compile(r"cpu|auto|cuda(:[0-9]+)?")


def valid_device(name: object) -> bool:
    """Whether ``name`` is ``cpu``, ``cuda``, ``cuda:N`` (N a non-negative integer) or
    ``auto``."""
    return isinstance(name, str) and _DEVICE_PATTERN.fullmatch(name) is not None


def device_name(name: str) -> str:
    """The torch device string of a config's ``device`` (``auto``: ``cuda`` when torch sees a
    CUDA device, else ``cpu``; every other name unchanged)."""
    if name != "auto":
        return name
    import torch  # only here: checking a name must not import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


__all__ = ["device_name", "valid_device"]
