"""Perception front end: backend interfaces + registries, equation (1) merge, tight crops and
the pipeline. Importing it registers the deterministic "test-*" doubles."""
from falh.perception import doubles as _doubles  # noqa: F401  (registers the test doubles)
from falh.perception.interfaces import (
    BOX_PROPOSERS,
    BOX_SEGMENTERS,
    DETECTORS,
    FULL_SEGMENTERS,
    IMAGE_ENCODERS,
    TEXT_ENCODERS,
    BoxGuidedSegmenter,
    BoxProposer,
    BoxSet,
    FullImageSegmenter,
    ImageEncoder,
    MaskSet,
    OpenVocabDetector,
    TextEncoder,
)
from falh.perception.merge import MergedMasks, merge_masks
from falh.perception.pipeline import PerceptionPipeline, PerceptionResult

__all__ = [
    "BOX_PROPOSERS", "BOX_SEGMENTERS", "DETECTORS", "FULL_SEGMENTERS", "IMAGE_ENCODERS", "TEXT_ENCODERS",
    "BoxGuidedSegmenter", "BoxProposer", "BoxSet", "FullImageSegmenter", "ImageEncoder", "MaskSet",
    "OpenVocabDetector", "TextEncoder", "MergedMasks", "merge_masks", "PerceptionPipeline", "PerceptionResult",
]

# Registers the learned and classic backends of issue 5 (imports no heavy library).
from falh.models import backends as _backends  # noqa: E402,F401
