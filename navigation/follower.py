"""Regulated pure pursuit for a differential-drive base.

Pure in the sense that matters for tests: every `step` takes the estimated pose, the time and
the current cost grid and returns one wheel command and a status; nothing talks to a robot.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from navigation.errors import NavigationError
from navigation.grid import CostGrid, densify
from navigation.types import Pose2D, as_pose, wrap_angle

FOLLOWING, ROTATING, FINAL_ROTATION, REACHED, BLOCKED, RECOVERING, STUCK = (
    "following", "rotating", "final_rotation", "reached", "blocked", "recovering", "stuck")


@dataclass(frozen=True)
class FollowerConfig:
    v_max: float = 0.45
    v_min: float = 0.05                   # regulation never slows below this while moving
    w_max: float = 1.5
    lookahead_min_m: float = 0.25
    lookahead_max_m: float = 0.6
    lookahead_time_s: float = 1.2         # lookahead grows with speed
    rotate_in_place_above_rad: float = 0.75
    rotate_gain: float = 2.5
    min_turn_radius_m: float = 0.6        # tighter turns slow down proportionally
    slow_clearance_m: float = 0.45        # closer to an obstacle than this -> slow down
    approach_dist_m: float = 0.6          # slow down over the last metres
    goal_xy_tol_m: float = 0.10
    # No progress this near the goal (a slow final creep, a wheel on a flat object) counts as
    # arrived: turn to the goal heading instead of backing away.
    goal_close_enough_m: float = 0.25
    goal_yaw_tol_rad: float = 0.15
    blocked_check_m: float = 3.0          # check this much of the path ahead for new obstacles
    blocked_skip_m: float = 0.10          # ...ignoring the first part (the robot stands there)
    stuck_window_s: float = 4.0
    stuck_min_progress_m: float = 0.08
    recovery_backup_m: float = 0.20
    recovery_backup_speed: float = 0.12
    recovery_rotate_rad: float = 1.0
    max_recoveries: int = 2

    def __post_init__(self) -> None:
        if not (0 < self.lookahead_min_m <= self.lookahead_max_m):
            raise NavigationError("FollowerConfig needs 0 < lookahead_min_m <= lookahead_max_m")
        if not (self.v_max > 0 and self.w_max > 0):
            raise NavigationError("FollowerConfig.v_max and w_max must be > 0")


@dataclass(frozen=True)
class FollowCommand:
    """A wheel command (m/s, rad/s) with the status that produced it."""

    v: float
    w: float
    status: str
    reason: str = ""
    TERMINAL: ClassVar[frozenset] = frozenset({REACHED, BLOCKED, STUCK})

    @property
    def done(self) -> bool:
        return self.status in self.TERMINAL


class PathFollower:
    """Follows one path; `set_path` starts over (replanning keeps stuck history clear too)."""

    def __init__(self, config: FollowerConfig | None = None) -> None:
        self.config = config or FollowerConfig()
        self.path = np.empty((0, 2))
        self.goal_yaw: float | None = None
        self._reset_progress()

    def _reset_progress(self) -> None:
        self._index = 0
        self._history: deque[tuple[float, float]] = deque()
        self._recovery: list[tuple[str, float, float]] = []   # (kind, until_t, value)
        self._recoveries = 0
        self._final_rotation = False
        self._last_v = 0.0

    def set_path(self, path_xy: np.ndarray, goal_yaw: float | None = None, keep_recoveries: bool = False) -> None:
        path_xy = np.asarray(path_xy, dtype=float).reshape(-1, 2)
        if len(path_xy) < 1 or not np.all(np.isfinite(path_xy)):
            raise NavigationError(f"path must be a non-empty finite (N, 2) array, got shape {path_xy.shape}")
        if goal_yaw is not None and not math.isfinite(goal_yaw):
            raise NavigationError(f"goal_yaw must be finite or None, got {goal_yaw}")
        recoveries = self._recoveries
        self.path = densify(path_xy, 0.05)
        self.goal_yaw = None if goal_yaw is None else float(wrap_angle(goal_yaw))
        self._reset_progress()
        if keep_recoveries:
            self._recoveries = recoveries
        self._cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.path, axis=0), axis=1))])

    # ----------------------------------------------------------------------------------
    def remaining_path(self) -> np.ndarray:
        return self.path[self._index:]

    def path_blocked(self, grid: CostGrid) -> bool:
        """Whether the path ahead now crosses a blocked cell (a moved object, a new obstacle)."""
        cfg = self.config
        s0 = self._cum[self._index]
        ahead = (self._cum >= s0 + cfg.blocked_skip_m) & (self._cum <= s0 + cfg.blocked_check_m)
        pts = self.path[ahead]
        return bool(len(pts) and grid.blocked_at(pts).any())

    def step(self, pose, t: float, grid: CostGrid | None = None) -> FollowCommand:
        cfg = self.config
        pose = as_pose(pose, "pose")
        if not math.isfinite(t):
            raise NavigationError(f"time must be finite, got {t}")
        if len(self.path) == 0:
            raise NavigationError("PathFollower.step called before set_path")
        goal = self.path[-1]
        dist_goal = float(np.hypot(*(goal - pose.xy)))
        if self._recovery:
            return self._recover(pose, t, grid)
        # --- goal handling -------------------------------------------------------------
        if self._final_rotation or dist_goal <= cfg.goal_xy_tol_m:
            if not self._final_rotation:
                # Progress is heading error from here on, not path length: the drive's history
                # would read a slow arrival as a rotation that makes no progress.
                self._history.clear()
            self._final_rotation = True
            if self.goal_yaw is None:
                return self._cmd(0.0, 0.0, REACHED, f"within {cfg.goal_xy_tol_m} m of the goal")
            err = float(wrap_angle(self.goal_yaw - pose.yaw))
            if abs(err) <= cfg.goal_yaw_tol_rad:
                return self._cmd(0.0, 0.0, REACHED, "goal position and heading reached")
            stuck = self._check_stuck(t, abs(err) * 0.3)
            if stuck is not None:
                return stuck
            return self._cmd(0.0, self._turn(err), FINAL_ROTATION)
        if grid is not None and self.path_blocked(grid):
            return self._cmd(0.0, 0.0, BLOCKED, "path ahead crosses newly occupied cells")
        # --- progress along the path ---------------------------------------------------
        window = slice(self._index, min(len(self.path), self._index + 60))
        d = np.linalg.norm(self.path[window] - pose.xy, axis=1)
        self._index = window.start + int(np.argmin(d))
        lookahead = float(np.clip(abs(self._last_v) * cfg.lookahead_time_s, cfg.lookahead_min_m, cfg.lookahead_max_m))
        s_target = self._cum[self._index] + lookahead
        target_i = int(np.searchsorted(self._cum, s_target))
        target = self.path[min(target_i, len(self.path) - 1)]
        dx, dy = target - pose.xy
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        alpha = math.atan2(ly, lx)
        remaining = float(self._cum[-1] - self._cum[self._index]) + float(d.min())
        stuck = self._check_stuck(t, remaining + 0.3 * abs(alpha), near_goal=dist_goal <= cfg.goal_close_enough_m)
        if stuck is not None:
            return stuck
        if abs(alpha) > cfg.rotate_in_place_above_rad:
            return self._cmd(0.0, self._turn(alpha), ROTATING)
        ld2 = max(lx * lx + ly * ly, 1e-6)
        curvature = 2.0 * ly / ld2
        v = cfg.v_max
        radius = 1.0 / abs(curvature) if curvature != 0 else math.inf
        if radius < cfg.min_turn_radius_m:
            v *= radius / cfg.min_turn_radius_m
        if grid is not None:
            clearance = float(grid.clearance_at(pose.xy[None])[0])
            if clearance < cfg.slow_clearance_m:
                v *= max(clearance / cfg.slow_clearance_m, 0.0)
        v *= min(1.0, dist_goal / cfg.approach_dist_m)
        v = max(v, cfg.v_min)
        w = v * curvature
        if abs(w) > cfg.w_max:  # keep the curvature, lower the speed
            v *= cfg.w_max / abs(w)
            w = math.copysign(cfg.w_max, w)
        return self._cmd(v, w, FOLLOWING)

    # ----------------------------------------------------------------------------------
    def _turn(self, err: float) -> float:
        return float(np.clip(self.config.rotate_gain * err, -self.config.w_max, self.config.w_max))

    def _cmd(self, v: float, w: float, status: str, reason: str = "") -> FollowCommand:
        self._last_v = v
        return FollowCommand(float(v), float(w), status, reason)

    def _check_stuck(self, t: float, progress_measure: float, near_goal: bool = False) -> FollowCommand | None:
        """No progress over the window -> start a recovery (back up if free, then rotate), or,
        near_goal, finish with the final rotation (see goal_close_enough_m)."""
        cfg = self.config
        self._history.append((t, progress_measure))
        while self._history and self._history[0][0] < t - cfg.stuck_window_s:
            self._history.popleft()
        t_old, m_old = self._history[0]
        if t - t_old < 0.9 * cfg.stuck_window_s or m_old - progress_measure >= cfg.stuck_min_progress_m:
            return None
        if near_goal:
            self._history.clear()
            self._final_rotation = True
            return self._cmd(0.0, 0.0, FINAL_ROTATION, f"no closer than {cfg.goal_close_enough_m} m: close enough")
        if self._recoveries >= cfg.max_recoveries:
            return self._cmd(0.0, 0.0, STUCK, f"no progress for {cfg.stuck_window_s:.1f} s after "
                                              f"{self._recoveries} recoveries")
        self._recoveries += 1
        self._history.clear()
        back_time = cfg.recovery_backup_m / cfg.recovery_backup_speed
        rot_time = cfg.recovery_rotate_rad / (0.5 * cfg.w_max)
        direction = 1.0 if self._recoveries % 2 else -1.0
        self._recovery = [("backup", t + back_time, -cfg.recovery_backup_speed),
                          ("rotate", t + back_time + rot_time, direction * 0.5 * cfg.w_max)]
        return self._cmd(0.0, 0.0, RECOVERING, f"recovery {self._recoveries}: no progress")

    def _recover(self, pose: Pose2D, t: float, grid: CostGrid | None) -> FollowCommand:
        while self._recovery and t >= self._recovery[0][1]:
            self._recovery.pop(0)
        if not self._recovery:
            self._history.clear()
            return self._cmd(0.0, 0.0, RECOVERING, "recovery finished")
        kind, _, value = self._recovery[0]
        if kind == "backup":
            behind = pose.xy - 0.12 * np.array([math.cos(pose.yaw), math.sin(pose.yaw)])
            if grid is not None and grid.blocked_at(behind[None])[0] and not grid.blocked_at(pose.xy[None])[0]:
                self._recovery.pop(0)  # never reverse blind into an obstacle
                return self._cmd(0.0, 0.0, RECOVERING, "backup skipped: blocked behind")
            return self._cmd(value, 0.0, RECOVERING, "backing up")
        return self._cmd(0.0, value, RECOVERING, "rotating")
