import math

import numpy as np
import pytest

from navigation.errors import NavigationError
from navigation.grid import FREE, OCCUPIED, UNKNOWN
from navigation.occupancy import OccupancyConfig, OccupancyMap, render_map_rgb
from navigation.types import DepthPoints, Pose2D, Scan
from tests.navigation.synthetic import World


def test_scan_in_synthetic_room_marks_walls_free_and_unknown_apart():
    world = World.empty(6.0, 4.0).box(2.8, 1.5, 3.2, 2.5)  # a pillar in the middle
    omap = OccupancyMap(OccupancyConfig(initial_half_size_m=1.0), center_xy=(1.0, 2.0))
    pose = Pose2D(1.0, 2.0, 0.3)
    omap.integrate_scan(world.scan(pose, n_rays=360), pose)
    grid = omap.cost_grid()
    # the grid grew to hold the whole room (it started 2 x 2 m)
    xmin, ymin, xmax, ymax = grid.extent
    assert xmin <= 0.0 and ymin <= 0.0 and xmax >= 5.9 and ymax >= 3.9
    def state_at(x, y):
        iy, ix = grid.world_to_cell(np.array([x, y]))
        return grid.state[iy, ix]
    assert state_at(2.0, 2.0) == FREE
    assert state_at(2.82, 2.0) == OCCUPIED          # pillar face towards the robot
    assert state_at(0.02, 2.0) == OCCUPIED          # left wall
    assert state_at(4.5, 2.0) == UNKNOWN            # shadow behind the pillar
    assert state_at(-1.0, 2.0) == UNKNOWN           # outside the room
    # inflation: a free cell 0.15 m from the pillar is blocked, one 0.6 m away is not
    assert grid.blocked_at(np.array([2.65, 2.0])) and not grid.blocked_at(np.array([2.2, 2.0]))
    # unknown blocks, unknown and outside count as blocked
    assert grid.blocked_at(np.array([4.5, 2.0]))
    img = render_map_rgb(grid, path_xy=np.array([[1.0, 2.0], [2.0, 2.0]]))
    assert img.shape == grid.shape + (3,) and img.dtype == np.uint8


def test_moved_obstacle_is_cleared_by_later_scans():
    world = World.empty(4.0, 4.0).box(2.5, 1.8, 2.9, 2.2)
    omap = OccupancyMap(center_xy=(1.0, 2.0))
    pose = Pose2D(1.0, 2.0, 0.0)
    omap.integrate_scan(world.scan(pose), pose)
    probe = np.array([2.52, 2.0])
    assert omap.cost_grid().state[omap.cost_grid().world_to_cell(probe)] == OCCUPIED
    world.box(2.5, 1.8, 2.9, 2.2, value=False)
    for _ in range(15):
        omap.integrate_scan(world.scan(pose), pose)
    assert omap.cost_grid().state[omap.cost_grid().world_to_cell(probe)] == FREE


def test_depth_points_mark_low_obstacles_that_lidar_misses_and_floor_clears_them():
    world = World.empty(4.0, 4.0)
    omap = OccupancyMap(center_xy=(1.0, 2.0))
    pose = Pose2D(1.0, 2.0, 0.0)
    scan = world.scan(pose)
    omap.integrate_scan(scan, pose)
    leg = np.array([[2.0, 2.0, z] for z in np.linspace(0.05, 0.4, 8)])  # a chair leg
    high = np.array([[2.5, 1.0, 1.8]])                                   # above the robot: ignored
    floor = np.array([[1.5, 2.0, 0.0]])
    frame = DepthPoints(np.vstack([leg, high, floor]), camera_xyz=(1.0, 2.0, 0.8))
    omap.integrate_depth(frame)
    grid = omap.cost_grid()
    assert grid.state[grid.world_to_cell(np.array([2.0, 2.0]))] == FREE   # one frame is not enough
    omap.integrate_depth(frame)
    for _ in range(3):  # the LiDAR plane passes over the chair and keeps clearing its layer
        omap.integrate_scan(scan, pose)
    grid = omap.cost_grid()
    assert grid.state[grid.world_to_cell(np.array([2.0, 2.0]))] == OCCUPIED
    assert grid.state[grid.world_to_cell(np.array([2.5, 1.0]))] == FREE
    # the chair is removed: the camera now sees the floor there
    for _ in range(6):
        omap.integrate_depth(DepthPoints(np.array([[2.0, 2.0, 0.0]]), camera_xyz=(1.0, 2.0, 0.8)))
    grid = omap.cost_grid()
    assert grid.state[grid.world_to_cell(np.array([2.0, 2.0]))] == FREE


def test_bad_inputs_are_refused_with_the_field_named():
    omap = OccupancyMap()
    scan = Scan(angles=[0.0], ranges=[1.0], range_max=5.0)
    with pytest.raises(NavigationError, match="base_pose must be finite"):
        omap.integrate_scan(scan, (math.nan, 0.0, 0.0))
    with pytest.raises(NavigationError, match="Scan.angles"):
        Scan(angles=[0.0, 1.0], ranges=[1.0], range_max=5.0)
    with pytest.raises(NavigationError, match="DepthPoints.points_world"):
        DepthPoints(np.zeros((3, 2)), camera_xyz=(0, 0, 1))
    with pytest.raises(NavigationError, match="max_size_m"):
        OccupancyMap(OccupancyConfig(max_size_m=20.0)).integrate_scan(scan, (500.0, 0.0, 0.0))


def test_camera_seen_since_counts_only_later_depth_frames_and_survives_growth():
    omap = OccupancyMap(OccupancyConfig(initial_half_size_m=1.0), center_xy=(0.0, 0.0))
    first = DepthPoints(np.array([[0.5, 0.0, 0.0]]), camera_xyz=(0.0, 0.0, 0.8))
    omap.integrate_depth(first)
    mark = omap.depth_frames
    # the second frame lies outside the map: the arrays grow, and the first frame's cell keeps its frame number
    second = DepthPoints(np.array([[3.0, 0.0, 0.0]]), camera_xyz=(2.0, 0.0, 0.8))
    omap.integrate_depth(second)
    old_cell = omap.cost_grid().world_to_cell(np.array([0.5, 0.0]))
    new_cell = omap.cost_grid().world_to_cell(np.array([3.0, 0.0]))
    assert omap.camera_seen[old_cell] and omap.camera_seen[new_cell]
    since = omap.camera_seen_since(mark)
    assert not since[old_cell] and since[new_cell]
    assert omap.camera_seen.sum() == 2 and since.sum() == 1


def test_cells_the_robot_stood_on_open_to_its_bare_radius_on_the_relaxed_grid_and_survive_growth():
    world = World.empty(4.0, 3.0)
    omap = OccupancyMap(OccupancyConfig(initial_half_size_m=1.0), center_xy=(1.0, 1.5))
    pose = Pose2D(1.0, 0.32, 0.0)  # 0.25 m clearance to the south wall: inside radius + margin, outside the radius
    omap.integrate_scan(world.scan(pose, n_rays=360), pose)
    grid = omap.cost_grid()
    stood, beside = np.array([1.0, 0.32]), np.array([1.3, 0.32])  # beside: as near the wall, never stood on
    assert grid.blocked_at(stood) and grid.blocked_at(beside)  # the plain grid is as before
    relaxed = grid.relaxed()
    assert not relaxed.blocked_at(stood) and relaxed.blocked_at(beside)
    assert relaxed.relaxed() is relaxed and relaxed.traversed is None
    wide = grid.with_inflation(0.4).relaxed()  # a wider inflation keeps the layer
    assert not wide.blocked_at(stood) and wide.blocked_at(beside)
    # growing the map keeps the layer aligned with its cells
    far = Pose2D(3.5, 2.5, 0.0)
    omap.integrate_scan(world.scan(far, n_rays=360), far)
    assert not omap.cost_grid().relaxed().blocked_at(stood) and omap.cost_grid().relaxed().blocked_at(beside)
    # off: no layer, the relaxed grid is the plain one
    plain = OccupancyMap(OccupancyConfig(initial_half_size_m=1.0, traversed_margin_m=None), center_xy=(1.0, 1.5))
    plain.integrate_scan(world.scan(pose, n_rays=360), pose)
    assert plain.cost_grid().traversed is None and plain.cost_grid().relaxed().blocked_at(stood)
    with pytest.raises(NavigationError, match="traversed_margin_m"):
        OccupancyConfig(traversed_margin_m=0.1)
