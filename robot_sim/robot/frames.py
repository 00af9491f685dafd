"""Rigid transforms of the robot package, and the ONE place where body and optical frames meet.

Conventions (REP-103/105): world/odom/base x forward, y left, z up; base_link on the ground under
the robot centre. Camera optical frame: z forward (viewing direction), x right, y down. PyBullet's
OpenGL camera looks along -z with y up; that conversion lives here too.
"""
from __future__ import annotations

import math

import numpy as np

# Rotation taking optical-frame vectors into the ROS camera body frame (x fwd, y left, z up).
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0],
                           [-1.0, 0.0, 0.0],
                           [0.0, -1.0, 0.0]])
# Rotation taking OpenGL-camera vectors (x right, y up, z backward) into the optical frame.
R_OPTICAL_GL = np.diag([1.0, -1.0, -1.0])


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(pitch: float) -> np.ndarray:
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def se3(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float)
    return T


def se3_inverse(T: np.ndarray) -> np.ndarray:
    R = T[:3, :3]
    return se3(R.T, -R.T @ T[:3, 3])


def se3_from_pose2d(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    return se3(rot_z(yaw), (x, y, z))


def pose2d_from_se3(T: np.ndarray) -> tuple[float, float, float]:
    """Planar projection: position x, y and the heading of the body x axis."""
    return float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0])


def quat_xyzw_to_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def se3_from_pos_quat(pos, quat_xyzw) -> np.ndarray:
    return se3(quat_xyzw_to_matrix(quat_xyzw), pos)


def T_base_optical(xyz, pitch_down: float) -> np.ndarray:
    """Optical frame of a camera mounted at `xyz` in base_link, looking forward, tilted down."""
    # Positive rotation about the body y axis (left) pitches the x axis downward.
    return se3(rot_y(pitch_down) @ R_BODY_OPTICAL, xyz)


def gl_view_matrix(T_world_optical: np.ndarray) -> list[float]:
    """PyBullet viewMatrix (column-major flat list) for an optical-frame camera pose."""
    T_world_gl = T_world_optical.copy()
    T_world_gl[:3, :3] = T_world_optical[:3, :3] @ R_OPTICAL_GL
    return se3_inverse(T_world_gl).T.reshape(-1).tolist()
