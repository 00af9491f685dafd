"""Turn a FALH candidate (a memory cell seen from a camera pose) into a pose the robot can reach
that looks at the same place: the original pose if it is free and reachable, else the nearest
free, reachable pose on rings around it that still has a line of sight, facing the point."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navigation.errors import NavigationError
from navigation.grid import OCCUPIED, CostGrid, densify, free_components, nearest_unblocked_cell
from navigation.types import Pose2D, as_pose


@dataclass(frozen=True)
class CandidateGoalConfig:
    ring_step_m: float = 0.15
    max_radius_m: float = 1.5
    ring_spacing_m: float = 0.10         # distance between samples along a ring
    view_distance_m: float = 1.0         # looked-at point along the camera yaw when none is given
    min_view_distance_m: float = 0.35    # never stand on top of the looked-at point
    target_free_radius_m: float = 0.25   # occupied cells this close to the target do not block the view

    def __post_init__(self) -> None:
        if not (0 < self.ring_step_m <= self.max_radius_m):
            raise NavigationError("CandidateGoalConfig needs 0 < ring_step_m <= max_radius_m")


@dataclass(frozen=True)
class CandidateGoal:
    pose: Pose2D | None        # None when nothing suitable is within max_radius_m
    look_at_xy: np.ndarray
    moved_m: float = math.nan  # distance from the candidate's camera pose
    reason: str = ""


def closer_camera_pose(camera_pose, target_xy, within_m: float, stand_off_m: float) -> Pose2D:
    """Where to look at target_xy from when the candidate's camera saw it from farther than
    within_m: stand_off_m short of it on the line from the camera, facing it (a far view's
    mask is small and noisy, and the next frame from there often loses it). Nearer views are
    kept as they are."""
    cam = as_pose(camera_pose, "camera_pose")
    target = np.asarray(target_xy, dtype=float).ravel()[:2]
    if not 0 < stand_off_m < within_m:
        raise NavigationError(f"closer view needs 0 < stand_off_m < within_m, got {stand_off_m} and {within_m}")
    offset = target - cam.xy
    d = float(np.hypot(*offset))
    if d <= within_m:
        return cam
    xy = target - stand_off_m * offset / d
    return Pose2D(float(xy[0]), float(xy[1]), math.atan2(offset[1], offset[0]))


def line_of_sight(grid: CostGrid, from_xy, to_xy, ignore_near_target_m: float) -> bool:
    """No occupied cell on the segment, except right at the target (the object's own support)."""
    a, b = np.asarray(from_xy, dtype=float), np.asarray(to_xy, dtype=float)
    pts = densify(np.array([a, b]), grid.resolution / 2)
    pts = pts[np.linalg.norm(pts - b, axis=1) > ignore_near_target_m]
    if len(pts) == 0:
        return True
    iy, ix = grid.world_to_cell(pts)
    ok = grid.inside(iy, ix)
    return bool(ok.all() and not np.any(grid.state[iy, ix] == OCCUPIED))


def robot_free_component(grid: CostGrid, robot: Pose2D) -> tuple[np.ndarray, int | None]:
    """Free-component labels and the robot's component (None: the map has no free cell). A robot
    standing in inflation counts in the component it will be backed out to."""
    robot_cell = grid.world_to_cell(robot.xy)
    if not grid.inside(*robot_cell):
        raise NavigationError(f"robot ({robot.x:.2f}, {robot.y:.2f}) is outside the map")
    labels = free_components(grid)
    label = int(labels[robot_cell])
    if label == 0:
        escape = nearest_unblocked_cell(grid, robot_cell)
        if escape is None:
            return labels, None
        label = int(labels[escape])
    return labels, label


def candidate_goal(grid: CostGrid, camera_pose, robot_xy, look_at_xy=None,
                   config: CandidateGoalConfig | None = None) -> CandidateGoal:
    cfg = config or CandidateGoalConfig()
    cam = as_pose(camera_pose, "camera_pose")
    robot = as_pose(robot_xy, "robot_xy")
    if look_at_xy is None:
        target = cam.xy + cfg.view_distance_m * np.array([math.cos(cam.yaw), math.sin(cam.yaw)])
    else:
        target = np.asarray(look_at_xy, dtype=float).ravel()
        if target.shape != (2,) or not np.all(np.isfinite(target)):
            raise NavigationError(f"look_at_xy must be 2 finite numbers, got {look_at_xy!r}")
    # Reachability through cells the robot has stood on (the navigator plans there when the plain
    # grid is cut); the pose itself must be free on the plain grid.
    labels, robot_label = robot_free_component(grid.relaxed(), robot)
    if robot_label is None:
        return CandidateGoal(None, target, reason="the map has no free cell")

    samples = [cam.xy[None]]
    for r in np.arange(cfg.ring_step_m, cfg.max_radius_m + 1e-9, cfg.ring_step_m):
        n = max(8, int(math.ceil(2 * math.pi * r / cfg.ring_spacing_m)))
        a = np.linspace(0, 2 * math.pi, n, endpoint=False)
        samples.append(cam.xy + r * np.stack([np.cos(a), np.sin(a)], axis=1))
    pts = np.concatenate(samples)
    iy, ix = grid.world_to_cell(pts)
    inside = grid.inside(iy, ix)
    ok = np.zeros(len(pts), dtype=bool)
    ok[inside] = (labels[iy[inside], ix[inside]] == robot_label) & ~grid.blocked[iy[inside], ix[inside]]
    ok &= np.linalg.norm(pts - target, axis=1) >= cfg.min_view_distance_m
    # nearest first; ties broken by keeping the original viewing distance
    view_change = np.abs(np.linalg.norm(pts - target, axis=1) - np.linalg.norm(cam.xy - target))
    order = np.lexsort((view_change, np.round(np.linalg.norm(pts - cam.xy, axis=1), 6)))
    for i in order:
        if not ok[i]:
            continue
        if not line_of_sight(grid, pts[i], target, cfg.target_free_radius_m):
            continue
        d = target - pts[i]
        yaw = math.atan2(d[1], d[0])
        return CandidateGoal(Pose2D(float(pts[i, 0]), float(pts[i, 1]), yaw), target,
                             moved_m=float(np.linalg.norm(pts[i] - cam.xy)))
    return CandidateGoal(None, target, reason=(
        f"no free pose reachable from the robot with a line of sight to ({target[0]:.2f}, {target[1]:.2f}) "
        f"within {cfg.max_radius_m} m of the candidate pose ({cam.x:.2f}, {cam.y:.2f})"))


def nearest_reachable_pose(grid: CostGrid, robot_xy, target_xy, min_distance_m: float) -> Pose2D | None:
    """The free cell in the robot's free component nearest the target (no line of sight needed),
    facing it: the last resort when no ring pose sees the target (in a cramped room the object's
    furniture hides it from every free pose), so the robot at least stops as near as the map allows.
    None when the robot's component has no cell at least min_distance_m from the target."""
    robot = as_pose(robot_xy, "robot_xy")
    target = np.asarray(target_xy, dtype=float).ravel()
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise NavigationError(f"target_xy must be 2 finite numbers, got {target_xy!r}")
    labels, label = robot_free_component(grid, robot)
    if label is None:
        return None
    iy, ix = np.nonzero(labels == label)
    centres = grid.cell_to_world(iy, ix)
    dist = np.linalg.norm(centres - target, axis=1)
    dist[dist < min_distance_m] = np.inf
    best = int(np.argmin(dist))
    if not np.isfinite(dist[best]):
        return None
    d = target - centres[best]
    return Pose2D(float(centres[best, 0]), float(centres[best, 1]), math.atan2(d[1], d[0]))
