"""Navigator: occupancy map + OMPL planner + path follower, with replanning.

A goal ends in one of three statuses, each with a reason: "reached", "unreachable" (no free
connection, or the goal itself became blocked), "stuck" (no progress after recoveries, or too
many replans). On any of them the command is a stop (v = w = 0), so a caller that just forwards
commands to the wheels stops safely.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navigation.errors import NavigationError
from navigation.follower import BLOCKED, REACHED, RECOVERING, STUCK, FollowCommand, FollowerConfig, PathFollower
from navigation.grid import CostGrid
from navigation.occupancy import OccupancyConfig, OccupancyMap
from navigation.planning import Planner, PlannerConfig, PlanResult, goal_problem
from navigation.types import DepthPoints, Pose2D, Scan, as_pose

IDLE, ACTIVE, ESCAPING, REACHED_S, UNREACHABLE, STUCK_S = (
    "idle", "active", "escaping", "reached", "unreachable", "stuck")
TERMINAL = frozenset({REACHED_S, UNREACHABLE, STUCK_S})


@dataclass(frozen=True)
class NavigatorConfig:
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    follower: FollowerConfig = field(default_factory=FollowerConfig)
    max_replans: int = 25                # per goal
    max_planner_timeouts: int = 3        # consecutive
    escape_speed: float = 0.10
    # Paths are planned this much further from obstacles when the map allows it, so that pure
    # pursuit cutting a corner stays outside the hard inflation; else on the plain inflation.
    preferred_extra_clearance_m: float = 0.08
    escape_timeout_s: float = 6.0
    # When the plain inflation (radius + safety margin) leaves no path, the goal is planned on
    # the robot radius plus this much instead: a squeeze through a gap that only the safety margin
    # closes, as between a studio's furniture. It is also the way back out of such a gap.
    # None, the default, never squeezes (not yet shown to help the closed loop).
    squeeze_margin_m: float | None = None
    # Squeeze any goal the plain inflation leaves unreachable (or whose start it blocks). False:
    # only goals set with squeeze=True, so that a caller can squeeze the last metres to an object
    # while every other drive keeps the safety margin.
    auto_squeeze: bool = True


class NavCommand(FollowCommand):
    """The navigator's command; done once a goal is reached, unreachable or stuck."""

    TERMINAL = TERMINAL


@dataclass
class NavStats:
    plans: int = 0
    replans: int = 0
    plan_ms: list[float] = field(default_factory=list)
    escapes: int = 0
    recoveries: int = 0
    margin_plans: int = 0      # plans that kept the preferred extra clearance
    squeezes: int = 0          # goals planned on the squeeze inflation
    relaxed_plans: int = 0     # goals planned through cells the robot had stood on (CostGrid.relaxed)


class Navigator:
    def __init__(self, config: NavigatorConfig | None = None, occupancy: OccupancyMap | None = None,
                 start_xy=(0.0, 0.0)) -> None:
        self.config = config or NavigatorConfig()
        self.map = occupancy or OccupancyMap(self.config.occupancy, center_xy=start_xy)
        self.planner = Planner(self.config.planner)
        self.follower = PathFollower(self.config.follower)
        self.stats = NavStats()
        self.goal: Pose2D | None = None
        self.goal_yaw: float | None = None
        self.status = IDLE
        self.reason = ""
        self.path = np.empty((0, 2))
        self._need_plan = False
        self._timeouts = 0
        self._escape: tuple[np.ndarray, float] | None = None
        self._replans_this_goal = 0
        self._inflation_m: float | None = None  # this goal's inflation when not the map's own
        self._relaxed = False  # this goal is planned on the relaxed grid (CostGrid.relaxed)
        self.goal_blocked = False   # the last failure was the goal itself becoming blocked

    # ------------------------------------------------------------------ sensing
    def observe_scan(self, scan: Scan, base_pose) -> None:
        self.map.integrate_scan(scan, base_pose)

    def observe_depth(self, depth: DepthPoints) -> None:
        self.map.integrate_depth(depth)

    # ------------------------------------------------------------------ goals
    @property
    def squeeze_inflation_m(self) -> float | None:
        margin = self.config.squeeze_margin_m
        return None if margin is None else self.config.occupancy.robot_radius_m + margin

    def cost_grid(self, squeeze: bool = False) -> CostGrid:
        """The map's grid, or (squeeze=True) the same map inflated by the squeeze radius."""
        grid = self.map.cost_grid()
        if squeeze and self.squeeze_inflation_m is not None:
            return grid.with_inflation(min(self.squeeze_inflation_m, grid.inflation_radius_m))
        return grid

    def _grid(self) -> CostGrid:
        grid = self.map.cost_grid()
        grid = grid if self._inflation_m is None else grid.with_inflation(self._inflation_m)
        return grid.relaxed() if self._relaxed else grid

    def set_goal(self, goal, use_yaw: bool = True, squeeze: bool = False) -> None:
        """Refuses (NavigationError) a goal that is outside the map, unmapped or inside an
        obstacle. squeeze=True plans it on the squeeze inflation from the start (a goal that
        only the squeeze grid has free)."""
        goal = as_pose(goal, "goal")
        if squeeze and self.squeeze_inflation_m is None:
            raise NavigationError("set_goal: squeeze requested but navigator squeeze_margin_m is None")
        problem = goal_problem(self.cost_grid(squeeze), goal.x, goal.y)
        if problem:
            raise NavigationError(problem)
        self._inflation_m = self.cost_grid(True).inflation_radius_m if squeeze else None
        self._relaxed = False
        self.goal = goal
        self.goal_yaw = goal.yaw if use_yaw else None
        self.status, self.reason = ACTIVE, ""
        self._need_plan = True
        self._timeouts = 0
        self._replans_this_goal = 0
        self._escape = None
        self.goal_blocked = False

    def cancel(self) -> None:
        self.goal, self.status, self.reason = None, IDLE, "cancelled"
        self.path = np.empty((0, 2))

    # ------------------------------------------------------------------ control
    def step(self, pose, t: float) -> NavCommand:
        pose = as_pose(pose, "pose")
        if not math.isfinite(t):
            raise NavigationError(f"time must be finite, got {t}")
        if self.goal is None:
            return NavCommand(0.0, 0.0, IDLE, self.reason)
        if self.status in TERMINAL:
            return NavCommand(0.0, 0.0, self.status, self.reason)
        grid = self._grid()
        if self._escape is not None:
            return self._escape_step(pose, t, grid)
        if self._need_plan:
            stop = self._plan(pose, t, grid)
            if stop is not None:
                return stop
            grid = self._grid()  # the plan may have switched this goal to the squeeze inflation
        cmd = self.follower.step(pose, t, grid)
        if cmd.status == REACHED:
            return self._finish(REACHED_S, cmd.reason)
        if cmd.status == STUCK:
            return self._finish(STUCK_S, cmd.reason)
        if cmd.status == BLOCKED:
            self._need_plan = True
            self._replans_this_goal += 1
            self.stats.replans += 1
            if self._replans_this_goal > self.config.max_replans:
                return self._finish(STUCK_S, f"path blocked again after {self.config.max_replans} replans")
            stop = self._plan(pose, t, grid)
            if stop is not None:
                return stop
            cmd = self.follower.step(pose, t, self._grid())
        if cmd.status == RECOVERING and cmd.reason.startswith("recovery "):
            self.stats.recoveries += 1
        self.status = ACTIVE
        return NavCommand(cmd.v, cmd.w, ACTIVE, cmd.status)

    def _plan(self, pose: Pose2D, t: float, grid: CostGrid) -> NavCommand | None:
        """Plan from the current pose; returns a command when no path to follow exists yet."""
        problem = goal_problem(grid, self.goal.x, self.goal.y)
        if problem:
            self.goal_blocked = True
            return self._finish(UNREACHABLE, problem)
        result = self._plan_with_margin(grid, pose)
        if result is None:
            result = self.planner.plan(grid, pose.xy, self.goal.xy)
        if self.config.auto_squeeze and result.status in ("unreachable", "start_blocked") and self._inflation_m is None:
            squeezed = self._plan_squeezed(pose)
            if squeezed is not None:
                result = squeezed
        if result.status == "unreachable" and not self._relaxed:
            relaxed = self._plan_relaxed(pose)
            if relaxed is not None:
                result = relaxed
        self.stats.plans += 1
        self.stats.plan_ms.append(result.plan_ms)
        if result.status == "ok":
            self._timeouts = 0
            self._need_plan = False
            self.path = result.path
            self.follower.set_path(result.path, self.goal_yaw, keep_recoveries=True)
            return None
        if result.status == "unreachable":
            return self._finish(UNREACHABLE, result.reason)
        if result.status == "start_blocked":
            if result.escape_xy is None:
                return self._finish(STUCK_S, result.reason + " and no free cell exists")
            self.stats.escapes += 1
            self._escape = (np.asarray(result.escape_xy, dtype=float), t + self.config.escape_timeout_s)
            return self._escape_step(pose, t, grid)
        if result.status == "timeout":
            self._timeouts += 1
            if self._timeouts >= self.config.max_planner_timeouts:
                return self._finish(UNREACHABLE, f"{result.reason} ({self._timeouts} times)")
            return NavCommand(0.0, 0.0, ACTIVE, "planner timeout, retrying")
        raise NavigationError(f"unexpected plan status {result.status!r}")

    def _plan_with_margin(self, grid: CostGrid, pose: Pose2D) -> PlanResult | None:
        """A plan on the grid with the preferred extra clearance, or None when the start or goal
        lack that clearance or no such path exists (then the plain grid decides)."""
        extra = self.config.preferred_extra_clearance_m
        if extra <= 0:
            return None
        roomy = grid.with_inflation(grid.inflation_radius_m + extra)
        if roomy.blocked_at(pose.xy[None])[0] or goal_problem(roomy, self.goal.x, self.goal.y):
            return None
        result = self.planner.plan(roomy, pose.xy, self.goal.xy)
        if not result.ok:
            return None
        self.stats.margin_plans += 1
        return result

    def _plan_squeezed(self, pose: Pose2D) -> PlanResult | None:
        """A plan on the squeeze inflation when it connects the robot to the goal; the goal then
        stays on that grid (the follower checks the path against it). None leaves the plain
        result to decide (unreachable, or an escape from the inflated zone)."""
        tight = self.cost_grid(squeeze=True)
        if tight.inflation_radius_m >= self.map.cost_grid().inflation_radius_m or tight.blocked_at(pose.xy[None])[0]:
            return None
        if goal_problem(tight, self.goal.x, self.goal.y):
            return None
        result = self.planner.plan(tight, pose.xy, self.goal.xy)
        if not result.ok:
            return None
        self._inflation_m = tight.inflation_radius_m
        self.stats.squeezes += 1
        return result

    def _plan_relaxed(self, pose: Pose2D) -> PlanResult | None:
        """A plan through cells the robot has stood on when the plain grid (and the squeeze) has
        no connection; the goal then stays on that grid. None leaves the plain result to decide."""
        grid = self._grid()
        relaxed = grid.relaxed()
        if relaxed is grid or relaxed.blocked_at(pose.xy[None])[0]:
            return None
        result = self.planner.plan(relaxed, pose.xy, self.goal.xy)
        if not result.ok:
            return None
        self._relaxed = True
        self.stats.relaxed_plans += 1
        return result

    def _escape_step(self, pose: Pose2D, t: float, grid: CostGrid) -> NavCommand:
        """Back out of an inflated zone along the shortest way to free space (forward or reverse,
        whichever needs less turning), slowly."""
        target, deadline = self._escape
        if not grid.blocked_at(pose.xy[None])[0]:
            self._escape = None
            self._need_plan = True
            return NavCommand(0.0, 0.0, ACTIVE, "escaped inflated zone")
        if t > deadline:
            self._escape = None
            return self._finish(STUCK_S, f"could not leave the inflated zone within {self.config.escape_timeout_s} s")
        d = target - pose.xy
        dist = float(np.hypot(*d))
        if dist < 0.02:  # at the target cell centre yet still blocked: map changed, re-plan
            self._escape = None
            self._need_plan = True
            return NavCommand(0.0, 0.0, ACTIVE, "escape target reached")
        heading = math.atan2(d[1], d[0])
        err_fwd = math.remainder(heading - pose.yaw, 2 * math.pi)
        err_back = math.remainder(heading - pose.yaw - math.pi, 2 * math.pi)
        direction, err = (1.0, err_fwd) if abs(err_fwd) <= abs(err_back) else (-1.0, err_back)
        w = float(np.clip(2.0 * err, -1.0, 1.0))
        v = direction * self.config.escape_speed if abs(err) < 0.5 else 0.0
        return NavCommand(v, w, ACTIVE, "escaping inflated zone")

    def _finish(self, status: str, reason: str) -> NavCommand:
        self.status, self.reason = status, reason
        return NavCommand(0.0, 0.0, status, reason)
