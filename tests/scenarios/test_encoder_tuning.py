"""Fine-tuning the backbone's top layers: the tuned layers travel in the head file, the encoder
loads them (and refuses arrays that fit no layer), and training moves only those layers."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from falh.config import EMBEDDED_PERCEPTION
from falh.errors import FalhError
from falh.models.config import DEFAULT_HEAD
from falh.models.embedded import TUNED_PREFIX, EfficientNetBackbone, EfficientNetMiniLMImageEncoder
from falh.models.weights import load_npz, save_npz
from scenarios.encoder_training import (TrainConfig, _trunk_features, _tunable_top, pooled_from_trunk,
                                        train_tuned)
from scenarios.errors import ScenarioError

START = 15  # the last MBConv block: the cheapest top to tune


def _crops(n: int = 6) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, size=(20 + 3 * i, 30, 3), dtype=np.uint8) for i in range(n)]


def _encoder_with(tmp_path, extra: dict[str, np.ndarray]) -> EfficientNetMiniLMImageEncoder:
    arrays = load_npz(DEFAULT_HEAD, (), "committed head")
    path = tmp_path / "head.npz"
    save_npz(path, {**arrays, **extra})
    models = dataclasses.replace(EMBEDDED_PERCEPTION.models, image_head_path=str(path))
    return EfficientNetMiniLMImageEncoder(dataclasses.replace(EMBEDDED_PERCEPTION, models=models))


def test_tuned_layers_travel_in_the_head_file(tmp_path):
    import torch

    plain = EfficientNetBackbone(96, threads=1)
    top = _tunable_top(plain.model, START)
    with torch.no_grad():
        top.net._conv_head.weight.mul_(1.5)
    state = top.tuned_state()
    assert state and all(k.startswith(("_blocks.15.", "_conv_head.", "_bn1.")) for k in state)
    encoder = _encoder_with(tmp_path, {TUNED_PREFIX + k: v for k, v in state.items()})
    crops = _crops()
    tuned = encoder.backbone.features(crops)
    expected = pooled_from_trunk(top, _trunk_features(plain, crops, START))
    assert np.allclose(tuned, expected, atol=0.05 * np.abs(expected).max())
    assert not np.allclose(tuned, plain.features(crops), atol=0.05 * np.abs(expected).max())
    # The shared ImageNet model is untouched: other encoders still get its features.
    assert np.array_equal(EfficientNetBackbone(96, threads=1).features(crops), plain.features(crops))


@pytest.mark.parametrize("key, shape, words", [("_blocks.99.x.weight", (3,), "match no"),
                                               ("_conv_head.weight", (3, 3), "has shape")])
def test_a_head_file_with_backbone_arrays_that_fit_no_layer_is_refused(tmp_path, key, shape, words):
    with pytest.raises(FalhError, match=words):
        _encoder_with(tmp_path, {TUNED_PREFIX + key: np.zeros(shape, np.float16)})


def test_tuning_moves_only_the_top_layers_and_keeps_batch_norm_statistics():
    rng = np.random.default_rng(0)
    plain = EfficientNetBackbone(96, threads=1)
    trunk = _trunk_features(plain, _crops(8) * 8, START)            # 64 crops
    text_emb = rng.normal(size=(6, 384)).astype(np.float32)
    text_emb /= np.linalg.norm(text_emb, axis=1, keepdims=True)
    crop_label = np.arange(64) % 3
    pos = np.zeros((3, 6), bool)
    pos[np.arange(3), np.arange(3)] = True
    cfg = TrainConfig(tune_from_block=START, epochs=2, batch=32, text_pool=4, ensemble=1)
    before = {k: v.copy() for k, v in _tunable_top(plain.model, START).tuned_state().items()}
    arrays, top = train_tuned(cfg, trunk, crop_label, pos, text_emb, lambda msg: None)
    after = top.tuned_state()
    assert set(after) == set(before)
    moved = [k for k in after if "running" not in k and not np.array_equal(after[k], before[k])]
    assert "_conv_head.weight" in moved
    assert all(np.array_equal(after[k], before[k]) for k in after if "running" in k)
    assert arrays["w1"].shape[0] == 1280 and arrays["w2"].shape[1] == 384
    again, top_again = train_tuned(cfg, trunk, crop_label, pos, text_emb, lambda msg: None)
    assert all(np.array_equal(v, top_again.tuned_state()[k]) for k, v in after.items())   # reproducible
    assert all(np.array_equal(v, again[k]) for k, v in arrays.items())


def test_tune_from_block_outside_the_backbone_is_refused():
    with pytest.raises(ScenarioError, match="tune_from_block"):
        TrainConfig(tune_from_block=16)


def test_a_crop_size_perception_would_refuse_is_refused_before_training():
    with pytest.raises(ScenarioError, match="crop_size_px"):
        TrainConfig(crop_size_px=16)


def _look_alike_gap(cfg: TrainConfig) -> float:
    """Two categories whose texts nearly coincide (cos 0.9, a vase's and a bottle's): the mean
    cosine by which a trained head puts each crop nearer its own text than the other's."""
    from falh.models.embedded import ProjectionHead
    from scenarios.encoder_training import train_head

    rng = np.random.default_rng(1)
    base = rng.normal(size=384)
    other = rng.normal(size=384)
    other -= other @ base / (base @ base) * base
    texts = np.stack([base / np.linalg.norm(base), 0.9 * base / np.linalg.norm(base) + np.sqrt(1 - 0.81) * other / np.linalg.norm(other),
                      *rng.normal(size=(4, 384))]).astype(np.float32)
    texts /= np.linalg.norm(texts, axis=1, keepdims=True)
    centres = rng.normal(size=(2, 1280))
    label = np.arange(256) % 2
    feats = (centres[label] + 2.0 * rng.normal(size=(256, 1280))).astype(np.float32)
    pos = np.zeros((2, len(texts)), bool)
    pos[[0, 1], [0, 1]] = True
    arrays = train_head(cfg, feats, label, pos, texts, lambda msg: None)
    head = ProjectionHead({**arrays, "crop_size": np.array(96)}, source=None)
    z = head(feats)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    own, wrong = texts[label], texts[1 - label]
    return float(np.mean(np.sum(z * own, 1) - np.sum(z * wrong, 1)))


def test_a_positive_margin_pushes_crops_further_from_a_look_alikes_text():
    plain = TrainConfig(epochs=4, batch=64, ensemble=1, tune_from_block=0, text_pool=0, image_to_image_weight=0.0)
    assert _look_alike_gap(dataclasses.replace(plain, positive_margin=0.2)) > _look_alike_gap(plain) + 0.01


@pytest.mark.parametrize("changes", [{"positive_margin": -0.1}, {"positive_margin": 1.0}, {"text_pool": -1}])
def test_a_margin_or_text_pool_out_of_range_is_refused(changes):
    with pytest.raises(ScenarioError, match="text_pool >= 0 and positive_margin"):
        TrainConfig(**changes)
