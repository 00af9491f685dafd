"""The prompt-free perception front end: proposals -> equation (1) merge -> tight crops ->
image features. Shared by the memory thread and by fine search's fallback path, so both see
exactly the same masks for the same frame."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.perception.crops import dimmed_crop, tight_crop
from falh.perception.interfaces import (
    BOX_PROPOSERS,
    BOX_SEGMENTERS,
    FULL_SEGMENTERS,
    IMAGE_ENCODERS,
    BoxGuidedSegmenter,
    BoxProposer,
    FullImageSegmenter,
    ImageEncoder,
    check_features,
    check_masks,
)
from falh.perception.merge import (add_adjacent_unions, add_object_trims, extend_over_image_rim, grow_into_depth_holes,
                                   mean_over_masks, merge_masks)


def median_filtered_depth(frame: RGBDFrame, size: int) -> RGBDFrame:
    """The frame with its valid depth median-filtered (invalid pixels stay invalid and do not
    drag their neighbours to zero: a median of a window that is mostly invalid is invalid)."""
    if size == 0:
        return frame
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(frame.depth) & (frame.depth > 0)
    filled = cv2.medianBlur(np.where(valid, frame.depth, 0.0).astype(np.float32), size)
    depth = np.where(valid & (filled > 0), filled, np.nan).astype(np.float32)
    return dataclasses.replace(frame, depth=depth)


@dataclass(frozen=True)
class PerceptionResult:
    masks: np.ndarray  # (N, H, W) bool, equation (1) output
    # (N, D) float32, row i encodes tight_crop(masks[i], ...): the encoder's unit vector times the
    # mask's object prior in (0, 1] (1 without an objectness map; see object_priors).
    features: np.ndarray
    sources: tuple[str, ...]
    scores: np.ndarray


class PerceptionPipeline:
    def __init__(
        self,
        config: PerceptionConfig,
        box_proposer: BoxProposer,
        box_segmenter: BoxGuidedSegmenter,
        full_segmenter: FullImageSegmenter,
        image_encoder: ImageEncoder,
    ) -> None:
        self.config = config
        self.box_proposer = box_proposer
        self.box_segmenter = box_segmenter
        self.full_segmenter = full_segmenter
        self.image_encoder = image_encoder
        # The last frame's result: fine search, its detector and the memory thread often perceive
        # the same frame one after another, and segmenting + encoding it is most of their cost.
        self._last: tuple[RGBDFrame, PerceptionResult] | None = None
        self._last_prepared: tuple[RGBDFrame, RGBDFrame] | None = None

    @classmethod
    def from_config(cls, config: PerceptionConfig) -> "PerceptionPipeline":
        return cls(
            config,
            BOX_PROPOSERS.create(config.box_proposer, config),
            BOX_SEGMENTERS.create(config.box_segmenter, config),
            FULL_SEGMENTERS.create(config.full_segmenter, config),
            IMAGE_ENCODERS.create(config.image_encoder, config),
        )

    @property
    def feature_dim(self) -> int:
        return self.image_encoder.dim

    def crops(self, frame: RGBDFrame, masks: np.ndarray, detail: bool = False, dimmed: bool = False) -> list[np.ndarray]:
        """What the encoder sees of each mask (the head's training cuts its mask pass this way too);
        detail cuts the same boxes from the frame's detail image; dimmed darkens each box's pixels
        off its mask (perception.crop_background_dim)."""
        cfg = self.config
        context = cfg.crop_context if cfg.depth_noise_k == 0 else 0.0
        rgb, scale = (frame.rgb_detail, frame.detail_scale) if detail else (frame.rgb, 1)
        if dimmed:
            if cfg.crop_background_dim is None:
                raise FalhError("dimmed crops asked for with perception.crop_background_dim off")
            return [dimmed_crop(rgb, m, cfg.crop_background_dim, context, cfg.crop_context_below_px, scale) for m in masks]
        return [tight_crop(rgb, m, context, cfg.crop_context_below_px, scale) for m in masks]

    def _encode_crops(self, crops: list[np.ndarray]) -> np.ndarray:
        features = self.image_encoder.encode_images(crops) if crops else np.zeros((0, self.feature_dim), np.float32)
        return check_features(features, len(crops), self.feature_dim, "image encoder")

    def encode_masks(self, frame: RGBDFrame, masks: np.ndarray) -> np.ndarray:
        mode = self.config.detail_crops if frame.rgb_detail is not None else "off"
        sources = {"off": (False,), "detail": (True,), "average": (False, True)}[mode]
        dims = (False,) if self.config.crop_background_dim is None else (False, True)
        features = None
        for dimmed in dims:
            for detail in sources:
                one = self._encode_crops(self.crops(frame, masks, detail=detail, dimmed=dimmed))
                features = one if features is None else features + one
        if len(sources) * len(dims) > 1 and len(masks):
            # The encoders' features are unit vectors: their mean, renormalised, is the direction
            # all the crops agree on.
            features = (features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), 1e-12)).astype(np.float32)
        priors = self.object_priors(frame, masks)
        return features if priors is None else (features * priors[:, None]).astype(np.float32)

    def object_priors(self, frame: RGBDFrame, masks: np.ndarray) -> np.ndarray | None:
        """Each mask's object prior (ModelsConfig.objectness_prior) from the full-image segmenter's
        objectness map, or None where the segmenter has no map (or the prior is off). Folding it
        into the feature's length lets every <f, t> downstream (memory cells, fine search, the
        detector) rank a wall strip below an object of the same cosine without carrying a second
        array through the memory."""
        models = self.config.models
        object_map = getattr(self.full_segmenter, "object_map", None)  # optional capability
        if object_map is None or models.objectness_prior == 0 or not len(masks):
            return None
        p = np.nan_to_num(mean_over_masks(masks, object_map(self.prepared(frame))), nan=0.0)
        return 1.0 - models.objectness_prior * (1.0 - np.minimum(p / models.objectness_prior_full, 1.0))

    def __call__(self, frame: RGBDFrame) -> PerceptionResult:
        last = self._last  # one read: another thread may replace it meanwhile
        if last is not None and last[0] is frame:
            return last[1]
        merged = self.segment(frame)
        features = self.encode_masks(frame, merged.masks)
        result = PerceptionResult(merged.masks, features, merged.sources, merged.scores)
        self._last = (frame, result)
        return result

    def prepared(self, frame: RGBDFrame) -> RGBDFrame:
        """The frame as the segmenters see it (depth median-filtered); the same object for the same
        frame, so a box segmenter called later on it reuses the frame's geometry analysis."""
        last = self._last_prepared
        if last is not None and last[0] is frame:
            return last[1]
        filtered = median_filtered_depth(frame, self.config.depth_median_px)
        self._last_prepared = (frame, filtered)
        return filtered

    def segment(self, frame: RGBDFrame):
        """The prompt-free masks of equation (1) plus adjacent-fragment unions, carried over the
        image's rim and grown over the depth holes at their rims, before encoding (also used to
        render training crops that look like the pipeline's own)."""
        frame = self.prepared(frame)
        boxes = self.box_proposer.propose(frame)
        if len(boxes):
            box_masks = check_masks(self.box_segmenter.segment_boxes(frame, boxes.boxes), frame.shape, "box segmenter")
            if len(box_masks) != len(boxes):
                raise FalhError(f"box segmenter returned {len(box_masks)} masks for {len(boxes)} boxes")
        else:
            box_masks = np.zeros((0, *frame.shape), bool)
        full = self.full_segmenter.segment(frame)
        full_masks = check_masks(full.masks, frame.shape, "full-image segmenter")
        merged = merge_masks(box_masks, boxes.scores, full_masks, np.asarray(full.scores), self.config)
        object_map = getattr(self.full_segmenter, "object_map", None)  # optional capability, as for object_priors
        if self.config.object_trim_min_cut > 0 and object_map is not None:
            merged = add_object_trims(merged, object_map(frame), self.config.models.objectness_threshold, self.config)
        merged = add_adjacent_unions(merged, self.config)
        return dataclasses.replace(merged, masks=self._finish_masks(merged.masks, frame))

    def _finish_masks(self, masks: np.ndarray, prepared: RGBDFrame) -> np.ndarray:
        """Over the image's rim, then over the depth holes at the masks' own rims (a rim pixel
        without depth is then reached from the extended mask)."""
        masks = extend_over_image_rim(masks, prepared.depth, self.config.mask_rim_px)
        return grow_into_depth_holes(masks, prepared.depth, self.config.mask_hole_grow_px)

    def segment_boxes(self, frame: RGBDFrame, boxes: np.ndarray) -> np.ndarray:
        """Box-guided masks for given boxes (a detector's), prepared and grown as segment()'s are."""
        prepared = self.prepared(frame)
        masks = check_masks(self.box_segmenter.segment_boxes(prepared, boxes), frame.shape, "box segmenter")
        return self._finish_masks(masks, prepared)
