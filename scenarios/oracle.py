"""oracle-sim-seg: instance masks read from the simulator's segmentation buffer. For ablations
only (how good would retrieval be with perfect masks?); it is ground truth and must never be the
segmenter of a reported pipeline. It lives in scenarios/ because it needs simulator data: the
caller hands it each frame's instance image before segmenting that frame."""
from __future__ import annotations

import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.perception import FULL_SEGMENTERS, MaskSet

ORACLE_NAME = "oracle-sim-seg"


class OracleSimSegmenter:
    def __init__(self, config: PerceptionConfig) -> None:
        self.min_area = config.min_mask_area_px
        self._frame: RGBDFrame | None = None
        self._instances: np.ndarray | None = None
        self.object_bodies: frozenset[int] | None = None

    def provide(self, frame: RGBDFrame, instance_ids: np.ndarray, object_bodies: frozenset[int]) -> None:
        if instance_ids.shape != frame.shape:
            raise FalhError(f"{ORACLE_NAME}: instance image {instance_ids.shape} does not match frame {frame.shape}")
        self._frame, self._instances, self.object_bodies = frame, instance_ids, object_bodies

    def segment(self, frame: RGBDFrame) -> MaskSet:
        if self._frame is not frame or self._instances is None:
            raise FalhError(f"{ORACLE_NAME}: no instance image was provided for this frame (call provide() first)")
        ids = [b for b in np.unique(self._instances) if b in self.object_bodies]
        masks = [self._instances == b for b in ids]
        masks = [m for m in masks if m.sum() >= self.min_area]
        h, w = frame.shape
        return MaskSet(np.stack(masks) if masks else np.zeros((0, h, w), bool), np.ones(len(masks)))


if ORACLE_NAME not in FULL_SEGMENTERS:
    FULL_SEGMENTERS.register(ORACLE_NAME, OracleSimSegmenter)
