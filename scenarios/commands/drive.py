"""`falh-sim drive`: drive a collision-free route and score the odometry against the truth.

The route (A* over the apartment's ground-truth free-space grid) is test-harness scaffolding, not
a reported pipeline; the follower steers from the LiDAR-odometry estimate, and the simulator's
truth is read only to score the odometry and measure the distance driven.
"""
from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import replace

import numpy as np

from robot_sim.robot import frames
from robot_sim.robot.rig import RIG_PRESETS, Rig, rig_preset
from robot_sim.world import TEMPLATES, ApartmentConfig, build_apartment
from scenarios.commands._args import non_negative_int, positive_float
from scenarios.drive_route import GridRouter, PurePursuit, PursuitConfig, RouteConfig
from scenarios.errors import ScenarioError

NAME = "drive"
HELP = "drive the robot through an apartment and report LiDAR vs wheel odometry error"

CONTROL_PERIOD = 0.05       # s, follower rate (20 Hz)
STUCK_SLACK = 10.0          # s of sim time beyond the leg's nominal duration before replanning
MAX_REPLANS = 6
SNAPSHOTS = 4


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=non_negative_int, default=0, help="apartment and sensor seed")
    p.add_argument("--distance", type=positive_float, default=20.0, help="metres to drive")
    p.add_argument("--template", default=None, choices=sorted(TEMPLATES),
                   help="apartment template (default: the world's default)")
    p.add_argument("--preset", default="default", choices=sorted(RIG_PRESETS), help="rig preset")
    p.add_argument("--no-camera", action="store_true", help="switch the D435i off")
    p.add_argument("--camera-hz", type=positive_float, default=None, help="D435i frame rate")
    p.add_argument("--snapshot", metavar="DIR", default=None,
                   help="save RGB, depth and LiDAR PNGs (and a route map) into DIR")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def _build_world(seed: int, template: str | None):
    cfg = ApartmentConfig(seed=seed) if template is None else ApartmentConfig(seed=seed, template=template)
    return build_apartment(cfg, client_id=None)


def _pose_error(T_true: np.ndarray, T_est: np.ndarray) -> tuple[float, float]:
    x, y, th = frames.pose2d_from_se3(T_true)
    xe, ye, the = frames.pose2d_from_se3(T_est)
    return math.hypot(x - xe, y - ye), math.degrees(abs(frames.wrap_angle(th - the)))


def run(args) -> dict:
    overrides = {"seed": args.seed}
    if args.no_camera:
        overrides["camera_enabled"] = False
    rig_cfg = rig_preset(args.preset, **overrides)
    if args.camera_hz is not None:
        rig_cfg = replace(rig_cfg, camera=replace(rig_cfg.camera, rate_hz=args.camera_hz))
    apt = _build_world(args.seed, args.template)
    try:
        return _drive(apt, rig_cfg, args)
    finally:
        apt.close()


def _drive(apt, rig_cfg, args) -> dict:
    route_cfg = RouteConfig()
    clearance = rig_cfg.base.base_radius + route_cfg.margin
    router = GridRouter(apt.free_space_grid(resolution=0.05, clearance=clearance), route_cfg)
    rig = Rig(apt, rig_cfg)
    rng = np.random.default_rng(args.seed + 7919)
    snapshot_at = [args.distance * (k + 0.5) / SNAPSHOTS for k in range(SNAPSHOTS)] if args.snapshot else []
    snaps_taken = 0
    true_path, est_path, wheel_path = [], [], []

    def est_pose():
        return np.array(frames.pose2d_from_se3(rig.estimated_T_world_base()))

    driven_est = 0.0
    distance_true = 0.0
    prev_true = rig.true_pose()[:2, 3].copy()
    prev_est = est_pose()[:2]
    replans = 0
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    sim0 = rig.sim_time
    while driven_est < args.distance:
        start = router.nearest_free(est_pose()[:2])
        goal = router.random_goal(rng, start, route_cfg.min_leg_length)
        pursuit_cfg = PursuitConfig()
        waypoints = router.plan(start, goal)
        follower = PurePursuit(pursuit_cfg, waypoints)
        leg_length = float(np.sum(np.hypot(*np.diff(waypoints, axis=0).T))) if len(waypoints) > 1 else 0.0
        leg_deadline = rig.sim_time + 2.0 * leg_length / pursuit_cfg.cruise_speed + STUCK_SLACK
        while not follower.done(est_pose()) and driven_est < args.distance:
            if rig.sim_time > leg_deadline:
                replans += 1
                if replans > MAX_REPLANS:
                    raise ScenarioError(f"robot stuck: {replans} legs timed out (seed {args.seed})")
                break
            rig.set_velocity(*follower.command(est_pose()))
            rig.step(CONTROL_PERIOD)
            cur_true = rig.true_pose()[:2, 3].copy()
            cur_est = est_pose()[:2]
            distance_true += float(np.hypot(*(cur_true - prev_true)))
            driven_est += float(np.hypot(*(cur_est - prev_est)))
            prev_true, prev_est = cur_true, cur_est
            if args.snapshot:
                true_path.append(cur_true)
                est_path.append(cur_est)
                wheel_path.append((rig.T_world_odom @ rig.wheel_odometry_pose().T_odom_base)[:2, 3])
                if snaps_taken < len(snapshot_at) and driven_est >= snapshot_at[snaps_taken]:
                    _save_sensor_snapshot(rig, args.snapshot, snaps_taken)
                    snaps_taken += 1
    rig.set_velocity(0.0, 0.0)
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    sim = rig.sim_time - sim0

    T_true = rig.true_pose()
    lidar_err, heading_err = _pose_error(T_true, rig.estimated_T_world_base())
    wheel_err, wheel_heading_err = _pose_error(T_true, rig.T_world_odom @ rig.wheel_odometry_pose().T_odom_base)
    if args.snapshot:
        _save_route_map(router, args.snapshot, true_path, est_path, wheel_path)
    stats = rig.odometry_stats
    return {
        "distance_m": round(distance_true, 3),
        "lidar_odom_error_m": round(lidar_err, 4),
        "lidar_odom_error_pct": round(100 * lidar_err / distance_true, 3),
        "wheel_odom_error_pct": round(100 * wheel_err / distance_true, 3),
        "heading_error_deg": round(heading_err, 3),
        "sim_time_s": round(sim, 2),
        "wall_time_s": round(wall, 2),
        "realtime_factor": round(sim / wall, 2),
        "camera_hz": round(rig.stats.camera_frames / rig.sim_time, 2) if rig.sim_time > 0 else 0.0,
        "collisions": rig.collision_events,
        # CPU seconds of this process: on a shared machine wall time also counts other users.
        "cpu_time_s": round(cpu, 2),
        "wheel_odom_error_m": round(wheel_err, 4),
        "wheel_heading_error_deg": round(wheel_heading_err, 3),
        "camera_resolution": (f"{rig_cfg.camera.width}x{rig_cfg.camera.height}"
                              if rig_cfg.camera_enabled else "off"),
        "scans": stats.scans,
        "scan_updates": stats.updates,
        "empty_scans": stats.empty_scans,
        "match_failures": stats.match_failures,
        "gated_out": stats.gated_out,
        "odometry_recoveries": stats.recoveries,
        "clipped_commands": rig.stats.clipped_commands,
        "replans": replans,
        "seed": args.seed,
    }


def _save_sensor_snapshot(rig: Rig, directory: str, k: int) -> None:
    from scenarios.snapshots import colourise_depth, lidar_topdown, save_png
    frame = rig.latest_camera_frame()
    if frame is not None:
        save_png(os.path.join(directory, f"rgb_{k:02d}.png"), frame.rgb)
        save_png(os.path.join(directory, f"depth_{k:02d}.png"), colourise_depth(frame.depth))
    scan = rig.latest_scan()
    save_png(os.path.join(directory, f"lidar_{k:02d}.png"),
             lidar_topdown(scan.points_base(), robot_radius=rig.config.base.base_radius))


def _save_route_map(router: GridRouter, directory: str, true_path, est_path, wheel_path) -> None:
    from scenarios.snapshots import route_map, save_png
    save_png(os.path.join(directory, "route.png"),
             route_map(router.free, router.origin, router.res,
                       {"true": true_path, "lidar_odometry": est_path, "wheel_odometry": wheel_path}))


def format_human(result: dict) -> str:
    return "\n".join(f"{k:>24}: {v}" for k, v in result.items())
