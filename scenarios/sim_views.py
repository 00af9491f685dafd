"""Rendered 424x240 D435i-like views of seeded apartments, with the simulator's instance image.

For encoder training data and perception benchmarks only: the instance image (segmentation
buffer) is ground truth and must never reach a reported pipeline except through the explicitly
named oracle backend. The robot's own camera (robot_sim.robot) is the runtime sensor; this helper
renders from arbitrary free poses so training and benchmarks can cover many views cheaply.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from falh.frames import RGBDFrame
from robot_sim.world.apartment import Apartment
from robot_sim.world.layout import TEMPLATES

NO_BODY = -1


@dataclass(frozen=True)
class ViewConfig:
    """The D435i colour stream the robot carries (424x240, 69.4 deg horizontal FOV), mounted at
    the robot's camera height and pitch."""

    width: int = 424
    height: int = 240
    horizontal_fov_deg: float = 69.4
    camera_height_m: float = 1.15
    pitch_down_deg: float = 12.0
    near_m: float = 0.05
    far_m: float = 12.0

    @property
    def vertical_fov_deg(self) -> float:
        aspect = self.width / self.height
        return math.degrees(2 * math.atan(math.tan(math.radians(self.horizontal_fov_deg) / 2) / aspect))

    def intrinsics(self) -> np.ndarray:
        fy = (self.height / 2.0) / math.tan(math.radians(self.vertical_fov_deg) / 2)
        return np.array([[fy, 0.0, self.width / 2.0 - 0.5], [0.0, fy, self.height / 2.0 - 0.5], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Lighting:
    direction: tuple[float, float, float] = (0.3, 0.2, 1.0)
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.5
    specular: float = 0.1
    shadow: bool = False

    @staticmethod
    def random(rng: np.random.Generator) -> "Lighting":
        azimuth = rng.uniform(-math.pi, math.pi)
        elevation = rng.uniform(0.4, 1.4)
        direction = (math.cos(azimuth) * math.cos(elevation), math.sin(azimuth) * math.cos(elevation), math.sin(elevation))
        tint = np.clip(1.0 + rng.normal(0.0, 0.06, 3), 0.8, 1.0)
        return Lighting(direction, tuple(float(v) for v in tint), float(rng.uniform(0.35, 0.85)),
                        float(rng.uniform(0.25, 0.75)), float(rng.uniform(0.0, 0.4)), bool(rng.random() < 0.3))


@dataclass(frozen=True)
class SimView:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, NaN where nothing was hit
    body_ids: np.ndarray  # (H, W) int32 PyBullet body id per pixel, NO_BODY where none (ground truth)
    K: np.ndarray
    T_world_cam: np.ndarray
    rgb_detail: np.ndarray | None = None  # the same view's colour at an integer multiple of its size

    @property
    def detail_scale(self) -> int:
        """rgb_detail's size over rgb's (1 without a detail image): RGBDFrame's rule, checked there."""
        return self.frame().detail_scale

    def frame(self, stamp: float = 0.0) -> RGBDFrame:
        return RGBDFrame(self.rgb, self.depth, self.K, self.T_world_cam, stamp, self.rgb_detail)


def camera_pose(x: float, y: float, yaw: float, config: ViewConfig, pitch_down_deg: float | None = None) -> np.ndarray:
    """T_world_cam of the optical frame (z forward, x right, y down) at a ground pose."""
    pitch = math.radians(config.pitch_down_deg if pitch_down_deg is None else pitch_down_deg)
    forward = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), -math.sin(pitch)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(forward, right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = right, down, forward
    T[:3, 3] = (x, y, config.camera_height_m)
    return T


def render_view(client: int, T_world_cam: np.ndarray, config: ViewConfig, lighting: Lighting = Lighting(),
                detail_scale: int = 1) -> SimView:
    """detail_scale > 1 also renders the colour at that multiple of the size (SimView.rgb_detail)."""
    eye = T_world_cam[:3, 3]
    forward, down = T_world_cam[:3, 2], T_world_cam[:3, 1]
    view = p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), (-down).tolist(), physicsClientId=client)
    proj = p.computeProjectionMatrixFOV(config.vertical_fov_deg, config.width / config.height, config.near_m, config.far_m,
                                        physicsClientId=client)

    def colour_render(width: int, height: int, flags: int):
        return p.getCameraImage(
            width, height, view, proj, renderer=p.ER_TINY_RENDERER, flags=flags,
            lightDirection=list(lighting.direction), lightColor=list(lighting.colour), lightAmbientCoeff=lighting.ambient,
            lightDiffuseCoeff=lighting.diffuse, lightSpecularCoeff=lighting.specular, shadow=int(lighting.shadow),
            physicsClientId=client)

    _, _, rgba, zbuf, seg = colour_render(config.width, config.height, p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX)
    rgb = np.ascontiguousarray(np.asarray(rgba, np.uint8).reshape(config.height, config.width, 4)[..., :3])
    detail = None
    if detail_scale > 1:
        width, height = detail_scale * config.width, detail_scale * config.height
        detail_rgba = colour_render(width, height, p.ER_NO_SEGMENTATION_MASK)[2]
        detail = np.ascontiguousarray(np.asarray(detail_rgba, np.uint8).reshape(height, width, 4)[..., :3])
    z = np.asarray(zbuf, np.float64).reshape(config.height, config.width)
    far, near = config.far_m, config.near_m
    depth = far * near / (far - (far - near) * z)
    depth[z >= 1.0 - 1e-7] = np.nan
    seg = np.asarray(seg, np.int64).reshape(config.height, config.width)
    body = np.where(seg >= 0, seg & 0xFFFFFF, NO_BODY).astype(np.int32)
    return SimView(rgb, depth.astype(np.float32), body, config.intrinsics(), T_world_cam, detail)


def furniture_bodies(apt: Apartment) -> dict[int, str]:
    """body id -> furniture kind. The apartment creates furniture bodies last among its static
    bodies, in layout order; the count check keeps this honest if that ever changes."""
    pieces = apt.layout.furniture
    static = sorted(apt.static_body_ids)
    if len(static) < len(pieces):
        raise RuntimeError("fewer static bodies than furniture pieces: apartment build order changed")
    return {body: piece.kind for body, piece in zip(static[len(static) - len(pieces):], pieces)}


def sample_pose(apt: Apartment, rng: np.random.Generator, grid, targets: list[np.ndarray] | None = None,
                distance_m: tuple[float, float] = (0.7, 3.0)) -> tuple[float, float, float]:
    """A free ground pose; with targets, one placed at a random distance looking at a random target."""
    iy, ix = np.nonzero(grid.free)
    if not targets:
        k = int(rng.integers(len(iy)))
        x, y = grid.cell_centre(int(iy[k]), int(ix[k]))
        return x, y, float(rng.uniform(-math.pi, math.pi))
    xs = grid.origin_xy[0] + (ix + 0.5) * grid.resolution
    ys = grid.origin_xy[1] + (iy + 0.5) * grid.resolution
    target = targets[int(rng.integers(len(targets)))]
    dist = np.hypot(xs - target[0], ys - target[1])
    ok = np.flatnonzero((dist >= distance_m[0]) & (dist <= distance_m[1]))
    if len(ok) == 0:
        k = int(rng.integers(len(iy)))
    else:
        k = int(ok[rng.integers(len(ok))])
    yaw = math.atan2(target[1] - ys[k], target[0] - xs[k]) + rng.normal(0.0, 0.25)
    return float(xs[k]), float(ys[k]), float(yaw)


def template_for_seed(seed: int) -> str:
    """Cycle layout templates by seed so a run of seeds covers every kind of apartment."""
    names = sorted(TEMPLATES)
    return names[seed % len(names)]
