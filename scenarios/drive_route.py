"""A deliberately simple route generator and follower for `falh-sim drive`.

A* over the apartment's free-space grid (cells grown by the robot radius plus a margin, with a
cost that keeps paths away from obstacles), and a pure-pursuit follower that steers from the
robot's ESTIMATED pose. The real planner and follower live in `navigation`; this only has to
produce a collision-free drive for benchmarking sensing and odometry.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from scenarios.errors import ScenarioError

_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass(frozen=True)
class RouteConfig:
    margin: float = 0.08             # planning clearance = robot radius + margin
    centre_weight: float = 6.0       # extra cost per cell near obstacles (keeps to the middle)
    centre_distance: float = 0.4     # metres from the grown obstacles beyond which cost is flat
    min_leg_length: float = 2.0      # random goals at least this far (straight line)
    waypoint_spacing: float = 0.15


class GridRouter:
    """A* between cells of one connected free component of a FreeSpaceGrid-like object."""

    def __init__(self, grid, cfg: RouteConfig):
        self.cfg = cfg
        self.free = np.asarray(grid.free, dtype=bool)
        self.origin = np.asarray(grid.origin_xy, dtype=float)
        self.res = float(grid.resolution)
        clearance_m = ndimage.distance_transform_edt(self.free) * self.res
        closeness = np.clip(1.0 - clearance_m / cfg.centre_distance, 0.0, 1.0)
        self.cell_cost = 1.0 + cfg.centre_weight * closeness
        self.labels, _ = ndimage.label(self.free, structure=np.ones((3, 3)))

    def cell_of(self, xy) -> tuple[int, int]:
        ix = int(math.floor((xy[0] - self.origin[0]) / self.res))
        iy = int(math.floor((xy[1] - self.origin[1]) / self.res))
        return iy, ix

    def centre_of(self, cell) -> np.ndarray:
        iy, ix = cell
        return self.origin + (np.array([ix, iy]) + 0.5) * self.res

    def nearest_free(self, xy) -> tuple[int, int]:
        iy, ix = self.cell_of(xy)
        ys, xs = np.nonzero(self.free)
        if len(ys) == 0:
            raise ScenarioError("the free-space grid has no free cell for the route")
        k = int(np.argmin((ys - iy) ** 2 + (xs - ix) ** 2))
        return int(ys[k]), int(xs[k])

    def random_goal(self, rng: np.random.Generator, start_cell, min_distance: float):
        """A free cell in the start's component, preferring ones at least min_distance away."""
        comp = self.labels == self.labels[start_cell]
        ys, xs = np.nonzero(comp)
        d = np.hypot(ys - start_cell[0], xs - start_cell[1]) * self.res
        far = d >= min_distance
        pool = np.nonzero(far)[0] if far.any() else np.arange(len(ys))
        k = int(rng.choice(pool))
        return int(ys[k]), int(xs[k])

    def plan(self, start, goal) -> np.ndarray:
        """World (x, y) waypoints from start cell to goal cell."""
        if self.labels[start] == 0 or self.labels[start] != self.labels[goal]:
            raise ScenarioError(f"no free route between cells {start} and {goal}")
        ny, nx = self.free.shape
        g = {start: 0.0}
        parent = {start: None}
        heap = [(0.0, start)]
        gy, gx = goal
        while heap:
            _, cur = heapq.heappop(heap)
            if cur == goal:
                break
            cy, cx = cur
            gc = g[cur]
            for dy, dx in _NEIGHBOURS:
                ny_, nx_ = cy + dy, cx + dx
                if not (0 <= ny_ < ny and 0 <= nx_ < nx) or not self.free[ny_, nx_]:
                    continue
                step = (1.4142135623730951 if dy and dx else 1.0) * self.cell_cost[ny_, nx_]
                cand = gc + step
                nb = (ny_, nx_)
                if cand < g.get(nb, math.inf):
                    g[nb] = cand
                    parent[nb] = cur
                    heapq.heappush(heap, (cand + math.hypot(ny_ - gy, nx_ - gx), nb))
        if goal not in parent:
            raise ScenarioError(f"A* found no route between cells {start} and {goal}")
        cells = []
        node = goal
        while node is not None:
            cells.append(node)
            node = parent[node]
        pts = np.array([self.centre_of(c) for c in reversed(cells)])
        return _resample(pts, self.cfg.waypoint_spacing)


def _resample(pts: np.ndarray, spacing: float) -> np.ndarray:
    """Evenly spaced points along a polyline after light smoothing of the grid staircase."""
    if len(pts) < 3:
        return pts
    smooth = pts.copy()
    for _ in range(3):
        smooth[1:-1] = 0.25 * smooth[:-2] + 0.5 * smooth[1:-1] + 0.25 * smooth[2:]
    seg = np.hypot(*np.diff(smooth, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(s[-1] / spacing), 1)
    q = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(q, s, smooth[:, 0]), np.interp(q, s, smooth[:, 1])], axis=1)


@dataclass(frozen=True)
class PursuitConfig:
    lookahead: float = 0.35
    cruise_speed: float = 0.5
    turn_in_place_angle_deg: float = 50.0
    turn_rate: float = 1.0
    max_angular: float = 1.5
    goal_tolerance: float = 0.15


class PurePursuit:
    """Steers a diff-drive robot along waypoints from the pose it believes it has."""

    def __init__(self, cfg: PursuitConfig, waypoints: np.ndarray):
        self.cfg = cfg
        self.path = waypoints
        self.index = 0

    def done(self, pose) -> bool:
        return self.index >= len(self.path) - 1 and \
            math.hypot(*(self.path[-1] - pose[:2])) < self.cfg.goal_tolerance

    def command(self, pose) -> tuple[float, float]:
        cfg = self.cfg
        x, y, th = pose
        # Advance the index to the closest point ahead, then take the lookahead point.
        window = self.path[self.index:self.index + 20]
        self.index += int(np.argmin(np.hypot(window[:, 0] - x, window[:, 1] - y)))
        target = self.path[-1]
        for k in range(self.index, len(self.path)):
            if math.hypot(self.path[k, 0] - x, self.path[k, 1] - y) >= cfg.lookahead:
                target = self.path[k]
                break
        dx, dy = target[0] - x, target[1] - y
        alpha = (math.atan2(dy, dx) - th + math.pi) % (2 * math.pi) - math.pi
        if abs(alpha) > math.radians(cfg.turn_in_place_angle_deg):
            return 0.0, math.copysign(cfg.turn_rate, alpha)
        dist_goal = math.hypot(*(self.path[-1] - pose[:2]))
        v = min(cfg.cruise_speed, 0.3 + dist_goal) * max(0.3, math.cos(alpha))
        curvature = 2.0 * math.sin(alpha) / max(math.hypot(dx, dy), 1e-3)
        if abs(v * curvature) > cfg.max_angular:      # slow down rather than leave the arc
            v = cfg.max_angular / abs(curvature)
        return v, v * curvature
