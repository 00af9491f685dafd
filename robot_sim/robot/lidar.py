"""360 degree planar LiDAR built on rayTestBatch, with range noise, dropouts and a max range.

Rays ignore the robot's own body through pybullet's ray collision mask: the robot sits in its own
collision group, which the ray mask leaves out, while it still collides with the world (Bullet
puts dynamic bodies in group 1, static ones in 2, kinematic ones in 4).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from robot_sim.errors import SimError

WORLD_COLLISION_GROUPS = 1 | 2 | 4
ROBOT_COLLISION_GROUP = 64


@dataclass(frozen=True)
class LidarConfig:
    num_beams: int = 360
    rate_hz: float = 10.0
    min_range: float = 0.12
    max_range: float = 12.0
    range_noise_std: float = 0.02
    dropout_probability: float = 0.01
    num_threads: int = 1

    def __post_init__(self):
        if self.num_beams < 8:
            raise SimError(f"LidarConfig.num_beams must be >= 8, got {self.num_beams}")
        if not 0 <= self.min_range < self.max_range:
            raise SimError("LidarConfig needs 0 <= min_range < max_range")
        if not self.rate_hz > 0:
            raise SimError(f"LidarConfig.rate_hz must be > 0, got {self.rate_hz}")
        if not 0 <= self.dropout_probability < 1:
            raise SimError("LidarConfig.dropout_probability must lie in [0, 1)")


@dataclass
class Scan:
    """One planar scan in the LiDAR frame (x forward, y left, angles CCW from x). NaN = no return."""
    angles: np.ndarray          # (N,) rad
    ranges: np.ndarray          # (N,) m
    T_base_lidar: np.ndarray    # (4, 4)
    stamp: float

    def points_lidar(self) -> np.ndarray:
        ok = np.isfinite(self.ranges)
        r, a = self.ranges[ok], self.angles[ok]
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)

    def points_base(self) -> np.ndarray:
        """Valid returns as (M, 2) points in base_link (the scan plane projected to the ground)."""
        pts = self.points_lidar()
        T = self.T_base_lidar
        return pts @ T[:2, :2].T + T[:2, 3]


class Lidar2D:
    def __init__(self, client: int, cfg: LidarConfig, T_base_lidar: np.ndarray, rng: np.random.Generator):
        self.client = client
        self.cfg = cfg
        self.T_base_lidar = T_base_lidar
        self.rng = rng
        self.angles = np.arange(cfg.num_beams) * (2 * math.pi / cfg.num_beams)
        self._dirs = np.stack([np.cos(self.angles), np.sin(self.angles), np.zeros(cfg.num_beams)], axis=1)

    def scan(self, T_world_base: np.ndarray, stamp: float) -> Scan:
        """Cast the beams from the true sensor pose and apply the noise model."""
        cfg = self.cfg
        T_world_lidar = T_world_base @ self.T_base_lidar
        R, origin = T_world_lidar[:3, :3], T_world_lidar[:3, 3]
        dirs = self._dirs @ R.T
        starts = origin + dirs * cfg.min_range
        ends = origin + dirs * cfg.max_range
        hits = p.rayTestBatch(starts.tolist(), ends.tolist(), numThreads=cfg.num_threads,
                              collisionFilterMask=WORLD_COLLISION_GROUPS, physicsClientId=self.client)
        frac = np.array([h[2] for h in hits])
        hit = np.array([h[0] >= 0 for h in hits])
        ranges = cfg.min_range + frac * (cfg.max_range - cfg.min_range)
        ranges = ranges + self.rng.standard_normal(cfg.num_beams) * cfg.range_noise_std
        lost = ~hit | (self.rng.random(cfg.num_beams) < cfg.dropout_probability)
        ranges[lost] = np.nan
        ranges[ranges > cfg.max_range] = np.nan
        return Scan(self.angles.copy(), ranges, self.T_base_lidar, stamp)


def put_robot_in_own_group(client: int, body_id: int) -> None:
    """Robot: a group of its own that collides with everything; the LiDAR's rays skip it."""
    for link in range(-1, p.getNumJoints(body_id, physicsClientId=client)):
        p.setCollisionFilterGroupMask(body_id, link, ROBOT_COLLISION_GROUP, 0xFFFF, physicsClientId=client)
