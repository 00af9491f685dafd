import math
from dataclasses import replace

import numpy as np
import pytest

from navigation.errors import NavigationError
from navigation.navigator import Navigator, NavigatorConfig
from navigation.occupancy import OccupancyConfig
from navigation.types import Pose2D
from tests.navigation.synthetic import Unicycle, World, closed_loop


def loop_world() -> World:
    """A 6 x 4 m room with a central block: two corridors (south short, north long) to the goal."""
    return World.empty(6.0, 4.0).box(1.5, 1.0, 4.5, 2.6)


def premapped(world: World, poses) -> Navigator:
    nav = Navigator(start_xy=poses[0][:2])
    for p in poses:
        nav.observe_scan(world.scan(Pose2D(*p), n_rays=360), Pose2D(*p))
    return nav


def test_blocked_corridor_triggers_replanning_and_the_robot_still_arrives():
    world = loop_world()
    nav = premapped(world, [(0.6, 0.5, 0.0), (3.0, 0.5, 0.0), (5.4, 0.5, 0.0), (3.0, 3.3, 0.0),
                            (0.6, 3.3, 0.0), (5.4, 3.3, 0.0)])
    robot = Unicycle(Pose2D(0.6, 0.5, 0.0))
    nav.set_goal(Pose2D(5.4, 0.5, 0.0))
    first_path = None

    def block_south_corridor(w):
        nonlocal first_path
        first_path = nav.path.copy()
        w.box(3.0, 0.05, 3.3, 1.0)      # a moved object closes the south corridor

    run = closed_loop(nav, world, robot, max_t=90.0, events={1.0: block_south_corridor})
    assert run["status"] == "reached", run["reason"]
    assert first_path is not None and first_path[:, 1].max() < 1.0     # first plan went south
    assert nav.stats.replans >= 1
    assert nav.path[:, 1].max() > 2.6                                   # the final plan goes north
    assert run["collisions"] == 0


def test_unreachable_goal_returns_unreachable_and_the_robot_stops():
    world = World.empty(6.0, 3.0).box(2.95, 0.0, 3.05, 3.0).box(2.95, 1.0, 3.05, 2.0, value=False)
    nav = premapped(world, [(1.0, 1.5, 0.0), (2.0, 1.5, 0.0), (4.0, 1.5, 0.0), (5.0, 1.5, 0.0)])
    robot = Unicycle(Pose2D(1.0, 1.5, 0.0))
    nav.set_goal(Pose2D(5.0, 1.5, 0.0))
    # the door gets closed while the robot drives to it
    run = closed_loop(nav, world, robot, max_t=60.0,
                      events={0.5: lambda w: w.box(2.95, 1.0, 3.05, 2.0)})
    assert run["status"] == "unreachable", run["reason"]
    assert "no free connection" in run["reason"]
    last = run["commands"][-1]
    assert last.v == 0.0 and last.w == 0.0
    assert nav.step(robot.pose, run["t"] + 1.0).v == 0.0     # and keeps stopping
    assert run["collisions"] == 0


def test_goal_in_obstacle_outside_map_and_nan_pose_are_refused_clearly():
    world = loop_world()
    nav = premapped(world, [(0.6, 0.5, 0.0), (3.0, 0.5, 0.0)])
    with pytest.raises(NavigationError, match=r"goal \(3.00, 0.90\) is inside an obstacle: clearance 0.05 m is less than the 0.28 m"):
        nav.set_goal((3.0, 0.9, 0.0))
    with pytest.raises(NavigationError, match=r"goal \(2.00, 0.05\) is inside an obstacle"):
        nav.set_goal((2.0, 0.05, 0.0))
    with pytest.raises(NavigationError, match="outside the map"):
        nav.set_goal((40.0, 0.5, 0.0))
    with pytest.raises(NavigationError, match="goal must be finite"):
        nav.set_goal((math.nan, 0.5, 0.0))
    nav.set_goal((3.0, 0.5, 0.0))
    with pytest.raises(NavigationError, match="Pose2D.x must be a finite number"):
        nav.step(Pose2D(math.nan, 0.5, 0.0), 0.0)


def test_start_inside_inflation_is_backed_out_before_planning():
    world = World.empty(4.0, 3.0)
    nav = premapped(world, [(1.0, 1.5, 0.0), (3.0, 1.5, 0.0)])
    robot = Unicycle(Pose2D(0.3, 1.5, math.pi))   # 0.025 m clear of the wall, facing it
    nav.observe_scan(world.scan(robot.pose), robot.pose)
    nav.set_goal(Pose2D(3.0, 1.5, 0.0))
    run = closed_loop(nav, world, robot, max_t=40.0)
    assert run["status"] == "reached", run["reason"]
    assert nav.stats.escapes >= 1
    assert run["collisions"] == 0


def test_low_obstacle_seen_only_by_the_depth_camera_is_driven_around():
    def drive(camera: bool):
        world = World.empty(7.0, 3.0).low_box(3.3, 1.1, 3.7, 1.9)   # a footstool under the LiDAR plane
        nav = premapped(world, [(0.6, 1.5, 0.0), (3.5, 0.4, 0.0), (6.4, 1.5, 0.0)])
        robot = Unicycle(Pose2D(0.6, 1.5, 0.0))
        nav.set_goal(Pose2D(6.4, 1.5, 0.0))
        return nav, closed_loop(nav, world, robot, max_t=60.0, camera=camera)

    blind_nav, blind = drive(camera=False)
    assert blind["collisions"] > 0          # LiDAR alone drives straight through the stool
    nav, run = drive(camera=True)
    assert run["status"] == "reached", run["reason"]
    assert run["collisions"] == 0
    assert nav.map.cost_grid().blocked_at(np.array([3.5, 1.5]))


def test_a_gap_only_the_safety_margin_closes_is_squeezed_through_and_back():
    """A 0.6 m door (0.25 m clearance at its centre on the scanned map): closed on the plain inflation (radius 0.225 + margin 0.05), open on the
    robot radius alone. The navigator squeezes through it, and back out again from the far side."""
    world = World.empty(6.0, 3.0).box(2.95, 0.0, 3.05, 3.0).box(2.95, 1.2, 3.05, 1.8, value=False)
    nav = premapped(world, [(1.0, 1.5, 0.0), (2.0, 1.5, 0.0), (4.0, 1.5, 0.0), (5.0, 1.5, 0.0)])
    nav = Navigator(NavigatorConfig(squeeze_margin_m=0.0), nav.map)
    assert nav.planner.plan(nav.map.cost_grid(), np.array([1.0, 1.5]), np.array([5.0, 1.5])).status == "unreachable"
    robot = Unicycle(Pose2D(1.0, 1.5, 0.0))
    nav.set_goal(Pose2D(5.0, 1.5, 0.0))
    run = closed_loop(nav, world, robot, max_t=90.0)
    assert run["status"] == "reached", run["reason"]
    assert nav.stats.squeezes == 1 and run["collisions"] == 0
    nav.set_goal(Pose2D(1.0, 1.5, math.pi))  # and back again
    run = closed_loop(nav, world, robot, max_t=90.0)
    assert run["status"] == "reached", run["reason"]
    assert nav.stats.squeezes == 2 and run["collisions"] == 0
    # Without squeezing, the plain grid has no connection, but the robot has now stood in the
    # door: the plan goes through those cells, open down to its bare radius.
    strict = Navigator(replace(nav.config, squeeze_margin_m=None), nav.map)
    strict.set_goal(Pose2D(5.0, 1.5, 0.0))
    run = closed_loop(strict, world, Unicycle(Pose2D(1.0, 1.5, 0.0)), max_t=90.0)
    assert run["status"] == "reached" and run["collisions"] == 0, run["reason"]
    assert strict.stats.relaxed_plans == 1 and strict.stats.squeezes == 0


def test_without_auto_squeeze_only_a_goal_set_to_squeeze_goes_through_the_gap():
    """auto_squeeze=False (the runner's object approaches): the same door stays closed to an
    ordinary goal, which ends unreachable, and opens to one set with squeeze=True."""
    world = World.empty(6.0, 3.0).box(2.95, 0.0, 3.05, 3.0).box(2.95, 1.2, 3.05, 1.8, value=False)
    mapped = premapped(world, [(1.0, 1.5, 0.0), (2.0, 1.5, 0.0), (4.0, 1.5, 0.0), (5.0, 1.5, 0.0)])
    nav = Navigator(NavigatorConfig(squeeze_margin_m=0.0, auto_squeeze=False), mapped.map)
    robot = Unicycle(Pose2D(1.0, 1.5, 0.0))
    nav.set_goal(Pose2D(5.0, 1.5, 0.0))
    run = closed_loop(nav, world, robot, max_t=30.0)
    assert run["status"] == "unreachable" and nav.stats.squeezes == 0, run["reason"]
    nav.set_goal(Pose2D(5.0, 1.5, 0.0), squeeze=True)
    run = closed_loop(nav, world, robot, max_t=90.0)
    assert run["status"] == "reached" and run["collisions"] == 0, run["reason"]


def test_a_door_driven_through_stays_open_when_a_later_scan_narrows_it():
    """dynamic/203: a 0.7 m door is open on the plain inflation by one cell; a later scan adds a
    wall cell and, without the traversed layer, cuts the rooms apart for a whole query."""
    def run(traversed_margin_m):
        world = World.empty(6.0, 3.0).box(2.95, 0.0, 3.05, 3.0).box(2.95, 1.15, 3.05, 1.85, value=False)
        cfg = NavigatorConfig(occupancy=OccupancyConfig(traversed_margin_m=traversed_margin_m))
        nav = Navigator(cfg, start_xy=(1.0, 1.5))
        for p in [(1.0, 1.5, 0.0), (2.0, 1.5, 0.0), (4.0, 1.5, 0.0), (5.0, 1.5, 0.0)]:
            nav.observe_scan(world.scan(Pose2D(*p), n_rays=360), Pose2D(*p))
        robot = Unicycle(Pose2D(1.0, 1.5, 0.0))
        nav.set_goal(Pose2D(5.0, 1.5, 0.0))
        assert closed_loop(nav, world, robot, max_t=90.0)["status"] == "reached"
        world.box(2.95, 1.15, 3.05, 1.25)  # the door's post, 10 cm wider than scanned before
        for _ in range(5):
            nav.observe_scan(world.scan(Pose2D(3.5, 1.5, math.pi), n_rays=720), Pose2D(3.5, 1.5, math.pi))
        door = np.array([[3.0, y] for y in np.arange(1.2, 1.85, 0.05)])
        assert nav.map.cost_grid().blocked_at(door).all()  # the plain grid is cut at the door
        nav.set_goal(Pose2D(1.0, 1.5, math.pi))
        return closed_loop(nav, world, robot, max_t=90.0)

    back = run(0.0)
    assert back["status"] == "reached", back["reason"]
    assert back["collisions"] == 0
    assert run(None)["status"] == "unreachable"
