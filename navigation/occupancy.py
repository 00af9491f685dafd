"""Log-odds occupancy mapping from LiDAR scans and depth-camera points at the estimated pose.

Two layers: the LiDAR layer (one plane, rays clear what they pass) and a low-obstacle layer fed
only by depth points, because the LiDAR plane passes over chair seats and between table legs and
would otherwise erase what the camera saw. A cell is occupied if either layer says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navigation.errors import NavigationError
from navigation.grid import FREE, OCCUPIED, UNKNOWN, CostGrid, build_cost_grid, densify
from navigation.types import DepthPoints, Pose2D, Scan, as_pose


@dataclass(frozen=True)
class OccupancyConfig:
    resolution: float = 0.05
    initial_half_size_m: float = 3.0     # grid starts as a square around the first pose
    grow_chunk_m: float = 2.0            # extra margin added whenever data falls outside
    max_size_m: float = 200.0            # refuse to grow beyond (a runaway pose estimate)
    l_hit: float = 0.85
    l_miss: float = -0.4
    l_min: float = -2.0
    l_max: float = 3.5
    occupied_above: float = 0.5          # log-odds > this -> occupied
    free_below: float = -0.3             # log-odds < this -> free (one clear observation)
    max_ray_range_m: float = 8.0         # hits beyond are used as free space only
    clear_on_no_return: bool = True      # a NaN ray means nothing up to Scan.range_max
    ray_step_fraction: float = 0.5       # sample rays every fraction * resolution
    robot_radius_m: float = 0.225
    inflation_margin_m: float = 0.05
    # Cells the robot centre has stood on (3x3 around each scan pose) open down to robot_radius_m
    # + traversed_margin_m on `CostGrid.relaxed()`, which the navigator plans on when the plain
    # grid has no connection, and on which candidate goals judge reachability: the robot fitted
    # there. In dynamic/203 a 0.7 m doorway kept one free cell under the full margin; a wall cell
    # more from a later scan cut a room off, and every candidate in the rest of the flat was "not
    # reachable" for a whole query. (Opening them on the plain grid as well changed exploration and
    # lost 5 of 20 static queries in session 24.) None: no layer.
    traversed_margin_m: float | None = 0.0
    low_obstacle_z_min_m: float = 0.03   # depth points between these heights are obstacles
    low_obstacle_z_max_m: float = 1.0    # the robot's height
    floor_z_max_m: float = 0.02          # depth points below are floor: clears the low layer
    low_obstacle_min_points: int = 2     # depth points per cell and frame to count as a hit
    # Stereo depth noise sigma_z = k z^2 moves a floor point along its ray; its height error is
    # about k * d * h at planar range d from a camera h above the floor (2.9 cm at 2.5 m from
    # 1.15 m). Obstacle points must stand this many sigmas above low_obstacle_z_min_m.
    depth_noise_k: float = 0.01
    depth_noise_sigmas: float = 4.0
    low_occupied_above: float = 1.0      # the low layer needs two hits (two frames) to mark a cell
    depth_max_range_m: float = 3.5       # floor (clearing) and camera_seen up to this range...
    depth_obstacle_range_m: float = 2.5  # ...obstacles only this close: stereo noise grows ~ range^2

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise NavigationError(f"OccupancyConfig.resolution must be > 0, got {self.resolution}")
        if not self.l_hit > 0 > self.l_miss:
            raise NavigationError("OccupancyConfig needs l_hit > 0 > l_miss")
        if self.traversed_margin_m is not None and not 0 <= self.traversed_margin_m <= self.inflation_margin_m:
            raise NavigationError(f"OccupancyConfig.traversed_margin_m must be None or in [0, inflation_margin_m "
                                  f"{self.inflation_margin_m}], got {self.traversed_margin_m}")

    @property
    def inflation_radius_m(self) -> float:
        return self.robot_radius_m + self.inflation_margin_m


class OccupancyMap:
    """Growing log-odds grid; `cost_grid()` gives the inflated snapshot planners use."""

    def __init__(self, config: OccupancyConfig | None = None, center_xy=(0.0, 0.0)) -> None:
        self.config = config or OccupancyConfig()
        res = self.config.resolution
        half = self.config.initial_half_size_m
        cx, cy = (float(v) for v in center_xy)
        if not (math.isfinite(cx) and math.isfinite(cy)):
            raise NavigationError(f"OccupancyMap center_xy must be finite, got {center_xy!r}")
        self.origin_xy = (math.floor((cx - half) / res) * res, math.floor((cy - half) / res) * res)
        n = int(math.ceil(2 * half / res))
        self.lidar = np.zeros((n, n), dtype=np.float32)
        self.low = np.zeros((n, n), dtype=np.float32)
        # per cell, the number of the last depth frame that saw it (floor or obstacle), -1 never:
        # what the memory has pictures of, and how recent they are (camera_seen_since)
        self.camera_seen_frame = np.full((n, n), -1, dtype=np.int32)
        self.traversed = np.zeros((n, n), dtype=bool)  # cells the robot centre has stood on
        self.depth_frames = 0  # depth frames integrated so far
        self.version = 0
        self._cached: CostGrid | None = None
        self._cached_version = -1

    # ---------------------------------------------------------------- geometry
    @property
    def shape(self) -> tuple[int, int]:
        return self.lidar.shape

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        res = self.config.resolution
        ix = np.floor((xy[:, 0] - self.origin_xy[0]) / res).astype(np.int64)
        iy = np.floor((xy[:, 1] - self.origin_xy[1]) / res).astype(np.int64)
        return iy, ix

    def ensure_contains(self, xy: np.ndarray) -> None:
        """Grow the arrays (keeping cell alignment) so that every point lies inside."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(xy) == 0:
            return
        res, chunk = self.config.resolution, self.config.grow_chunk_m
        ny, nx = self.shape
        x0, y0 = self.origin_xy
        lo = xy.min(axis=0)
        hi = xy.max(axis=0)
        pad_left = int(math.ceil((x0 - lo[0] + chunk) / res)) if lo[0] < x0 else 0
        pad_bottom = int(math.ceil((y0 - lo[1] + chunk) / res)) if lo[1] < y0 else 0
        pad_right = int(math.ceil((hi[0] - (x0 + nx * res) + chunk) / res)) if hi[0] >= x0 + nx * res else 0
        pad_top = int(math.ceil((hi[1] - (y0 + ny * res) + chunk) / res)) if hi[1] >= y0 + ny * res else 0
        if not (pad_left or pad_bottom or pad_right or pad_top):
            return
        new_w = (nx + pad_left + pad_right) * res
        new_h = (ny + pad_bottom + pad_top) * res
        if max(new_w, new_h) > self.config.max_size_m:
            raise NavigationError(
                f"occupancy map would grow to {new_w:.0f} x {new_h:.0f} m (max_size_m "
                f"{self.config.max_size_m}): data at ({lo[0]:.1f}, {lo[1]:.1f})..({hi[0]:.1f}, {hi[1]:.1f}); "
                "is the pose estimate diverging?")
        pad = ((pad_bottom, pad_top), (pad_left, pad_right))
        self.lidar = np.pad(self.lidar, pad)
        self.low = np.pad(self.low, pad)
        self.camera_seen_frame = np.pad(self.camera_seen_frame, pad, constant_values=-1)
        self.traversed = np.pad(self.traversed, pad)
        self.origin_xy = (x0 - pad_left * res, y0 - pad_bottom * res)
        self.version += 1

    # ---------------------------------------------------------------- updates
    def _apply(self, layer: np.ndarray, free_idx: np.ndarray, hit_idx: np.ndarray) -> None:
        """One miss per cell passed and one hit per cell hit per sweep; hits win over passes.
        (Boolean masks instead of np.unique: a sweep has ~10^5 samples, a map ~10^5 cells.)"""
        cfg = self.config
        flat = layer.reshape(-1)
        hit = np.zeros(flat.size, dtype=bool)
        hit[hit_idx] = True
        passed = np.zeros(flat.size, dtype=bool)
        passed[free_idx] = True
        passed &= ~hit
        flat[passed] = np.maximum(flat[passed] + cfg.l_miss, cfg.l_min)
        flat[hit] = np.minimum(flat[hit] + cfg.l_hit, cfg.l_max)
        self.version += 1

    def integrate_scan(self, scan: Scan, base_pose) -> None:
        """Ray-cast one sweep taken at `base_pose` (the estimated map pose of base_link)."""
        cfg = self.config
        base_pose = as_pose(base_pose, "base_pose")
        lidar_pose = base_pose.compose(scan.lidar_in_base)
        ranges = scan.ranges
        has_return = np.isfinite(ranges) & (ranges <= cfg.max_ray_range_m)
        free_len = np.where(has_return, ranges, np.nan)
        if cfg.clear_on_no_return:
            free_len = np.where(np.isnan(ranges), min(scan.range_max, cfg.max_ray_range_m), free_len)
        free_len = np.where(np.isfinite(ranges) & ~has_return, cfg.max_ray_range_m, free_len)
        use = np.isfinite(free_len)
        theta = lidar_pose.yaw + scan.angles
        direction = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        origin = lidar_pose.xy
        hits = origin + direction[has_return] * ranges[has_return, None]
        free_len_used = free_len[use]
        far_ends = origin + direction[use] * free_len_used[:, None]
        self.ensure_contains(np.vstack([origin[None], hits, far_ends,
                                        base_pose.xy + cfg.robot_radius_m, base_pose.xy - cfg.robot_radius_m]))
        step = cfg.ray_step_fraction * cfg.resolution
        if free_len_used.size:
            t = np.arange(0.0, float(free_len_used.max()), step)
            mask = t[None, :] < free_len_used[:, None] - 0.5 * step
            pts = origin + direction[use][:, None, :] * t[None, :, None]
            free_idx = self._flat(pts[mask])
        else:
            free_idx = np.empty(0, dtype=np.int64)
        self._apply(self.lidar, free_idx, self._flat(hits))
        self._clear_footprint(base_pose)
        self._mark_traversed(base_pose)

    def _mark_traversed(self, base_pose: Pose2D) -> None:
        """3x3 cells around the robot centre: a 4-connected band even where it drove diagonally,
        and one cell of slack for the pose estimate's error."""
        iy, ix = self._cells(base_pose.xy[None])
        ny, nx = self.shape
        y0, x0 = int(iy[0]), int(ix[0])
        block = self.traversed[max(0, y0 - 1):min(ny, y0 + 2), max(0, x0 - 1):min(nx, x0 + 2)]
        if not block.all():
            block[...] = True
            self.version += 1

    def _clear_footprint(self, base_pose: Pose2D) -> None:
        """The robot stands on these cells, so nothing can be there (the LiDAR cannot see them)."""
        cfg = self.config
        r = cfg.robot_radius_m
        g = np.arange(-r, r + 1e-9, cfg.resolution / 2)
        gx, gy = np.meshgrid(g, g)
        inside = gx ** 2 + gy ** 2 <= r * r
        pts = base_pose.xy + np.stack([gx[inside], gy[inside]], axis=1)
        idx = self._flat(pts)
        for layer in (self.lidar, self.low):
            flat = layer.reshape(-1)
            flat[idx] = np.minimum(flat[idx], cfg.free_below - 1e-3)
        self.version += 1

    def integrate_depth(self, depth: DepthPoints) -> None:
        """Low obstacles from depth: points between floor+z_min and robot height are hits;
        floor points clear the low layer (so a removed chair disappears again)."""
        cfg = self.config
        pts = depth.points_world
        planar = np.linalg.norm(pts[:, :2] - depth.camera_xyz[:2], axis=1)
        near = planar <= cfg.depth_max_range_m
        pts, planar = pts[near], planar[near]
        z = pts[:, 2]
        cam_height = max(float(depth.camera_xyz[2]), 0.0)
        z_min = cfg.low_obstacle_z_min_m + cfg.depth_noise_sigmas * cfg.depth_noise_k * planar * cam_height
        obstacle = pts[(z >= z_min) & (z <= cfg.low_obstacle_z_max_m) & (planar <= cfg.depth_obstacle_range_m), :2]
        floor = pts[z <= cfg.floor_z_max_m, :2]
        self.ensure_contains(np.vstack([obstacle, floor, depth.camera_xyz[None, :2]]))
        # per-cell vote: depth noise scatters single floor points above z_min, so a cell is hit
        # only with enough obstacle points and not outvoted by floor points seen in it
        size = self.lidar.size
        n_obs = np.bincount(self._flat(obstacle), minlength=size)
        n_floor = np.bincount(self._flat(floor), minlength=size)
        hit = np.flatnonzero((n_obs >= cfg.low_obstacle_min_points) & (n_obs >= n_floor))
        seen_floor = np.flatnonzero(n_floor > n_obs)
        self._apply(self.low, seen_floor, hit)
        self.camera_seen_frame.reshape(-1)[np.flatnonzero(n_obs + n_floor)] = self.depth_frames
        self.depth_frames += 1

    @property
    def camera_seen(self) -> np.ndarray:
        """Cells the depth camera has ever seen."""
        return self.camera_seen_frame >= 0

    def camera_seen_since(self, frame: int) -> np.ndarray:
        """Cells seen by depth frame `frame` (a past `depth_frames` value) or later: a search for
        something that may have moved since then treats every other cell as unseen."""
        return self.camera_seen_frame >= frame

    def _flat(self, xy: np.ndarray) -> np.ndarray:
        iy, ix = self._cells(np.asarray(xy, dtype=float).reshape(-1, 2))
        return iy * self.shape[1] + ix

    # ---------------------------------------------------------------- outputs
    def state(self) -> np.ndarray:
        """UNKNOWN / FREE / OCCUPIED per cell (int8)."""
        cfg = self.config
        occ = (self.lidar > cfg.occupied_above) | (self.low > cfg.low_occupied_above)
        free = (self.lidar < cfg.free_below) | (self.low < cfg.free_below)
        out = np.full(self.shape, UNKNOWN, dtype=np.int8)
        out[free] = FREE
        out[occ] = OCCUPIED
        return out

    def cost_grid(self) -> CostGrid:
        """Inflated snapshot (cached until the next update)."""
        if self._cached_version != self.version:
            cfg = self.config
            traversed = None if cfg.traversed_margin_m is None else self.traversed.copy()
            self._cached = build_cost_grid(self.state(), self.origin_xy, cfg.resolution, cfg.inflation_radius_m,
                                           unknown_blocks=True, traversed=traversed,
                                           traversed_inflation_m=cfg.robot_radius_m + (cfg.traversed_margin_m or 0.0))
            self._cached_version = self.version
        return self._cached

    def known_free_area_m2(self) -> float:
        return float(np.count_nonzero(self.state() == FREE)) * self.config.resolution ** 2


def render_map_rgb(grid: CostGrid, path_xy: np.ndarray | None = None,
                   robot_xy: np.ndarray | None = None) -> np.ndarray:
    """RGB image of a grid, row 0 at the top = max y (unknown grey, free white, occupied black,
    inflation light red, path blue, robot green)."""
    img = np.full(grid.shape + (3,), 128, dtype=np.uint8)
    img[grid.state == FREE] = (255, 255, 255)
    img[(grid.state == FREE) & grid.blocked] = (255, 200, 200)
    img[grid.state == OCCUPIED] = (0, 0, 0)
    for pts, colour in ((path_xy, (30, 60, 220)), (robot_xy, (0, 170, 0))):
        if pts is None:
            continue
        pts = densify(np.asarray(pts, dtype=float).reshape(-1, 2), grid.resolution / 2)
        iy, ix = grid.world_to_cell(pts)
        ok = grid.inside(iy, ix)
        img[iy[ok], ix[ok]] = colour
    return img[::-1].copy()
