"""Equation (5) lifting (incl. a rotated, pitched camera) and the fine-search decision paths."""
from dataclasses import replace
import math

import numpy as np
import pytest

from falh.config import TEST_DOUBLES_PERCEPTION, FalhConfig, FineSearchConfig, LiftConfig
from falh.errors import FalhError
from falh.fine_search import (
    PATH_DETECTOR, PATH_PROMPT_FREE, REASON_BELOW_TAU, REASON_NO_DEPTH, REASON_NO_MASK, FineSearch,
    back_project, largest_cluster, lift_mask,
)
from falh.frames import RGBDFrame
from falh.geometry import Pose2D, camera_pose_from_ground
from falh.localize import Query
from falh.perception.doubles import PALETTE
from tests.falh.scene import intrinsics, two_objects, view

# 80x60 test images have fx = 60: pixels 3 cm apart at 2 m, so link clusters at 10 cm.
LIFT = LiftConfig(cluster_radius_m=0.1)


def test_equation_5_back_projection_by_hand():
    K = intrinsics()  # fx = fy = 60, cx = 39.5, cy = 29.5
    mask = np.zeros((60, 80), bool)
    mask[35, 45] = mask[0, 0] = mask[1, 1] = True
    depth = np.full((60, 80), np.nan, np.float32)
    depth[35, 45] = 3.0
    depth[0, 0] = 20.0  # beyond depth_max
    points = back_project(mask, depth, K, 0.1, 10.0)
    assert points.shape == (1, 3)
    assert points[0] == pytest.approx([3.0 * 5.5 / 60, 3.0 * 5.5 / 60, 3.0])


def _floor_frame(pose, pitch):
    """A camera at 1 m looking down at the floor z = 0: depth of pixel (row, col) by ray casting."""
    K = np.array([[60.0, 0, 40.0], [0, 60.0, 30.0], [0, 0, 1]])
    T = camera_pose_from_ground(pose, 1.0, pitch=pitch)
    rows, cols = np.mgrid[0:60, 0:80]
    rays = np.stack([(cols - 40.0) / 60.0, (rows - 30.0) / 60.0, np.ones_like(rows, float)], -1)
    down = -(rays @ T[:3, :3].T)[..., 2]  # world -z component of each optical ray (z-depth 1)
    with np.errstate(divide="ignore"):
        depth = np.where(down > 1e-6, 1.0 / down, np.nan).astype(np.float32)
    rgb = np.zeros((60, 80, 3), np.uint8)
    return RGBDFrame(rgb, depth, K, T, 0.0)


def test_lifting_with_a_rotated_and_pitched_camera():
    frame = _floor_frame(Pose2D(1.0, 2.0, math.pi / 2), pitch=math.pi / 4)
    mask = np.zeros((60, 80), bool)
    mask[30, 40] = True  # the principal point
    points = lift_mask(mask, frame, LiftConfig(erode_px=0, cluster_min_points=1))
    # 45 deg down from 1 m, facing world +y: the optical axis meets the floor 1 m ahead
    assert points[0] == pytest.approx([1.0, 3.0, 0.0], abs=1e-6)
    assert frame.depth[30, 40] == pytest.approx(math.sqrt(2), abs=1e-6)
    mask[20:40, 30:50] = True
    assert np.allclose(lift_mask(mask, frame, LIFT)[:, 2], 0.0, atol=1e-5)  # every point on the floor


def test_lifting_erodes_limits_and_keeps_the_largest_cluster():
    frame = two_objects()  # red at 2 m, gray background at 4 m; camera at origin facing +x
    mask = np.zeros((60, 80), bool)
    mask[17:43, 7:33] = True  # red rectangle plus a 3-px ring of background
    points = lift_mask(mask, frame, LIFT)
    # erosion leaves a 24x24 mask: 400 red points at 2 m + a 176-point background ring at 4 m,
    # which is a separate (smaller) cluster
    assert len(points) == 400
    assert np.allclose(points[:, 0], 2.0)  # no background point at 4 m survived
    strays = np.vstack([points, [[9.0, 9.0, 9.0]]])
    assert len(largest_cluster(strays, 0.1, 5)) == len(points)
    assert len(largest_cluster(points[:3], 0.1, 5)) == 0


def test_a_mask_that_erosion_empties_is_lifted_whole():
    """A thin object (two pixels wide, like a plant's stem) has no pixel left after erosion."""
    frame = two_objects()
    mask = np.zeros((60, 80), bool)
    mask[20:40, 15:17] = True  # inside the red object at 2 m
    points = lift_mask(mask, frame, replace(LIFT, erode_px=1, cluster_min_points=1))
    assert len(points) == 40 and np.allclose(points[:, 0], 2.0)
    # the whole mask still has to make a cluster of cluster_min_points
    assert len(lift_mask(mask, frame, replace(LIFT, erode_px=1, cluster_min_points=41))) == 0


def test_a_far_mask_under_depth_noise_is_clustered_at_the_noise_scale():
    """A 10x10-px patch 6 m away under the D435i's noise (sigma = k z^2 = 0.36 m): its points
    scatter along the ray so no 2 cm cluster holds 5 of them; with the sensor's k it is lifted,
    at the patch."""
    K = intrinsics()
    depth = np.full((60, 80), np.nan, np.float32)
    rng = np.random.default_rng(0)
    depth[25:35, 35:45] = 6.0 + rng.normal(0.0, 0.01 * 36, (10, 10))
    frame = RGBDFrame(np.zeros((60, 80, 3), np.uint8), depth, K, np.eye(4), 0.0)
    mask = np.isfinite(depth)
    lift = LiftConfig(erode_px=0)
    assert len(lift_mask(mask, frame, lift)) == 0  # no noise model: depth-less, as before
    points = lift_mask(mask, frame, lift, depth_noise_k=0.01)
    assert len(points) >= lift.cluster_min_points
    assert np.median(points[:, 2]) == pytest.approx(6.0, abs=0.3)
    assert len(lift_mask(mask, frame, replace(lift, noise_cluster_sigmas=0.0), depth_noise_k=0.01)) == 0


def _search(**kwargs):
    cfg = FalhConfig(perception=replace(TEST_DOUBLES_PERCEPTION, feature_dim=32), fine_search=FineSearchConfig(lift=LIFT, **kwargs))
    return FineSearch.from_config(cfg)


def test_language_query_uses_detector_and_lifts_goal():
    result = _search().search(two_objects(), "the red box")
    assert result.accepted and result.reason is None and result.path == PATH_DETECTOR
    goal = result.goal
    # red columns 11..28 after erosion -> mean optical x = 2 * (19.5 - 39.5) / 60 -> world y = +0.667
    assert goal.centroid == pytest.approx([2.0, 2 * 20 / 60, 1.0], abs=1e-6)
    assert goal.aabb_min[0] == pytest.approx(2.0) and goal.aabb_max[1] > goal.aabb_min[1]
    assert goal.score >= 0.15 and goal.mask.sum() == 400


def test_text_without_detection_falls_back_and_rejects_below_tau():
    result = _search().search(two_objects(), "a chair")
    assert not result.accepted and result.reason == REASON_BELOW_TAU and result.path == PATH_PROMPT_FREE


def test_image_query_uses_prompt_free_path():
    crop = np.empty((8, 8, 3), np.uint8)
    crop[:] = PALETTE["blue"]
    result = _search().search(two_objects(), Query(image=crop))
    assert result.accepted and result.path == PATH_PROMPT_FREE
    assert result.goal.centroid[0] == pytest.approx(3.0)


def test_rejections_say_why():
    checker = np.indices((60, 80)).sum(axis=0) % 2 == 0
    frame = view()
    rgb = frame.rgb.copy()
    rgb[checker] = PALETTE["white"]  # every region is one pixel: no mask survives min area
    noisy = RGBDFrame(rgb, frame.depth, frame.K, frame.T_world_cam, 0.0)
    assert _search().search(noisy, "red").reason == REASON_NO_MASK
    no_depth = two_objects()
    depth = no_depth.depth.copy()
    depth[20:40, 10:30] = np.nan
    blind = RGBDFrame(no_depth.rgb, depth, no_depth.K, no_depth.T_world_cam, 0.0)
    result = _search().search(blind, "red")
    assert result.reason == REASON_NO_DEPTH and result.score >= 0.15 and result.goal is None


def test_confidence_and_image_tau_are_separate_thresholds():
    frame = two_objects()
    either = "a red or blue box"  # cosine 0.71 with each box in the test doubles' space
    assert _search(confident_text=0.7).search(frame, either).confident
    possible = _search(confident_text=0.8).search(frame, either)
    assert possible.accepted and not possible.confident  # a possible goal, not the end of the search
    crop = np.empty((8, 8, 3), np.uint8)
    crop[:, :4], crop[:, 4:] = PALETTE["blue"], PALETTE["red"]  # cosine 0.71 with each box
    assert _search(tau_image=0.7).search(frame, Query(image=crop)).accepted
    strict = _search(tau=0.15, tau_image=0.8).search(frame, Query(image=crop))
    assert not strict.accepted and strict.reason == REASON_BELOW_TAU  # the text tau does not apply to images


def test_verify_near_scores_only_the_object_at_the_goal():
    frame = two_objects()  # red centre ~(2, 0.67, 1), blue ~(3, -0.5, 1.1)
    search = _search()
    at_red = search.verify_near(frame, "the red box", [2.0, 0.67, 1.0], radius_m=0.5)
    assert at_red.accepted and at_red.goal.centroid == pytest.approx([2.0, 2 * 20 / 60, 1.0], abs=1e-6)
    at_blue = search.verify_near(frame, "the red box", at_red.goal.centroid + [1.0, -1.17, 0.0], radius_m=0.5)
    assert not at_blue.accepted  # the red box elsewhere in the view does not vouch for the blue one
    nowhere = search.verify_near(frame, "the red box", [9.0, 9.0, 0.0], radius_m=0.5)
    assert nowhere.reason == REASON_NO_MASK and nowhere.goal is None
    with pytest.raises(FalhError):
        FineSearchConfig(tau=0.3, confident_text=0.2)
