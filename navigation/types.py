"""Input types of navigation: poses, LiDAR scans and depth points, as plain numpy dataclasses.

navigation consumes these, so it defines them; scenarios adapts the robot's own types to them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navigation.errors import NavigationError


def wrap_angle(angle):
    """Wrap to [-pi, pi) (OMPL's SE2 bounds and every heading error use this range)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in the map frame: x, y in metres, yaw in radians (REP-103, x forward)."""

    x: float
    y: float
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
                raise NavigationError(f"Pose2D.{name} must be a finite number, got {value!r}")
        object.__setattr__(self, "x", float(self.x))
        object.__setattr__(self, "y", float(self.y))
        object.__setattr__(self, "yaw", float(wrap_angle(self.yaw)))

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])

    def compose(self, other: "Pose2D") -> "Pose2D":
        """self * other: `other` expressed in self's frame, returned in self's parent frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose2D(self.x + c * other.x - s * other.y, self.y + s * other.x + c * other.y,
                      self.yaw + other.yaw)

    def distance_to(self, other: "Pose2D") -> float:
        return math.hypot(other.x - self.x, other.y - self.y)

    @classmethod
    def from_matrix(cls, T: np.ndarray, name: str = "pose") -> "Pose2D":
        """Planar part of a 4x4 (or 3x3) homogeneous transform."""
        T = np.asarray(T, dtype=float)
        if T.shape not in ((4, 4), (3, 3)) or not np.all(np.isfinite(T)):
            raise NavigationError(f"{name} must be a finite 4x4 or 3x3 transform, got shape {T.shape}")
        tx, ty = (T[0, 3], T[1, 3]) if T.shape == (4, 4) else (T[0, 2], T[1, 2])
        return cls(tx, ty, math.atan2(T[1, 0], T[0, 0]))


@dataclass(frozen=True)
class Scan:
    """One planar LiDAR sweep in the lidar frame.

    `ranges` NaN = no return within `range_max`. `T_base_lidar` places the lidar on the base
    (only its planar part matters for a 2-D map).
    """

    angles: np.ndarray
    ranges: np.ndarray
    range_max: float
    T_base_lidar: np.ndarray = field(default_factory=lambda: np.eye(4))
    stamp: float = 0.0

    def __post_init__(self) -> None:
        angles = np.asarray(self.angles, dtype=float).ravel()
        ranges = np.asarray(self.ranges, dtype=float).ravel()
        if angles.shape != ranges.shape:
            raise NavigationError(f"Scan.angles {angles.shape} and Scan.ranges {ranges.shape} differ in length")
        if not np.all(np.isfinite(angles)):
            raise NavigationError("Scan.angles must be finite")
        if np.any(ranges[np.isfinite(ranges)] < 0) or np.any(np.isinf(ranges)):
            raise NavigationError("Scan.ranges must be >= 0, or NaN for no return")
        if not (math.isfinite(self.range_max) and self.range_max > 0):
            raise NavigationError(f"Scan.range_max must be a positive finite number, got {self.range_max!r}")
        object.__setattr__(self, "angles", angles)
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "T_base_lidar", np.asarray(self.T_base_lidar, dtype=float))

    @property
    def lidar_in_base(self) -> Pose2D:
        return Pose2D.from_matrix(self.T_base_lidar, "Scan.T_base_lidar")


@dataclass(frozen=True)
class DepthPoints:
    """Depth-camera points already in the map frame (N, 3), with the camera centre they came from.

    The camera centre lets the map clear floor cells the camera saw (for moved low obstacles).
    """

    points_world: np.ndarray
    camera_xyz: np.ndarray
    stamp: float = 0.0

    def __post_init__(self) -> None:
        pts = np.asarray(self.points_world, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise NavigationError(f"DepthPoints.points_world must be (N, 3), got {pts.shape}")
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        cam = np.asarray(self.camera_xyz, dtype=float).ravel()
        if cam.shape != (3,) or not np.all(np.isfinite(cam)):
            raise NavigationError(f"DepthPoints.camera_xyz must be 3 finite numbers, got {self.camera_xyz!r}")
        object.__setattr__(self, "points_world", pts)
        object.__setattr__(self, "camera_xyz", cam)


def as_pose(pose, name: str = "pose") -> Pose2D:
    """Accept a Pose2D or an (x, y, yaw) sequence; NaN and malformed input -> NavigationError."""
    if isinstance(pose, Pose2D):
        return pose
    try:
        values = [float(v) for v in pose]
    except (TypeError, ValueError):
        raise NavigationError(f"{name} must be a Pose2D or (x, y, yaw), got {pose!r}") from None
    if len(values) not in (2, 3):
        raise NavigationError(f"{name} must have 2 or 3 numbers (x, y[, yaw]), got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise NavigationError(f"{name} must be finite, got {tuple(values)}")
    return Pose2D(*values)
