import dataclasses
import math

import numpy as np
import pytest

from robot_sim.robot import frames
from robot_sim.robot.odometry import (LidarOdometry, LidarOdometryConfig, LocalMapMatcher, MatchResult,
                                      ScanMatcherConfig, WheelModel)
from robot_sim.robot.rig import Rig, RigConfig
from tests.robot.fixture_world import add_box, build_fixture_world

MODEL = WheelModel(wheel_radius=0.06, track_width=0.34)


def _room_points(pose, rng, n=360, noise=0.02):
    """Synthetic 2-D scan (base frame) of a 6 x 4 m rectangular room with a pillar."""
    x0, y0, th = pose
    angles = np.arange(n) * 2 * math.pi / n
    pts = []
    for a in angles:
        d = np.array([math.cos(a + th), math.sin(a + th)])
        best = np.inf
        for axis, wall in ((0, 3.0), (0, -3.0), (1, 2.0), (1, -2.0)):
            if abs(d[axis]) > 1e-9:
                t = (wall - (x0, y0)[axis]) / d[axis]
                if t > 0:
                    best = min(best, t)
        # square pillar [1, 1.4] x [0.5, 0.9]
        for axis, lo, hi in ((0, 1.0, 1.4), (1, 0.5, 0.9)):
            if abs(d[axis]) > 1e-9:
                for face in (lo, hi):
                    t = (face - (x0, y0)[axis]) / d[axis]
                    q = np.array([x0, y0]) + t * d
                    other = 1 - axis
                    lo2, hi2 = ((0.5, 0.9) if axis == 0 else (1.0, 1.4))
                    if t > 0 and lo2 <= q[other] <= hi2:
                        best = min(best, t)
        r = best + rng.normal(0, noise)
        pts.append((r * math.cos(a), r * math.sin(a)))
    return np.array(pts)


def test_icp_recovers_a_known_motion():
    rng = np.random.default_rng(0)
    matcher = LocalMapMatcher(ScanMatcherConfig())
    matcher.insert(_room_points((0, 0, 0), rng), np.zeros(3))
    truth = np.array([0.25, -0.12, math.radians(6)])
    result = matcher.match(_room_points(truth, rng), np.zeros(3))
    assert result is not None
    assert np.hypot(*(result.pose[:2] - truth[:2])) < 0.01
    assert abs(result.pose[2] - truth[2]) < math.radians(0.3)
    assert np.all(np.linalg.eigvalsh(result.covariance) > 0)


def test_empty_scan_skips_the_update_inflates_covariance_and_is_counted():
    odo = LidarOdometry(LidarOdometryConfig(), MODEL)
    odo.predict(1.0, 1.0, 0.0, 0.1)
    before = odo.covariance.copy()
    pose = odo.pose
    assert odo.update_scan(np.zeros((0, 2))) is False
    assert odo.stats.empty_scans == 1 and odo.stats.updates == 0
    assert np.all(np.diag(odo.covariance) > np.diag(before))
    assert np.allclose(odo.pose, pose)


def test_rig_survives_scans_without_returns(world_without_walls):
    rig = Rig(world_without_walls, RigConfig(camera_enabled=False))
    start_cov = rig.estimated_pose().covariance
    rig.set_velocity(0.3, 0.2)
    rig.step(1.0)
    stats = rig.odometry_stats
    assert stats.empty_scans == stats.scans >= 10
    est = rig.estimated_pose()
    assert np.all(np.isfinite(est.T_odom_base)) and np.all(np.isfinite(est.covariance))
    # Uncertainty grows without LiDAR corrections (empty-scan inflation + wheel/gyro noise).
    assert est.covariance[0, 0] - start_cov[0, 0] > 9 * rig.config.odometry.empty_scan_inflation[0]


def test_pose_is_published_at_the_odometry_rate_with_covariance(world):
    rig = Rig(world, RigConfig(camera_enabled=False), spawn_pose=(-1.0, -0.5, 0.0))
    rig.set_velocity(0.3, 0.0)
    stamps = []
    for _ in range(60):
        rig.step(1 / 240 * 4)
        stamps.append(rig.estimated_pose().stamp)
    rate = (len(set(stamps)) - 1) / (stamps[-1] - stamps[0])
    assert rate >= 10.0
    cov = rig.estimated_pose().covariance
    assert cov.shape == (3, 3) and np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)


def _pose_error(rig, T_world_base_est):
    x, y, th = frames.pose2d_from_se3(rig.true_pose())
    xe, ye, the = frames.pose2d_from_se3(T_world_base_est)
    return math.hypot(x - xe, y - ye), abs(frames.wrap_angle(th - the))


def test_lidar_odometry_beats_dead_reckoning_on_a_short_drive(world):
    rig = Rig(world, RigConfig(camera_enabled=False, seed=4), spawn_pose=(-1.0, -0.5, 0.0))
    distance = 0.0
    prev = rig.true_pose()[:2, 3].copy()
    for _ in range(2):                          # two laps of a 1.8 m square with rounded corners
        for _ in range(4):
            for v, w, t in ((0.5, 0.0, 3.6), (0.2, 1.0, math.pi / 2)):
                rig.set_velocity(v, w)
                for _ in range(int(t / 0.1)):
                    rig.step(0.1)
                    cur = rig.true_pose()[:2, 3].copy()
                    distance += np.hypot(*(cur - prev))
                    prev = cur
    assert distance > 15.0
    assert rig.collision_events == 0
    lidar_err, lidar_heading = _pose_error(rig, rig.estimated_T_world_base())
    wheel_err, wheel_heading = _pose_error(rig, rig.T_world_odom @ rig.wheel_odometry_pose().T_odom_base)
    assert lidar_err < wheel_err and lidar_heading < wheel_heading
    assert lidar_err / distance < 0.01
    assert rig.odometry_stats.updates > 0.9 * rig.odometry_stats.scans
    cov = rig.estimated_pose().covariance
    assert lidar_err < 3.0 * np.sqrt(cov[0, 0] + cov[1, 1])      # the covariance is not overconfident
    assert np.sqrt(cov[0, 0] + cov[1, 1]) < 0.1
    assert abs(rig.odometry.gyro_bias - rig.gyro.bias) < 0.5 * abs(rig.gyro.bias) + 5e-4


@pytest.mark.parametrize("motion", ["wheels spin, base stays", "turn in place", "drive across the offset"])
def test_recovery_takes_only_registrations_on_the_dead_reckoned_path(motion):
    """Slip loses motion the wheels reported, so the truth lies on the dead-reckoned path. Scans
    that sit 0.3 m off in x while the robot turns in place, or drives along y, slid in the map:
    the estimate must stand (dynamic/201 lost its pose that way)."""
    rng = np.random.default_rng(1)
    odo = LidarOdometry(LidarOdometryConfig(), MODEL)
    odo.update_scan(_room_points((0, 0, 0), rng))           # the first scan builds the map
    dt, step_m = 0.1, 0.05
    truth = np.zeros(3)
    for _ in range(12):
        if motion == "wheels spin, base stays":
            wheel = step_m / MODEL.wheel_radius
            odo.predict(wheel, wheel, 0.0, dt)
            seen_from = truth
        elif motion == "turn in place":
            odo.predict(-0.01, 0.01, 0.2, dt)
            truth = truth + (0.0, 0.0, 0.2 * dt)
            seen_from = truth + (0.3, 0.0, 0.0)
        else:                                               # heading +y, driving straight
            if truth[2] == 0.0:
                odo.ekf.x[2] = truth[2] = math.pi / 2
            wheel = step_m / MODEL.wheel_radius
            odo.predict(wheel, wheel, 0.0, dt)
            truth = truth + (0.0, step_m, 0.0)
            seen_from = truth + (0.3, 0.0, 0.0)
        odo.update_scan(_room_points(tuple(seen_from), rng))
        if odo.stats.recoveries:
            break
    assert odo.stats.gated_out >= odo.cfg.recovery_after_gated
    error = np.hypot(*(odo.pose[:2] - truth[:2]))
    if motion == "wheels spin, base stays":
        assert odo.stats.recoveries > 0 and error < 0.05
    else:
        assert odo.stats.recoveries == 0 and error < 0.05


def _corridor_points(pose, rng, n=360, noise=0.005, max_range=3.0):
    """Synthetic scan of a long corridor (walls at y = +-0.8 m) with a 0.1 m post on each wall
    every 0.3 m: seen from anywhere, it looks the same 0.3 m further along."""
    x0, y0, th = pose
    pts = []
    for a in np.arange(n) * 2 * math.pi / n:
        d = np.array([math.cos(a + th), math.sin(a + th)])
        best = np.inf
        for wall, face in ((0.8, 0.75), (-0.8, -0.75)):
            for y_hit in (wall, face):
                if abs(d[1]) > 1e-9:
                    t = (y_hit - y0) / d[1]
                    if t > 0:
                        x_hit = x0 + t * d[0]
                        on_post = (x_hit % 0.3) < 0.1
                        if (y_hit == face) == on_post:
                            best = min(best, t)
        if best < max_range:
            r = best + rng.normal(0, noise)
            pts.append((r * math.cos(a), r * math.sin(a)))
    return np.array(pts)


@pytest.mark.parametrize("place", ["corridor", "room"])
def test_recovery_refuses_a_registration_that_fits_no_better_than_the_prediction(place):
    """Aliasing, not slip: in a corridor that repeats itself every 0.3 m, a registration one
    period behind a right prediction passes the sigma, rms and path tests (static/303 lost its
    pose to such registrations), but the scan fits the map as well at the prediction: no recovery.
    In a room the same registration, at the truth after slip, fits clearly better: recovery."""
    rng = np.random.default_rng(2)
    scan_at = _corridor_points if place == "corridor" else _room_points
    odo = LidarOdometry(LidarOdometryConfig(), MODEL)
    odo.update_scan(scan_at((0, 0, 0), rng))
    wheel = 0.05 / MODEL.wheel_radius
    for _ in range(6):                                   # the wheels report 0.3 m along x
        odo.predict(wheel, wheel, 0.0, 0.1)
    # The corridor robot drove the 0.3 m; the room robot's wheels slipped and it stayed at x = 0.
    truth = (0.3, 0.0, 0.0) if place == "corridor" else (0.0, 0.0, 0.0)
    registration = MatchResult(np.zeros(3), np.diag([0.02 ** 2, 0.02 ** 2, 1e-4]), 300, 0.01, 5)
    odo.matcher.match = lambda points, initial: registration     # what the scan matcher returned
    for _ in range(odo.cfg.recovery_after_gated):
        odo.update_scan(scan_at(truth, rng))
    assert odo.stats.gated_out == odo.cfg.recovery_after_gated
    scan = scan_at(truth, rng)
    at_prediction = odo.matcher.fit_residual(scan, np.array([0.3, 0, 0]), odo.cfg.recovery_fit_cap_m)
    at_registration = odo.matcher.fit_residual(scan, np.zeros(3), odo.cfg.recovery_fit_cap_m)
    if place == "corridor":
        assert odo.stats.recoveries == 0 and abs(odo.pose[0] - 0.3) < 0.03
        assert at_prediction < 1.2 * at_registration
    else:
        assert odo.stats.recoveries == 1 and abs(odo.pose[0]) < 1e-9
        assert at_prediction > 2.0 * at_registration


@pytest.mark.parametrize("recovery_after_gated", [0, 5])
def test_wheel_slip_against_a_low_obstacle_does_not_lose_the_pose(recovery_after_gated):
    """The robot pushes against a block below the LiDAR plane: the wheels turn, the base barely
    moves. Without recovery the gate refuses every registration that disagrees with the wheels,
    and the estimate runs off on dead reckoning; with it, a good registration takes over."""
    world = build_fixture_world()
    try:
        add_box(world.client, (0.6, 0.0, 0.05), (0.05, 0.4, 0.05), (0.5, 0.5, 0.5, 1))
        cfg = RigConfig(camera_enabled=False, seed=4)
        cfg = dataclasses.replace(cfg, odometry=dataclasses.replace(cfg.odometry, recovery_after_gated=recovery_after_gated))
        rig = Rig(world, cfg, spawn_pose=(0.0, 0.0, 0.0))
        for v, t in ((0.4, 4.0), (-0.3, 2.0)):
            rig.set_velocity(v, 0.0)
            for _ in range(int(t / 0.1)):
                rig.step(0.1)
        error, _ = _pose_error(rig, rig.estimated_T_world_base())
        if recovery_after_gated:
            assert error < 0.05 and rig.odometry_stats.recoveries > 0
        else:
            assert error > 0.3 and rig.odometry_stats.gated_out > 20  # the failure the recovery exists for
    finally:
        world.close()


def test_recovery_judges_the_fit_on_the_points_either_pose_explains():
    """After slip, a scan that is mostly new to the local map (tuning/405: most points had no
    map surface within the cap, even at the truth) still fits far better at the registration
    than at the prediction on the points that either pose explains: recovery. Over all points
    the unexplained rest adds the cap to both sides and the ratio falls below the bar."""
    rng = np.random.default_rng(3)
    odo = LidarOdometry(LidarOdometryConfig(), MODEL)
    odo.update_scan(_room_points((0, 0, 0), rng))
    wheel = 0.05 / MODEL.wheel_radius
    for _ in range(6):                                   # the wheels report 0.3 m; the robot stayed
        odo.predict(wheel, wheel, 0.0, 0.1)
    registration = MatchResult(np.zeros(3), np.diag([0.02 ** 2, 0.02 ** 2, 1e-4]), 300, 0.01, 5)
    odo.matcher.match = lambda points, initial: registration

    def cluttered(n_new=700):
        """The room's scan plus points on things the map has never seen (1-1.6 m away)."""
        angles = rng.uniform(-math.pi, math.pi, n_new)
        ranges = rng.uniform(1.0, 1.6, n_new)
        return np.vstack([_room_points((0, 0, 0), rng), np.column_stack([ranges * np.cos(angles), ranges * np.sin(angles)])])

    for _ in range(odo.cfg.recovery_after_gated - 1):
        odo.update_scan(cluttered())
    scan = cluttered()
    cap = odo.cfg.recovery_fit_cap_m
    over_all = odo.matcher.fit_residual(scan, np.array([0.3, 0, 0]), cap) / odo.matcher.fit_residual(scan, np.zeros(3), cap)
    assert over_all < odo.cfg.recovery_min_fit_ratio  # the test before session 26 refused this
    odo.update_scan(scan)
    assert odo.stats.recoveries == 1 and abs(odo.pose[0]) < 1e-9


def test_a_map_thickened_by_revisits_still_registers_scans_at_their_true_heading():
    """Revisits a few cm and 1-2 degrees off layer each wall into a band in the map (dynamic/203,
    session 52). Scans must still register at their true heading: residuals are taken to the line
    fitted through the band, and the band's noisy patches are kept rather than refused."""
    errors = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        matcher = LocalMapMatcher(ScanMatcherConfig())
        for _ in range(12):
            truth = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)])
            estimate = truth + [rng.normal(0, 0.03), rng.normal(0, 0.03), math.radians(rng.normal(0, 1.5))]
            matcher.insert(_room_points(truth, rng), estimate)
        for _ in range(10):
            truth = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)])
            result = matcher.match(_room_points(truth, rng), truth)
            assert result is not None, f"seed {seed}: no registration at {truth}"
            errors.append(abs(math.degrees(math.remainder(result.pose[2] - truth[2], 2 * math.pi))))
    assert np.mean(errors) < 1.0 and max(errors) < 4.0, (np.mean(errors), max(errors))
