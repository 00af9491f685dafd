"""Real-model backends: the loading code runs on tiny randomly initialised models saved by the
tests (no weights are downloaded), and a missing checkpoint names the file and how to get it."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

transformers = pytest.importorskip("transformers", reason="transformers not installed (optional extra 'models-hf')")
torch = pytest.importorskip("torch", reason="torch not installed")

from falh.config import PerceptionConfig  # noqa: E402
from falh.errors import FalhError  # noqa: E402
from falh.frames import RGBDFrame  # noqa: E402
from falh.models.config import ModelsConfig  # noqa: E402
from falh.perception import BOX_SEGMENTERS, DETECTORS, IMAGE_ENCODERS, TEXT_ENCODERS  # noqa: E402


def _tokenizer():
    from falh.models.embedded import minilm_path

    return transformers.AutoTokenizer.from_pretrained(str(minilm_path()), local_files_only=True)


def _config(**models) -> PerceptionConfig:
    return dataclasses.replace(PerceptionConfig(), models=ModelsConfig(**models))


def _frame(h=48, w=64) -> RGBDFrame:
    rgb = np.random.default_rng(0).integers(0, 255, (h, w, 3), dtype=np.uint8)
    K = np.array([[50.0, 0, w / 2], [0, 50.0, h / 2], [0, 0, 1]])
    return RGBDFrame(rgb, np.full((h, w), 2.0, np.float32), K, np.eye(4), 0.0)


def _tiny_towers(tok, max_positions: int) -> dict:
    """Text and vision towers of a CLIP-like model, small enough to build in milliseconds."""
    layers = dict(hidden_size=32, intermediate_size=64, num_hidden_layers=1, num_attention_heads=2)
    return dict(text_config=dict(vocab_size=tok.vocab_size, max_position_embeddings=max_positions,
                                 eos_token_id=tok.sep_token_id, **layers),
                vision_config=dict(image_size=32, patch_size=16, **layers))


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("tiny-clip")
    tok = _tokenizer()
    cfg = transformers.CLIPConfig(**_tiny_towers(tok, 64), projection_dim=24)
    torch.manual_seed(0)
    transformers.CLIPModel(cfg).save_pretrained(path)
    tok.save_pretrained(path)
    transformers.CLIPImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32}).save_pretrained(path)
    return path


def test_clip_backend_loads_a_local_checkpoint(tiny_clip):
    cfg = _config(clip_checkpoint=str(tiny_clip))
    image = IMAGE_ENCODERS.create("clip-hf", cfg)
    text = TEXT_ENCODERS.create("clip-hf", cfg)
    assert image.dim == text.dim == 24
    crops = [np.full((20, 12, 3), 200, np.uint8), np.zeros((7, 30, 3), np.uint8)]
    f = image.encode_images(crops)
    t = text.encode_texts(["a red mug", "a blue mug"])
    assert f.shape == (2, 24) and t.shape == (2, 24) and f.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, atol=1e-4)
    assert not np.allclose(t[0], t[1])


def test_missing_checkpoint_names_the_file_and_how_to_get_it(tmp_path):
    missing = tmp_path / "no-such-clip"
    with pytest.raises(FalhError, match=r"no-such-clip.*not found.*How to obtain.*save_pretrained"):
        IMAGE_ENCODERS.create("clip-hf", _config(clip_checkpoint=str(missing)))
    with pytest.raises(FalhError, match=r"sam_checkpoint is not set.*facebook/sam"):
        BOX_SEGMENTERS.create("sam-hf", _config())
    with pytest.raises(FalhError, match=r"owl_checkpoint.*not found"):
        DETECTORS.create("owlvit-hf", _config(owl_checkpoint=str(missing)))


def test_open_clip_backend_says_what_to_install():
    try:
        import open_clip  # noqa: F401
    except ImportError:
        with pytest.raises(FalhError, match="open_clip_torch"):
            IMAGE_ENCODERS.create("open-clip", _config(open_clip_model="ViT-B-32"))
    else:
        with pytest.raises(FalhError, match="open_clip_model is not set"):
            IMAGE_ENCODERS.create("open-clip", _config())


def test_owlvit_backend_loads_and_detects(tmp_path):
    tok = _tokenizer()
    # The processor pads texts to the tokenizer's max length (128); OWL needs projection = width.
    cfg = transformers.OwlViTConfig(**_tiny_towers(tok, 128), projection_dim=32)
    torch.manual_seed(0)
    transformers.OwlViTForObjectDetection(cfg).save_pretrained(tmp_path)
    image_processor = transformers.OwlViTImageProcessor(size={"height": 32, "width": 32}, crop_size={"height": 32, "width": 32})
    transformers.OwlViTProcessor(image_processor=image_processor, tokenizer=tok).save_pretrained(tmp_path)
    detector = DETECTORS.create("owlvit-hf", _config(owl_checkpoint=str(tmp_path)))
    boxes = detector.detect(_frame(), "a red mug")
    assert len(boxes) == 4  # (32 / 16)^2 patches, one box each
    assert np.all((boxes.scores >= 0) & (boxes.scores <= 1))
    assert np.all(boxes.boxes[:, 2] <= 64) and np.all(boxes.boxes[:, 3] <= 48)


def test_sam_backend_loads_and_segments_boxes(tmp_path):
    cfg = transformers.SamConfig(
        vision_config=dict(hidden_size=32, intermediate_size=64, num_hidden_layers=1, num_attention_heads=2, image_size=64,
                           patch_size=16, output_channels=16, global_attn_indexes=[0], window_size=2, num_pos_feats=8,
                           mlp_dim=64),
        prompt_encoder_config=dict(hidden_size=16, image_size=64, patch_size=16, mask_input_channels=4),
        mask_decoder_config=dict(hidden_size=16, mlp_dim=32, num_hidden_layers=1, num_attention_heads=2,
                                 iou_head_hidden_dim=16))
    torch.manual_seed(0)
    transformers.SamModel(cfg).save_pretrained(tmp_path)
    image_processor = transformers.SamImageProcessor(size={"longest_edge": 64}, pad_size={"height": 64, "width": 64})
    transformers.SamProcessor(image_processor=image_processor).save_pretrained(tmp_path)
    seg = BOX_SEGMENTERS.create("sam-hf", _config(sam_checkpoint=str(tmp_path)))
    masks = seg.segment_boxes(_frame(), np.array([[4, 4, 30, 30], [20, 10, 60, 40]], float))
    assert masks.shape == (2, 48, 64) and masks.dtype == bool
