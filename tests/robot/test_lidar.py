import math

import numpy as np

from robot_sim.robot.rig import Rig, RigConfig


def test_scan_sees_walls_at_their_distance_and_never_the_robot(world):
    rig = Rig(world, RigConfig(camera_enabled=False), spawn_pose=(0.0, 0.0, 0.0))
    rig.step(0.2)
    scan = rig.latest_scan()
    lx = rig.config.base.T_base_lidar[0, 3]
    assert len(scan.angles) == rig.config.lidar.num_beams
    ok = np.isfinite(scan.ranges)
    assert 0.95 < ok.mean() < 1.0         # dropouts, but the closed room returns nearly everywhere
    # Mast and chassis are closer than 0.3 m: never seen.
    assert np.nanmin(scan.ranges) > 0.5
    # Forward beam hits the wall face at x = 4.0.
    assert abs(scan.ranges[0] - (4.0 - lx)) < 0.1 or not ok[0]
    # Left beam (90 deg) hits the wall face at y = 3.0.
    i = len(scan.angles) // 4
    assert abs(scan.ranges[i] - 3.0) < 0.1 or not ok[i]


def test_range_noise_is_about_two_centimetres(world):
    rig = Rig(world, RigConfig(camera_enabled=False), spawn_pose=(0.0, 0.0, 0.0))
    lx = rig.config.base.T_base_lidar[0, 3]
    errors = []
    for _ in range(20):
        rig.step(0.1)
        s = rig.latest_scan()
        # Beams within +-20 deg of forward hit the x = 4 wall: range = (4 - lx) / cos(a).
        a = (s.angles + math.pi) % (2 * math.pi) - math.pi
        sel = np.abs(a) < math.radians(20)
        errors.append(s.ranges[sel] - (4.0 - lx) / np.cos(a[sel]))
    errors = np.concatenate(errors)
    errors = errors[np.isfinite(errors)]
    assert abs(np.std(errors) - rig.config.lidar.range_noise_std) < 0.004
    assert abs(np.mean(errors)) < 0.005


def test_open_space_gives_an_all_nan_scan(world_without_walls):
    rig = Rig(world_without_walls, RigConfig(camera_enabled=False))
    rig.step(0.1)
    assert np.all(np.isnan(rig.latest_scan().ranges))
