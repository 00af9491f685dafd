"""`falh-sim explore`: explore an apartment from scratch with frontier exploration + Navigator.

The pipeline sees only the robot's sensors and estimated pose; the ground-truth free space is
used afterwards for scoring (coverage) only.
"""
from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import replace

import numpy as np

from navigation.exploration import EXPLORERS, ExplorationSession
from navigation.navigator import Navigator, NavigatorConfig
from navigation.occupancy import OccupancyConfig, render_map_rgb
from navigation.types import Pose2D
from scenarios.commands._args import non_negative_int, positive_float
from scenarios.errors import ScenarioError
from scenarios.nav_adapter import (cost_grid_from_free_space, depth_points_world, nav_scan, observed_fraction,
                                   reachable_truth_mask)

NAME = "explore"
HELP = "explore an apartment from scratch (frontiers + OMPL navigation) and report coverage"

CONTROL_PERIOD_S = 0.05


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=non_negative_int, required=True, help="apartment and sensor seed")
    p.add_argument("--template", default=None, help="apartment template (default: the world's default)")
    p.add_argument("--max-sim-s", type=positive_float, default=480.0, help="simulated time limit (s)")
    p.add_argument("--no-camera", action="store_true", help="LiDAR only (no low-obstacle marking)")
    p.add_argument("--explorer", default="frontier", choices=[n for n in EXPLORERS if n != "waypoints"],
                   help="frontier: until the LiDAR map is complete; camera: then also until the depth "
                        "camera has seen every free patch (pictures for the memory)")
    p.add_argument("--waypoints", metavar="FILE.yaml",
                   help="scripted mode: visit these [x, y] or [x, y, yaw] map poses in order instead of exploring")
    p.add_argument("--map", metavar="FILE.png", help="save the final occupancy map")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def run(args: argparse.Namespace) -> dict:
    from robot_sim.robot.rig import Rig, RigConfig
    from robot_sim.world import ApartmentConfig, build_apartment

    waypoints = load_waypoints(args.waypoints) if args.waypoints else None   # fail before building
    if args.explorer == "camera" and args.no_camera:
        raise ScenarioError("--explorer camera needs the camera (drop --no-camera)")
    apt_cfg = ApartmentConfig(seed=args.seed) if args.template is None else ApartmentConfig(seed=args.seed, template=args.template)
    rig_cfg = RigConfig(seed=args.seed, camera_enabled=not args.no_camera)
    with build_apartment(apt_cfg) as apt:
        rig = Rig(apt, rig_cfg)
        try:
            return _explore(apt, rig, rig_cfg, args, waypoints)
        finally:
            rig.set_velocity(0.0, 0.0)
            rig.close()


def _explore(apt, rig, rig_cfg, args, waypoints: list[Pose2D] | None) -> dict:
    base = rig_cfg.base
    occ_cfg = OccupancyConfig(
        robot_radius_m=base.base_radius,
        low_obstacle_z_max_m=base.camera_xyz[2] + 0.1,   # the mast carries the camera
        clear_on_no_return=False,                         # a NaN ray here is a dropout, not open space
        max_ray_range_m=min(8.0, rig_cfg.lidar.max_range))
    nav_cfg = NavigatorConfig(occupancy=occ_cfg)
    nav_cfg = replace(nav_cfg, follower=replace(nav_cfg.follower, v_max=min(0.5, base.max_linear_velocity),
                                                w_max=min(1.5, base.max_angular_velocity)))
    start = Pose2D.from_matrix(rig.estimated_T_world_base(), "estimated pose")
    nav = Navigator(nav_cfg, start_xy=start.xy)
    if waypoints:
        explorer, use_yaw = EXPLORERS["waypoints"](waypoints), True
    else:
        explorer, use_yaw = EXPLORERS[args.explorer](), args.explorer == "camera"
    session = ExplorationSession(nav, explorer, use_goal_yaw=use_yaw)
    last_scan = last_frame = None
    trace_est, trace_true = [], []
    wall0 = time.perf_counter()
    t0 = rig.sim_time
    status = "exploring"
    while rig.sim_time - t0 < args.max_sim_s:
        pose = Pose2D.from_matrix(rig.estimated_T_world_base(), "estimated pose")
        scan = rig.latest_scan()
        if scan is not None and scan is not last_scan:
            nav.observe_scan(nav_scan(scan, rig_cfg.lidar.max_range), pose)
            last_scan = scan
        frame = rig.latest_camera_frame()
        if frame is not None and frame is not last_frame:
            nav.observe_depth(depth_points_world(frame))
            last_frame = frame
        cmd = session.step(pose, rig.sim_time)
        if session.status != "exploring":
            status = session.status
            break
        rig.set_velocity(cmd.v, cmd.w)
        rig.step(CONTROL_PERIOD_S)
        trace_est.append(pose.xy)
        trace_true.append(rig.true_pose()[:2, 3].copy())
    rig.set_velocity(0.0, 0.0)
    sim_s = rig.sim_time - t0
    wall_s = time.perf_counter() - wall0

    # ---- scoring against ground truth (never fed back) ----------------------------------
    truth = cost_grid_from_free_space(apt.free_space_grid(resolution=0.05), occ_cfg.inflation_radius_m)
    reachable = reachable_truth_mask(truth, apt.spawn_pose[:2])
    grid = nav.map.cost_grid()
    coverage = observed_fraction(truth, reachable, grid)
    camera_coverage = observed_fraction(truth, reachable, grid, nav.map.camera_seen)
    true_xy = np.array(trace_true) if trace_true else np.empty((0, 2))
    path_len = float(np.sum(np.linalg.norm(np.diff(true_xy, axis=0), axis=1))) if len(true_xy) > 1 else 0.0
    T_true = rig.true_pose()
    est = Pose2D.from_matrix(rig.estimated_T_world_base())
    result = {
        "seed": args.seed,
        "template": apt.config.template,
        "area_m2": round(apt.area_m2, 1),
        "status": status if status != "exploring" else "time_limit",
        "reason": session.reason,
        "coverage": round(coverage, 4),
        "coverage_definition": "share of ground-truth cells reachable by the robot centre from the spawn "
                               "(inflation %.3f m) that the robot's map holds as free" % occ_cfg.inflation_radius_m,
        "camera_coverage": round(camera_coverage, 4),
        "explorer": "waypoints" if waypoints else args.explorer,
        "sim_time_s": round(sim_s, 2),
        "wall_time_s": round(wall_s, 2),
        "path_length_m": round(path_len, 2),
        "collisions": int(rig.collision_events),
        "plans": nav.stats.plans,
        "replans": nav.stats.replans,
        "plan_ms_p50": round(float(np.median(nav.stats.plan_ms)), 2) if nav.stats.plan_ms else None,
        "plan_ms_p95": round(float(np.percentile(nav.stats.plan_ms, 95)), 2) if nav.stats.plan_ms else None,
        "goals": session.stats.goals,
        "skipped_goals": [{"goal": [round(g.x, 3), round(g.y, 3), round(g.yaw, 3)], "reason": why}
                          for g, why in session.stats.skipped],
        "failed_goals": session.stats.failed_goals,
        "escapes": nav.stats.escapes,
        "recoveries": nav.stats.recoveries,
        "final_pose_error_m": round(math.hypot(T_true[0, 3] - est.x, T_true[1, 3] - est.y), 3),
    }
    if args.map:
        _save_png(render_map_rgb(grid, path_xy=np.array(trace_est) if trace_est else None), args.map)
        result["map"] = args.map
    return result


def load_waypoints(path: str) -> list[Pose2D]:
    """A YAML list of [x, y] or [x, y, yaw] map poses; errors name the file and the entry."""
    import yaml

    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    if not isinstance(data, list) or not data:
        raise ScenarioError(f"{path}: expected a non-empty YAML list of [x, y] or [x, y, yaw]")
    poses = []
    for i, entry in enumerate(data):
        if not (isinstance(entry, list) and len(entry) in (2, 3)
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in entry)):
            raise ScenarioError(f"{path}: waypoint {i} must be [x, y] or [x, y, yaw] numbers, got {entry!r}")
        if not all(math.isfinite(v) for v in entry):
            raise ScenarioError(f"{path}: waypoint {i} must be finite, got {entry!r}")
        poses.append(Pose2D(*(float(v) for v in entry)))
    return poses


def _save_png(img: np.ndarray, path: str) -> None:
    from PIL import Image

    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    tmp = os.path.join(directory, f".{os.path.basename(path)}.tmp.png")
    scale = 4  # one cell per pixel is too small to read
    Image.fromarray(img).resize((img.shape[1] * scale, img.shape[0] * scale), Image.NEAREST).save(tmp)
    os.replace(tmp, path)
