"""A tiny synthetic world for closed-loop navigation tests: a boolean obstacle grid, an exact
grid ray caster standing in for the LiDAR, and a kinematic unicycle standing in for the base."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navigation.grid import FREE, OCCUPIED, build_cost_grid
from navigation.types import Pose2D, Scan

RES = 0.05


@dataclass
class World:
    """occupied[iy, ix] True = wall/furniture; `low` = obstacles under the LiDAR plane (only the
    depth camera sees them, the robot still hits them); origin at (0, 0)."""

    occupied: np.ndarray
    resolution: float = RES
    low: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.low is None:
            self.low = np.zeros_like(self.occupied)

    @classmethod
    def empty(cls, width_m: float, height_m: float) -> "World":
        nx, ny = int(round(width_m / RES)), int(round(height_m / RES))
        occ = np.zeros((ny, nx), dtype=bool)
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
        return cls(occ)

    def box(self, xmin, ymin, xmax, ymax, value=True) -> "World":
        r = self.resolution
        self.occupied[int(round(ymin / r)):int(round(ymax / r)), int(round(xmin / r)):int(round(xmax / r))] = value
        return self

    def low_box(self, xmin, ymin, xmax, ymax) -> "World":
        r = self.resolution
        self.low[int(round(ymin / r)):int(round(ymax / r)), int(round(xmin / r)):int(round(xmax / r))] = True
        return self

    def occupied_at(self, xy: np.ndarray, include_low: bool = False) -> np.ndarray:
        ix = np.floor(xy[..., 0] / self.resolution).astype(int)
        iy = np.floor(xy[..., 1] / self.resolution).astype(int)
        ny, nx = self.occupied.shape
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.ones(ix.shape, dtype=bool)
        layer = self.occupied | self.low if include_low else self.occupied
        out[inside] = layer[iy[inside], ix[inside]]
        return out

    def scan(self, pose: Pose2D, n_rays: int = 180, range_max: float = 6.0) -> Scan:
        angles = np.linspace(-math.pi, math.pi, n_rays, endpoint=False)
        t = np.arange(0.0, range_max, self.resolution / 2)
        theta = pose.yaw + angles
        pts = pose.xy + np.stack([np.cos(theta), np.sin(theta)], 1)[:, None, :] * t[None, :, None]
        hit = self.occupied_at(pts)
        first = np.argmax(hit, axis=1)
        ranges = np.where(hit.any(axis=1), t[first], np.nan)
        return Scan(angles=angles, ranges=ranges, range_max=range_max, stamp=0.0)

    def depth(self, pose: Pose2D, hfov_deg: float = 69.0, near: float = 1.7, far: float = 3.5):
        """A forward depth camera: floor points it sees between near and far, and two points
        up the face of the first obstacle on each ray (world frame)."""
        from navigation.types import DepthPoints

        angles = pose.yaw + np.radians(np.linspace(-hfov_deg / 2, hfov_deg / 2, 70))
        t = np.arange(0.0, far, self.resolution / 2)
        dirs = np.stack([np.cos(angles), np.sin(angles)], 1)
        pts = pose.xy + dirs[:, None, :] * t[None, :, None]
        hit = self.occupied_at(pts, include_low=True)
        first = np.where(hit.any(axis=1), np.argmax(hit, axis=1), len(t))
        floor = pts[(t[None, :] >= near) & (np.arange(len(t))[None, :] < first[:, None])]
        faces = pts[np.arange(len(angles))[first < len(t)], first[first < len(t)]]
        xyz = [np.column_stack([floor, np.zeros(len(floor))])]
        xyz += [np.column_stack([faces, np.full(len(faces), z)]) for z in (0.3, 0.35)]
        return DepthPoints(np.vstack(xyz), camera_xyz=(pose.x, pose.y, 1.1))

    def truth_cost_grid(self, inflation: float = 0.275):
        state = np.where(self.occupied, OCCUPIED, FREE).astype(np.int8)
        return build_cost_grid(state, (0.0, 0.0), self.resolution, inflation)

    def collides(self, pose: Pose2D, radius: float = 0.225) -> bool:
        a = np.linspace(0, 2 * math.pi, 32, endpoint=False)
        ring = pose.xy + radius * np.stack([np.cos(a), np.sin(a)], 1)
        return bool(self.occupied_at(ring, include_low=True).any() or self.occupied_at(pose.xy[None], include_low=True).any())


@dataclass
class Unicycle:
    pose: Pose2D
    v_max: float = 0.6
    w_max: float = 2.0
    trace: list = field(default_factory=list)

    def step(self, v: float, w: float, dt: float) -> Pose2D:
        v = float(np.clip(v, -self.v_max, self.v_max))
        w = float(np.clip(w, -self.w_max, self.w_max))
        p = self.pose
        yaw = p.yaw + 0.5 * w * dt
        self.pose = Pose2D(p.x + v * dt * math.cos(yaw), p.y + v * dt * math.sin(yaw), p.yaw + w * dt)
        self.trace.append(self.pose)
        return self.pose


def apartment(seed: int, width_m: float = 9.0, height_m: float = 7.0) -> World:
    """A few rooms split by walls with 0.9 m doorways plus random furniture blocks."""
    rng = np.random.default_rng(seed)
    w = World.empty(width_m, height_m)
    split_x = rng.uniform(0.4, 0.6) * width_m
    split_y = rng.uniform(0.4, 0.6) * height_m
    w.box(split_x, 0, split_x + 0.1, height_m)
    w.box(0, split_y, split_x, split_y + 0.1)
    w.box(split_x, split_y + 0.5, width_m, split_y + 0.6)
    # doorways
    for y in (rng.uniform(0.8, split_y - 1.0), rng.uniform(split_y + 1.0, height_m - 1.0)):
        w.box(split_x, y, split_x + 0.1, y + 0.9, value=False)
    dx = rng.uniform(0.5, split_x - 1.5)
    w.box(dx, split_y, dx + 0.9, split_y + 0.1, value=False)
    dx = rng.uniform(split_x + 0.5, width_m - 1.5)
    w.box(dx, split_y + 0.5, dx + 0.9, split_y + 0.6, value=False)
    for _ in range(7):
        bw, bh = rng.uniform(0.3, 1.2, size=2)
        x, y = rng.uniform(0.3, width_m - 1.5), rng.uniform(0.3, height_m - 1.5)
        w.box(x, y, x + bw, y + bh)
    return w


def closed_loop(nav, world: World, robot: Unicycle, max_t: float, dt: float = 0.05,
                events=None, camera: bool = False) -> dict:
    """Scan -> map -> navigator -> unicycle at 20 Hz until a terminal status; `events` maps a
    time to a callable(world) run once (e.g. an object moved onto the path)."""
    events = dict(events or {})
    t, collisions, commands = 0.0, 0, []
    while t < max_t:
        for when in [k for k in events if k <= t]:
            events.pop(when)(world)
        nav.observe_scan(world.scan(robot.pose), robot.pose)
        if camera:
            nav.observe_depth(world.depth(robot.pose))
        cmd = nav.step(robot.pose, t)
        commands.append(cmd)
        if cmd.done:
            break
        robot.step(cmd.v, cmd.w, dt)
        collisions += world.collides(robot.pose)
        t += dt
    return {"status": commands[-1].status, "reason": commands[-1].reason, "t": t,
            "collisions": collisions, "commands": commands}
