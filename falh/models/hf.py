"""Real-model backends behind the same interfaces: CLIP-family encoders (transformers CLIP/SigLIP,
open_clip), a SAM-family box-guided segmenter and an OWL-ViT open-vocabulary detector.

No registry package ships their weights; they load from a local directory written by
`save_pretrained` (or, where the network allows, a hub name). Configure them in
`perception.models` (falh/models/config.py); docs/models.md says how to obtain checkpoints.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.models.embedded import _Once, _require, _torch, l2_normalise
from falh.perception.interfaces import BoxSet

HOW_TO_GET = {
    "clip_checkpoint": "e.g. on a machine with internet: python -c \"from transformers import CLIPModel, AutoProcessor; "
                       "n='openai/clip-vit-base-patch32'; CLIPModel.from_pretrained(n).save_pretrained('DIR'); "
                       "AutoProcessor.from_pretrained(n).save_pretrained('DIR')\" (SigLIP: google/siglip-base-patch16-224)",
    "sam_checkpoint": "e.g. SamModel / SamProcessor .from_pretrained('facebook/sam-vit-base') then .save_pretrained('DIR')",
    "owl_checkpoint": "e.g. OwlViTForObjectDetection / OwlViTProcessor .from_pretrained('google/owlvit-base-patch32') "
                      "then .save_pretrained('DIR')",
}


def resolve_checkpoint(value: str, field: str) -> str:
    """A local directory (must exist, with config.json) or a hub name ("org/model")."""
    if not value:
        raise FalhError(f"perception.models.{field} is not set; point it at a local checkpoint directory. "
                        f"How to obtain one: {HOW_TO_GET[field]}")
    path = Path(value).expanduser()
    looks_local = path.is_absolute() or value.startswith(".") or path.exists() or value.count("/") != 1
    if looks_local:
        if not (path / "config.json").is_file():
            missing = path if not path.exists() else path / "config.json"
            raise FalhError(f"perception.models.{field}: checkpoint file {missing} not found. How to obtain it: "
                            f"{HOW_TO_GET[field]}")
        return str(path)
    return value  # a hub name: from_pretrained fetches it if the network allows, and says so if not


def _transformers():
    return _require("transformers", "transformers")


def _features(output):
    """get_*_features returns a tensor in transformers 4 and may return a model output in 5."""
    if hasattr(output, "pooler_output") and not hasattr(output, "shape"):
        return output.pooler_output
    return output


class _HFClip:
    def __init__(self, config: PerceptionConfig) -> None:
        models = config.models
        self.device = models.device
        self.threads = models.torch_threads
        checkpoint = resolve_checkpoint(models.clip_checkpoint, "clip_checkpoint")
        self.model, self.tokenizer, self.image_processor = _Once.get(("clip", checkpoint, self.device), lambda: self._load(checkpoint))
        cfg = self.model.config
        self.dim = int(getattr(cfg, "projection_dim", 0) or cfg.text_config.hidden_size)

    def _load(self, checkpoint: str):
        _torch(self.threads)
        tf = _transformers()
        model = tf.AutoModel.from_pretrained(checkpoint).to(self.device).eval()
        return model, tf.AutoTokenizer.from_pretrained(checkpoint), tf.AutoImageProcessor.from_pretrained(checkpoint)


class HFClipImageEncoder(_HFClip):
    def encode_images(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        if len(crops) == 0:
            return np.zeros((0, self.dim), np.float32)
        torch = _torch(self.threads)
        inputs = self.image_processor(images=[np.asarray(c, np.uint8) for c in crops], return_tensors="pt").to(self.device)
        with torch.inference_mode():
            feats = _features(self.model.get_image_features(pixel_values=inputs["pixel_values"]))
        return l2_normalise(feats.float().cpu().numpy())


class HFClipTextEncoder(_HFClip):
    def encode_texts(self, texts: Sequence[str]) -> np.ndarray:
        if len(texts) == 0:
            return np.zeros((0, self.dim), np.float32)
        torch = _torch(self.threads)
        # SigLIP was trained with max-length padding; CLIP does not care.
        padding = "max_length" if "siglip" in type(self.model).__name__.lower() else True
        batch = self.tokenizer(list(texts), padding=padding, truncation=True, return_tensors="pt").to(self.device)
        kwargs = {k: v for k, v in batch.items() if k in ("input_ids", "attention_mask")}
        with torch.inference_mode():
            feats = _features(self.model.get_text_features(**kwargs))
        return l2_normalise(feats.float().cpu().numpy())


class _OpenClip:
    def __init__(self, config: PerceptionConfig) -> None:
        models = config.models
        open_clip = _require("open_clip", "open_clip_torch")
        if not models.open_clip_model:
            raise FalhError("perception.models.open_clip_model is not set (e.g. 'ViT-B-32'); "
                            "open_clip_pretrained takes a local weights file or a pretrained tag")
        pretrained = models.open_clip_pretrained or None
        if pretrained and (Path(pretrained).suffix in (".pt", ".bin", ".safetensors")) and not Path(pretrained).is_file():
            raise FalhError(f"perception.models.open_clip_pretrained: weights file {pretrained} not found; download it "
                            f"with open_clip on a machine with internet (open_clip.create_model_and_transforms"
                            f"('{models.open_clip_model}', pretrained=TAG) caches it) and copy the file here")
        self.threads = models.torch_threads
        self.device = models.device
        key = ("open_clip", models.open_clip_model, pretrained, self.device)
        self.model, self.preprocess, self.tokenizer = _Once.get(key, lambda: self._load(open_clip, models.open_clip_model, pretrained))
        self.dim = int(self.model.text_projection.shape[1]) if hasattr(self.model, "text_projection") else 512

    def _load(self, open_clip, name, pretrained):
        _torch(self.threads)
        model, _, preprocess = open_clip.create_model_and_transforms(name, pretrained=pretrained, device=self.device)
        return model.eval(), preprocess, open_clip.get_tokenizer(name)


class OpenClipImageEncoder(_OpenClip):
    def encode_images(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        if len(crops) == 0:
            return np.zeros((0, self.dim), np.float32)
        torch = _torch(self.threads)
        from PIL import Image

        x = torch.stack([self.preprocess(Image.fromarray(np.asarray(c, np.uint8))) for c in crops]).to(self.device)
        with torch.inference_mode():
            return l2_normalise(self.model.encode_image(x).float().cpu().numpy())


class OpenClipTextEncoder(_OpenClip):
    def encode_texts(self, texts: Sequence[str]) -> np.ndarray:
        if len(texts) == 0:
            return np.zeros((0, self.dim), np.float32)
        torch = _torch(self.threads)
        with torch.inference_mode():
            return l2_normalise(self.model.encode_text(self.tokenizer(list(texts)).to(self.device)).float().cpu().numpy())


class HFSamBoxSegmenter:
    """SAM with box prompts: one mask per box (the single-mask output)."""

    def __init__(self, config: PerceptionConfig) -> None:
        models = config.models
        self.threads, self.device = models.torch_threads, models.device
        checkpoint = resolve_checkpoint(models.sam_checkpoint, "sam_checkpoint")
        self.model, self.processor = _Once.get(("sam", checkpoint, self.device), lambda: self._load(checkpoint))

    def _load(self, checkpoint: str):
        _torch(self.threads)
        tf = _transformers()
        return tf.SamModel.from_pretrained(checkpoint).to(self.device).eval(), tf.SamProcessor.from_pretrained(checkpoint)

    def segment_boxes(self, frame: RGBDFrame, boxes: np.ndarray) -> np.ndarray:
        h, w = frame.shape
        if len(boxes) == 0:
            return np.zeros((0, h, w), bool)
        torch = _torch(self.threads)
        inputs = self.processor(images=np.asarray(frame.rgb), input_boxes=[np.asarray(boxes, np.float64).tolist()],
                                return_tensors="pt").to(self.device)
        with torch.inference_mode():
            out = self.model(pixel_values=inputs["pixel_values"], input_boxes=inputs["input_boxes"], multimask_output=False)
        masks = self.processor.image_processor.post_process_masks(
            out.pred_masks.cpu(), inputs["original_sizes"].cpu(), inputs["reshaped_input_sizes"].cpu())[0]
        return masks[:, 0].numpy().astype(bool).reshape(len(boxes), h, w)


class HFOwlDetector:
    """OWL-ViT / OWLv2 text-queried boxes; its sigmoid class scores are the confidences."""

    def __init__(self, config: PerceptionConfig) -> None:
        models = config.models
        self.threads, self.device = models.torch_threads, models.device
        checkpoint = resolve_checkpoint(models.owl_checkpoint, "owl_checkpoint")
        self.model, self.processor = _Once.get(("owl", checkpoint, self.device), lambda: self._load(checkpoint))

    def _load(self, checkpoint: str):
        _torch(self.threads)
        tf = _transformers()
        model = tf.AutoModelForZeroShotObjectDetection.from_pretrained(checkpoint).to(self.device).eval()
        return model, tf.AutoProcessor.from_pretrained(checkpoint)

    def detect(self, frame: RGBDFrame, text: str) -> BoxSet:
        torch = _torch(self.threads)
        h, w = frame.shape
        inputs = self.processor(text=[[text]], images=np.asarray(frame.rgb), return_tensors="pt").to(self.device)
        with torch.inference_mode():
            out = self.model(**inputs)
        logits = out.logits[0].max(dim=-1).values.sigmoid().cpu().numpy()
        cx, cy, bw, bh = out.pred_boxes[0].cpu().numpy().T  # normalised to the padded square input
        # OWLv2 pads the image to a square (fractions of the longer side); OWL-ViT stretches it.
        sx, sy = (max(h, w), max(h, w)) if "owlv2" in self.model.config.model_type else (w, h)
        boxes = np.stack([(cx - bw / 2) * sx, (cy - bh / 2) * sy, (cx + bw / 2) * sx, (cy + bh / 2) * sy], axis=1)
        boxes = np.clip(boxes, 0, [w, h, w, h])
        return BoxSet(boxes.astype(np.float64), logits.astype(np.float64))
