"""Planner benchmark on given cost grids: timing, success on reachable pairs, path length
against the 8-connected grid shortest path, and how unreachable pairs are reported.

Grids come from the caller (scenarios builds them from apartments), so this module stays free
of the simulator.
"""
from __future__ import annotations

import time
from collections import Counter

import numpy as np

from navigation.grid import OCCUPIED, CostGrid, build_cost_grid, free_components, grid_shortest_path
from navigation.planning import Planner, PlannerConfig


def sealed_copy(grid: CostGrid, goal_cell, inner_m: float = 0.65, thickness_m: float = 0.1) -> CostGrid:
    """The same grid with a closed ring wall around the goal: a free goal nobody can reach."""
    ny, nx = grid.shape
    yy, xx = np.mgrid[0:ny, 0:nx]
    r = np.hypot(yy - goal_cell[0], xx - goal_cell[1]) * grid.resolution
    state = grid.state.copy()
    state[(r >= inner_m) & (r <= inner_m + thickness_m)] = OCCUPIED
    return build_cost_grid(state, grid.origin_xy, grid.resolution, grid.inflation_radius_m)


def _pct(values, q) -> float | None:
    return round(float(np.percentile(values, q)), 3) if len(values) else None


def bench_planner(grids: list[CostGrid], pairs_per_grid: int, unreachable_per_grid: int, seed: int,
                  config: PlannerConfig | None = None, min_pair_distance_m: float = 1.0) -> dict:
    config = config or PlannerConfig()
    planner = Planner(config)
    rng = np.random.default_rng(seed)
    plan_ms, ompl_ms, ratios, statuses, methods = [], [], [], Counter(), Counter()
    unreachable_ms, unreachable_statuses = [], Counter()
    failures = []
    t0 = time.perf_counter()
    for gi, grid in enumerate(grids):
        labels = free_components(grid)
        main_label = np.bincount(labels[labels > 0]).argmax()
        cells = np.argwhere(labels == main_label)
        done = tries = 0
        while done < pairs_per_grid and tries < 50 * pairs_per_grid:
            tries += 1
            a, b = cells[rng.integers(len(cells), size=2)]
            start, goal = grid.cell_to_world(*a), grid.cell_to_world(*b)
            if np.linalg.norm(goal - start) < min_pair_distance_m:
                continue
            done += 1
            ref_m, _ = grid_shortest_path(grid, a, b)
            result = planner.plan(grid, start, goal)
            statuses[result.status] += 1
            methods[result.method or result.status] += 1
            plan_ms.append(result.plan_ms)
            if result.used_ompl:
                ompl_ms.append(result.plan_ms)
            if result.ok:
                ratios.append(result.length_m / ref_m)
            else:
                failures.append({"grid": gi, "start": start.round(2).tolist(), "goal": goal.round(2).tolist(),
                                 "status": result.status, "reason": result.reason})
        for _ in range(unreachable_per_grid):
            for _attempt in range(50):
                a, b = cells[rng.integers(len(cells), size=2)]
                start, goal = grid.cell_to_world(*a), grid.cell_to_world(*b)
                if np.linalg.norm(goal - start) < 2.0:
                    continue
                sealed = sealed_copy(grid, b)
                if not sealed.blocked[tuple(b)] and not sealed.blocked[tuple(a)]:
                    break
            else:
                continue
            result = planner.plan(sealed, start, goal)
            unreachable_statuses[result.status] += 1
            unreachable_ms.append(result.plan_ms)
    reachable = sum(statuses.values())
    return {
        "planner": config.planner,
        "time_budget_s": config.time_budget_s,
        "grids": len(grids),
        "reachable_pairs": reachable,
        "success_rate": round(statuses["ok"] / reachable, 4) if reachable else None,
        "plan_ms_p50": _pct(plan_ms, 50),
        "plan_ms_p95": _pct(plan_ms, 95),
        "ompl_pairs": len(ompl_ms),
        "ompl_plan_ms_p50": _pct(ompl_ms, 50),
        "ompl_plan_ms_p95": _pct(ompl_ms, 95),
        "length_ratio_p50": _pct(ratios, 50),
        "length_ratio_p95": _pct(ratios, 95),
        "length_ratio_max": round(max(ratios), 3) if ratios else None,
        "reachable_statuses": dict(statuses),
        "methods": dict(methods),
        "unreachable_pairs": sum(unreachable_statuses.values()),
        "unreachable_statuses": dict(unreachable_statuses),
        "unreachable_ms_max": round(max(unreachable_ms), 3) if unreachable_ms else None,
        "unreachable_within_budget": bool(unreachable_ms) and max(unreachable_ms) <= config.time_budget_s * 1e3,
        "failures": failures[:10],
        "bench_wall_s": round(time.perf_counter() - t0, 2),
    }
