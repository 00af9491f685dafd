import numpy as np
import pytest

from navigation.errors import NavigationError
from navigation.exploration import (CameraCoverageConfig, CameraCoverageExplorer, ExplorationSession, FrontierExplorer, WaypointExplorer,
                                    find_frontiers, frontier_mask)
from navigation.grid import FREE, free_components
from navigation.navigator import Navigator, NavigatorConfig
from navigation.planning import PlannerConfig
from navigation.occupancy import OccupancyMap
from navigation.types import Pose2D
from tests.navigation.synthetic import Unicycle, World, apartment


def test_frontiers_are_free_cells_next_to_unknown_clustered_and_scored():
    world = World.empty(8.0, 4.0).box(3.95, 0.0, 4.05, 4.0).box(3.95, 1.5, 4.05, 2.5, value=False)
    omap = OccupancyMap(center_xy=(1.5, 2.0))
    pose = Pose2D(1.5, 2.0, 0.0)
    omap.integrate_scan(world.scan(pose, n_rays=360, range_max=3.0), pose)
    grid = omap.cost_grid()
    mask = frontier_mask(grid)
    assert mask.any() and np.all(grid.state[mask] == FREE)
    frontiers = find_frontiers(grid, pose.xy)
    assert frontiers, "the doorway to the unseen room must be a frontier"
    assert all(a.score >= b.score for a, b in zip(frontiers, frontiers[1:]))
    best = frontiers[0]
    assert not grid.blocked_at(best.goal_xy[None])[0] and best.path_m > 0
    # a failed goal is not offered again
    explorer = FrontierExplorer()
    g1 = explorer.next_goal(grid, pose)
    explorer.mark_failed(g1.xy)
    g2 = explorer.next_goal(grid, pose)
    assert g2 is None or np.hypot(*(g2.xy - g1.xy)) >= explorer.config.failed_radius_m


def explore(world: World, explorer, camera: bool, max_t: float = 400.0):
    truth = world.truth_cost_grid()
    roomiest = np.unravel_index(np.argmax(np.where(truth.blocked, -1.0, truth.clearance_m)), truth.shape)
    start = Pose2D(*truth.cell_to_world(*roomiest), 0.0)
    # Iteration-bounded planning: the run must not depend on how busy the machine is.
    nav = Navigator(NavigatorConfig(planner=PlannerConfig(deterministic=True)), start_xy=start.xy)
    session = ExplorationSession(nav, explorer, use_goal_yaw=camera)
    robot = Unicycle(start)
    t, dt, collisions, k = 0.0, 0.1, 0, 0
    while t < max_t:
        if k % 2 == 0:  # 5 Hz sensors
            nav.observe_scan(world.scan(robot.pose, n_rays=120, range_max=5.0), robot.pose)
        if camera and k % 2 == 0:
            nav.observe_depth(world.depth(robot.pose))
        cmd = session.step(robot.pose, t)
        if session.status != "exploring":
            break
        robot.step(cmd.v, cmd.w, dt)
        collisions += world.collides(robot.pose)
        t += dt
        k += 1
    labels = free_components(truth)
    reachable = labels == labels[truth.world_to_cell(start.xy)]
    grid = nav.map.cost_grid()
    iy, ix = np.nonzero(reachable)
    cells = grid.world_to_cell(truth.cell_to_world(iy, ix))
    explore.last = (nav, robot)  # for tests that go on from where the exploration ended
    return session, grid.state[cells] == FREE, nav.map.camera_seen[cells], collisions


def test_frontier_exploration_covers_a_synthetic_apartment_without_collisions():
    session, seen_free, _, collisions = explore(apartment(2, width_m=7.0, height_m=5.0), FrontierExplorer(), False)
    assert session.status == "done", session.reason
    # coverage of the truly reachable free area (robot-centre reachable, seen as free)
    assert seen_free.mean() >= 0.95
    assert collisions == 0


def test_camera_coverage_explorer_shows_the_camera_every_free_patch():
    world = apartment(2, width_m=7.0, height_m=5.0)
    session, seen_free, camera_seen, collisions = explore(world, CameraCoverageExplorer(), True, max_t=600.0)
    assert session.status == "done", session.reason
    assert seen_free.mean() >= 0.95 and camera_seen.mean() >= 0.75   # LiDAR frontiers alone: ~0.25
    assert collisions == 0
    # A second search of the mapped flat by the same explorer: nothing it has not tried is left
    # unseen (a fresh explorer may retry a patch the camera cannot see from any pose it reached),
    # unless only the camera's later frames count (seen_since), and then the explorer has camera
    # patches to offer again.
    nav, robot = explore.last
    session.explorer.look_around_before_done = False
    again = ExplorationSession(nav, session.explorer, use_goal_yaw=True)
    again.step(robot.pose, 1000.0)
    assert again.status == "done"
    # (the whole flat is one patch now, and its nearest cell lies behind a wall: more targets)
    fresh = ExplorationSession(nav, CameraCoverageExplorer(camera=CameraCoverageConfig(targets_per_patch=8),
                                                           look_around_before_done=False),
                               use_goal_yaw=True, seen_since=nav.map.depth_frames)
    cmd = fresh.step(robot.pose, 1000.0)
    assert fresh.status == "exploring" and fresh._goal is not None, cmd


def test_waypoint_mode_returns_scripted_goals_in_order():
    grid = World.empty(4.0, 4.0).truth_cost_grid()
    explorer = WaypointExplorer([(1.0, 1.0, 0.0), Pose2D(2.0, 2.0, 1.0)])
    assert explorer.next_goal(grid, (0.5, 0.5, 0)).xy.tolist() == [1.0, 1.0]
    assert explorer.next_goal(grid, (0.5, 0.5, 0)).yaw == 1.0
    assert explorer.next_goal(grid, (0.5, 0.5, 0)) is None
    with pytest.raises(NavigationError, match=r"waypoints\[0\] must be finite"):
        WaypointExplorer([(float("nan"), 1.0, 0.0)])


def test_waypoint_session_visits_mapped_waypoints_and_skips_unmapped_ones_with_a_reason():
    world = World.empty(6.0, 3.0).box(2.95, 0.0, 3.05, 3.0)           # the right room is sealed
    start = Pose2D(1.0, 1.5, 0.0)
    nav = Navigator(start_xy=start.xy)
    waypoints = [(2.0, 1.0, 0.0), (4.5, 1.5, 0.0), (1.0, 2.2, 1.5)]   # the 2nd cannot be mapped
    session = ExplorationSession(nav, WaypointExplorer(waypoints), use_goal_yaw=True)
    robot = Unicycle(start)
    t = 0.0
    while t < 60.0 and session.status == "exploring":
        nav.observe_scan(world.scan(robot.pose), robot.pose)
        cmd = session.step(robot.pose, t)
        robot.step(cmd.v, cmd.w, 0.1)
        t += 0.1
    assert session.status == "done" and session.reason == "all scripted waypoints handled"
    assert session.stats.goals == 2
    (skipped, why), = session.stats.skipped
    assert skipped.xy.tolist() == [4.5, 1.5] and ("unmapped" in why or "outside the map" in why)
    assert robot.pose.distance_to(Pose2D(1.0, 2.2)) < 0.15


def test_unreachable_unknown_space_gets_a_look_around_before_exploration_ends():
    world = World.empty(6.0, 3.0).box(2.95, 0.0, 3.05, 3.0).box(2.95, 1.2, 3.05, 1.8, value=False)  # 0.6 m gap
    start = Pose2D(1.0, 1.5, 0.0)
    nav = Navigator(start_xy=start.xy)
    session = ExplorationSession(nav, FrontierExplorer(), max_lookarounds=1)
    robot = Unicycle(start)
    t, turned = 0.0, 0.0
    while t < 60.0 and session.status == "exploring":
        nav.observe_scan(world.scan(robot.pose), robot.pose)
        cmd = session.step(robot.pose, t)
        turned += abs(cmd.w) * 0.1 if cmd.reason == "looking around" else 0.0
        robot.step(cmd.v, cmd.w, 0.1)
        t += 0.1
    assert session.status == "done" and session.reason == "no reachable frontier left"
    assert turned >= 2 * np.pi - 0.1          # one full turn on the spot before giving up
    assert frontier_mask(nav.map.cost_grid()).any()   # the room behind the narrow gap stays unknown
