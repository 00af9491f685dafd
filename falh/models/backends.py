"""Registers every backend of falh.models by name. Cheap to import: each factory imports its
heavy library (torch, transformers, open_clip) only when called."""
from __future__ import annotations

from falh.perception.interfaces import BOX_PROPOSERS, BOX_SEGMENTERS, DETECTORS, FULL_SEGMENTERS, IMAGE_ENCODERS, TEXT_ENCODERS


def _embedded(name: str):
    def factory(config):
        from falh.models import embedded

        return getattr(embedded, name)(config)

    return factory


def _module(module: str, name: str):
    def factory(config):
        import importlib

        return getattr(importlib.import_module(f"falh.models.{module}"), name)(config)

    return factory


# The offline defaults (preset "embedded").
TEXT_ENCODERS.register("minilm-l6", _embedded("MiniLMTextEncoder"))
IMAGE_ENCODERS.register("effnet-lite0-minilm", _embedded("EfficientNetMiniLMImageEncoder"))
BOX_PROPOSERS.register("rgbd-islands", _module("geometric", "GeometricBoxProposer"))
BOX_SEGMENTERS.register("depth-box-refine", _module("geometric", "DepthBoxSegmenter"))
FULL_SEGMENTERS.register("rgbd-colour-geometric", _module("geometric", "ColourGeometricSegmenter"))
FULL_SEGMENTERS.register("rgbd-colour-geometric-objectness", _module("geometric", "ObjectnessColourGeometricSegmenter"))
DETECTORS.register("encoder-scored", _module("detector", "EncoderScoredDetector"))
# Real models from local checkpoints (or hub names when the network allows); see docs/models.md.
IMAGE_ENCODERS.register("clip-hf", _module("hf", "HFClipImageEncoder"))
TEXT_ENCODERS.register("clip-hf", _module("hf", "HFClipTextEncoder"))
IMAGE_ENCODERS.register("open-clip", _module("hf", "OpenClipImageEncoder"))
TEXT_ENCODERS.register("open-clip", _module("hf", "OpenClipTextEncoder"))
BOX_SEGMENTERS.register("sam-hf", _module("hf", "HFSamBoxSegmenter"))
DETECTORS.register("owlvit-hf", _module("hf", "HFOwlDetector"))
