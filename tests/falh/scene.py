"""Synthetic RGB-D views for FALH tests: flat palette-coloured rectangles at known depths, so the
right mask, score and 3D point are known by construction."""
from __future__ import annotations

import numpy as np

from falh.frames import RGBDFrame
from falh.geometry import Pose2D, camera_pose_from_ground
from falh.perception.doubles import PALETTE

WIDTH, HEIGHT = 80, 60
FX = FY = 60.0


def intrinsics(width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    return np.array([[FX, 0.0, (width - 1) / 2], [0.0, FY, (height - 1) / 2], [0.0, 0.0, 1.0]])


def view(rects=(), background="gray", background_depth=4.0, pose=Pose2D(0.0, 0.0, 0.0), height=1.0,
         stamp=0.0, size=(WIDTH, HEIGHT)) -> RGBDFrame:
    """rects: (colour, x0, y0, x1, y1, depth_m) painted in order over the background."""
    width, h = size
    rgb = np.empty((h, width, 3), np.uint8)
    rgb[:] = PALETTE[background]
    depth = np.full((h, width), background_depth, np.float32)
    for colour, x0, y0, x1, y1, d in rects:
        rgb[y0:y1, x0:x1] = PALETTE[colour]
        depth[y0:y1, x0:x1] = d
    return RGBDFrame(rgb, depth, intrinsics(width, h), camera_pose_from_ground(pose, height), stamp)


def two_objects(**kwargs) -> RGBDFrame:
    return view([("red", 10, 20, 30, 40, 2.0), ("blue", 50, 15, 70, 35, 3.0)], **kwargs)


def unit(dim: int, *axes_weights) -> np.ndarray:
    """Unit vector with given (axis, weight) pairs."""
    v = np.zeros(dim, np.float32)
    for axis, w in axes_weights:
        v[axis] = w
    return v / np.linalg.norm(v)
