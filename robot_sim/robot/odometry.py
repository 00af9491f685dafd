"""Wheel dead reckoning and LiDAR-inertial-wheel odometry (scan-to-local-map ICP in an EKF).

The LiDAR odometry is a planar, loosely coupled cousin of FAST-LIO2: every scan is registered
(point-to-line ICP, Huber kernel, scipy KD-tree) against a voxel-downsampled map of earlier scans
around the robot (first observation of a voxel wins, so old, well-anchored points are not
overwritten by later drifted ones), and the registration result corrects an EKF that is
propagated by wheel distance and gyro rate. The
filter also estimates the gyro bias. The registration covariance comes from the point-to-line
Hessian, so geometrically degenerate scans (a long corridor) leave the wheels in charge along
the unconstrained direction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from scipy.spatial import cKDTree

from robot_sim.errors import SimError
from robot_sim.robot.frames import wrap_angle


@dataclass(frozen=True)
class WheelModel:
    """The robot's belief about its own wheel geometry (may differ from the true one)."""
    wheel_radius: float
    track_width: float

    def body_motion(self, d_left: float, d_right: float) -> tuple[float, float]:
        """Wheel rotation increments (rad) -> (distance along heading, heading change)."""
        sl, sr = d_left * self.wheel_radius, d_right * self.wheel_radius
        return (sl + sr) / 2.0, (sr - sl) / self.track_width


def compose_pose2d(pose: np.ndarray, ds: float, dtheta: float) -> np.ndarray:
    """Midpoint integration of an arc increment."""
    x, y, th = pose
    mid = th + dtheta / 2.0
    return np.array([x + ds * math.cos(mid), y + ds * math.sin(mid), wrap_angle(th + dtheta)])


class WheelOdometry:
    """Dead reckoning from the encoders alone, kept for comparison."""

    def __init__(self, model: WheelModel):
        self.model = model
        self.pose = np.zeros(3)

    def update(self, d_left: float, d_right: float) -> np.ndarray:
        ds, dth = self.model.body_motion(d_left, d_right)
        self.pose = compose_pose2d(self.pose, ds, dth)
        return self.pose


@dataclass(frozen=True)
class ScanMatcherConfig:
    voxel_size: float = 0.05
    view_sectors: int = 4               # per voxel, one point per viewing-direction sector
    map_radius: float = 10.0            # map points kept for matching around the robot
    normal_neighbours: int = 8
    # sqrt(small/large eigenvalue) above which a patch has no usable line (a corner, a leg). 0.35
    # until session 52 also refused most of a wall that range noise and revisits had thickened
    # into a band, and what it kept of the band fitted a rotated line (see fit_line_anchor). 0.7
    # did as well on the drives and on tuning-b (42 of 50 both, session 53), so 0.6 stays.
    max_normal_spread: float = 0.6
    max_iterations: int = 20
    correspondence_distances: tuple[float, ...] = (0.5, 0.3, 0.2, 0.15)
    huber_delta: float = 0.03
    min_correspondences: int = 40
    convergence_translation: float = 1e-4
    convergence_rotation: float = 1e-4
    keyframe_translation: float = 0.3
    keyframe_rotation_deg: float = 15.0
    # Residuals to the line fitted through a map point's neighbours (through their centroid), not
    # to the line through the point itself. Range noise (2 cm) and revisits a few cm or 1-2 degrees
    # off make a wall a band 10-15 cm thick in the map. In dynamic/203 (1,100 s of driving), scans
    # registered against such a band came out 2-6 degrees rotated, were accepted, and the pose ran
    # 0.26 m off; on that map, from the true pose, the registrations' mean yaw error was 2.5
    # degrees, 2.0 with the centroid, 0.34 with it and max_normal_spread 0.6 (docs/scenarios.md,
    # session 52).
    fit_line_anchor: bool = True
    covariance_inflation: float = 20.0  # Hessian covariance ignores correlated errors
    min_residual_std: float = 0.01


@dataclass
class MatchResult:
    pose: np.ndarray          # (3,) x, y, yaw of base in odom
    covariance: np.ndarray    # (3, 3)
    correspondences: int
    rms_residual: float
    iterations: int


class LocalMapMatcher:
    """Point-to-line ICP of a scan (base-frame points) against a voxel map in the odom frame."""

    def __init__(self, cfg: ScanMatcherConfig):
        self.cfg = cfg
        # (ix, iy, view sector) -> (x, y, viewpoint x, viewpoint y). Keeping the viewing side
        # apart keeps both faces of a thin wall, and lets matching refuse the face it cannot see.
        self._voxels: dict[tuple[int, int, int], tuple[float, float, float, float]] = {}
        self._tree: cKDTree | None = None
        self._map_pts = np.zeros((0, 2))
        self._map_normals = np.zeros((0, 2))     # oriented towards the side they were seen from
        self._map_anchors = np.zeros((0, 2))     # a point on each map point's fitted line
        self._last_keyframe: np.ndarray | None = None

    @property
    def has_map(self) -> bool:
        return self._tree is not None

    @property
    def num_map_points(self) -> int:
        return len(self._voxels)

    def wants_keyframe(self, pose: np.ndarray) -> bool:
        if self._last_keyframe is None:
            return True
        d = np.hypot(*(pose[:2] - self._last_keyframe[:2]))
        dth = abs(wrap_angle(pose[2] - self._last_keyframe[2]))
        return d > self.cfg.keyframe_translation or dth > math.radians(self.cfg.keyframe_rotation_deg)

    def insert(self, points_base: np.ndarray, pose: np.ndarray) -> None:
        """Add a scan taken at `pose`; voxels already filled keep their first point."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        world = points_base @ np.array([[c, s], [-s, c]]) + pose[:2]
        keys = np.floor(world / self.cfg.voxel_size).astype(np.int64)
        look = np.arctan2(pose[1] - world[:, 1], pose[0] - world[:, 0])
        sector = np.floor((look + math.pi) / (2 * math.pi) * self.cfg.view_sectors).astype(np.int64)
        sector %= self.cfg.view_sectors
        vx, vy = float(pose[0]), float(pose[1])
        for kx, ky, sec, pt in zip(keys[:, 0].tolist(), keys[:, 1].tolist(), sector.tolist(), world.tolist()):
            self._voxels.setdefault((kx, ky, sec), (pt[0], pt[1], vx, vy))
        self._last_keyframe = pose.copy()
        self._rebuild(pose)

    def _rebuild(self, centre: np.ndarray) -> None:
        data = np.array(list(self._voxels.values()))
        data = data[np.hypot(*(data[:, :2] - centre[:2]).T) < self.cfg.map_radius]
        pts, views = data[:, :2], data[:, 2:]
        k = self.cfg.normal_neighbours
        if len(pts) <= k:
            self._tree = None
            return
        tree = cKDTree(pts)
        _, idx = tree.query(pts, k=k + 1)
        nb = pts[idx]                                  # (n, k+1, 2)
        centred = nb - nb.mean(axis=1, keepdims=True)
        cov = np.einsum("nki,nkj->nij", centred, centred) / (k + 1)
        evals, evecs = np.linalg.eigh(cov)             # ascending
        spread = np.sqrt(np.maximum(evals[:, 0], 0) / np.maximum(evals[:, 1], 1e-12))
        good = spread < self.cfg.max_normal_spread
        normals = evecs[good, :, 0]
        facing = np.einsum("ij,ij->i", normals, views[good] - pts[good])
        self._map_pts = pts[good]
        self._map_normals = normals * np.where(facing < 0, -1.0, 1.0)[:, None]
        self._map_anchors = nb.mean(axis=1)[good] if self.cfg.fit_line_anchor else self._map_pts
        self._tree = cKDTree(self._map_pts) if good.sum() > k else None

    def fit_residual(self, points_base: np.ndarray, pose: np.ndarray, cap_m: float) -> float:
        """Mean point-to-line distance of a scan placed at `pose`, each point's capped at cap_m
        (a point with no visible map surface within cap_m counts as cap_m): how well that pose
        explains the scan, comparable between two poses of the same scan."""
        return float(np.mean(self.point_residuals(points_base, pose, cap_m)))

    def point_residuals(self, points_base: np.ndarray, pose: np.ndarray, cap_m: float) -> np.ndarray:
        """Per scan point, its capped point-to-line distance at `pose` (cap_m: no visible map
        surface within cap_m)."""
        if self._tree is None or len(points_base) == 0:
            raise SimError("a scan fit needs a map and a non-empty scan")
        world, idx, ok = self._nearest_visible(points_base, pose, cap_m)
        r = np.full(len(points_base), cap_m)
        r[ok] = np.minimum(np.abs(np.einsum("ij,ij->i", self._map_normals[idx[ok]], world[ok] - self._map_anchors[idx[ok]])), cap_m)
        return r

    def _nearest_visible(self, points_base: np.ndarray, pose: np.ndarray, gate_m: float):
        """The scan in the odom frame at `pose`, each point's nearest map point within gate_m, and
        which of them count: a surface seen from the other side (the far face of a wall) does not."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        world = points_base @ np.array([[c, s], [-s, c]]) + pose[:2]
        dist, idx = self._tree.query(world, k=1, distance_upper_bound=gate_m)
        ok = np.isfinite(dist)
        idx = np.where(ok, idx, 0)
        ok &= np.einsum("ij,ij->i", self._map_normals[idx], pose[:2] - self._map_pts[idx]) > 0
        return world, idx, ok

    def match(self, points_base: np.ndarray, initial: np.ndarray) -> MatchResult | None:
        """None when too few correspondences support a pose (the caller counts that)."""
        cfg = self.cfg
        if self._tree is None or len(points_base) < cfg.min_correspondences:
            return None
        pose = initial.astype(float).copy()
        gates = cfg.correspondence_distances
        it = 0
        H = np.eye(3)
        r = w = np.zeros(0)
        for it in range(1, cfg.max_iterations + 1):
            gate = gates[min(it - 1, len(gates) - 1)]
            c, s = math.cos(pose[2]), math.sin(pose[2])
            world, idx, ok = self._nearest_visible(points_base, pose, gate)
            if ok.sum() < cfg.min_correspondences:
                return None
            q, n, pb, pw = self._map_anchors[idx[ok]], self._map_normals[idx[ok]], points_base[ok], world[ok]
            r = np.einsum("ij,ij->i", n, pw - q)
            dp = np.stack([-s * pb[:, 0] - c * pb[:, 1], c * pb[:, 0] - s * pb[:, 1]], axis=1)
            J = np.column_stack([n[:, 0], n[:, 1], np.einsum("ij,ij->i", n, dp)])
            a = np.abs(r)
            w = np.where(a <= cfg.huber_delta, 1.0, cfg.huber_delta / np.maximum(a, 1e-12))
            H = J.T @ (J * w[:, None])
            g = J.T @ (w * r)
            delta = -np.linalg.solve(H + 1e-9 * np.eye(3), g)
            pose += delta
            pose[2] = wrap_angle(pose[2])
            if (np.hypot(delta[0], delta[1]) < cfg.convergence_translation
                    and abs(delta[2]) < cfg.convergence_rotation and it >= len(gates)):
                break
        dof = max(len(r) - 3, 1)
        sigma2 = max(float(np.sum(w * r * r)) / dof, cfg.min_residual_std ** 2)
        cov = cfg.covariance_inflation * sigma2 * np.linalg.inv(H + 1e-9 * np.eye(3))
        return MatchResult(pose, cov, int(len(r)), float(np.sqrt(np.mean(r * r))), it)


@dataclass(frozen=True)
class LidarOdometryConfig:
    """Filter noise model. State: x, y, yaw of base_link in odom, gyro bias."""
    distance_noise_rel: float = 0.02         # wheel distance error per metre (slip, radius)
    lateral_noise_rel: float = 0.01          # sideways slip per metre
    gyro_noise_density: float = 0.0015       # rad/s/sqrt(Hz)
    gyro_bias_random_walk: float = 0.0002    # rad/s/sqrt(s)
    initial_bias_std: float = 0.005          # rad/s
    empty_scan_inflation: tuple[float, float, float] = (0.01 ** 2, 0.01 ** 2, math.radians(0.5) ** 2)
    gate_chi2: float = 25.0                  # Mahalanobis gate on the registration innovation
    # Error of the local map itself (it was built from estimated poses). Registrations against
    # the same map are not independent, so the filter alone would shrink its covariance far
    # below the true error; this term is added to the published covariance.
    map_error_std: tuple[float, float, float] = (0.012, 0.012, math.radians(0.25))
    # Wheel slip (the robot pushing against a floor object the LiDAR passes over) moves the wheel
    # prediction away from the truth faster than the filter's noise model allows, and the gate
    # then refuses every registration that would correct it: in studio 302 the estimate ran off
    # by 1.6 m on dead reckoning while 1,400 good matches were gated out. After this many
    # consecutive gated scans, a registration that is well constrained (its position sigma below
    # recovery_max_sigma_m, its rms residual below recovery_max_rms_m) replaces the estimate.
    # Slip only loses motion the wheels reported: the true pose lies on the dead-reckoned path
    # since the last accepted registration, short of its end. A recovering registration must lie
    # within recovery_slack_m of that path. Without this test, registrations that sat 0.6 m off
    # in x whatever the robot did (turning in place, driving across) replaced a correct estimate
    # in dynamic/201 (docs/scenarios.md, "A false odometry recovery").
    # Nor can that test tell slip from aliasing along the path: in the corridor of static/303,
    # registrations 0.2-0.36 m from a prediction that was right to 3 cm, each with sigma 0.03 m,
    # passed it and put the estimate 0.57 m off. There the scan fitted the map about as well at
    # the prediction as at the registration (mean capped residual 0.053 against 0.049 m); in the
    # slip against a low block, 0.05 against 0.016 m. A recovering registration must explain the
    # scan recovery_min_fit_ratio times better than the prediction does (residuals capped at
    # recovery_fit_cap_m), over the scan points that either pose explains. In tuning/405 the
    # wheels slipped while the robot turned against an obstacle; at the truth most of the scan
    # had no map surface within the cap (mean capped residual 0.078 m, 0.1 at the prediction),
    # so the ratio over all points stayed at 1.2-1.3 and registrations right to 2 cm were
    # refused for the rest of the episode (pose error 0.4 m, later 1.2 m).
    recovery_after_gated: int = 5
    recovery_max_sigma_m: float = 0.05
    recovery_max_rms_m: float = 0.05
    recovery_slack_m: float = 0.15
    recovery_min_fit_ratio: float = 1.5
    recovery_fit_cap_m: float = 0.1
    matcher: ScanMatcherConfig = field(default_factory=ScanMatcherConfig)


@dataclass
class OdometryStats:
    scans: int = 0
    updates: int = 0
    empty_scans: int = 0
    match_failures: int = 0
    gated_out: int = 0
    recoveries: int = 0  # estimates replaced by a registration after persistent gating (wheel slip)


def _residual_with_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[2] = wrap_angle(d[2])
    return d


def _distance_to_polyline(point: np.ndarray, path: np.ndarray) -> float:
    if len(path) == 1:
        return float(np.hypot(*(point - path[0])))
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + t[:, None] * ab - point).T)))


_H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0]])


class LidarOdometry:
    """EKF over (x, y, yaw, gyro bias), predicted by wheels + gyro, corrected by scan matching."""

    def __init__(self, cfg: LidarOdometryConfig, wheel_model: WheelModel):
        self.cfg = cfg
        self.wheel_model = wheel_model
        self.matcher = LocalMapMatcher(cfg.matcher)
        self.ekf = ExtendedKalmanFilter(dim_x=4, dim_z=3)
        self.ekf.x = np.zeros(4)
        self.ekf.P = np.diag([1e-6, 1e-6, 1e-6, cfg.initial_bias_std ** 2])
        self.stats = OdometryStats()
        self._gated_in_a_row = 0
        # Dead-reckoned positions since the last accepted update: where slip may have left the robot.
        self._path_since_update: list[tuple[float, float]] = [(0.0, 0.0)]

    @property
    def pose(self) -> np.ndarray:
        return self.ekf.x[:3].copy()

    @property
    def covariance(self) -> np.ndarray:
        """(x, y, yaw) covariance of the pose: filter covariance plus the map's own error."""
        return self.ekf.P[:3, :3] + np.diag(np.square(self.cfg.map_error_std))

    @property
    def gyro_bias(self) -> float:
        return float(self.ekf.x[3])

    def predict(self, d_left: float, d_right: float, gyro_rate: float, dt: float) -> None:
        """Propagate with the wheel distance and the bias-corrected gyro heading change."""
        if dt <= 0:
            raise SimError(f"odometry predict needs dt > 0, got {dt}")
        cfg = self.cfg
        ds, _ = self.wheel_model.body_motion(d_left, d_right)
        x, y, th, b = self.ekf.x
        dth = (gyro_rate - b) * dt
        mid = th + dth / 2.0
        cm, sm = math.cos(mid), math.sin(mid)
        self.ekf.x = np.array([x + ds * cm, y + ds * sm, wrap_angle(th + dth), b])
        # A point every centimetre at most: the path stays short over long gated stretches, and
        # 1 cm is far below recovery_slack_m.
        last = self._path_since_update[-1]
        if math.hypot(self.ekf.x[0] - last[0], self.ekf.x[1] - last[1]) >= 0.01:
            self._path_since_update.append((float(self.ekf.x[0]), float(self.ekf.x[1])))
        F = np.eye(4)
        F[0, 2], F[1, 2] = -ds * sm, ds * cm
        F[0, 3], F[1, 3], F[2, 3] = ds * sm * dt / 2.0, -ds * cm * dt / 2.0, -dt
        # Noise: body-frame distance/lateral, gyro white noise, bias walk.
        var_s = (cfg.distance_noise_rel * abs(ds)) ** 2 + 1e-10
        var_l = (cfg.lateral_noise_rel * abs(ds)) ** 2 + 1e-10
        Rm = np.array([[cm, -sm], [sm, cm]])
        Q = np.zeros((4, 4))
        Q[:2, :2] = Rm @ np.diag([var_s, var_l]) @ Rm.T
        Q[2, 2] = cfg.gyro_noise_density ** 2 * dt
        Q[3, 3] = cfg.gyro_bias_random_walk ** 2 * dt
        self.ekf.P = F @ self.ekf.P @ F.T + Q

    def update_scan(self, points_base: np.ndarray) -> bool:
        """Register a scan and correct the filter. False (and counted) when no update was made."""
        self.stats.scans += 1
        if len(points_base) == 0:
            self.stats.empty_scans += 1
            self.ekf.P[:3, :3] += np.diag(self.cfg.empty_scan_inflation)
            return False
        if not self.matcher.has_map:
            self.matcher.insert(points_base, self.pose)
            return False
        result = self.matcher.match(points_base, self.pose)
        if result is None:
            self.stats.match_failures += 1
            return False
        innovation = _residual_with_angle(result.pose, self.ekf.x[:3])
        S = _H @ self.ekf.P @ _H.T + result.covariance
        if float(innovation @ np.linalg.solve(S, innovation)) > self.cfg.gate_chi2:
            self.stats.gated_out += 1
            self._gated_in_a_row += 1
            if not self._recover(result, points_base):
                return False
        else:
            self._gated_in_a_row = 0
            self.ekf.update(result.pose, HJacobian=lambda _x: _H, Hx=lambda x: _H @ x,
                            R=result.covariance, residual=_residual_with_angle)
            self.ekf.x[2] = wrap_angle(self.ekf.x[2])
            self._restart_path()
        self.stats.updates += 1
        pose = self.pose
        if self.matcher.wants_keyframe(pose):
            self.matcher.insert(points_base, pose)
        return True

    def _restart_path(self) -> None:
        self._path_since_update = [(float(self.ekf.x[0]), float(self.ekf.x[1]))]

    def _recover(self, result: MatchResult, points_base: np.ndarray) -> bool:
        """After persistent gating, take a well-constrained registration as the pose (see
        LidarOdometryConfig.recovery_after_gated); True when it did."""
        cfg = self.cfg
        if cfg.recovery_after_gated <= 0 or self._gated_in_a_row < cfg.recovery_after_gated:
            return False
        sigma_xy = math.sqrt(float(np.linalg.eigvalsh(result.covariance[:2, :2])[-1]))
        if sigma_xy > cfg.recovery_max_sigma_m or result.rms_residual > cfg.recovery_max_rms_m:
            return False
        if _distance_to_polyline(result.pose[:2], np.array(self._path_since_update)) > cfg.recovery_slack_m:
            return False
        at_prediction = self.matcher.point_residuals(points_base, self.ekf.x[:3], cfg.recovery_fit_cap_m)
        at_registration = self.matcher.point_residuals(points_base, result.pose, cfg.recovery_fit_cap_m)
        # Only the points that at least one of the two poses explains: points that neither does
        # (what the local map has not seen yet) add the cap to both sides and pull the ratio to 1.
        explained = np.minimum(at_prediction, at_registration) < cfg.recovery_fit_cap_m
        if explained.sum() < self.matcher.cfg.min_correspondences:
            return False
        if at_prediction[explained].mean() < cfg.recovery_min_fit_ratio * at_registration[explained].mean():
            return False
        self.ekf.x[:3] = result.pose
        self.ekf.x[2] = wrap_angle(self.ekf.x[2])
        self.ekf.P[:3, :] = 0.0
        self.ekf.P[:, :3] = 0.0
        self.ekf.P[:3, :3] = result.covariance
        self.ekf.P[3, 3] = max(self.ekf.P[3, 3], cfg.initial_bias_std ** 2)
        self._gated_in_a_row = 0
        self._restart_path()
        self.stats.recoveries += 1
        return True
