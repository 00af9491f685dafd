"""The head's mask pass: training crops cut from the pipeline's own masks, as the benchmark (clean
renders) and the closed loop (the D435i model) feed them to the encoder."""
from __future__ import annotations

import numpy as np
import pytest

from falh.perception.crops import mask_bbox
from robot_sim.world import ApartmentConfig, build_apartment
from scenarios.encoder_data import TRAIN_SEEDS, AugmentConfig, CropDataConfig, CropSet, crops_from_pipeline_masks, views_of
from scenarios.encoder_training import MASK_PASSES, TrainConfig, _apartment_key
from scenarios.errors import ScenarioError
from scenarios.sim_views import ViewConfig, template_for_seed


def test_an_unknown_mask_pass_lists_the_valid_ones():
    with pytest.raises(ScenarioError, match="clean-and-sensor, session-3"):
        TrainConfig(mask_pass="sam")


def test_each_mask_pass_has_its_own_cache():
    keys = {_apartment_key(TrainConfig(mask_pass=name), TRAIN_SEEDS[0], True, "masks") for name in MASK_PASSES}
    assert len(keys) == len(MASK_PASSES)


def test_clean_and_sensor_pass_cuts_each_view_as_the_pipeline_sees_it():
    seed = TRAIN_SEEDS[0]
    with build_apartment(ApartmentConfig(seed=seed, template=template_for_seed(seed))) as apt:
        view = next(iter(views_of(apt, np.random.default_rng(3), 1, 1.0, ViewConfig())))
    (clean_masks, clean_crops), (noisy_masks, noisy_crops) = MASK_PASSES["clean-and-sensor"].looks(seed, CropDataConfig())(view)
    assert len(clean_masks) == len(clean_crops) > 0 and len(noisy_masks) == len(noisy_crops) > 0
    small = {True: 0, False: 0}
    for masks, crops, small_get_context in ((clean_masks, clean_crops, True), (noisy_masks, noisy_crops, False)):
        for m, crop in zip(masks, crops):
            x0, y0, x1, y1 = mask_bbox(m)
            box = (y1 - y0, x1 - x0)
            if 10 <= max(box) < 40 and 0 < x0 and x1 < m.shape[1] and 0 < y0 and y1 < m.shape[0]:
                assert (crop.shape[:2] > np.array(box)).all() == small_get_context
                small[small_get_context] += 1
    assert small[True] >= 1 and small[False] >= 1  # both looks had small masks to check
    # the sensor look is cut from the noisy colour image, not the clean render
    x0, y0, x1, y1 = mask_bbox(noisy_masks[0])
    assert not np.array_equal(noisy_crops[0], view.rgb[y0:y1, x0:x1])
    labelled = CropSet.empty()
    crops_from_pipeline_masks(seed, 1, labelled, AugmentConfig(), MASK_PASSES["clean-and-sensor"].looks(seed, CropDataConfig()))
    assert len(labelled) > 0 and all(c.size for c in labelled.crops)


def test_detail_crops_are_cut_from_the_views_detail_image_and_named_by_the_cache():
    """CropDataConfig.detail_fraction: that share of the training crops is the same box cut from
    the view's detail image, as perception.detail_crops cuts it; plain settings keep their keys."""
    from dataclasses import replace

    from scenarios.encoder_data import crops_from_apartment

    seed = TRAIN_SEEDS[0]
    plain_key = _apartment_key(TrainConfig(), seed, True)
    detail_cfg = TrainConfig(data=CropDataConfig(detail_fraction=1.0))
    assert _apartment_key(detail_cfg, seed, True) != plain_key
    assert _apartment_key(TrainConfig(data=CropDataConfig(detail_fraction=0.0, detail_scale=3)), seed, True) == plain_key
    with pytest.raises(ValueError, match="detail_fraction"):
        CropDataConfig(detail_fraction=1.5)
    # One view: augmenting a crop draws noise per pixel, so after the first augmented (background)
    # crop the two passes' streams part.
    small = replace(CropDataConfig(), views_per_apartment=1, max_crops_per_object_view=1)
    plain, detail = CropSet.empty(), CropSet.empty()
    crops_from_apartment(seed, small, plain, training=False)
    crops_from_apartment(seed, replace(small, detail_fraction=1.0), detail, training=False)
    assert len(plain) == len(detail) > 0 and plain.category == detail.category
    objects = [(a, b) for a, b, cat in zip(plain.crops, detail.crops, plain.category) if cat != "background"]
    assert objects
    for a, b in objects:  # validation crops: the exact box, twice the pixels
        assert b.shape[:2] == (2 * a.shape[0], 2 * a.shape[1])
    with build_apartment(ApartmentConfig(seed=seed, template=template_for_seed(seed))) as apt:
        view = next(iter(views_of(apt, np.random.default_rng(3), 1, 1.0, ViewConfig(), detail_scale=2)))
    (masks, crops), (_, noisy) = MASK_PASSES["clean-and-sensor"].looks(seed, CropDataConfig(detail_fraction=1.0))(view)
    (_, plain_crops), _ = MASK_PASSES["clean-and-sensor"].looks(seed, CropDataConfig())(view)
    assert [c.shape[0] for c in crops] == [2 * c.shape[0] for c in plain_crops]
    (_, s3), = MASK_PASSES["session-3"].looks(seed, CropDataConfig(detail_fraction=1.0))(view)
    assert all(c.shape[0] % 2 == 0 and c.shape[1] % 2 == 0 for c in s3)
