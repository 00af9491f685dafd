"""Adapters from the simulator's types to navigation's inputs (navigation never imports
robot_sim, so scenarios does the translation)."""
from __future__ import annotations

import numpy as np

from navigation.grid import FREE, OCCUPIED, CostGrid, build_cost_grid
from navigation.occupancy import OccupancyConfig


def cost_grid_from_free_space(free_space, inflation_radius_m: float | None = None) -> CostGrid:
    """Ground-truth planning grid from `Apartment.free_space_grid()` (clearance 0), with a one-cell
    occupied border so that the outside of the apartment inflates like a wall. Scoring and
    benchmarks only: a reported pipeline plans on the robot's own map."""
    if inflation_radius_m is None:
        inflation_radius_m = OccupancyConfig().inflation_radius_m
    free = np.asarray(free_space.free, dtype=bool)
    state = np.pad(np.where(free, FREE, OCCUPIED).astype(np.int8), 1, constant_values=OCCUPIED)
    res = float(free_space.resolution)
    x0, y0 = free_space.origin_xy
    return build_cost_grid(state, (x0 - res, y0 - res), res, inflation_radius_m)


def nav_scan(scan, range_max: float):
    """robot_sim LiDAR scan -> navigation.Scan (same fields; NaN = no return)."""
    from navigation.types import Scan

    return Scan(angles=scan.angles, ranges=scan.ranges, range_max=range_max,
                T_base_lidar=scan.T_base_lidar, stamp=scan.stamp)


def depth_points_world(frame, stride: int = 4):
    """Back-project a camera frame's depth (z-depth, optical frame, NaN invalid) into map-frame
    points with the ESTIMATED camera pose; every `stride`-th pixel is enough for a 5 cm grid."""
    from navigation.types import DepthPoints

    depth = np.asarray(frame.depth, dtype=float)[::stride, ::stride]
    K = np.asarray(frame.K, dtype=float)
    v, u = np.mgrid[0:frame.depth.shape[0]:stride, 0:frame.depth.shape[1]:stride]
    ok = np.isfinite(depth) & (depth > 0)
    z = depth[ok]
    x = (u[ok] - K[0, 2]) * z / K[0, 0]
    y = (v[ok] - K[1, 2]) * z / K[1, 1]
    T = np.asarray(frame.T_world_cam_est, dtype=float)
    pts_cam = np.stack([x, y, z], axis=1)
    pts_world = pts_cam @ T[:3, :3].T + T[:3, 3]
    return DepthPoints(points_world=pts_world, camera_xyz=T[:3, 3], stamp=float(frame.stamp))


def reachable_truth_mask(truth: CostGrid, start_xy) -> np.ndarray:
    """Cells a robot centre can reach from start_xy on a ground-truth grid (for coverage)."""
    from navigation.grid import free_components

    labels = free_components(truth)
    cell = truth.world_to_cell(np.asarray(start_xy, dtype=float))
    label = labels[cell]
    if label == 0:
        from navigation.grid import nearest_unblocked_cell

        near = nearest_unblocked_cell(truth, cell)
        label = labels[near]
    return labels == label


def observed_fraction(truth: CostGrid, mask: np.ndarray, observed: CostGrid,
                      seen: np.ndarray | None = None) -> float:
    """Share of `mask` cells (on the truth grid) that the robot's map holds as free, or, with
    `seen` (a bool layer on the observed grid, e.g. cells the camera saw), that are marked there."""
    iy, ix = np.nonzero(mask)
    if len(iy) == 0:
        return 0.0
    centres = truth.cell_to_world(iy, ix)
    oy, ox = observed.world_to_cell(centres)
    inside = observed.inside(oy, ox)
    layer = observed.state == FREE if seen is None else seen
    hit = np.zeros(len(iy), dtype=bool)
    hit[inside] = layer[oy[inside], ox[inside]]
    return float(hit.mean())
