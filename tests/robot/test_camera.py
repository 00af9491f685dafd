import math

import numpy as np
import pybullet as p
import pytest

from robot_sim.errors import SimError
from robot_sim.robot import frames
from robot_sim.robot.camera import D435iCamera, D435iConfig
from tests.robot.fixture_world import add_box

# An arbitrary, non-axis-aligned camera pose (optical frame) in the world.
T_WORLD_CAM = frames.se3(frames.rot_z(0.7) @ frames.rot_y(0.2) @ frames.R_BODY_OPTICAL, (0.3, -0.4, 1.1))


def _sphere(client, centre, radius=0.015):
    vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=(1, 0, 0, 1), physicsClientId=client)
    return p.createMultiBody(0, -1, vis, basePosition=centre, physicsClientId=client)


@pytest.mark.parametrize("width,height", [(424, 240), (640, 480), (160, 120)])
def test_K_projects_points_where_the_renderer_draws_them(empty_client, width, height):
    cfg = D435iConfig(width=width, height=height, segmentation=True)
    cam = D435iCamera(empty_client, cfg, np.random.default_rng(0))
    K = cam.K
    # Points in the optical frame: centre, near the corners, different depths.
    points_cam = [(0.0, 0.0, 1.2), (0.45, 0.2, 1.0), (-0.5, -0.25, 1.1), (0.3, -0.3, 0.8), (-0.2, 0.35, 1.5)]
    for pc in points_cam:
        pw = (T_WORLD_CAM @ np.array([*pc, 1.0]))[:3]
        body = _sphere(empty_client, pw)
        _, _, seg = cam.render(T_WORLD_CAM)
        vs, us = np.nonzero(seg == body)
        assert len(us) > 3, f"sphere at {pc} not rendered"
        uv = K @ np.array(pc)
        uv = uv[:2] / uv[2]
        assert abs(us.mean() - uv[0]) < 1.0 and abs(vs.mean() - uv[1]) < 1.0, (pc, us.mean(), vs.mean(), uv)
        p.removeBody(body, physicsClientId=empty_client)


def test_K_matches_d435i_field_of_view():
    cam = D435iCamera(p.connect(p.DIRECT), D435iConfig(), np.random.default_rng(0))
    fx, fy = cam.K[0, 0], cam.K[1, 1]
    assert math.degrees(2 * math.atan(424 / 2 / fx)) == pytest.approx(69.4, abs=0.05)
    assert 41.0 < math.degrees(2 * math.atan(240 / 2 / fy)) < 44.0
    assert fx == pytest.approx(fy, rel=1e-5)   # square pixels
    p.disconnect(cam.client)


def _wall_frame(client, distance, cfg, seed=1):
    """A large wall `distance` m in front of the camera, filling the view."""
    add_box(client, (0, 0, 0), (0.05, 20, 20))
    T = frames.se3(frames.R_BODY_OPTICAL, (-distance - 0.05, 0, 0))   # looks along +x at the wall face
    cam = D435iCamera(client, cfg, np.random.default_rng(seed))
    rgb, depth, _ = cam.render(T)
    return cam, rgb, depth


@pytest.mark.parametrize("distance", [1.0, 2.0, 4.0])
def test_depth_noise_follows_k_z_squared(empty_client, distance):
    cfg = D435iConfig(width=160, height=120, dropout_probability=0.0)
    cam, rgb, clean = _wall_frame(empty_client, distance, cfg)
    assert np.nanmax(np.abs(clean - distance)) < 2e-3     # the clean render is exact z-depth
    noisy = np.concatenate([cam.apply_sensor_model(rgb, clean)[1].ravel() for _ in range(3)])
    valid = noisy[np.isfinite(noisy)]
    assert len(valid) > 0.9 * noisy.size
    expected = cfg.depth_noise_k * distance ** 2
    assert np.std(valid) == pytest.approx(expected, rel=0.08)
    assert abs(np.mean(valid) - distance) < 3 * expected / np.sqrt(len(valid)) + cfg.depth_quantum


def test_depth_at_2m_has_the_configured_relative_rms(empty_client):
    cfg = D435iConfig(width=160, height=120, dropout_probability=0.0)
    cam, rgb, clean = _wall_frame(empty_client, 2.0, cfg)
    depth = cam.apply_sensor_model(rgb, clean)[1]
    rms = np.sqrt(np.nanmean((depth - 2.0) ** 2))
    assert rms / 2.0 == pytest.approx(cfg.depth_noise_k * 2.0, rel=0.1)


def test_left_border_band_the_right_imager_cannot_see_is_missing(empty_client):
    cfg = D435iConfig(width=160, height=120, dropout_probability=0.0)
    cam, rgb, clean = _wall_frame(empty_client, 1.0, cfg)
    depth = cam.apply_sensor_model(rgb, clean)[1]
    band = cam.K[0, 0] * cfg.stereo_baseline / 1.0
    assert np.all(np.isnan(depth[:, :int(band) - 1]))
    assert np.isfinite(depth[:, int(band) + 2:]).mean() > 0.99


@pytest.mark.parametrize("distance", [11.0, 0.15])
def test_depth_outside_the_range_is_missing(empty_client, distance):
    cfg = D435iConfig(width=64, height=48)
    cam, rgb, clean = _wall_frame(empty_client, distance, cfg)
    assert np.all(np.isfinite(clean))
    assert np.all(np.isnan(cam.apply_sensor_model(rgb, clean)[1]))


def test_depth_edges_and_stereo_shadow_are_missing(empty_client):
    cfg = D435iConfig(width=160, height=120, dropout_probability=0.0)
    # Camera at x = -3.05 looking along +x; wall face 3 m away; a post 0.95 m away in front of it.
    add_box(empty_client, (-2.0, 0, 0), (0.1, 0.15, 0.3))
    cam, rgb, clean = _wall_frame(empty_client, 3.0, cfg)
    depth = cam.apply_sensor_model(rgb, clean)[1]
    row = cfg.height // 2
    near = np.nonzero(clean[row] < 2.0)[0]
    assert len(near) > 5
    left, right = near.min(), near.max()
    assert np.isnan(depth[row, left]) and np.isnan(depth[row, right])    # flying pixels removed
    z_post, z_wall = clean[row, left + 2], clean[row, left - 20]
    band = cam.K[0, 0] * cfg.stereo_baseline * (1 / z_post - 1 / z_wall)
    holes_left = np.isnan(depth[row, max(0, left - int(band) - 3):left]).sum()
    holes_right = np.isnan(depth[row, right + 1:right + int(band) + 4]).sum()
    assert holes_left >= int(band) - 1        # occlusion band left of the foreground
    assert holes_right <= 1


def test_bad_camera_config_is_refused():
    with pytest.raises(SimError, match="renderer"):
        D435iConfig(renderer="raytracer")
    with pytest.raises(SimError, match="min_range"):
        D435iConfig(min_range=20.0)
