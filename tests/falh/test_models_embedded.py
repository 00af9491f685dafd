"""The offline default models: load without any network, behave sanely on bad input."""
from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

pytest.importorskip("torch", reason="torch not installed (pip install torch==2.13.0)")
os.environ["HF_HUB_OFFLINE"] = "1"  # prove the defaults never reach for a model hub

from falh.config import EMBEDDED_PERCEPTION  # noqa: E402
from falh.errors import FalhError  # noqa: E402
from falh.frames import RGBDFrame  # noqa: E402
from falh.models.config import ModelsConfig  # noqa: E402
from falh.perception import FULL_SEGMENTERS, IMAGE_ENCODERS, TEXT_ENCODERS, PerceptionPipeline  # noqa: E402


@pytest.fixture(scope="module")
def text_encoder():
    return TEXT_ENCODERS.create("minilm-l6", EMBEDDED_PERCEPTION)


@pytest.fixture(scope="module")
def pipeline():
    return PerceptionPipeline.from_config(EMBEDDED_PERCEPTION)


def _frame(rgb: np.ndarray, depth: np.ndarray) -> RGBDFrame:
    h, w = depth.shape
    K = np.array([[200.0, 0, w / 2], [0, 200.0, h / 2], [0, 0, 1]])
    return RGBDFrame(rgb, depth.astype(np.float32), K, np.eye(4), 0.0)


def test_text_encoder_is_offline_normalised_and_knows_synonyms(text_encoder):
    t = text_encoder.encode_texts(["couch", "a sofa", "a coffee mug", "something to drink coffee from", "a hammer"])
    assert t.shape == (5, 384) and t.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-5)
    assert t[0] @ t[1] > t[0] @ t[2]
    assert t[3] @ t[2] > t[3] @ t[4]
    again = text_encoder.encode_texts(["a hammer"])  # served from the cache, identical
    np.testing.assert_array_equal(again[0], t[4])


def test_image_encoder_outputs_unit_vectors(pipeline):
    crops = [np.full((30, 12, 3), (200, 30, 30), np.uint8), np.zeros((5, 40, 3), np.uint8)]
    f = pipeline.image_encoder.encode_images(crops)
    assert f.shape == (2, 384) and f.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, atol=1e-4)
    assert pipeline.image_encoder.encode_images([]).shape == (0, 384)


def test_fused_backbone_matches_the_module_it_was_folded_from(pipeline):
    """The inference path folds batch norms into convolutions; it must compute what the torch
    module computes (plain and fine-tuned layers alike), for any batch size."""
    import torch

    backbone = pipeline.image_encoder.backbone
    rng = np.random.default_rng(3)
    crops = [rng.integers(0, 255, (int(rng.integers(8, 90)), int(rng.integers(8, 90)), 3), dtype=np.uint8)
             for _ in range(5)]
    with torch.inference_mode():
        x = torch.from_numpy(backbone.preprocess(crops))
        module = backbone.model.extract_features(x).mean(dim=(2, 3)).numpy()
    fused = backbone.features(crops)
    assert fused.shape == (5, 1280)
    np.testing.assert_allclose(fused, module, atol=2e-4, rtol=1e-4)
    np.testing.assert_allclose(backbone.features(crops[2:3])[0], fused[2], atol=2e-5)


def test_flip_average_is_mirror_invariant():
    cfg = dataclasses.replace(EMBEDDED_PERCEPTION, models=ModelsConfig(flip_average=True))
    enc = IMAGE_ENCODERS.create("effnet-lite0-minilm", cfg)
    rng = np.random.default_rng(0)
    crop = rng.integers(0, 255, (24, 18, 3), dtype=np.uint8)
    f = enc.encode_images([crop, np.ascontiguousarray(crop[:, ::-1])])
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, atol=1e-4)
    np.testing.assert_allclose(f[0], f[1], atol=1e-4)


def test_bad_backend_name_lists_valid_names():
    with pytest.raises(FalhError, match=r"unknown image encoder 'clip-typo'; valid names: .*effnet-lite0-minilm"):
        IMAGE_ENCODERS.create("clip-typo", EMBEDDED_PERCEPTION)


def test_missing_head_names_the_file_and_how_to_make_it(tmp_path):
    missing = tmp_path / "head.npz"
    cfg = dataclasses.replace(EMBEDDED_PERCEPTION, models=ModelsConfig(image_head_path=str(missing)))
    with pytest.raises(FalhError, match=r"head\.npz not found.*falh-sim train-encoder"):
        IMAGE_ENCODERS.create("effnet-lite0-minilm", cfg)


def test_black_and_depthless_frames_yield_no_masks(pipeline):
    h, w = 60, 80
    rng = np.random.default_rng(0)
    black = _frame(np.zeros((h, w, 3), np.uint8), np.full((h, w), 2.0))
    no_depth = _frame(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), np.full((h, w), np.nan))
    for frame in (black, no_depth):
        result = pipeline(frame)
        assert result.masks.shape == (0, h, w) and result.features.shape == (0, 384)
        assert len(FULL_SEGMENTERS.create("rgbd-colour-geometric", EMBEDDED_PERCEPTION).segment(frame)) == 0


def _floor_from_above(fx: float, h: int = 240, w: int = 424):
    """A 424x240 camera looking straight down at a floor 1 m below (optical z = -world z)."""
    K = np.array([[fx, 0, w / 2 - 0.5], [0, fx, h / 2 - 0.5], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    return h, w, K, T, np.full((h, w, 3), (150, 120, 90), np.uint8), np.full((h, w), 1.0, np.float32)


def test_a_box_on_a_floor_is_segmented(pipeline):
    """A small box on a floor plane seen from 1 m up, in a 424x240 frame: one mask over it."""
    h, w, K, T, rgb, depth = _floor_from_above(fx=120.0)
    depth[50:70, 70:94] = 0.8
    rgb[50:70, 70:94] = (200, 30, 30)
    result = pipeline(RGBDFrame(rgb, depth, K, T, 0.0))
    truth = np.zeros((h, w), bool)
    truth[50:70, 70:94] = True
    ious = [(m & truth).sum() / (m | truth).sum() for m in result.masks]
    assert ious and max(ious) > 0.7


def test_a_box_whose_silhouette_has_no_depth_keeps_its_rim(pipeline):
    """A stereo camera voids the pixels on both sides of a depth jump: the mask still covers the
    whole box (its crop shows all of it), and the floor around it stays out."""
    h, w, K, T, rgb, depth = _floor_from_above(fx=120.0)
    depth[50:70, 70:94] = 0.8
    rgb[50:70, 70:94] = (200, 30, 30)
    rim = np.zeros((h, w), bool)
    rim[49:71, 69:95] = True
    rim[51:69, 71:93] = False
    depth[rim] = np.nan
    result = pipeline(RGBDFrame(rgb, depth, K, T, 0.0))
    truth = np.zeros((h, w), bool)
    truth[50:70, 70:94] = True
    best = max(result.masks, key=lambda m: (m & truth).sum())
    assert (best & truth).sum() == truth.sum()
    assert (best & ~truth).sum() <= 2 * (truth.shape[0] + truth.shape[1])  # at most the outer rim ring


def test_flat_faces_score_below_curved_objects():
    """The geometric prior: a raised flat slab (a furniture face) ranks below a dome of the same
    footprint (an object), seen from 1 m above a floor."""
    from falh.models.geometric import GeometricBoxProposer

    h, w, K, T, rgb, depth = _floor_from_above(fx=240.0)
    vs, us = np.mgrid[0:h, 0:w]
    dome = (us - 100.0) ** 2 + (vs - 120.0) ** 2 < 30.0 ** 2
    depth[dome] = 1.0 - 0.12 * np.sqrt(1.0 - ((us[dome] - 100.0) ** 2 + (vs[dome] - 120.0) ** 2) / 30.0 ** 2)
    slab = (np.abs(us - 320) < 27) & (np.abs(vs - 120) < 27)
    depth[slab] = 0.9
    rgb[dome | slab] = (200, 30, 30)
    boxes = GeometricBoxProposer(EMBEDDED_PERCEPTION).propose(RGBDFrame(rgb, depth, K, T, 0.0))
    centres = (boxes.boxes[:, 0] + boxes.boxes[:, 2]) / 2
    dome_score = boxes.scores[np.abs(centres - 100) < 10]
    slab_score = boxes.scores[np.abs(centres - 320) < 10]
    assert len(dome_score) == 1 and len(slab_score) == 1
    assert dome_score[0] > 2 * slab_score[0]


def test_plane_offset_histogram_survives_float32_rounding_and_holes():
    from falh.models.geometric import _peaks

    # float32 offsets whose minimum rounds onto its bin's upper edge (bin -1 before the fix)
    offsets = np.array([-5.88, -5.88, -5.78, np.nan], np.float32)
    peaks = _peaks(offsets, 0.02, 2)
    assert len(peaks) >= 1 and abs(peaks[0] - (-5.88)) <= 0.02 + 1e-6


def _speck_scene(island_height_m: float, island_colour=(150, 120, 90), plane_around: bool = True):
    """A floor at z = 0 seen 2 m away, with one 16x16 px island whose points lie island_height_m
    above it (a patch whose noisy normals failed the plane test, or an object)."""
    import cv2

    h, w = 60, 80
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    world = np.stack([xs * 0.02, ys * 0.02, np.zeros_like(xs)], axis=-1)
    island = np.zeros((h, w), bool)
    island[20:36, 30:46] = True
    world[island, 2] = island_height_m
    rgb = np.full((h, w, 3), (150, 120, 90), np.uint8)
    rgb[island] = island_colour
    plane = ~island if plane_around else np.zeros((h, w), bool)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(island.astype(np.uint8), connectivity=4)
    return labels, stats, plane, world, np.full((h, w), 2.0, np.float32), rgb, island


def test_a_patch_lying_on_its_plane_in_its_colour_is_plane_not_an_object():
    from falh.models.geometric import _plane_specks

    def specks(*args, on_table: bool = False, **kwargs):
        labels, stats, plane, world, depth, rgb, island = _speck_scene(*args, **kwargs)
        found, raised = _plane_specks(labels, stats, plane, plane if on_table else np.zeros_like(plane), world, depth, rgb, 64)
        return bool(found[island].all()), bool(found.any()), bool(raised.any())

    assert specks(0.01) == (True, True, False)  # within the depth noise at 2 m: part of the floor
    assert specks(0.01, on_table=True) == (True, True, True)  # part of a table top stays raised with it
    assert specks(0.10)[1] is False  # stands 10 cm out of the floor: an object
    assert specks(0.01, island_colour=(40, 160, 60))[1] is False  # flat, but not the floor's colour
    assert specks(0.01, plane_around=False)[1] is False  # not enclosed by a plane


def test_a_noisy_wall_is_found_as_a_plane_when_the_sensor_noise_is_known():
    """A wall 3 m ahead under D435i-like noise (sigma = 0.01 z^2, then the pipeline's median):
    2-pixel normals scatter too widely for the plane test, so the wall is one big non-plane
    region unless the segmenters are told the noise; the box in front of it stays an object."""
    from falh.models.geometric import analyse
    from falh.perception.pipeline import median_filtered_depth

    h, w, f = 240, 424, 210.0
    K = np.array([[f, 0, w / 2 - 0.5], [0, f, h / 2 - 0.5], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # optical z forward = world x, camera 0.5 m up
    T[2, 3] = 0.5
    v = np.arange(h)[:, None] - K[1, 2]
    with np.errstate(divide="ignore"):
        floor_z = np.where(v > 0, 0.5 * f / v, np.inf)
    depth = np.minimum(np.full((h, w), 3.0), np.broadcast_to(floor_z, (h, w))).astype(np.float32)
    wall = depth == 3.0
    rgb = np.where(wall[..., None], np.array((200, 200, 190), np.uint8), np.array((150, 120, 90), np.uint8)).astype(np.uint8)
    box = np.zeros((h, w), bool)
    box[100:140, 190:230] = True
    depth[box] = 2.5
    rgb[box] = (180, 40, 40)
    wall &= ~box
    noise = np.random.default_rng(0).standard_normal(depth.shape).astype(np.float32) * 0.01 * depth ** 2
    frame = median_filtered_depth(RGBDFrame(rgb, (depth + noise).astype(np.float32), K, T, 0.0), 5)

    def wall_on_planes_and_box_iou(depth_noise_k):
        g = analyse(frame, 64, depth_noise_k)
        islands = [g.islands == label for label in range(1, len(g.island_stats)) if g.island_stats[label][4] >= 64]
        return (g.plane & wall).sum() / wall.sum(), max((m & box).sum() / (m | box).sum() for m in islands)

    unaware, aware = wall_on_planes_and_box_iou(0.0), wall_on_planes_and_box_iou(0.01)
    assert unaware[0] < 0.2 and aware[0] > 0.9
    assert aware[1] > 0.9


def test_depth_noise_must_be_a_non_negative_number():
    with pytest.raises(FalhError, match="perception.depth_noise_k"):
        dataclasses.replace(EMBEDDED_PERCEPTION, depth_noise_k=-0.01)


def _best_cover(result, truth: np.ndarray) -> float:
    return max(((m & truth).sum() / truth.sum() for m in result.masks), default=0.0)


def test_a_thin_object_lying_on_a_clean_floor_is_not_taken_into_it(pipeline):
    """A remote-like slab 1.2 cm high on a floor, clean depth: the floor plane keeps its own
    height within 1 cm, so the slab stays out of it and has a mask."""
    h, w, K, T, rgb, depth = _floor_from_above(fx=120.0)
    depth[100:112, 150:200] = 1.0 - 0.012
    rgb[100:112, 150:200] = (60, 60, 60)
    truth = np.zeros((h, w), bool)
    truth[100:112, 150:200] = True
    assert _best_cover(pipeline(RGBDFrame(rgb, depth, K, T, 0.0)), truth) >= 0.5


def test_a_cushion_lying_flat_is_a_plane_and_a_mask(pipeline):
    """A 0.4 x 0.4 m top 12 cm above the floor is large enough to be a plane; it measures like
    an object, so it is also proposed as a mask."""
    from falh.models.geometric import GEOMETRY

    h, w, K, T, rgb, depth = _floor_from_above(fx=120.0)
    top = np.zeros((h, w), bool)
    top[80:140, 160:220] = True                      # ~0.44 m at 0.88 m
    depth[top] = 0.88
    rgb[top] = (200, 40, 40)
    frame = RGBDFrame(rgb, depth, K, T, 0.0)
    result = pipeline(frame)
    geometry = GEOMETRY.get(pipeline.prepared(frame), EMBEDDED_PERCEPTION.min_mask_area_px)
    assert geometry.plane[top].mean() > 0.8 and (geometry.plane_parts[top] > 0).mean() > 0.8  # less its rim
    assert _best_cover(result, top) >= 0.8
    assert not (geometry.plane_parts[~top] > 0).any()   # the floor is no object


def test_holes_at_the_masks_depth_are_filled_and_holes_that_show_the_background_are_not():
    from falh.models.geometric import fill_coplanar_holes

    depth = np.full((40, 40), 3.0, np.float32)
    ring = np.zeros((40, 40), bool)
    ring[10:30, 10:30] = True
    ring[15:25, 15:25] = False
    depth[10:30, 10:30] = 1.0                        # a screen in its bezel, both at 1 m
    filled = fill_coplanar_holes(ring, depth)
    assert filled[15:25, 15:25].all() and filled.sum() == 400
    depth[15:25, 15:25] = 3.0                        # a mug's handle: the wall shows through
    assert (fill_coplanar_holes(ring, depth) == ring).all()
