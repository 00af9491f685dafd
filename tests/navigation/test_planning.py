import math

import numpy as np
import pytest

from navigation.errors import NavigationError
from navigation.grid import grid_shortest_path
from navigation.planning import PLANNERS, Planner, PlannerConfig
from tests.navigation.synthetic import World, apartment


def two_rooms(door_open: bool) -> World:
    w = World.empty(6.0, 3.0).box(2.95, 0.0, 3.05, 3.0)
    if door_open:
        w.box(2.95, 1.0, 3.05, 2.0, value=False)
    return w


def test_plan_through_doorway_is_valid_short_and_ends_at_goal():
    grid = two_rooms(door_open=True).truth_cost_grid()
    result = Planner().plan(grid, (1.0, 0.6), (5.0, 2.4))
    assert result.status == "ok", result.reason
    assert np.allclose(result.path[0], (1.0, 0.6)) and np.allclose(result.path[-1], (5.0, 2.4))
    assert grid.path_free(result.path)
    ref, _ = grid_shortest_path(grid, grid.world_to_cell(np.array([1.0, 0.6])),
                                grid.world_to_cell(np.array([5.0, 2.4])))
    assert result.length_m <= 1.15 * ref
    assert result.length_m == pytest.approx(np.sum(np.linalg.norm(np.diff(result.path, axis=0), axis=1)))


@pytest.mark.parametrize("name", ["prm", "kpiece", "rrt_star"])
def test_planners_by_name_solve_an_apartment(name):
    grid = apartment(1).truth_cost_grid()
    free = np.argwhere(~grid.blocked)
    start, goal = grid.cell_to_world(*free[0]), grid.cell_to_world(*free[-1])
    result = Planner(PlannerConfig(planner=name, time_budget_s=0.3)).plan(grid, start, goal)
    assert result.status == "ok" and result.planner == name and grid.path_free(result.path)


def test_unreachable_goal_is_reported_fast_not_after_the_budget():
    grid = two_rooms(door_open=False).truth_cost_grid()
    planner = Planner(PlannerConfig(time_budget_s=2.0))
    result = planner.plan(grid, (1.0, 1.5), (5.0, 1.5))
    assert result.status == "unreachable" and "no free connection" in result.reason
    assert result.plan_ms < 200.0 and len(result.path) == 0


def test_goal_inside_obstacle_outside_map_and_nan_are_clear_errors():
    grid = two_rooms(door_open=True).truth_cost_grid()
    planner = Planner()
    with pytest.raises(NavigationError, match=r"goal \(3.00, 0.50\) is inside an obstacle"):
        planner.plan(grid, (1.0, 1.5), (3.0, 0.5))
    with pytest.raises(NavigationError, match="outside the map"):
        planner.plan(grid, (1.0, 1.5), (12.0, 1.5))
    with pytest.raises(NavigationError, match="start .* not a finite position"):
        planner.plan(grid, (math.nan, 1.5), (5.0, 1.5))
    with pytest.raises(NavigationError, match="unknown planner 'astar'; valid: rrt_connect"):
        PlannerConfig(planner="astar")
    assert "bit_star" in PLANNERS


def test_start_inside_inflation_reports_an_escape_point():
    grid = two_rooms(door_open=True).truth_cost_grid()
    result = Planner().plan(grid, (2.8, 0.5), (5.0, 1.5))   # 0.15 m from the wall
    assert result.status == "start_blocked"
    assert not grid.blocked_at(result.escape_xy)
    assert np.linalg.norm(result.escape_xy - np.array([2.8, 0.5])) < 0.2


def test_a_plan_depends_on_its_inputs_and_seed_not_on_the_plans_before_it():
    """OMPL draws every RNG's seed from one process-wide generator; each plan re-seeds it."""
    grid, other = apartment(1).truth_cost_grid(), two_rooms(door_open=True).truth_cost_grid()
    free = np.argwhere(~grid.blocked)
    start, goal = grid.cell_to_world(*free[0]), grid.cell_to_world(*free[-1])
    planner = Planner(PlannerConfig(deterministic=True, simplify_iterations=2))
    first = planner.plan(grid, start, goal)
    for _ in range(3):
        assert planner.plan(other, (1.0, 0.6), (5.0, 2.4)).status == "ok"
    again = planner.plan(grid, start, goal)
    assert first.status == "ok" and np.array_equal(first.path, again.path)
    reseeded = Planner(PlannerConfig(deterministic=True, simplify_iterations=2, ompl_seed=7)).plan(grid, start, goal)
    assert reseeded.status == "ok" and not np.array_equal(first.path, reseeded.path)
    with pytest.raises(NavigationError, match="ompl_seed"):
        PlannerConfig(ompl_seed=-1)
