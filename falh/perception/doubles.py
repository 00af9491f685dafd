"""Deterministic test doubles for every perception interface, registered under "test-*" names.

They are not models: they understand only flat colours from a fixed palette, which is exactly
enough to give unit tests, benches and CPU-only scenarios a known right answer ("red" text must
retrieve the red object's crop). The learned backends of issue 5 register beside them.
"""
from __future__ import annotations

import hashlib
from typing import Sequence

import cv2
import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.perception.crops import box_to_pixels
from falh.perception.interfaces import (
    BOX_PROPOSERS,
    BOX_SEGMENTERS,
    DETECTORS,
    FULL_SEGMENTERS,
    IMAGE_ENCODERS,
    TEXT_ENCODERS,
    BoxSet,
    MaskSet,
)

PALETTE: dict[str, tuple[int, int, int]] = {
    "red": (220, 30, 30),
    "green": (30, 180, 30),
    "blue": (30, 30, 220),
    "yellow": (230, 220, 30),
    "cyan": (30, 210, 220),
    "magenta": (210, 30, 210),
    "orange": (240, 140, 20),
    "white": (245, 245, 245),
    "gray": (128, 128, 128),
    "black": (15, 15, 15),
}
COLOR_NAMES = tuple(PALETTE)
_PALETTE_RGB = np.array([PALETTE[n] for n in COLOR_NAMES], dtype=np.int32)
# "Objects" are the saturated colours; white/gray/black play walls, floor and furniture.
OBJECT_COLORS = tuple(range(7))
# Depth jumps above 5 cm between neighbours separate surfaces of the same colour.
DEPTH_EDGE_M = 0.05
DETECTOR_CONFIDENCE = 0.9


def palette_index(rgb: np.ndarray) -> np.ndarray:
    """(H, W) index of the nearest palette colour per pixel."""
    diff = rgb.astype(np.int32)[..., None, :] - _PALETTE_RGB
    return np.argmin((diff * diff).sum(axis=-1), axis=-1)


def _depth_edges(depth: np.ndarray) -> np.ndarray:
    """Pixels on the far side of a depth jump: the nearer surface keeps its full extent."""
    edges = np.zeros(depth.shape, bool)
    with np.errstate(invalid="ignore"):
        dx = np.diff(depth, axis=1)
        dy = np.diff(depth, axis=0)
    edges[:, 1:] |= dx > DEPTH_EDGE_M
    edges[:, :-1] |= dx < -DEPTH_EDGE_M
    edges[1:, :] |= dy > DEPTH_EDGE_M
    edges[:-1, :] |= dy < -DEPTH_EDGE_M
    return edges


def color_components(frame: RGBDFrame, classes: Sequence[int], min_area: int) -> list[tuple[np.ndarray, int]]:
    """Connected regions of one palette colour, split at depth discontinuities."""
    index = palette_index(frame.rgb)
    edges = _depth_edges(frame.depth)
    found: list[tuple[np.ndarray, int]] = []
    for cls in classes:
        region = ((index == cls) & ~edges).astype(np.uint8)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(region, connectivity=4)
        for label in range(1, count):
            if stats[label, cv2.CC_STAT_AREA] >= min_area:
                found.append((labels == label, cls))
    return found


def _boxes_of(components: list[tuple[np.ndarray, int]], score: float) -> BoxSet:
    boxes = []
    for mask, _ in components:
        ys, xs = np.nonzero(mask)
        boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    return BoxSet(np.array(boxes, dtype=np.float64).reshape(-1, 4), np.full(len(boxes), score))


class ComponentBoxProposer:
    """Boxes around saturated-colour regions (the "objects")."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.min_area = config.min_mask_area_px

    def propose(self, frame: RGBDFrame) -> BoxSet:
        return _boxes_of(color_components(frame, OBJECT_COLORS, self.min_area), DETECTOR_CONFIDENCE)


class BoxFillSegmenter:
    """Inside each box, the pixels of the box's dominant object colour."""

    def __init__(self, config: PerceptionConfig) -> None:
        pass

    def segment_boxes(self, frame: RGBDFrame, boxes: np.ndarray) -> np.ndarray:
        index = palette_index(frame.rgb)
        masks = np.zeros((len(boxes), *frame.shape), bool)
        for i, box in enumerate(boxes):
            x0, y0, x1, y1 = box_to_pixels(box, frame.shape)
            patch = index[y0:y1, x0:x1]
            if patch.size == 0:
                continue
            counts = np.bincount(patch.ravel(), minlength=len(COLOR_NAMES))
            object_counts = counts[list(OBJECT_COLORS)]
            cls = int(np.argmax(object_counts)) if object_counts.any() else int(np.argmax(counts))
            masks[i, y0:y1, x0:x1] = patch == cls
        return masks


class ConnectedComponentsSegmenter:
    """Every palette-colour region (objects, walls, floor), like a class-agnostic segmenter."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.min_area = config.min_mask_area_px

    def segment(self, frame: RGBDFrame) -> MaskSet:
        comps = color_components(frame, range(len(COLOR_NAMES)), self.min_area)
        masks = np.stack([m for m, _ in comps]) if comps else np.zeros((0, *frame.shape), bool)
        return MaskSet(masks, np.ones(len(comps)))


def _hash_unit_vector(payload: bytes, dim: int, zero_first: int = 0) -> np.ndarray:
    seed = int.from_bytes(hashlib.sha256(payload).digest()[:8], "little")
    vec = np.random.default_rng(seed).standard_normal(dim)
    vec[:zero_first] = 0.0
    return (vec / np.linalg.norm(vec)).astype(np.float32)


def _check_dim(dim: int) -> None:
    if dim <= len(COLOR_NAMES):
        raise FalhError(f"perception.feature_dim: colour test encoders need > {len(COLOR_NAMES)}, got {dim}")


class ColorImageEncoder:
    """Crop -> its palette-colour histogram, embedded on the first len(PALETTE) axes."""

    def __init__(self, config: PerceptionConfig) -> None:
        _check_dim(config.feature_dim)
        self.dim = config.feature_dim

    def encode_images(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        out = np.zeros((len(crops), self.dim), np.float32)
        for i, crop in enumerate(crops):
            hist = np.bincount(palette_index(crop).ravel(), minlength=len(COLOR_NAMES)).astype(np.float32)
            out[i, : len(COLOR_NAMES)] = hist / np.linalg.norm(hist)
        return out


class ColorTextEncoder:
    """Colour words -> the same axes as ColorImageEncoder; other text -> a hash vector orthogonal
    to every colour (so "a chair" matches nothing)."""

    def __init__(self, config: PerceptionConfig) -> None:
        _check_dim(config.feature_dim)
        self.dim = config.feature_dim

    def encode_texts(self, texts: Sequence[str]) -> np.ndarray:
        out = np.zeros((len(texts), self.dim), np.float32)
        for i, text in enumerate(texts):
            words = colour_words(text)
            if words:
                out[i, [COLOR_NAMES.index(w) for w in words]] = 1.0
                out[i] /= np.linalg.norm(out[i])
            else:
                out[i] = _hash_unit_vector(text.encode(), self.dim, zero_first=len(COLOR_NAMES))
        return out


def colour_words(text: str) -> list[str]:
    tokens = {t.strip(".,;:!?'\"").lower() for t in text.split()}
    return [name for name in COLOR_NAMES if name in tokens]


class HashImageEncoder:
    """A crop's bytes -> a pseudo-random unit vector: identical crops match, others do not."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.dim = config.feature_dim

    def encode_images(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        if not crops:
            return np.zeros((0, self.dim), np.float32)
        return np.stack([_hash_unit_vector(repr(c.shape).encode() + c.tobytes(), self.dim) for c in crops])


class HashTextEncoder:
    def __init__(self, config: PerceptionConfig) -> None:
        self.dim = config.feature_dim

    def encode_texts(self, texts: Sequence[str]) -> np.ndarray:
        if not texts:
            return np.zeros((0, self.dim), np.float32)
        return np.stack([_hash_unit_vector(t.encode(), self.dim) for t in texts])


class ColorDetector:
    """Open-vocabulary detector double: boxes of the regions whose colour the text names."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.min_area = config.min_mask_area_px

    def detect(self, frame: RGBDFrame, text: str) -> BoxSet:
        classes = [COLOR_NAMES.index(w) for w in colour_words(text)]
        if not classes:
            return BoxSet.empty()
        return _boxes_of(color_components(frame, classes, self.min_area), DETECTOR_CONFIDENCE)


BOX_PROPOSERS.register("test-component-boxes", ComponentBoxProposer)
BOX_SEGMENTERS.register("test-box-fill", BoxFillSegmenter)
FULL_SEGMENTERS.register("test-connected-components", ConnectedComponentsSegmenter)
IMAGE_ENCODERS.register("test-color-encoder", ColorImageEncoder)
IMAGE_ENCODERS.register("test-hash-encoder", HashImageEncoder)
TEXT_ENCODERS.register("test-color-text-encoder", ColorTextEncoder)
TEXT_ENCODERS.register("test-hash-text-encoder", HashTextEncoder)
DETECTORS.register("test-color-detector", ColorDetector)
