"""PNG snapshots of robot sensor data (RGB, colourised depth, top-down LiDAR) for eyeballing."""
from __future__ import annotations

import os
import tempfile

import cv2
import numpy as np
from PIL import Image


def save_png(path: str, image: np.ndarray) -> None:
    """Atomic write (tmp + os.replace) so a crash never leaves half an image."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=directory)
    os.close(fd)
    try:
        Image.fromarray(image).save(tmp, format="PNG")
        os.replace(tmp, path)
    except BaseException:
        os.remove(tmp)
        raise


def colourise_depth(depth: np.ndarray, max_depth: float = 6.0) -> np.ndarray:
    """Turbo colour map of metric depth, invalid (NaN) pixels black, like realsense-viewer."""
    valid = np.isfinite(depth)
    scaled = np.zeros(depth.shape, dtype=np.uint8)
    scaled[valid] = np.clip(255.0 * depth[valid] / max_depth, 0, 255).astype(np.uint8)
    rgb = cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO)[:, :, ::-1].copy()
    rgb[~valid] = 0
    return rgb


def lidar_topdown(points_xy: np.ndarray, size_px: int = 480, half_extent_m: float = 6.0,
                  robot_radius: float = 0.225) -> np.ndarray:
    """Scan points (base frame, x forward drawn upward) on a 1 m grid around the robot."""
    img = np.full((size_px, size_px, 3), 255, dtype=np.uint8)
    scale = size_px / (2 * half_extent_m)
    centre = size_px // 2

    def to_px(x, y):
        return int(round(centre - y * scale)), int(round(centre - x * scale))

    for m in np.arange(-np.floor(half_extent_m), np.floor(half_extent_m) + 1):
        a, b = to_px(m, -half_extent_m), to_px(m, half_extent_m)
        cv2.line(img, a, b, (225, 225, 225), 1)
        a, b = to_px(-half_extent_m, m), to_px(half_extent_m, m)
        cv2.line(img, a, b, (225, 225, 225), 1)
    cv2.circle(img, to_px(0, 0), int(robot_radius * scale), (60, 120, 220), 2)
    cv2.line(img, to_px(0, 0), to_px(robot_radius * 1.6, 0), (60, 120, 220), 2)
    for x, y in points_xy:
        cv2.circle(img, to_px(x, y), 2, (200, 30, 30), -1)
    return img


PATH_COLOURS = {"true": (20, 20, 20), "lidar_odometry": (30, 150, 40), "wheel_odometry": (220, 60, 30)}


def route_map(free: np.ndarray, origin_xy, resolution: float, paths: dict, px_per_m: float = 60.0) -> np.ndarray:
    """Top-down map: free space light, obstacles dark, one polyline per named path."""
    ny, nx = free.shape
    scale = px_per_m * resolution
    base = np.where(free, 245, 120).astype(np.uint8)[::-1]          # row 0 = max y (north up)
    img = cv2.resize(base, (int(nx * scale), int(ny * scale)), interpolation=cv2.INTER_NEAREST)
    img = np.stack([img] * 3, axis=2).copy()
    h = img.shape[0]
    for name, pts in paths.items():
        pts = np.asarray(pts)
        if len(pts) < 2:
            continue
        px = np.stack([(pts[:, 0] - origin_xy[0]) * px_per_m, h - (pts[:, 1] - origin_xy[1]) * px_per_m], axis=1)
        cv2.polylines(img, [np.round(px).astype(np.int32)], False, PATH_COLOURS.get(name, (0, 0, 255)), 1,
                      lineType=cv2.LINE_AA)
    for i, (name, colour) in enumerate(PATH_COLOURS.items()):
        cv2.putText(img, name, (8, 18 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    return img
