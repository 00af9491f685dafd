import math

import numpy as np
import pybullet as p
import pytest

from robot_sim.errors import SimError
from robot_sim.robot.base import DiffDriveConfig, clip_velocity
from robot_sim.robot.rig import Rig, RigConfig, rig_preset

NO_CAMERA = RigConfig(camera_enabled=False)


def test_commands_beyond_limits_are_clipped_and_reported(world):
    cfg = DiffDriveConfig()
    rig = Rig(world, NO_CAMERA)
    report = rig.set_velocity(2.0, 0.0)
    assert report.clipped and report.applied == (cfg.max_linear_velocity, 0.0)
    assert report.ramp_time_s == pytest.approx(cfg.max_linear_velocity / cfg.max_linear_acceleration)
    assert report.requested == (2.0, 0.0) and "max_linear_velocity" in report.reasons[0]
    report = rig.set_velocity(0.0, -5.0)
    assert report.clipped and report.applied[1] == -cfg.max_angular_velocity
    report = rig.set_velocity(0.3, 0.5)
    assert not report.clipped and report.applied == (0.3, 0.5)
    assert rig.stats.commands == 3 and rig.stats.clipped_commands == 2


def test_wheel_speed_limit_keeps_the_curvature():
    cfg = DiffDriveConfig()
    report = clip_velocity(cfg, cfg.max_linear_velocity, cfg.max_angular_velocity)
    v, w = report.applied
    assert report.clipped and any("wheel speed" in r for r in report.reasons)
    assert abs(v) + abs(w) * cfg.track_width / 2 == pytest.approx(cfg.max_wheel_speed * cfg.wheel_radius)
    assert w / v == pytest.approx(cfg.max_angular_velocity / cfg.max_linear_velocity)


def test_non_finite_command_is_an_error(world):
    rig = Rig(world, NO_CAMERA)
    with pytest.raises(SimError, match="finite"):
        rig.set_velocity(float("nan"), 0.0)


def test_robot_moves_by_physics_within_acceleration_limit(world):
    rig = Rig(world, NO_CAMERA)
    cfg = rig.config.base
    x0 = rig.true_pose()[0, 3]
    rig.set_velocity(0.5, 0.0)
    rig.step(0.25)
    v_ramp = rig.base.commanded_velocity[0]
    assert v_ramp == pytest.approx(cfg.max_linear_acceleration * 0.25, abs=0.01)
    rig.step(1.5)
    dx = rig.true_pose()[0, 3] - x0
    # Ramp to 0.5 m/s at the acceleration limit, then cruise.
    t_ramp = 0.5 / cfg.max_linear_acceleration
    expected = 0.5 * (1.75 - t_ramp) + 0.25 * t_ramp
    assert dx == pytest.approx(expected, rel=0.05)
    assert abs(rig.true_pose()[1, 3]) < 0.02
    assert rig.sim_time == pytest.approx(1.75)


def test_base_link_is_on_the_ground_and_sensors_are_mounted_high(world):
    rig = Rig(world, NO_CAMERA)
    rig.step(0.5)
    assert abs(rig.true_pose()[2, 3]) < 0.005
    cam = rig.config.base.T_base_camera_optical
    assert 1.0 <= cam[2, 3] <= 1.3
    assert cam[:3, 2] @ np.array([1.0, 0, 0]) > 0.95 and cam[2, 2] < 0   # looks forward, slightly down
    assert 0.3 <= rig.config.base.T_base_lidar[2, 3] <= 0.4


def test_spawning_inside_furniture_names_the_pose(world):
    # The fixture has a box centred at (2.0, 1.5).
    with pytest.raises(SimError, match=r"x=2\.000, y=1\.500"):
        Rig(world, NO_CAMERA, spawn_pose=(2.0, 1.5, 0.3))
    with pytest.raises(SimError, match="spawn pose"):
        Rig(world, NO_CAMERA, spawn_pose=(2.0, 2.0, 0.0))    # base overlaps the box edge


def test_driving_into_a_wall_counts_one_collision_event(world):
    rig = Rig(world, NO_CAMERA, spawn_pose=(3.2, 0.0, 0.0))   # wall face at x = 4.0
    rig.set_velocity(0.4, 0.0)
    assert not rig.touching_static_bodies()
    rig.step(3.0)
    assert rig.collision_events == 1
    assert len(rig.touching_static_bodies()) == 1


def test_unknown_preset_lists_the_valid_names():
    with pytest.raises(SimError, match="default"):
        rig_preset("turbo")
    assert rig_preset("d435i_640x480").camera.width == 640
    with pytest.raises(SimError, match="camera_rate"):
        rig_preset("default", camera_rate=3)


def test_resting_objects_sleep_but_a_teleported_object_still_falls(world):
    from tests.robot.fixture_world import add_box
    box = add_box(world.client, (1.0, 0.0, 0.05), (0.05, 0.05, 0.05), mass=0.2)
    world.object_body_ids = frozenset([box])
    rig = Rig(world, NO_CAMERA)
    rig.step(3.0)                                   # long enough for Bullet to deactivate it
    p.resetBasePositionAndOrientation(box, [1.0, 0.5, 0.5], [0, 0, 0, 1], physicsClientId=world.client)
    rig.step(1.0)
    z = p.getBasePositionAndOrientation(box, physicsClientId=world.client)[0][2]
    assert z == pytest.approx(0.05, abs=0.005)
