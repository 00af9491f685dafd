"""Backend interfaces of the perception front end, and the registries that name them.

Keep these narrow: the learned models of issue 5 (prompt-free detector, box-guided SAM,
FastSAM-like segmenter, CLIP-like encoders) must drop in behind them unchanged.
Factories are called as `factory(config: PerceptionConfig)`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.registry import Registry

# Encoders promise unit-norm output; float32 round-off stays well inside this.
NORM_TOLERANCE = 1e-3


@dataclass(frozen=True)
class BoxSet:
    """Boxes (N, 4) as pixel [x0, y0, x1, y1] (x1, y1 exclusive) with scores (N,)."""

    boxes: np.ndarray
    scores: np.ndarray

    def __post_init__(self) -> None:
        boxes = np.asarray(self.boxes, dtype=np.float64).reshape(-1, 4)
        scores = np.asarray(self.scores, dtype=np.float64).reshape(-1)
        if len(boxes) != len(scores):
            raise FalhError(f"BoxSet: {len(boxes)} boxes but {len(scores)} scores")
        if not (np.all(np.isfinite(boxes)) and np.all(np.isfinite(scores))):
            raise FalhError("BoxSet: boxes and scores must be finite")
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "scores", scores)

    def __len__(self) -> int:
        return len(self.scores)

    @staticmethod
    def empty() -> "BoxSet":
        return BoxSet(np.zeros((0, 4)), np.zeros(0))


@dataclass(frozen=True)
class MaskSet:
    """Boolean masks (N, H, W) with per-mask scores (N,) (1.0 where a backend has none)."""

    masks: np.ndarray
    scores: np.ndarray

    def __len__(self) -> int:
        return len(self.scores)


def check_masks(masks: np.ndarray, shape: tuple[int, int], who: str) -> np.ndarray:
    arr = np.asarray(masks)
    if arr.ndim != 3 or arr.shape[1:] != shape or arr.dtype != np.bool_:
        raise FalhError(f"{who}: expected bool masks (N, {shape[0]}, {shape[1]}), got {arr.shape} {arr.dtype}")
    return arr


def check_features(features: np.ndarray, count: int, dim: int, who: str) -> np.ndarray:
    """Refuse encoder output that would silently corrupt similarity scores."""
    arr = np.asarray(features)
    if arr.shape != (count, dim) or arr.dtype != np.float32:
        raise FalhError(f"{who}: expected float32 features ({count}, {dim}), got {arr.shape} {arr.dtype}")
    if not np.all(np.isfinite(arr)):
        raise FalhError(f"{who}: features contain NaN or inf")
    if count and not np.allclose(np.linalg.norm(arr, axis=1), 1.0, atol=NORM_TOLERANCE):
        raise FalhError(f"{who}: features are not L2-normalised")
    return arr


@runtime_checkable
class BoxProposer(Protocol):
    """Class-agnostic (prompt-free) box proposals, e.g. MAVL."""

    def propose(self, frame: RGBDFrame) -> BoxSet: ...


@runtime_checkable
class BoxGuidedSegmenter(Protocol):
    """One mask per box, e.g. EfficientViT-SAM with box prompts."""

    def segment_boxes(self, frame: RGBDFrame, boxes: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class FullImageSegmenter(Protocol):
    """Class-agnostic masks over the whole image, e.g. FastSAM. A segmenter may also offer
    `object_map(frame) -> (H, W) float32 p(object)`; the pipeline then weighs each mask's
    feature by its object prior (PerceptionPipeline.object_priors)."""

    def segment(self, frame: RGBDFrame) -> MaskSet: ...


@runtime_checkable
class ImageEncoder(Protocol):
    """Crops (list of (h, w, 3) uint8) -> (N, dim) float32 unit vectors in the shared space."""

    dim: int

    def encode_images(self, crops: Sequence[np.ndarray]) -> np.ndarray: ...


@runtime_checkable
class TextEncoder(Protocol):
    """Texts -> (N, dim) float32 unit vectors in the image encoder's space."""

    dim: int

    def encode_texts(self, texts: Sequence[str]) -> np.ndarray: ...


@runtime_checkable
class OpenVocabDetector(Protocol):
    """Text-prompted boxes with confidences in [0, 1], e.g. an OWL/GroundingDINO-class model."""

    def detect(self, frame: RGBDFrame, text: str) -> BoxSet: ...


BOX_PROPOSERS: Registry[BoxProposer] = Registry("box proposer")
BOX_SEGMENTERS: Registry[BoxGuidedSegmenter] = Registry("box-guided segmenter")
FULL_SEGMENTERS: Registry[FullImageSegmenter] = Registry("full-image segmenter")
IMAGE_ENCODERS: Registry[ImageEncoder] = Registry("image encoder")
TEXT_ENCODERS: Registry[TextEncoder] = Registry("text encoder")
DETECTORS: Registry[OpenVocabDetector] = Registry("open-vocabulary detector")
