"""Equation (1): box masks first, full-image masks only where they add missing extents."""
import dataclasses

import numpy as np

from falh.config import TEST_DOUBLES_PERCEPTION
from falh.perception import PerceptionPipeline, merge_masks
from falh.perception.merge import SOURCE_BOX, SOURCE_FULL, dilated_boundary, iou
from tests.falh.scene import two_objects

H, W = 60, 80
CFG = dataclasses.replace(TEST_DOUBLES_PERCEPTION, min_mask_area_px=10)


def rect(x0, y0, x1, y1):
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def run(box, full, cfg=CFG, full_scores=None):
    box = np.array(box, bool).reshape(-1, H, W)
    full = np.array(full, bool).reshape(-1, H, W)
    scores = np.ones(len(full)) if full_scores is None else np.asarray(full_scores, float)
    return merge_masks(box, np.linspace(1, 0.5, len(box)), full, scores, cfg)


def test_dilated_boundary_is_three_pixels_wide():
    band = dilated_boundary(rect(10, 10, 30, 30))
    # inner contour ring (x 10..29) thickened by one pixel each side -> rows 9..11 at the top
    assert band[9:12, 15].all() and not band[12, 15] and not band[8, 15]
    assert iou(rect(0, 0, 10, 10), rect(5, 0, 15, 10)) == 50 / 150


def test_box_masks_take_precedence_over_duplicate_full_masks():
    box = rect(10, 10, 30, 30)
    near_duplicate = rect(11, 10, 31, 30)  # IoU 380/420 = 0.90
    out = run([box], [near_duplicate])
    assert out.sources == (SOURCE_BOX,)
    assert np.array_equal(out.masks[0], box)


def test_full_mask_completing_a_missing_extent_is_added():
    out = run([rect(10, 10, 30, 30)], [rect(40, 10, 60, 30)])
    assert out.sources == (SOURCE_BOX, SOURCE_FULL)


def test_full_mask_mostly_inside_box_masks_is_dropped():
    # all of the full mask lies in the box mask, away from its contour; IoU 144/400 = 0.36
    box = rect(10, 10, 30, 30)
    full = rect(14, 14, 26, 26)
    assert run([box], [full]).sources == (SOURCE_BOX,)
    assert run([box], [full], dataclasses.replace(CFG, merge_inside_box_max=1.0)).sources == (SOURCE_BOX, SOURCE_FULL)


def test_boundary_rule_drops_a_union_of_kept_masks_that_iou_misses():
    left, right = rect(10, 10, 30, 30), rect(32, 10, 52, 30)
    union_like = rect(10, 10, 52, 30)  # IoU with each: 400/840 = 0.48 < 0.5
    assert iou(union_like, left) < 0.5 and iou(union_like, right) < 0.5
    cfg = dataclasses.replace(CFG, merge_inside_box_max=1.0)
    # full-image masks only: left and right kept, the union's contour lies on theirs -> dropped
    out = run([], [left, right, union_like], cfg, full_scores=[0.9, 0.9, 0.8])
    assert len(out.masks) == 2 and not any(np.array_equal(m, union_like) for m in out.masks)
    # box masks count as kept contours too
    out = run([left, right], [union_like], cfg)
    assert out.sources == (SOURCE_BOX, SOURCE_BOX)
    # the rule disabled: IoU alone lets the duplicate union through
    out = run([left, right], [union_like], dataclasses.replace(cfg, merge_boundary_overlap_max=1.0))
    assert out.sources == (SOURCE_BOX, SOURCE_BOX, SOURCE_FULL)


def test_neighbour_sharing_one_edge_is_kept():
    # a touching neighbour shares 1 of its 4 sides: ~25 % of its contour -> kept
    out = run([], [rect(10, 10, 30, 30), rect(30, 10, 50, 30)])
    assert out.sources == (SOURCE_FULL, SOURCE_FULL)


def test_small_masks_and_mask_cap():
    assert len(run([rect(0, 0, 3, 3)], [rect(5, 5, 8, 8)]).masks) == 0
    many = [rect(4 * i, 0, 4 * i + 4, 10) for i in range(10)]
    out = run([], many, dataclasses.replace(CFG, max_masks_per_frame=4))
    assert len(out.masks) == 4


def test_pipeline_on_a_synthetic_view():
    pipeline = PerceptionPipeline.from_config(dataclasses.replace(TEST_DOUBLES_PERCEPTION, feature_dim=32))
    result = pipeline(two_objects())
    # red and blue come from the box path; the gray background from the full-image path
    assert result.sources.count(SOURCE_BOX) == 2 and result.sources.count(SOURCE_FULL) == 1
    assert result.features.shape == (3, 32) and result.features.dtype == np.float32
    assert np.allclose(np.linalg.norm(result.features, axis=1), 1.0)
    red = result.masks[0]
    assert red[20:40, 10:30].all() and red.sum() == 400


UNIONS = dataclasses.replace(CFG, pair_union_max_fraction=0.2, pair_union_gap_px=1)


def merged_of(masks, scores):
    from falh.perception.merge import MergedMasks
    return MergedMasks(np.array(masks, bool), (SOURCE_BOX,) * len(masks), np.asarray(scores, float))


def test_adjacent_fragments_also_get_their_union():
    from falh.perception.merge import SOURCE_PAIR, add_adjacent_unions
    left, right, far = rect(10, 10, 20, 20), rect(21, 10, 30, 20), rect(60, 40, 70, 50)  # a 1 px gap; far away
    out = add_adjacent_unions(merged_of([left, right, far], [0.8, 0.6, 0.9]), UNIONS)
    assert out.sources == (SOURCE_BOX, SOURCE_BOX, SOURCE_BOX, SOURCE_PAIR)
    assert np.array_equal(out.masks[3], left | right)
    assert out.scores[3] == 0.3  # after both parts
    # a gap wider than pair_union_gap_px, a union too large, or no room left: nothing added
    assert len(add_adjacent_unions(merged_of([left, rect(23, 10, 30, 20)], [1, 1]), UNIONS).masks) == 2
    assert len(add_adjacent_unions(merged_of([left, right], [1, 1]), dataclasses.replace(UNIONS, pair_union_max_fraction=0.03)).masks) == 2
    assert len(add_adjacent_unions(merged_of([left, right], [1, 1]), dataclasses.replace(UNIONS, max_masks_per_frame=2)).masks) == 2
    assert len(add_adjacent_unions(merged_of([left, right], [1, 1]), dataclasses.replace(UNIONS, pair_union_max_fraction=0.0)).masks) == 2


def test_pipeline_perceives_a_frame_once():
    pipeline = PerceptionPipeline.from_config(dataclasses.replace(TEST_DOUBLES_PERCEPTION, feature_dim=32))
    frame = two_objects()
    first = pipeline(frame)
    assert pipeline(frame) is first  # fine search, its detector and the memory share the work
    again = pipeline(two_objects())  # an equal but new frame is perceived anew
    assert again is not first and np.array_equal(again.features, first.features)


def test_depth_median_removes_noise_and_keeps_holes():
    from falh.perception.pipeline import median_filtered_depth

    frame = two_objects()
    rng = np.random.default_rng(0)
    noisy_depth = (frame.depth + rng.normal(0, 0.04, frame.depth.shape)).astype(np.float32)
    noisy_depth[5:8, 5:8] = np.nan  # a sensor hole
    noisy = dataclasses.replace(frame, depth=noisy_depth)
    out = median_filtered_depth(noisy, 5)
    flat = (slice(45, 55), slice(40, 70))  # background only
    assert np.nanstd(out.depth[flat]) < 0.6 * np.nanstd(noisy_depth[flat])
    assert np.isnan(out.depth[5:8, 5:8]).all() and out.depth.dtype == np.float32
    assert median_filtered_depth(noisy, 0) is noisy


def test_prepared_frame_is_computed_once_per_frame():
    pipeline = PerceptionPipeline.from_config(dataclasses.replace(TEST_DOUBLES_PERCEPTION, feature_dim=32))
    frame = two_objects()
    assert pipeline.prepared(frame) is pipeline.prepared(frame)
    assert pipeline.prepared(frame) is not frame  # the default median filter is on


def test_masks_grow_over_depth_holes_but_not_onto_valid_depth():
    from falh.perception.merge import grow_into_depth_holes

    depth = np.full((H, W), 2.0, np.float32)
    depth[19, 10:30] = np.nan  # the voided rim under an object
    depth[10:30, 30:33] = np.nan  # the stereo shadow beside it
    inner = rect(10, 10, 30, 19)
    grown = grow_into_depth_holes(inner[None], depth, 2)[0]
    # the whole rim, and the shadow as far as 2 px from the mask (rows 8-20, columns up to 31)
    assert np.array_equal(grown & ~inner, rect(10, 19, 30, 20) | rect(30, 10, 32, 21))
    assert not (grown & ~np.isnan(depth) & ~inner).any()  # valid depth never joins
    assert np.array_equal(grow_into_depth_holes(inner[None], depth, 0)[0], inner)
    assert np.array_equal(grow_into_depth_holes(inner[None], np.full((H, W), 2.0, np.float32), 2)[0], inner)


def test_masks_at_the_frame_edge_are_carried_over_the_rim_where_depth_is_continuous():
    from falh.perception.merge import extend_over_image_rim

    depth = np.full((H, W), 2.0, np.float32)
    depth[:, :2] = 3.0  # left rim: the wall behind, a depth jump
    depth[H - 2:, 40:44] = np.nan  # bottom rim: no depth under part of the mask
    at_bottom = rect(30, 50, 50, H - 2)  # (x0, y0, x1, y1): ends where the segmenter's rim begins
    at_left = rect(2, 10, 12, 20)
    inside = rect(20, 20, 30, 30)
    out = extend_over_image_rim(np.stack([at_bottom, at_left, inside]), depth, 2)
    # carried down to the last row, except where the rim has no depth
    assert np.array_equal(out[0], at_bottom | (rect(30, H - 2, 50, H) & ~np.isnan(depth)))
    assert np.array_equal(out[1], at_left)  # the rim beyond it is farther: another surface
    assert np.array_equal(out[2], inside)
    assert np.array_equal(extend_over_image_rim(at_bottom[None], depth, 0)[0], at_bottom)
    assert not (extend_over_image_rim(at_bottom[None], np.full((H, W), np.nan, np.float32), 2)[0] & ~at_bottom).any()


def test_small_masks_are_cropped_with_context_on_clean_depth_only():
    import pytest

    from falh.errors import FalhError
    from falh.perception.crops import tight_crop

    rgb = (np.arange(H * W * 3) % 251).astype(np.uint8).reshape(H, W, 3)
    small, large, corner = rect(50, 40, 70, 50), rect(5, 5, 75, 55), rect(0, 0, 20, 10)  # (x0, y0, x1, y1)
    assert tight_crop(rgb, small).shape == (10, 20, 3)
    assert np.array_equal(tight_crop(rgb, small, 0.1, 60), rgb[38:52, 48:72])  # 0.1 x 20 px each side
    assert tight_crop(rgb, large, 0.1, 60).shape == (50, 70, 3)  # long side 70 >= 60: the box only
    assert tight_crop(rgb, corner, 0.1, 60).shape == (12, 22, 3)  # clipped at the image's edge
    encoded = []

    class Spy:
        dim = 4

        def encode_images(self, crops):
            encoded.extend(c.shape for c in crops)
            return np.tile(np.array([1.0, 0, 0, 0], np.float32), (len(crops), 1))

    frame = two_objects()
    for noise_k, expect in ((0.0, (24, 24, 3)), (0.01, (20, 20, 3))):
        cfg = dataclasses.replace(TEST_DOUBLES_PERCEPTION, depth_noise_k=noise_k, crop_context=0.1)
        pipeline = PerceptionPipeline(cfg, None, None, None, Spy())
        encoded.clear()
        pipeline.encode_masks(frame, np.array([rect(10, 20, 30, 40)]))
        assert encoded == [expect]
    with pytest.raises(FalhError, match="crop_context"):
        dataclasses.replace(TEST_DOUBLES_PERCEPTION, crop_context=-0.1)


def test_detail_crops_cut_the_same_box_from_the_detail_image():
    import pytest

    from falh.errors import FalhError
    from falh.perception.crops import tight_crop

    rgb = (np.arange(H * W * 3) % 251).astype(np.uint8).reshape(H, W, 3)
    detail = np.repeat(np.repeat(rgb, 2, axis=0), 2, axis=1)
    small = rect(50, 40, 70, 50)
    assert np.array_equal(tight_crop(detail, small, 0.1, 60, scale=2), np.repeat(np.repeat(rgb[38:52, 48:72], 2, 0), 2, 1))
    with pytest.raises(FalhError, match="not 2 x"):
        tight_crop(rgb, small, scale=2)

    class Spy:
        """Encodes a crop by its size: plain and detail crops get orthogonal features."""
        dim = 4

        def encode_images(self, crops):
            return np.array([[1.0, 0, 0, 0] if c.shape[0] == 20 else [0, 1.0, 0, 0] for c in crops], np.float32)

    frame = two_objects()
    plain_rgb = frame.rgb
    frame = dataclasses.replace(frame, rgb_detail=np.repeat(np.repeat(plain_rgb, 2, axis=0), 2, axis=1))
    masks = np.array([rect(10, 20, 30, 40)])
    expect = {"off": [1.0, 0, 0, 0], "detail": [0, 1.0, 0, 0], "average": [0.5 ** 0.5, 0.5 ** 0.5, 0, 0]}
    for mode, feature in expect.items():
        cfg = dataclasses.replace(TEST_DOUBLES_PERCEPTION, depth_noise_k=0.01, detail_crops=mode)
        pipeline = PerceptionPipeline(cfg, None, None, None, Spy())
        assert np.allclose(pipeline.encode_masks(frame, masks), [feature]), mode
        # A frame without a detail image is encoded from its plain crops whatever the mode.
        assert np.allclose(pipeline.encode_masks(two_objects(), masks), [[1.0, 0, 0, 0]]), mode
    with pytest.raises(FalhError, match="detail_crops"):
        dataclasses.replace(TEST_DOUBLES_PERCEPTION, detail_crops="both")


def test_dimmed_crops_darken_only_the_box_pixels_off_the_mask():
    from falh.perception.crops import dimmed_crop, tight_crop

    rgb = np.full((H, W, 3), 200, np.uint8)
    mask = rect(10, 20, 30, 40)
    mask[20:25, 10:15] = False  # a notch: the box's corner lies off the mask
    crop = dimmed_crop(rgb, mask, 0.4)
    assert crop.shape == tight_crop(rgb, mask).shape and crop.dtype == np.uint8
    assert (crop[:5, :5] == 80).all() and (crop[5:, :] == 200).all() and (crop[:, 5:] == 200).all()
    detail = np.repeat(np.repeat(rgb, 2, axis=0), 2, axis=1)
    big = dimmed_crop(detail, mask, 0.4, scale=2)
    assert big.shape == (40, 40, 3) and (big[:10, :10] == 80).all() and (big[10:, :] == 200).all()


def test_masks_are_encoded_from_their_box_and_dimmed_crops_averaged():
    import pytest

    from falh.errors import FalhError

    class Spy:
        """Dimmed crops (a dark corner) and box crops get orthogonal features, as do plain and detail."""
        dim = 4

        def encode_images(self, crops):
            out = np.zeros((len(crops), 4), np.float32)
            for i, c in enumerate(crops):
                out[i, (c.shape[0] != 20) + 2 * (c[0, 0, 0] < 100)] = 1.0
            return out

    frame = two_objects()
    frame = dataclasses.replace(frame, rgb=np.full_like(frame.rgb, 200))
    frame = dataclasses.replace(frame, rgb_detail=np.repeat(np.repeat(frame.rgb, 2, axis=0), 2, axis=1))
    mask = rect(10, 20, 30, 40)
    mask[20:25, 10:15] = False
    half = 0.5 ** 0.5
    expect = {("off", None): [1.0, 0, 0, 0], ("average", None): [half, half, 0, 0],
              ("off", 0.4): [half, 0, half, 0], ("detail", 0.4): [0, half, 0, half], ("average", 0.4): [0.5] * 4}
    for (mode, dim), feature in expect.items():
        cfg = dataclasses.replace(TEST_DOUBLES_PERCEPTION, depth_noise_k=0.01, detail_crops=mode, crop_background_dim=dim)
        pipeline = PerceptionPipeline(cfg, None, None, None, Spy())
        assert np.allclose(pipeline.encode_masks(frame, mask[None]), [feature]), (mode, dim)
    off = PerceptionPipeline(dataclasses.replace(TEST_DOUBLES_PERCEPTION, crop_background_dim=None), None, None, None, Spy())
    with pytest.raises(FalhError, match="crop_background_dim"):
        off.crops(frame, mask[None], dimmed=True)
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(FalhError, match="crop_background_dim"):
            dataclasses.replace(TEST_DOUBLES_PERCEPTION, crop_background_dim=bad)


TRIMS = dataclasses.replace(CFG, object_trim_min_cut=0.3)


def test_a_mask_spilling_off_the_object_map_is_also_proposed_trimmed_to_it():
    from falh.perception.merge import SOURCE_TRIM, add_object_trims
    cup_on_board = rect(10, 10, 40, 30)  # the cup is x 10-20, the board x 20-40
    cup = rect(10, 10, 20, 30)
    prob = np.where(cup, 0.9, 0.1)
    out = add_object_trims(merged_of([cup_on_board], [0.8]), prob, 0.5, TRIMS)
    assert out.sources == (SOURCE_BOX, SOURCE_TRIM) and np.array_equal(out.masks[1], cup)
    assert out.scores[1] == 0.4  # after the mask it was cut from
    # two object pieces in one merged mask: each its own mask
    mug, bowl = rect(10, 10, 16, 30), rect(30, 10, 36, 30)
    out = add_object_trims(merged_of([cup_on_board], [0.8]), np.where(mug | bowl, 0.9, 0.1), 0.5, TRIMS)
    assert len(out.masks) == 3 and np.array_equal(out.masks[1], mug) and np.array_equal(out.masks[2], bowl)


def test_no_trim_where_the_cut_is_small_repeats_a_mask_or_is_off():
    from falh.perception.merge import add_object_trims
    mask = rect(10, 10, 40, 30)
    mostly_object = np.where(rect(10, 10, 35, 30), 0.9, 0.1)  # the trim would cut 1/6 < 0.3
    assert len(add_object_trims(merged_of([mask], [1]), mostly_object, 0.5, TRIMS).masks) == 1
    cup = rect(10, 10, 20, 30)
    prob = np.where(cup, 0.9, 0.1)
    assert len(add_object_trims(merged_of([mask, cup], [1, 1]), prob, 0.5, TRIMS).masks) == 2  # the cup is kept already
    assert len(add_object_trims(merged_of([mask], [1]), prob, 0.5, dataclasses.replace(TRIMS, object_trim_min_cut=0.0)).masks) == 1
    assert len(add_object_trims(merged_of([mask], [1]), prob, 0.5, dataclasses.replace(TRIMS, max_masks_per_frame=1)).masks) == 1
    tiny = np.where(rect(10, 10, 12, 14), 0.9, 0.1)  # 8 px < min_mask_area_px
    assert len(add_object_trims(merged_of([mask], [1]), tiny, 0.5, TRIMS).masks) == 1


def test_object_trims_come_only_from_a_segmenter_with_an_objectness_map():
    """As object priors do: the test doubles' segmenter has no map, so trims on or off give the
    same masks."""
    on, off = (PerceptionPipeline.from_config(dataclasses.replace(TEST_DOUBLES_PERCEPTION, feature_dim=32,
                                                                  object_trim_min_cut=cut)) for cut in (0.3, 0.0))
    a, b = on(two_objects()), off(two_objects())
    assert a.sources == b.sources and np.array_equal(a.masks, b.masks)
