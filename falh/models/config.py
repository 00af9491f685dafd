"""ModelsConfig: the single source of defaults for the learned backends (weights, input sizes,
checkpoints). Lives inside PerceptionConfig as `perception.models`, so a YAML scenario switches
to a real CLIP/SAM/OWL checkpoint by name and path without touching code."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from falh.errors import FalhError

WEIGHTS_DIR = Path(__file__).parent / "weights"
DEFAULT_HEAD = WEIGHTS_DIR / "effnet_lite0_minilm_head.npz"
DEFAULT_OBJECTNESS = WEIGHTS_DIR / "objectness_unet.npz"


@dataclass(frozen=True)
class ModelsConfig:
    # The projection head trained by `falh-sim train-encoder` (committed, 6.6 MB float16 npz with
    # the backbone's fine-tuned last block).
    # Empty = the committed file.
    image_head_path: str = ""
    # 96 px: crops are ~30 px on their long side at 424x240, so larger inputs only add cost
    # (12.9 ms/crop at 128 px vs 6.6 ms at 96 px on 2 cores) for detail the crop does not have.
    crop_size_px: int = 96
    # Test-time augmentation: average each crop's embedding with its mirror image's (one backbone
    # batch of 2N crops). Costs ~2x the encoding time per mask.
    flip_average: bool = False
    # Geometric segmenters drop regions whose score (pixel shape x metric size x flatness prior,
    # falh/models/geometric.py) is below this: they are walls, furniture faces and plane borders,
    # and each kept mask costs one crop encoding. 0.05 (tuned on benchmark seeds 4-11, never on
    # the reported 0-3): 15.3 -> 9.4 masks per frame, and retrieval no worse (top-3 0.756 ->
    # 0.775: fewer distractors). 0 keeps everything.
    min_region_score: float = 0.05
    # The objectness map of the full-image source "rgbd-colour-geometric-objectness", trained by
    # `falh-sim train-objectness` (committed). Empty = the committed file.
    objectness_path: str = ""
    # Pixels above this p(object) form the map's regions.
    objectness_threshold: float = 0.5
    # A mask's feature is scaled by its object prior w = 1 - objectness_prior * (1 - min(1, p /
    # objectness_prior_full)), p the map's mean p(object) over the mask: every <f, t> of a mask
    # the map calls structure shrinks by up to this fraction, and it ranks after an object with
    # the same cosine. 0.15 and 0.2 (bench seeds 4-19, never the reported 0-3): reference-image
    # top-1 +0.5 to +2.2 points on each of four seed sets, text retrieval within a query. 0 = off.
    objectness_prior: float = 0.15
    objectness_prior_full: float = 0.2
    # torch intra-op threads. 1, although the target machine has 2 cores: the simulator, the
    # memory thread and other processes share them, and an oversubscribed 2-thread torch spins
    # (measured at load 5 on 2 cores: 126 ms to encode a frame's crops with 1 thread, 1410 ms with 2).
    torch_threads: int = 1
    # Encoded texts kept per text encoder (queries repeat; MiniLM costs ~10 ms per text).
    text_cache_size: int = 4096
    # Real-model backends: a local directory saved by `save_pretrained`, or a hub name when the
    # network allows (e.g. "openai/clip-vit-base-patch32", "facebook/sam-vit-base",
    # "google/owlv2-base-patch16-ensemble"). Empty = not configured (the backend says so).
    clip_checkpoint: str = ""
    sam_checkpoint: str = ""
    owl_checkpoint: str = ""
    # open_clip: architecture name and a local .pt/.safetensors (or a pretrained tag).
    open_clip_model: str = ""
    open_clip_pretrained: str = ""
    # "cpu" or "cuda"; the real models are meant for a GPU, the defaults run on a CPU.
    device: str = "cpu"

    def __post_init__(self) -> None:
        if not 32 <= self.crop_size_px <= 512:
            raise FalhError(f"perception.models.crop_size_px must be in [32, 512], got {self.crop_size_px}")
        if not 0.0 <= self.min_region_score <= 1.0:
            raise FalhError(f"perception.models.min_region_score must be in [0, 1], got {self.min_region_score}")
        if not 0.0 < self.objectness_threshold < 1.0:
            raise FalhError(f"perception.models.objectness_threshold must be in (0, 1), got {self.objectness_threshold}")
        if not 0.0 <= self.objectness_prior < 1.0:
            raise FalhError(f"perception.models.objectness_prior must be in [0, 1), got {self.objectness_prior}")
        if not 0.0 < self.objectness_prior_full <= 1.0:
            raise FalhError(f"perception.models.objectness_prior_full must be in (0, 1], got {self.objectness_prior_full}")
        if self.torch_threads < 1:
            raise FalhError("perception.models.torch_threads must be >= 1")
        if self.text_cache_size < 0:
            raise FalhError("perception.models.text_cache_size must be >= 0")
        if self.device not in ("cpu", "cuda"):
            raise FalhError(f"perception.models.device must be 'cpu' or 'cuda', got {self.device!r}")

    def objectness_weights(self) -> Path:
        return Path(self.objectness_path) if self.objectness_path else DEFAULT_OBJECTNESS

    def head_path(self) -> Path:
        return Path(self.image_head_path) if self.image_head_path else DEFAULT_HEAD
