"""OMPL path planning in R^2 over the inflated cost grid.

The robot is round and turns in place, so the planner works on the centre point only; heading is
the follower's job. A grid reachability test runs first so that unreachable goals return
"unreachable" in milliseconds instead of burning the planner's time budget.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from navigation.errors import NavigationError
from navigation.grid import (OCCUPIED, UNKNOWN, CostGrid, free_components, grid_shortest_path, nearest_unblocked_cell,
                             polyline_length)


# Planner name -> class name in ompl.geometric. Strings only: OMPL objects at module level leak.
PLANNERS = {
    "rrt_connect": "RRTConnect",
    "rrt": "RRT",
    "prm": "PRM",
    "prm_star": "PRMstar",
    "rrt_star": "RRTstar",
    "informed_rrt_star": "InformedRRTstar",
    "bit_star": "BITstar",
    "aorrtc": "AORRTC",
    "kpiece": "KPIECE1",
    "bkpiece": "BKPIECE1",
    "fmt": "FMT",
}
# Planners that keep improving until the budget ends; for them the budget is the planning time.
OPTIMIZING = frozenset({"prm_star", "rrt_star", "informed_rrt_star", "bit_star", "aorrtc", "fmt"})


@dataclass(frozen=True)
class PlannerConfig:
    planner: str = "rrt_connect"
    time_budget_s: float = 0.2          # whole plan() call, pre-check and simplification included
    simplify: bool = True               # OMPL shortcutting + B-spline smoothing
    restarts: int = 3                   # non-optimizing planners: best of this many solutions
    restart_budget_fraction: float = 0.1  # ...started while less than this share of the budget is used
    range_m: float = 0.0                # planner step; 0 = OMPL's default
    # Sampling planners rarely thread 0.2 m wide inflated doorways in time. If none has an
    # exact path after this share of the budget, OMPL's simplifier is seeded with the grid
    # shortest path instead (PlanResult.method says so); 0 disables the seed.
    grid_seed_after_fraction: float = 0.3
    # Seeds OMPL's random generator afresh before every plan (see _reseed_ompl).
    ompl_seed: int = 0
    check_step_fraction: float = 0.5    # motion checks every fraction * cell size
    # Deterministic: planners stop after a number of iterations, not seconds, and every restart
    # runs, so the same map and seed give the same path however loaded the machine is (eval
    # reproducibility across worker counts). The time budget still bounds a hopeless search.
    deterministic: bool = False
    max_iterations: int = 20000         # RRTConnect iterations per solve in deterministic mode
    simplify_iterations: int = 400      # simplifier rounds in deterministic mode

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise NavigationError(f"unknown planner {self.planner!r}; valid: {', '.join(PLANNERS)}")
        if not (self.time_budget_s > 0 and math.isfinite(self.time_budget_s)):
            raise NavigationError(f"PlannerConfig.time_budget_s must be > 0, got {self.time_budget_s}")
        if not 0 <= self.ompl_seed < 2**32 - 1:
            raise NavigationError(f"PlannerConfig.ompl_seed must be in [0, 2**32 - 2], got {self.ompl_seed}")
        if self.restarts < 1:
            raise NavigationError(f"PlannerConfig.restarts must be >= 1, got {self.restarts}")


@dataclass(frozen=True)
class PlanResult:
    """status: "ok" | "unreachable" (no free connection exists on this grid) | "start_blocked"
    (the start lies in an inflated obstacle; `escape_xy` is the nearest free point) | "timeout"
    (a connection exists but none was found within the budget)."""

    status: str
    path: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    length_m: float = math.inf
    plan_ms: float = 0.0
    reason: str = ""
    planner: str = ""
    escape_xy: np.ndarray | None = None
    used_ompl: bool = False     # False: answered by the grid pre-checks or a free straight line
    method: str = ""            # "direct" | the planner name | "grid_seed" (simplified grid path)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def goal_problem(grid: CostGrid, x: float, y: float) -> str | None:
    """Why (x, y) cannot be a goal on this grid, or None; one sentence naming the reason."""
    if not (math.isfinite(x) and math.isfinite(y)):
        return f"goal ({x}, {y}) is not a finite position"
    xmin, ymin, xmax, ymax = grid.extent
    if not grid.contains_xy(x, y):
        return (f"goal ({x:.2f}, {y:.2f}) is outside the map "
                f"[{xmin:.2f}, {xmax:.2f}] x [{ymin:.2f}, {ymax:.2f}] m")
    cell = grid.world_to_cell(np.array([x, y]))
    if grid.state[cell] == OCCUPIED:
        return f"goal ({x:.2f}, {y:.2f}) is inside an obstacle (occupied cell)"
    clearance = float(grid.clearance_m[cell])
    if clearance <= grid.inflation_radius_m:
        return (f"goal ({x:.2f}, {y:.2f}) is inside an obstacle: clearance {clearance:.2f} m "
                f"is less than the {grid.inflation_radius_m:.2f} m the robot needs")
    if grid.state[cell] == UNKNOWN:
        return f"goal ({x:.2f}, {y:.2f}) lies in unmapped space"
    if grid.blocked[cell]:
        return f"goal ({x:.2f}, {y:.2f}) is in a blocked cell"
    return None


# OMPL's RNG objects take their seeds from one process-wide generator, so a plan's samples used to
# depend on how many plans ran before it in the process: a second episode in one process planned
# differently from the same episode run alone. Re-seeding that generator before every plan makes
# each plan a function of its inputs and ompl_seed only. OMPL logs an error when the generator is
# re-seeded after first use ("will not lead to deterministic sampling" across plans, the coupling
# this removes), so the call runs with OMPL's logging off. The lock keeps a reset and the plan it
# seeds together when several threads plan.
_OMPL_LOCK = threading.RLock()


def _reseed_ompl(seed: int) -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(seed + 1)  # OMPL refuses 0 (it used 1 for our default 0 before)
    finally:
        ou.setLogLevel(ou.LOG_ERROR)


class Planner:
    """Plans on a CostGrid; holds OMPL objects only during a call."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self._labels_for: CostGrid | None = None
        self._labels: np.ndarray | None = None

    def components(self, grid: CostGrid) -> np.ndarray:
        """Connected free components of `grid` (cached for the last grid seen)."""
        if self._labels_for is not grid:
            self._labels = free_components(grid)
            self._labels_for = grid
        return self._labels

    def reachable(self, grid: CostGrid, start_xy, goal_xy) -> bool:
        labels = self.components(grid)
        a = grid.world_to_cell(np.asarray(start_xy, dtype=float))
        b = grid.world_to_cell(np.asarray(goal_xy, dtype=float))
        if not (grid.inside(*a) and grid.inside(*b)):
            return False
        return bool(labels[a] != 0 and labels[a] == labels[b])

    def plan(self, grid: CostGrid, start_xy, goal_xy) -> PlanResult:
        """Raises NavigationError for requests that are wrong rather than hard (NaN, goal outside
        the map or inside an obstacle); every other outcome is a PlanResult status."""
        t0 = time.perf_counter()
        cfg = self.config
        sx, sy = _finite_xy(start_xy, "start")
        gx, gy = _finite_xy(goal_xy, "goal")
        if not grid.contains_xy(sx, sy):
            xmin, ymin, xmax, ymax = grid.extent
            raise NavigationError(f"start ({sx:.2f}, {sy:.2f}) is outside the map "
                                  f"[{xmin:.2f}, {xmax:.2f}] x [{ymin:.2f}, {ymax:.2f}] m")
        problem = goal_problem(grid, gx, gy)
        if problem:
            raise NavigationError(problem)

        def done(status: str, **kw) -> PlanResult:
            return PlanResult(status=status, plan_ms=(time.perf_counter() - t0) * 1e3, planner=cfg.planner, **kw)

        start_cell = grid.world_to_cell(np.array([sx, sy]))
        if grid.blocked[start_cell]:
            escape = nearest_unblocked_cell(grid, start_cell)
            return done("start_blocked", escape_xy=None if escape is None else grid.cell_to_world(*escape),
                        reason=f"start ({sx:.2f}, {sy:.2f}) lies inside an inflated obstacle")
        if not self.reachable(grid, (sx, sy), (gx, gy)):
            return done("unreachable", reason=f"no free connection from ({sx:.2f}, {sy:.2f}) "
                                               f"to ({gx:.2f}, {gy:.2f}) on the current map")
        if grid.segment_free((sx, sy), (gx, gy)):
            path = np.array([[sx, sy], [gx, gy]])
            return done("ok", path=path, length_m=polyline_length(path), method="direct")
        deadline = t0 + cfg.time_budget_s
        best, method = self._solve_ompl(grid, (sx, sy), (gx, gy), t0, deadline)
        if best is None:
            return done("timeout", used_ompl=True, method=method,
                        reason=f"{cfg.planner} found no exact path within {cfg.time_budget_s:.3f} s")
        return done("ok", path=best, length_m=polyline_length(best), used_ompl=True, method=method)

    def _solve_ompl(self, grid: CostGrid, start, goal, t0: float, deadline: float) -> tuple[np.ndarray | None, str]:
        with _OMPL_LOCK:
            _reseed_ompl(self.config.ompl_seed)
            return self._solve_seeded(grid, start, goal, t0, deadline)

    def _solve_seeded(self, grid: CostGrid, start, goal, t0: float, deadline: float) -> tuple[np.ndarray | None, str]:
        from ompl import base as ob, geometric as og

        cfg = self.config
        xmin, ymin, xmax, ymax = grid.extent
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, xmin)
        bounds.setHigh(0, xmax - 1e-6)
        bounds.setLow(1, ymin)
        bounds.setHigh(1, ymax - 1e-6)
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        si = ss.getSpaceInformation()
        blocked, res = grid.blocked, grid.resolution
        x0, y0 = grid.origin_xy
        ny, nx = blocked.shape

        def is_valid(state) -> bool:
            ix = int((state[0] - x0) // res)
            iy = int((state[1] - y0) // res)
            return 0 <= ix < nx and 0 <= iy < ny and not blocked[iy, ix]

        step = cfg.check_step_fraction * res
        inv_step, inv_res = 1.0 / step, 1.0 / res
        blocked_flat = blocked.ravel()
        fractions = np.arange(int(math.hypot(xmax - xmin, ymax - ymin) * inv_step) + 2, dtype=float)

        class GridMotionValidator(ob.MotionValidator):
            """One vectorised segment test per motion instead of one Python call per sample.
            States lie inside the grid (the space bounds are the grid extent), so truncation
            equals floor and no bounds test is needed."""

            def checkMotion(self, s1, s2, *rest):  # noqa: N802 - OMPL API
                ax, ay, bx, by = s1[0] - x0, s1[1] - y0, s2[0] - x0, s2[1] - y0
                n = int(math.hypot(bx - ax, by - ay) * inv_step) + 1
                t = fractions[: n + 1] * (1.0 / n)
                ix = ((ax + t * (bx - ax)) * inv_res).astype(np.intp)
                iy = ((ay + t * (by - ay)) * inv_res).astype(np.intp)
                return not blocked_flat[iy * nx + ix].any()

        ss.setStateValidityChecker(is_valid)
        validator = GridMotionValidator(si)
        si.setMotionValidator(validator)
        si.setStateValidityCheckingResolution(min(1.0, step / max(si.getMaximumExtent(), 1e-9)))
        s = space.allocState()
        s[0], s[1] = start
        g = space.allocState()
        g[0], g[1] = goal
        ss.setStartAndGoalStates(s, g)
        planner = getattr(og, PLANNERS[cfg.planner])(si)
        if cfg.range_m > 0 and hasattr(planner, "setRange"):
            planner.setRange(cfg.range_m)
        ss.setPlanner(planner)
        optimizing = cfg.planner in OPTIMIZING
        seed_at = t0 + cfg.grid_seed_after_fraction * cfg.time_budget_s if cfg.grid_seed_after_fraction > 0 else deadline
        best, best_len = None, math.inf
        for attempt in range(1 if optimizing else cfg.restarts):
            now = time.perf_counter()
            if attempt > 0 and not cfg.deterministic and now - t0 > cfg.restart_budget_fraction * cfg.time_budget_s:
                break
            # keep a share of the budget for simplification
            solve_s = (deadline - now) * (0.7 if cfg.simplify else 1.0)
            if best is None and not cfg.deterministic:
                solve_s = min(solve_s, seed_at - now)
            if solve_s <= 0 and not cfg.deterministic:
                break
            if attempt > 0:
                ss.clear()
            if cfg.deterministic:
                ss.solve(_iteration_limit(cfg.max_iterations))
            else:
                ss.solve(solve_s)
            if not ss.haveExactSolutionPath():
                if best is None:
                    break
                continue
            raw = _path_xy(ss.getSolutionPath())
            candidate = raw
            if cfg.simplify:
                if cfg.deterministic:
                    ss.simplifySolution(_iteration_limit(cfg.simplify_iterations))
                else:
                    ss.simplifySolution(max(1e-3, 0.5 * (deadline - time.perf_counter())))
                candidate = _path_xy(ss.getSolutionPath())
                if not grid.path_free(candidate):  # smoothing may cut a corner: keep the raw path
                    candidate = raw
            if not grid.path_free(candidate):
                continue
            length = polyline_length(candidate)
            if length < best_len:
                best, best_len = candidate, length
        if best is not None or cfg.grid_seed_after_fraction <= 0:
            return best, cfg.planner
        return self._grid_seeded(grid, si, space, start, goal, deadline), "grid_seed"

    def _grid_seeded(self, grid: CostGrid, si, space, start, goal, deadline: float) -> np.ndarray | None:
        """Grid shortest path from start to goal, shortened and smoothed by OMPL's simplifier."""
        from ompl import geometric as og

        _, cells_xy = grid_shortest_path(grid, grid.world_to_cell(np.asarray(start)),
                                         grid.world_to_cell(np.asarray(goal)))
        if len(cells_xy) == 0:
            return None
        seed_xy = np.vstack([start, cells_xy[1:-1], goal])
        path = og.PathGeometric(si)
        for x, y in seed_xy:
            st = space.allocState()
            st[0], st[1] = float(x), float(y)
            path.append(st)
        raw = _path_xy(path)
        if self.config.deterministic:
            og.PathSimplifier(si).simplify(path, _iteration_limit(self.config.simplify_iterations))
        else:
            og.PathSimplifier(si).simplify(path, max(1e-3, deadline - time.perf_counter()))
        simplified = _path_xy(path)
        if grid.path_free(simplified):
            return simplified
        return raw if grid.path_free(raw) else None


def _iteration_limit(n: int):
    """A termination condition that fires after n checks: machine-speed independent."""
    from ompl import base as ob

    count = [0]

    def done() -> bool:
        count[0] += 1
        return count[0] > n

    return ob.PlannerTerminationCondition(done)


def _path_xy(path) -> np.ndarray:
    return np.array([[path.getState(i)[0], path.getState(i)[1]] for i in range(path.getStateCount())])


def _finite_xy(xy, name: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in np.asarray(xy, dtype=float).ravel()[:2])
    except (TypeError, ValueError):
        raise NavigationError(f"{name} must be (x, y) numbers, got {xy!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise NavigationError(f"{name} ({x}, {y}) is not a finite position")
    return x, y
