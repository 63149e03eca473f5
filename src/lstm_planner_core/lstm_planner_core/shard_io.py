"""Reproducible ``.npz`` bytes: the same arrays always give the same file, byte for byte.

``numpy.savez_compressed`` stamps every member of the zip archive with the current time, so two
builds of the same shard differ in a few header bytes. The dataset builder writes its shards
through :func:`npz_bytes` instead, which writes the same archive (one deflated ``KEY.npy``
member per array, zip64 forced, as numpy does) with a fixed timestamp; ``numpy.load`` reads it
unchanged. Identical datasets then have identical sha256 sums, whichever backend (process pool
or Ray) and however many workers built them.
"""

from __future__ import annotations

import io
import zipfile
from typing import Mapping

import numpy as np

# The earliest date a zip header can hold: a constant, so the bytes do not depend on the clock.
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """The compressed ``.npz`` archive of ``arrays`` (keys in the given order), as bytes.

    Raises:
        ValueError: an array of Python objects (pickling is never used).
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, mode="w", compression=zipfile.ZIP_DEFLATED,
                         allowZip64=True) as archive:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
    return buffer.getvalue()


__all__ = ["npz_bytes"]
