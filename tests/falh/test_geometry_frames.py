import math

import numpy as np
import pytest

from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.geometry import (
    Pose2D, body_from_optical, camera_ground_pose, camera_pose_from_ground, invert, optical_from_body,
    validate_rigid, wrap_angle,
)
from tests.falh.scene import intrinsics, view


@pytest.mark.parametrize(
    "T, words",
    [
        (np.diag([2.0, 1.0, 1.0, 1.0]), "orthonormal"),
        (np.diag([-1.0, 1.0, 1.0, 1.0]), "reflection"),
        (np.array([[1, 0.1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), "orthonormal"),
        (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]), "last row"),
        (np.full((4, 4), np.nan), "NaN"),
        (np.eye(3), "4x4"),
    ],
)
def test_non_rigid_pose_refused(T, words):
    with pytest.raises(FalhError, match=words):
        validate_rigid(T, "T_test")


def test_optical_body_round_trip_and_axes():
    T_world_body = np.eye(4)
    T_world_cam = optical_from_body(T_world_body)
    # optical z (forward) is world x, optical x (right) is world -y, optical y (down) is world -z
    assert np.allclose(T_world_cam[:3, 2], [1, 0, 0])
    assert np.allclose(T_world_cam[:3, 0], [0, -1, 0])
    assert np.allclose(T_world_cam[:3, 1], [0, 0, -1])
    assert np.allclose(body_from_optical(T_world_cam), T_world_body)
    assert np.allclose(invert(T_world_cam) @ T_world_cam, np.eye(4))


def test_camera_ground_pose_uses_optical_axis_heading_even_when_pitched():
    T = camera_pose_from_ground(Pose2D(-1.5, 2.0, 2.5), height=1.2, pitch=0.4)
    ground = camera_ground_pose(T)
    assert (ground.x, ground.y) == pytest.approx((-1.5, 2.0))
    assert ground.yaw == pytest.approx(2.5)


def test_vertical_camera_heading_refused():
    with pytest.raises(FalhError, match="vertical"):
        camera_ground_pose(camera_pose_from_ground(Pose2D(0, 0, 0), 1.0, pitch=math.pi / 2))


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)


def _parts():
    frame = view()
    return dict(rgb=frame.rgb.copy(), depth=frame.depth.copy(), K=intrinsics(), T_world_cam=np.eye(4), stamp=1.0)


@pytest.mark.parametrize(
    "change, words",
    [
        (dict(depth=np.ones((10, 10), np.float32)), "depth: shape"),
        (dict(depth=np.ones((60, 80), np.float64)), "float32"),
        (dict(rgb=np.zeros((60, 80), np.uint8)), "rgb"),
        (dict(rgb=np.zeros((60, 80, 3), np.float32)), "rgb"),
        (dict(K=np.eye(2)), "K"),
        (dict(T_world_cam=np.diag([1.0, 1.0, 3.0, 1.0])), "T_world_cam"),
        (dict(stamp=float("nan")), "stamp"),
        (dict(rgb_detail=np.zeros((60, 80, 3), np.uint8)), "rgb_detail"),  # scale 1 is no detail image
        (dict(rgb_detail=np.zeros((120, 161, 3), np.uint8)), "rgb_detail"),
        (dict(rgb_detail=np.zeros((120, 160, 3), np.float32)), "rgb_detail"),
    ],
)
def test_bad_frames_refused(change, words):
    parts = _parts() | change
    with pytest.raises(FalhError, match=words):
        RGBDFrame(**parts)


def test_negative_or_infinite_depth_refused_but_nan_means_invalid():
    parts = _parts()
    parts["depth"][0, 0] = np.nan
    frame = RGBDFrame(**parts)
    assert np.isnan(frame.depth[0, 0])
    for bad in (-1.0, np.inf):
        parts["depth"][0, 0] = bad
        with pytest.raises(FalhError, match="NaN"):
            RGBDFrame(**parts)


def test_detail_image_scale_and_read_only():
    frame = RGBDFrame(**(_parts() | dict(rgb_detail=np.zeros((180, 240, 3), np.uint8))))
    assert frame.detail_scale == 3 and view().detail_scale == 1
    with pytest.raises(ValueError):
        frame.rgb_detail[0, 0, 0] = 1


def test_frame_arrays_are_read_only():
    frame = view()
    with pytest.raises(ValueError):
        frame.depth[0, 0] = 1.0


def test_mask_points_world_is_the_median_of_the_masks_depth_points():
    from falh.geometry import mask_points_world
    from tests.falh.scene import view

    frame = view([("red", 30, 20, 50, 40, 2.0)])  # camera at 1 m height, looking along +x
    masks = np.zeros((2, *frame.depth.shape), bool)
    masks[0, 20:40, 30:50] = True
    masks[0, 0:2, 0:2] = True  # four stray background pixels do not move a median
    masks[1, 5:8, 5:8] = True
    depth = frame.depth.copy()
    depth[5:8, 5:8] = np.nan  # the second mask has no depth
    points = mask_points_world(masks, depth, frame.K, frame.T_world_cam)
    assert points[0] == pytest.approx([2.0, 0.0, 1.0], abs=0.03)
    assert np.isnan(points[1]).all()
    assert mask_points_world(masks[:0], depth, frame.K, frame.T_world_cam).shape == (0, 3)
