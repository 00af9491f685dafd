"""Tight crops c(m): the mask's bounding box (small masks optionally with a margin of
surroundings), RGB not masked (the encoder sees the context the reference code shows it, and
the crop stays a plain image for any encoder)."""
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


def crop_box(mask: np.ndarray, context: float = 0.0, context_below_px: int = 0) -> tuple[int, int, int, int]:
    """[x0, y0, x1, y1) of the mask's crop: its box; a mask whose long side is under
    context_below_px gets context x that side of surroundings on every side (clipped to the
    image): a 20 px object upscaled alone to the encoder's input is a blur, and its support tells
    what it is."""
    x0, y0, x1, y1 = mask_bbox(mask)
    side = max(x1 - x0, y1 - y0)
    if context > 0 and side < context_below_px:
        pad = int(round(context * side))
        height, width = mask.shape
        x0, y0, x1, y1 = max(0, x0 - pad), max(0, y0 - pad), min(width, x1 + pad), min(height, y1 + pad)
    return x0, y0, x1, y1


def _checked_box(rgb: np.ndarray, mask: np.ndarray, context: float, context_below_px: int,
                 scale: int) -> tuple[int, int, int, int]:
    """The mask's crop_box (mask pixels), once rgb is known to be the view at scale x its size."""
    if rgb.shape[:2] != (scale * mask.shape[0], scale * mask.shape[1]):
        raise FalhError(f"crop source {rgb.shape[:2]} is not {scale} x the mask's {mask.shape}")
    return crop_box(mask, context, context_below_px)


def tight_crop(rgb: np.ndarray, mask: np.ndarray, context: float = 0.0, context_below_px: int = 0,
               scale: int = 1) -> np.ndarray:
    """The mask's crop_box cut from rgb, which may be the same view at `scale` times the mask's
    size (a detail image: the same box, more pixels)."""
    x0, y0, x1, y1 = _checked_box(rgb, mask, context, context_below_px, scale)
    return np.ascontiguousarray(rgb[scale * y0:scale * y1, scale * x0:scale * x1])


def dimmed_crop(rgb: np.ndarray, mask: np.ndarray, dim: float, context: float = 0.0, context_below_px: int = 0,
                scale: int = 1) -> np.ndarray:
    """tight_crop with the box's pixels off the mask scaled by dim: the same surroundings, darker,
    so the encoder is told which of the box's things the mask is."""
    x0, y0, x1, y1 = _checked_box(rgb, mask, context, context_below_px, scale)
    crop = rgb[scale * y0:scale * y1, scale * x0:scale * x1].astype(np.float32)
    on_mask = mask[y0:y1, x0:x1]
    if scale > 1:
        on_mask = np.repeat(np.repeat(on_mask, scale, axis=0), scale, axis=1)
    crop[~on_mask] *= dim
    return crop.astype(rgb.dtype)


def box_to_pixels(box: np.ndarray, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """Round a float box to integer pixel bounds clipped to the image (may come out empty)."""
    height, width = shape
    x0 = int(np.clip(np.floor(box[0]), 0, width))
    y0 = int(np.clip(np.floor(box[1]), 0, height))
    x1 = int(np.clip(np.ceil(box[2]), 0, width))
    y1 = int(np.clip(np.ceil(box[3]), 0, height))
    return x0, y0, x1, y1
