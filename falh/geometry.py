"""Rigid transforms and planar poses: the one place where FALH converts between frames.

Conventions (ROS REP-103): world x forward, y left, z up; camera *optical* frame z forward,
x right, y down; camera *body* frame x forward, y left, z up. Every pose crossing into FALH is
validated here, because a silently non-rigid pose would corrupt the memory and the 3D goal.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from falh.errors import FalhError

# Columns are the optical axes expressed in the body frame: optical z (forward) = body x,
# optical x (right) = body -y, optical y (down) = body -z.
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

# Pose checks: float64 round-off from composing a few transforms stays far below this;
# a scaled or sheared matrix (a real bug) is far above it.
RIGID_TOLERANCE = 1e-6


def wrap_angle(angle: float) -> float:
    """Map to [-pi, pi) so yaw differences and yaw bins never see 2*pi jumps."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def validate_rigid(T: np.ndarray, name: str = "pose") -> np.ndarray:
    """Return T as a float64 4x4 copy, refusing anything that is not a proper rigid transform."""
    arr = np.asarray(T, dtype=np.float64)
    if arr.shape != (4, 4):
        raise FalhError(f"{name}: expected a 4x4 transform, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise FalhError(f"{name}: transform contains NaN or inf")
    if not np.allclose(arr[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOLERANCE):
        raise FalhError(f"{name}: last row must be [0, 0, 0, 1], got {arr[3].tolist()}")
    R = arr[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=RIGID_TOLERANCE):
        raise FalhError(f"{name}: rotation block is not orthonormal (scaled or sheared pose)")
    if np.linalg.det(R) < 0.0:
        raise FalhError(f"{name}: rotation block is a reflection (det < 0)")
    return arr.copy()


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Closed-form rigid inverse: exact and cheaper than a general matrix inverse."""
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply T to (N, 3) points."""
    return points @ T[:3, :3].T + T[:3, 3]


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


T_BODY_OPTICAL = make_transform(R_BODY_OPTICAL, np.zeros(3))
T_OPTICAL_BODY = invert(T_BODY_OPTICAL)


def optical_from_body(T_world_cambody: np.ndarray) -> np.ndarray:
    """T_world_cam (optical) from a camera pose given in the ROS body convention."""
    return validate_rigid(T_world_cambody, "T_world_cambody") @ T_BODY_OPTICAL


def body_from_optical(T_world_cam: np.ndarray) -> np.ndarray:
    return validate_rigid(T_world_cam, "T_world_cam") @ T_OPTICAL_BODY


@dataclass(frozen=True)
class Pose2D:
    """Ground-plane pose: position (m) and heading (rad, counter-clockwise from world x)."""

    x: float
    y: float
    yaw: float

    def __post_init__(self) -> None:
        for field in ("x", "y", "yaw"):
            if not math.isfinite(getattr(self, field)):
                raise FalhError(f"Pose2D.{field} must be finite, got {getattr(self, field)}")

    def distance_to(self, other: "Pose2D") -> float:
        return math.hypot(other.x - self.x, other.y - self.y)

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw])


# Below this horizontal component the optical axis points (nearly) straight up or down and its
# heading is undefined; a robot camera never looks that way, so it is refused, not guessed.
MIN_HORIZONTAL_AXIS = 1e-3


def camera_ground_pose(T_world_cam: np.ndarray) -> Pose2D:
    """Ground-plane pose of an optical-frame camera: its (x, y) and the heading of its optical
    axis projected on the ground. Memory cells and visit targets are where the robot *stood*
    and which way it *looked*, so this is the pose the paper's Gamma(p_t) bins."""
    T = validate_rigid(T_world_cam, "T_world_cam")
    axis = T[:3, 2]
    horizontal = math.hypot(axis[0], axis[1])
    if horizontal < MIN_HORIZONTAL_AXIS:
        raise FalhError("T_world_cam: optical axis is vertical, its ground heading is undefined")
    return Pose2D(float(T[0, 3]), float(T[1, 3]), math.atan2(axis[1], axis[0]))


def camera_pose_from_ground(pose: Pose2D, height: float, pitch: float = 0.0) -> np.ndarray:
    """T_world_cam (optical) for a camera at `height` looking along `pose.yaw`, pitched down by
    `pitch` rad. Used by synthetic trajectories and tests; real poses come from odometry."""
    R_world_body = rot_z(pose.yaw) @ np.array(
        [[math.cos(pitch), 0.0, math.sin(pitch)], [0.0, 1.0, 0.0], [-math.sin(pitch), 0.0, math.cos(pitch)]]
    )
    return make_transform(R_world_body, [pose.x, pose.y, height]) @ T_BODY_OPTICAL


MASK_POINT_SAMPLES = 256  # a median of this many of a mask's pixels is as good as of all of them


def mask_points_world(masks: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
                      depth_min_m: float = 0.1, depth_max_m: float = 10.0) -> np.ndarray:
    """(N, 3) world point per mask: the per-axis median of its back-projected pixels with valid
    depth (robust to the background pixels a mask edge picks up); NaN for a mask without depth."""
    out = np.full((len(masks), 3), np.nan)
    if not len(masks):
        return out
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth) & (depth >= depth_min_m) & (depth <= depth_max_m)
    K_inv = np.linalg.inv(K)
    rows_any, cols_any = masks.any(axis=2), masks.any(axis=1)  # bounding boxes: masks are small
    for i in range(len(masks)):
        r, c = np.flatnonzero(rows_any[i]), np.flatnonzero(cols_any[i])
        if len(r) == 0:
            continue
        r0, r1, c0, c1 = r[0], r[-1] + 1, c[0], c[-1] + 1
        rows, cols = np.nonzero(masks[i, r0:r1, c0:c1] & valid[r0:r1, c0:c1])
        if len(rows) == 0:
            continue
        step = max(1, len(rows) // MASK_POINT_SAMPLES)
        rows, cols = rows[::step] + r0, cols[::step] + c0
        d = depth[rows, cols].astype(np.float64)
        cam = d[:, None] * (np.stack([cols, rows, np.ones_like(cols)], axis=1).astype(np.float64) @ K_inv.T)
        out[i] = np.median(cam, axis=0)
    return transform_points(validate_rigid(T_world_cam, "T_world_cam"), out)
