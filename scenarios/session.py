"""The robot in the loop: rig, navigator and (optionally) the FALH memory feed, on one sim clock.

`RobotSession.tick()` is one control period: feed the newest LiDAR scan and depth frame into the
occupancy map, hand new camera keyframes to whoever listens (the FALH memory thread), send the
command to the wheels and step physics. Everything here sees the ESTIMATED pose; the true pose
is read only for the `on_true_pose` scoring hook.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from navigation.navigator import Navigator, NavigatorConfig
from navigation.occupancy import OccupancyConfig
from navigation.types import Pose2D
from scenarios.nav_adapter import depth_points_world, nav_scan


@dataclass(frozen=True)
class KeyframePolicy:
    """Which camera frames go to the memory: after enough motion, or after a while standing."""

    min_translation_m: float = 0.5  # one memory cell: each cell gets a fresh view as the robot passes
    min_rotation_rad: float = math.radians(30)  # under one 45 deg yaw bin, under half the 69 deg field of view
    max_interval_s: float = 5.0  # refresh what the robot is looking at even when it stands still


def navigator_config_for(rig_cfg, deterministic: bool = False) -> NavigatorConfig:
    """Navigation limits derived from the robot's geometry and sensors, so the two never disagree."""
    base = rig_cfg.base
    occ = OccupancyConfig(robot_radius_m=base.base_radius, low_obstacle_z_max_m=base.camera_xyz[2] + 0.1,
                          clear_on_no_return=False, max_ray_range_m=min(8.0, rig_cfg.lidar.max_range),
                          depth_noise_k=rig_cfg.camera.depth_noise_k)
    nav = NavigatorConfig(occupancy=occ)
    nav = replace(nav, planner=replace(nav.planner, deterministic=deterministic))
    return replace(nav, follower=replace(nav.follower, v_max=min(0.5, base.max_linear_velocity),
                                         w_max=min(1.5, base.max_angular_velocity)))


class RobotSession:
    def __init__(self, rig, nav_config: NavigatorConfig | None = None, control_period_s: float = 0.05,
                 keyframes: KeyframePolicy = KeyframePolicy(), use_depth_obstacles: bool = True):
        self.rig = rig
        self.control_period_s = control_period_s
        self.keyframes = keyframes
        self.use_depth_obstacles = use_depth_obstacles
        self.nav = Navigator(nav_config or navigator_config_for(rig.config), start_xy=self.pose().xy)
        self.on_keyframe: Callable | None = None  # frame -> None (the memory feed)
        self.on_tick: Callable | None = None  # session -> None (logging, events)
        self.on_true_pose: Callable | None = None  # (x, y) -> None (scoring only)
        self._last_scan = None
        self._last_frame = None
        self._last_key: tuple[float, float, float, float] | None = None  # x, y, yaw, t
        self.latest_frame = None
        self.trajectory_est: list[np.ndarray] = []
        self.trajectory_true: list[np.ndarray] = []

    @property
    def sim_time(self) -> float:
        return self.rig.sim_time

    def pose(self) -> Pose2D:
        return Pose2D.from_matrix(self.rig.estimated_T_world_base(), "estimated pose")

    def _is_keyframe(self, pose: Pose2D, t: float) -> bool:
        if self._last_key is None:
            return True
        x, y, yaw, t0 = self._last_key
        turned = abs(math.atan2(math.sin(pose.yaw - yaw), math.cos(pose.yaw - yaw)))
        return (math.hypot(pose.x - x, pose.y - y) >= self.keyframes.min_translation_m
                or turned >= self.keyframes.min_rotation_rad or t - t0 >= self.keyframes.max_interval_s)

    def sense(self) -> Pose2D:
        """Feed the newest sensor data to the map (and the memory); returns the estimated pose."""
        pose = self.pose()
        scan = self.rig.latest_scan()
        if scan is not None and scan is not self._last_scan:
            self.nav.observe_scan(nav_scan(scan, self.rig.config.lidar.max_range), pose)
            self._last_scan = scan
        frame = self.rig.latest_camera_frame()
        if frame is not None and frame is not self._last_frame:
            self._last_frame = frame
            self.latest_frame = frame
            if self.use_depth_obstacles:
                self.nav.observe_depth(depth_points_world(frame))
            if self.on_keyframe is not None and self._is_keyframe(pose, frame.stamp):
                self._last_key = (pose.x, pose.y, pose.yaw, frame.stamp)
                self.on_keyframe(frame)
        return pose

    def tick(self, v: float, w: float) -> None:
        self.rig.set_velocity(v, w)
        self.rig.step(self.control_period_s)
        true_xy = self.rig.true_pose()[:2, 3].copy()
        self.trajectory_true.append(true_xy)
        self.trajectory_est.append(self.pose().xy)
        if self.on_true_pose is not None:
            self.on_true_pose((float(true_xy[0]), float(true_xy[1])))
        if self.on_tick is not None:
            self.on_tick(self)

    def stop(self) -> None:
        self.rig.set_velocity(0.0, 0.0)

    def drive_to(self, goal: Pose2D, deadline_s: float, use_yaw: bool = True, squeeze: bool = False) -> tuple[str, str]:
        """Navigate to `goal` until reached / unreachable / stuck or the sim deadline; always stops.
        squeeze=True plans on the navigator's squeeze inflation (a goal in a gap between furniture)."""
        self.nav.set_goal(goal, use_yaw=use_yaw, squeeze=squeeze)
        while self.sim_time < deadline_s:
            pose = self.sense()
            cmd = self.nav.step(pose, self.sim_time)
            if cmd.done:
                self.stop()
                return cmd.status, cmd.reason
            self.tick(cmd.v, cmd.w)
        self.nav.cancel()
        self.stop()
        return "timeout", "time limit reached"

    def turn_to(self, yaw: float, deadline_s: float, tolerance_rad: float = math.radians(4), w_max: float = 0.8) -> bool:
        """Rotate in place (the look-around sweep); True when the heading is reached."""
        while self.sim_time < deadline_s:
            pose = self.sense()
            err = math.atan2(math.sin(yaw - pose.yaw), math.cos(yaw - pose.yaw))
            if abs(err) < tolerance_rad:
                self.stop()
                return True
            self.tick(0.0, float(np.clip(2.0 * err, -w_max, w_max)))
        self.stop()
        return False

    def wait_for_fresh_frame(self, deadline_s: float, settle_s: float = 0.25):
        """Stand still until a camera frame taken after now + settle_s arrives (no motion blur of poses)."""
        t_ready = self.sim_time + settle_s
        while self.sim_time < deadline_s:
            self.sense()
            if self.latest_frame is not None and self.latest_frame.stamp >= t_ready:
                return self.latest_frame
            self.tick(0.0, 0.0)
        return None
