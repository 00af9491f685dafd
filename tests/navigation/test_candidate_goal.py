import math
from dataclasses import replace

import numpy as np
import pytest

from navigation.candidate_goal import candidate_goal, closer_camera_pose
from navigation.errors import NavigationError
from navigation.types import Pose2D
from tests.navigation.synthetic import World


def room() -> World:
    # 6 x 4 m, a table-sized block in the middle and a sealed closet at the right end
    return World.empty(6.0, 4.0).box(2.5, 1.5, 3.5, 2.5).box(5.0, 0.0, 5.1, 4.0)


def test_free_reachable_candidate_pose_is_kept_and_faces_the_point():
    grid = room().truth_cost_grid()
    result = candidate_goal(grid, Pose2D(1.0, 2.0, 0.0), robot_xy=(0.6, 0.6), look_at_xy=(2.4, 2.0))
    assert result.pose is not None and result.moved_m == 0.0
    assert result.pose.yaw == pytest.approx(0.0, abs=1e-9)


def test_blocked_candidate_pose_moves_to_a_nearby_free_pose_looking_at_the_same_place():
    grid = room().truth_cost_grid()
    cam = Pose2D(2.4, 2.0, 0.0)          # camera pose recorded right against the block
    target = (2.55, 2.0)                 # an object on the block's edge
    result = candidate_goal(grid, cam, robot_xy=(0.6, 0.6), look_at_xy=target)
    pose = result.pose
    assert pose is not None and 0 < result.moved_m <= 0.6
    assert not grid.blocked_at(pose.xy[None])[0]
    bearing = math.atan2(target[1] - pose.y, target[0] - pose.x)
    assert abs(math.remainder(pose.yaw - bearing, 2 * math.pi)) < 1e-9


def test_candidate_behind_a_wall_is_reported_without_a_pose():
    grid = room().truth_cost_grid()
    result = candidate_goal(grid, Pose2D(5.5, 2.0, math.pi), robot_xy=(0.6, 0.6), look_at_xy=(5.6, 1.0))
    assert result.pose is None and "reachable" in result.reason
    with pytest.raises(NavigationError, match="camera_pose must be finite"):
        candidate_goal(grid, (math.nan, 1.0, 0.0), robot_xy=(0.6, 0.6))


def test_nearest_reachable_pose_stops_as_near_as_the_robots_free_space_allows():
    from navigation.candidate_goal import nearest_reachable_pose

    grid = room().truth_cost_grid()
    target = (5.5, 2.0)  # inside the sealed closet: never reachable, but the wall side is near
    pose = nearest_reachable_pose(grid, (0.6, 0.6), target, min_distance_m=0.45)
    assert pose is not None and pose.x < 5.0  # on the robot's side of the closet wall
    assert math.hypot(pose.x - target[0], pose.y - target[1]) < 1.0
    assert pose.yaw == pytest.approx(math.atan2(target[1] - pose.y, target[0] - pose.x))
    # every free cell of the robot's side lies beyond min_distance: none
    assert nearest_reachable_pose(grid, (0.6, 0.6), target, min_distance_m=50.0) is None


def test_a_far_view_moves_to_the_stand_off_distance_facing_the_target_and_a_near_one_stays():
    cam = Pose2D(0.0, 0.0, 0.3)
    closer = closer_camera_pose(cam, (-3.0, -4.0), within_m=2.5, stand_off_m=1.5)  # 5 m away
    assert math.hypot(closer.x + 3.0, closer.y + 4.0) == pytest.approx(1.5)
    assert (closer.x, closer.y) == pytest.approx((-0.6 * 3.5, -0.8 * 3.5))  # on the line of sight
    assert closer.yaw == pytest.approx(math.atan2(-4.0, -3.0))
    assert closer_camera_pose(cam, (1.0, 2.0), within_m=2.5, stand_off_m=1.5) is cam  # 2.24 m: kept
    with pytest.raises(NavigationError, match="stand_off_m < within_m"):
        closer_camera_pose(cam, (9.0, 0.0), within_m=1.0, stand_off_m=1.5)


def test_a_room_cut_off_only_by_the_margin_at_a_door_the_robot_stood_in_is_reachable():
    """The plain grid is cut at a 0.6 m door (0.25 m clearance, radius + margin 0.275); the
    robot has stood in it, so the pose beyond counts as reachable (the navigator plans through
    such cells), while the pose itself must be free on the plain grid."""
    world = World.empty(6.0, 3.0).box(2.95, 0.0, 3.05, 3.0).box(2.95, 1.2, 3.05, 1.8, value=False)
    grid = world.truth_cost_grid()
    iy, ix = grid.world_to_cell(np.array([[3.0, y] for y in np.arange(1.25, 1.8, 0.05)]))
    assert grid.blocked[iy, ix].all()
    cam, target = Pose2D(4.5, 1.5, 0.0), (5.2, 1.5)
    assert candidate_goal(grid, cam, robot_xy=(1.0, 1.5), look_at_xy=target).pose is None
    traversed = np.zeros(grid.shape, dtype=bool)
    ty, tx = grid.world_to_cell(np.array([[x, y] for x in np.arange(1.0, 5.0, 0.05) for y in (1.45, 1.5, 1.55)]))
    traversed[ty, tx] = True  # the band the robot drove along, through the door
    walked = replace(grid, traversed=traversed, traversed_inflation_m=0.225)
    pose = candidate_goal(walked, cam, robot_xy=(1.0, 1.5), look_at_xy=target).pose
    assert pose is not None and pose.x > 3.3 and not grid.blocked_at(pose.xy[None])[0]
