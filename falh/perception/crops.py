"""Tight crops c(m): the mask's bounding box, RGB not masked (the encoder sees the context the
reference code shows it, and the crop stays a plain image for any encoder)."""
from __future__ import annotations

import numpy as np

from falh.errors import FalhError


def mask_bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    """[x0, y0, x1, y1) of the mask's pixels."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        raise FalhError("cannot crop an empty mask")
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def tight_crop(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    x0, y0, x1, y1 = mask_bbox(mask)
    return np.ascontiguousarray(rgb[y0:y1, x0:x1])


def box_to_pixels(box: np.ndarray, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """Round a float box to integer pixel bounds clipped to the image (may come out empty)."""
    height, width = shape
    x0 = int(np.clip(np.floor(box[0]), 0, width))
    y0 = int(np.clip(np.floor(box[1]), 0, height))
    x1 = int(np.clip(np.ceil(box[2]), 0, width))
    y1 = int(np.clip(np.ceil(box[3]), 0, height))
    return x0, y0, x1, y1
