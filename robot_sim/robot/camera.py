"""Virtual Intel RealSense D435i: colour plus depth aligned to colour, with the sensor's artefacts.

Depth model (on top of the exact rendered z-depth):
- Gaussian noise with sigma = k * z^2 (stereo depth error grows with the square of range);
- no depth outside [min_range, max_range] and where nothing was hit;
- no depth at depth discontinuities ("flying pixels" get filtered on the real sensor);
- no depth in the stereo occlusion band left of foreground objects (background the right imager
  cannot see, baseline `stereo_baseline`) and in the invalid band along the left image border;
- sparse random dropouts; 1 mm quantisation (the z16 format).
Colour gets mild Gaussian sensor noise.
Invalid depth is NaN. K is derived from the projection matrix actually used for rendering, with
pixel centres at integer coordinates (pixel (0, 0) covers [-0.5, 0.5]^2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from robot_sim.errors import SimError
from robot_sim.robot import frames

RGB_NOISE_BANK = 8
RENDERERS = {"tiny": p.ER_TINY_RENDERER, "opengl": p.ER_BULLET_HARDWARE_OPENGL}


@dataclass(frozen=True)
class D435iConfig:
    width: int = 424
    height: int = 240
    rate_hz: float = 5.0
    horizontal_fov_deg: float = 69.4
    near_clip: float = 0.1              # renderer clip planes (not the sensor range)
    far_clip: float = 12.0
    min_range: float = 0.2
    max_range: float = 10.0
    depth_noise_k: float = 0.01         # sigma_z = k z^2 [m]: 0.04 m = 2 % RMS at 2 m (issue 3)
    edge_threshold: float = 0.04        # relative depth jump to a neighbour that voids a pixel
    stereo_baseline: float = 0.050      # m, D435 left-right imager baseline
    dropout_probability: float = 0.003
    depth_quantum: float = 0.001        # z16 depth unit
    rgb_noise_std: float = 2.0          # sensor noise, 8-bit counts
    renderer: str = "tiny"
    segmentation: bool = False          # ground truth for evaluation/oracles only
    # A second colour image of the same view at detail_scale x width x height (the D435i's colour
    # imager has more pixels than its depth; the depth stays aligned to the plain image). 1 = none.
    # Rendered on demand (Rig.detail_image): TinyRenderer takes ~4x the plain render's time at 2x.
    detail_scale: int = 1

    def __post_init__(self):
        if self.width < 8 or self.height < 8:
            raise SimError(f"D435iConfig width/height must be >= 8, got {self.width}x{self.height}")
        if not 1.0 <= self.horizontal_fov_deg < 179.0:
            raise SimError(f"D435iConfig.horizontal_fov_deg out of range: {self.horizontal_fov_deg}")
        if not 0 < self.near_clip < self.min_range < self.max_range <= self.far_clip:
            raise SimError("D435iConfig needs 0 < near_clip < min_range < max_range <= far_clip")
        if not self.rate_hz > 0:
            raise SimError(f"D435iConfig.rate_hz must be > 0, got {self.rate_hz}")
        if not isinstance(self.detail_scale, int) or not 1 <= self.detail_scale <= 4:
            raise SimError(f"D435iConfig.detail_scale must be an integer in 1..4, got {self.detail_scale!r}")
        if self.renderer not in RENDERERS:
            raise SimError(f"unknown renderer {self.renderer!r}; valid: {sorted(RENDERERS)}")

    @property
    def vertical_fov_deg(self) -> float:
        """computeProjectionMatrixFOV takes the vertical FOV."""
        aspect = self.width / self.height
        return math.degrees(2 * math.atan(math.tan(math.radians(self.horizontal_fov_deg) / 2) / aspect))


@dataclass
class CameraFrame:
    """One RGB-D frame. Depth is z-depth along the optical axis, metres, NaN = invalid.

    T_world_cam_est is the optical-frame pose from the robot's ESTIMATED pose (what a pipeline
    may use); T_world_cam_true and seg_ground_truth are simulator truth for evaluation only.
    """
    rgb: np.ndarray                 # (H, W, 3) uint8
    depth: np.ndarray               # (H, W) float32
    K: np.ndarray                   # (3, 3)
    stamp: float                    # sim seconds
    T_world_cam_est: np.ndarray     # (4, 4) optical frame: z forward, x right, y down
    T_world_cam_true: np.ndarray    # (4, 4) evaluation only
    seg_ground_truth: np.ndarray | None = None  # (H, W) int32 body id, -1 none; evaluation only


def projection_matrix(cfg: D435iConfig) -> np.ndarray:
    """The 4x4 OpenGL projection (row-major) the renderer is given."""
    flat = p.computeProjectionMatrixFOV(cfg.vertical_fov_deg, cfg.width / cfg.height,
                                        cfg.near_clip, cfg.far_clip)
    return np.array(flat).reshape(4, 4).T


def intrinsics_from_projection(P: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pinhole K equivalent to an OpenGL projection, integer pixel centres, rows top-down."""
    fx = P[0, 0] * width / 2.0
    fy = P[1, 1] * height / 2.0
    # NDC x = P00 X/Z + P02 (P02 = 0 for a symmetric frustum); pixel u = (ndc+1) W/2 - 0.5.
    cx = (1.0 - P[0, 2]) * width / 2.0 - 0.5
    cy = (1.0 + P[1, 2]) * height / 2.0 - 0.5
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


class D435iCamera:
    """Renders D435i-like frames from an optical-frame pose in a pybullet client."""

    def __init__(self, client: int, cfg: D435iConfig, rng: np.random.Generator):
        self.client = client
        self.cfg = cfg
        self.rng = rng
        self._P = projection_matrix(cfg)
        self._P_flat = self._P.T.reshape(-1).tolist()
        self.K = intrinsics_from_projection(self._P, cfg.width, cfg.height)
        self._columns = np.arange(cfg.width, dtype=np.float32)[None, :]
        # Colour noise is drawn from a small bank of pre-drawn frames: fresh Gaussian colour noise
        # for every frame would cost more than the rest of the sensor model.
        self._rgb_noise_bank = np.round(
            rng.standard_normal((RGB_NOISE_BANK, cfg.height, cfg.width, 3)) * cfg.rgb_noise_std).astype(np.int16) \
            if cfg.rgb_noise_std > 0 else np.zeros((0,), dtype=np.int16)
        # The detail image's noise has a stream of its own, spawned without drawing from rng, so
        # turning the detail image on leaves every plain frame as it was.
        self._detail_rng = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])
        self._detail_noise_bank = None

    def render_detail(self, T_world_cam: np.ndarray) -> np.ndarray:
        """The view's colour at detail_scale x the plain size, with the sensor's colour noise."""
        cfg = self.cfg
        width, height = cfg.detail_scale * cfg.width, cfg.detail_scale * cfg.height
        _, _, rgba, _, _ = p.getCameraImage(
            width, height, frames.gl_view_matrix(T_world_cam), self._P_flat, renderer=RENDERERS[cfg.renderer],
            flags=p.ER_NO_SEGMENTATION_MASK, shadow=0, physicsClientId=self.client)
        return self.apply_detail_noise(np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3])

    def apply_detail_noise(self, rgb: np.ndarray) -> np.ndarray:
        """The sensor's colour noise on a detail-size render."""
        cfg = self.cfg
        if cfg.rgb_noise_std <= 0:
            return rgb.copy()
        if self._detail_noise_bank is None or self._detail_noise_bank.shape[1:3] != rgb.shape[:2]:
            self._detail_noise_bank = np.round(self._detail_rng.standard_normal(
                (RGB_NOISE_BANK // 2, *rgb.shape[:2], 3)) * cfg.rgb_noise_std).astype(np.int16)
        noise = self._detail_noise_bank[self._detail_rng.integers(len(self._detail_noise_bank))]
        return np.clip(rgb.astype(np.int16) + noise, 0, 255).astype(np.uint8)

    def render(self, T_world_cam: np.ndarray):
        """Returns (rgb uint8, clean z-depth float32 with NaN for no hit, seg int32 or None)."""
        cfg = self.cfg
        flags = (p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX if cfg.segmentation
                 else p.ER_NO_SEGMENTATION_MASK)
        _, _, rgba, zbuf, seg = p.getCameraImage(
            cfg.width, cfg.height, frames.gl_view_matrix(T_world_cam), self._P_flat,
            renderer=RENDERERS[cfg.renderer], flags=flags, shadow=0, physicsClientId=self.client)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(cfg.height, cfg.width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(cfg.height, cfg.width)
        near, far = cfg.near_clip, cfg.far_clip
        depth = far * near / (far - (far - near) * zbuf)
        depth[zbuf >= 1.0 - 1e-7] = np.nan
        seg_out = None
        if cfg.segmentation:
            seg = np.asarray(seg, dtype=np.int64).reshape(cfg.height, cfg.width)
            seg_out = np.where(seg < 0, -1, seg & 0xFFFFFF).astype(np.int32)
        return rgba[:, :, :3].copy(), depth.astype(np.float32), seg_out

    def apply_sensor_model(self, rgb: np.ndarray, depth_true: np.ndarray):
        """D435i artefacts on a clean render; see the module docstring."""
        cfg = self.cfg
        z = depth_true.astype(np.float32, copy=False)
        zf = np.where(np.isfinite(z), z, np.float32(cfg.far_clip))
        invalid = (zf < cfg.min_range) | (zf > cfg.max_range)
        # Depth discontinuities: the largest jump to a 4-neighbour, relative to the depth.
        dx = np.abs(np.diff(zf, axis=1))
        dy = np.abs(np.diff(zf, axis=0))
        jump = np.zeros_like(zf)
        np.maximum(jump[:, 1:], dx, out=jump[:, 1:])
        np.maximum(jump[:, :-1], dx, out=jump[:, :-1])
        np.maximum(jump[1:, :], dy, out=jump[1:, :])
        np.maximum(jump[:-1, :], dy, out=jump[:-1, :])
        invalid |= jump > cfg.edge_threshold * zf
        # Stereo occlusion: a pixel is lost when something to its right lands at or left of it
        # in the right imager (u_right = u - fx B / z).
        u_right = self._columns - np.float32(self.K[0, 0] * cfg.stereo_baseline) / zf
        right_min = np.minimum.accumulate(u_right[:, :0:-1], axis=1)[:, ::-1]   # min over columns > u
        invalid[:, :-1] |= right_min < u_right[:, :-1] - 0.5
        invalid |= u_right < -0.5          # left border the right imager does not see
        if cfg.dropout_probability > 0:
            invalid |= self.rng.random(z.shape, dtype=np.float32) < cfg.dropout_probability
        noisy = zf + self.rng.standard_normal(z.shape, dtype=np.float32) * (np.float32(cfg.depth_noise_k) * zf * zf)
        if cfg.depth_quantum > 0:
            noisy = np.round(noisy / np.float32(cfg.depth_quantum)) * np.float32(cfg.depth_quantum)
        noisy[invalid] = np.nan
        if cfg.rgb_noise_std > 0:
            noise = self._rgb_noise_bank[self.rng.integers(len(self._rgb_noise_bank))]
            rgb = np.clip(rgb.astype(np.int16) + noise, 0, 255).astype(np.uint8)
        return rgb, noisy
