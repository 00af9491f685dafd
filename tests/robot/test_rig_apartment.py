"""The rig inside a real apartment (robot_sim.world), not the fixture room."""
import numpy as np
import pytest

from robot_sim.errors import SimError
from robot_sim.robot.rig import Rig, RigConfig
from robot_sim.world import ApartmentConfig, body_aabb, build_apartment


@pytest.fixture
def apartment():
    apt = build_apartment(ApartmentConfig(seed=3))
    yield apt
    apt.close()


def test_frames_carry_estimated_and_true_camera_poses(apartment):
    cfg = RigConfig(camera=RigConfig().camera.__class__(width=106, height=60))
    rig = Rig(apartment, cfg)
    frame = rig.latest_camera_frame()
    assert frame.rgb.shape == (60, 106, 3) and frame.depth.shape == (60, 106)
    assert frame.seg_ground_truth is None
    # The odom frame is anchored at the spawn pose: at t=0 estimate and truth agree.
    assert np.allclose(frame.T_world_cam_est[:3, 3], frame.T_world_cam_true[:3, 3], atol=0.01)
    # Optical z axis points forward (along the base heading) and slightly down.
    x, y, yaw = apartment.spawn_pose
    z_axis = frame.T_world_cam_true[:3, 2]
    assert z_axis @ np.array([np.cos(yaw), np.sin(yaw), 0.0]) > 0.95 and z_axis[2] < -0.1
    assert 1.0 < frame.T_world_cam_true[2, 3] < 1.3
    rig.set_velocity(0.3, 0.3)
    rig.step(1.0)
    later = rig.latest_camera_frame()
    assert later.stamp == pytest.approx(1.0)
    assert np.linalg.norm(later.T_world_cam_est[:3, 3] - later.T_world_cam_true[:3, 3]) < 0.05
    assert rig.collision_events == 0


def test_spawning_inside_apartment_furniture_is_refused(apartment):
    # A piece of furniture: a static body with a small footprint, taller than the chassis.
    pieces = []
    for body in sorted(apartment.static_body_ids):
        lo, hi = body_aabb(apartment.client, body)
        if (hi[0] - lo[0]) * (hi[1] - lo[1]) < 3.0 and hi[2] > 0.4 and lo[2] < 0.3:
            pieces.append((lo + hi) / 2)
    assert pieces
    x, y = pieces[0][:2]
    with pytest.raises(SimError, match=f"spawn pose \\(x={x:.3f}, y={y:.3f}"):
        Rig(apartment, RigConfig(camera_enabled=False), spawn_pose=(x, y, 0.0))


def test_detail_image_is_the_latest_view_at_twice_the_size(apartment):
    from dataclasses import replace
    plain_rig = Rig(apartment, RigConfig(camera=RigConfig().camera.__class__(width=106, height=60)))
    plain = plain_rig.latest_camera_frame()
    with pytest.raises(SimError, match="detail_scale"):
        plain_rig.detail_image(plain)
    plain_rig.close()
    cfg = RigConfig(camera=RigConfig().camera.__class__(width=106, height=60, detail_scale=2))
    rig = Rig(apartment, cfg)
    frame = rig.latest_camera_frame()
    # The detail stream has noise of its own: the plain frames are those of a camera without it.
    assert np.array_equal(frame.rgb, plain.rgb) and np.array_equal(frame.depth, plain.depth, equal_nan=True)
    detail = rig.detail_image(frame)
    assert detail.shape == (120, 212, 3) and detail.dtype == np.uint8
    # Each 2x2 block sees what the plain pixel sees (edges aside).
    blocks = detail.reshape(60, 2, 106, 2, 3).astype(float).mean(axis=(1, 3))
    assert np.median(np.abs(blocks - frame.rgb.astype(float))) < 6.0
    rig.set_velocity(0.3, 0.3)
    rig.step(0.5)
    with pytest.raises(SimError, match="not the latest camera frame"):
        rig.detail_image(frame)
    rig.close()
    with pytest.raises(SimError, match="detail_scale"):
        replace(cfg.camera, detail_scale=5)
