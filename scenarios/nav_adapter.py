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
