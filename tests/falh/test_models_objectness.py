"""The learned objectness map and the full-image source that uses it."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from falh.config import EMBEDDED_PERCEPTION
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.models.objectness import ObjectnessMap, build_network, objectness_inputs, state_to_arrays
from falh.models.weights import save_npz
from falh.perception import FULL_SEGMENTERS, TEXT_ENCODERS


def _floor_from_above(h: int = 240, w: int = 424, fx: float = 120.0):
    """A camera 1 m up looking straight down at a floor (optical z = -world z)."""
    K = np.array([[fx, 0, w / 2 - 0.5], [0, fx, h / 2 - 0.5], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    return K, T, np.full((h, w, 3), (150, 120, 90), np.uint8), np.full((h, w), 1.0, np.float32)


def test_inputs_give_each_pixel_its_height_above_the_floor():
    K, T, rgb, depth = _floor_from_above()
    depth[40:80, 100:160] = 0.8  # a box top 20 cm above the floor
    depth[0:10, 0:10] = np.nan
    x = objectness_inputs(rgb, depth, K, T)
    assert x.shape == (6, 120, 212)
    height = x[5] * 2.0
    assert np.allclose(height[60:100, 0:40], 0.0, atol=1e-5)
    assert np.allclose(height[22:38, 52:78], 0.2, atol=1e-5)
    assert x[4, 0:5, 0:5].sum() == 0 and x[3, 0:5, 0:5].sum() == 0  # no depth: no height, marked invalid


def test_the_map_loads_its_weights_and_gives_probabilities(tmp_path):
    path = tmp_path / "objectness.npz"
    save_npz(path, state_to_arrays(build_network()))
    K, T, rgb, depth = _floor_from_above()
    prob = ObjectnessMap(path)(RGBDFrame(rgb, depth, K, T, 0.0))
    assert prob.shape == (240, 424) and prob.dtype == np.float32
    assert np.all((prob >= 0) & (prob <= 1))


def test_missing_or_foreign_weights_name_the_file_and_how_to_make_them(tmp_path):
    with pytest.raises(FalhError, match=r"nothere\.npz.*train-objectness"):
        ObjectnessMap(tmp_path / "nothere.npz")
    arrays = state_to_arrays(build_network())
    arrays.pop(next(iter(arrays)))
    save_npz(tmp_path / "partial.npz", arrays)
    with pytest.raises(FalhError, match=r"partial\.npz lacks arrays"):
        ObjectnessMap(tmp_path / "partial.npz")


def test_regions_of_the_map_become_masks_even_inside_a_plane():
    """A sticker flush with the floor is part of the floor plane, so geometry and colour regions
    over non-planar pixels never propose it; where the map says "object", it gets a mask."""
    K, T, rgb, depth = _floor_from_above()
    rgb[100:130, 200:250] = (30, 160, 40)
    frame = RGBDFrame(rgb, depth, K, T, 0.0)
    sticker = np.zeros((240, 424), bool)
    sticker[100:130, 200:250] = True
    segmenter = FULL_SEGMENTERS.create("rgbd-colour-geometric-objectness", EMBEDDED_PERCEPTION)
    plain = FULL_SEGMENTERS.create("rgbd-colour-geometric", EMBEDDED_PERCEPTION).segment(frame)
    assert not any((m & sticker).sum() >= 0.5 * sticker.sum() for m in plain.masks)

    segmenter.objectness = lambda f: sticker.astype(np.float32)
    found = segmenter.segment(frame)
    ious = [(m & sticker).sum() / (m | sticker).sum() for m in found.masks]
    assert ious and max(ious) > 0.9


def test_colour_masks_the_map_calls_structure_are_dropped():
    """A box on the floor is a colour-geometric mask; a map that calls it structure removes it
    (and a map that calls it an object keeps it)."""
    K, T, rgb, depth = _floor_from_above()
    box = np.zeros((240, 424), bool)
    box[90:140, 180:240] = True
    depth[box] = 0.8
    rgb[box] = (200, 40, 40)
    plain = FULL_SEGMENTERS.create("rgbd-colour-geometric", EMBEDDED_PERCEPTION).segment(RGBDFrame(rgb, depth, K, T, 0.0))
    assert any((m & box).sum() >= 0.8 * box.sum() for m in plain.masks)
    segmenter = FULL_SEGMENTERS.create("rgbd-colour-geometric-objectness", EMBEDDED_PERCEPTION)
    segmenter.objectness = lambda f: np.zeros(f.shape, np.float32)
    assert len(segmenter.segment(RGBDFrame(rgb, depth, K, T, 0.0)).masks) == 0
    segmenter.objectness = lambda f: np.full(f.shape, 0.3, np.float32)  # below the region threshold
    kept = segmenter.segment(RGBDFrame(rgb, depth, K, T, 0.0))
    assert len(kept.masks) == len(plain.masks) and all(np.array_equal(a, b) for a, b in zip(kept.masks, plain.masks))


def test_the_threshold_and_the_prior_must_be_probabilities():
    with pytest.raises(FalhError, match="objectness_threshold"):
        dataclasses.replace(EMBEDDED_PERCEPTION.models, objectness_threshold=1.0)
    with pytest.raises(FalhError, match="objectness_prior must"):
        dataclasses.replace(EMBEDDED_PERCEPTION.models, objectness_prior=1.0)
    with pytest.raises(FalhError, match="objectness_prior_full"):
        dataclasses.replace(EMBEDDED_PERCEPTION.models, objectness_prior_full=0.0)


def test_a_mask_the_map_calls_structure_gets_a_shorter_feature_and_ranks_after_an_object():
    """Two boxes on the floor, one the map calls an object and one it calls structure: both are
    masks, and the structure's feature is shortened by the object prior, so with equal cosine
    to a query the object wins; with the prior off every feature is a unit vector."""
    from falh.perception.pipeline import PerceptionPipeline

    K, T, rgb, depth = _floor_from_above()
    thing, strip = np.zeros((240, 424), bool), np.zeros((240, 424), bool)
    thing[90:140, 100:160] = True
    strip[90:140, 260:320] = True
    depth[thing | strip] = 0.8
    rgb[thing | strip] = (200, 40, 40)
    prob = np.where(thing, 0.9, np.where(strip, 0.03, 0.0)).astype(np.float32)
    config = dataclasses.replace(EMBEDDED_PERCEPTION, image_encoder="test-color-encoder", text_encoder="test-color-text-encoder")
    norms = {}
    for prior in (0.15, 0.0):
        pipeline = PerceptionPipeline.from_config(
            dataclasses.replace(config, models=dataclasses.replace(config.models, objectness_prior=prior)))
        pipeline.full_segmenter.objectness = lambda f: prob
        result = pipeline(RGBDFrame(rgb, depth, K, T, 0.0))
        on = lambda region: [i for i, m in enumerate(result.masks) if (m & region).sum() >= 0.8 * m.sum()]  # noqa: E731
        assert on(thing) and on(strip)
        lengths = np.linalg.norm(result.features, axis=1)
        norms[prior] = (lengths[on(thing)], lengths[on(strip)])
        red = TEXT_ENCODERS.create("test-color-text-encoder", config).encode_texts(["a red box"])[0]
        sims = result.features @ red
        if prior:
            assert sims[on(thing)].max() > sims[on(strip)].max()
    assert np.allclose(norms[0.15][0], 1.0, atol=1e-3)
    assert np.allclose(norms[0.15][1], 1.0 - 0.15 * (1 - 0.03 / 0.2), atol=1e-3)
    assert np.allclose(np.concatenate(norms[0.0]), 1.0, atol=1e-3)
