"""Open-vocabulary detection for fine search, from the embedded parts: class-agnostic proposals
(the prompt-free pathway) scored against the query text by the shared encoders, with a
calibrated confidence p(match) = sigmoid(a * cos + b) fit on validation crops at training time."""
from __future__ import annotations

import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.perception.crops import mask_bbox
from falh.perception.interfaces import TEXT_ENCODERS, BoxSet
from falh.perception.pipeline import PerceptionPipeline


def calibrated(cosine: np.ndarray, a: float, b: float) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(a * np.asarray(cosine, np.float64) + b, -50.0, 50.0)))


class EncoderScoredDetector:
    def __init__(self, config: PerceptionConfig) -> None:
        self.pipeline = PerceptionPipeline.from_config(config)
        self.text_encoder = TEXT_ENCODERS.create(config.text_encoder, config)
        calibration = getattr(self.pipeline.image_encoder, "calibration", None)
        if calibration is None:
            raise FalhError(f"detector 'encoder-scored' needs an image encoder with a fitted calibration; "
                            f"{config.image_encoder!r} has none (the embedded head stores one)")
        self.a, self.b = calibration

    def share_pipeline(self, pipeline: PerceptionPipeline) -> None:
        """Score the caller's masks (same config): a frame is then segmented and encoded once
        for detection, the prompt-free fallback and the memory."""
        if pipeline.config != self.pipeline.config:
            raise FalhError("encoder-scored detector: a shared pipeline must have the detector's perception config")
        self.pipeline = pipeline

    def detect(self, frame: RGBDFrame, text: str) -> BoxSet:
        result = self.pipeline(frame)
        if len(result.masks) == 0:
            return BoxSet.empty()
        query = self.text_encoder.encode_texts([text])[0]
        boxes = np.array([mask_bbox(m) for m in result.masks], np.float64)
        return BoxSet(boxes, calibrated(result.features @ query, self.a, self.b))
