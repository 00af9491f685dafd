import math

import numpy as np

from navigation.follower import BLOCKED, RECOVERING, REACHED, ROTATING, STUCK, FollowerConfig, PathFollower
from navigation.types import Pose2D
from tests.navigation.synthetic import Unicycle, World

DT = 0.05


def drive(follower, robot, grid=None, max_t=60.0, moves=True):
    t, statuses = 0.0, []
    while t < max_t:
        cmd = follower.step(robot.pose, t, grid)
        statuses.append(cmd.status)
        if cmd.done:
            return cmd, statuses, t
        if moves:
            robot.step(cmd.v, cmd.w, DT)
        t += DT
    return cmd, statuses, t


def test_follower_drives_a_unicycle_along_an_s_path_to_tolerance():
    s = np.linspace(0, 1, 60)
    path = np.stack([0.5 + 4.0 * s, 1.5 + 0.8 * np.sin(2 * math.pi * s)], axis=1)
    robot = Unicycle(Pose2D(0.5, 1.5, math.pi))            # facing away: must turn in place first
    follower = PathFollower(FollowerConfig())
    follower.set_path(path, goal_yaw=math.pi / 2)
    grid = World.empty(6.0, 3.0).truth_cost_grid()
    cmd, statuses, t = drive(follower, robot, grid)
    assert cmd.status == REACHED, cmd
    assert statuses[0] == ROTATING
    assert robot.pose.distance_to(Pose2D(*path[-1])) <= follower.config.goal_xy_tol_m + 0.02
    assert abs(math.remainder(robot.pose.yaw - math.pi / 2, 2 * math.pi)) <= follower.config.goal_yaw_tol_rad
    # tracked the path: never far from it
    trace = np.array([[p.x, p.y] for p in robot.trace])
    dev = np.min(np.linalg.norm(trace[:, None] - path[None], axis=2), axis=1)
    assert dev.max() < 0.25
    assert t < 30.0


def test_newly_occupied_cells_on_the_path_report_blocked():
    world = World.empty(6.0, 3.0)
    follower = PathFollower()
    follower.set_path(np.array([[0.5, 1.5], [5.5, 1.5]]))
    assert follower.step(Pose2D(0.5, 1.5, 0.0), 0.0, world.truth_cost_grid()).status != BLOCKED
    world.box(2.0, 1.2, 2.3, 1.8)   # an object moved onto the path
    cmd = follower.step(Pose2D(0.5, 1.5, 0.0), 0.1, world.truth_cost_grid())
    assert cmd.status == BLOCKED and cmd.v == 0.0 and cmd.w == 0.0


def test_no_progress_triggers_recovery_then_stuck():
    cfg = FollowerConfig(stuck_window_s=1.0, max_recoveries=1)
    follower = PathFollower(cfg)
    follower.set_path(np.array([[0.5, 1.5], [5.5, 1.5]]))
    robot = Unicycle(Pose2D(0.5, 1.5, 0.0))
    grid = World.empty(6.0, 3.0).truth_cost_grid()
    cmd, statuses, _ = drive(follower, robot, grid, max_t=20.0, moves=False)   # wheels spin, no motion
    assert RECOVERING in statuses
    assert cmd.status == STUCK and "no progress" in cmd.reason
    assert cmd.v == 0.0 and cmd.w == 0.0


def test_no_progress_near_the_goal_turns_to_its_heading_and_arrives():
    """Translation blocked 0.18 m short of the goal (a slow creep, a wheel on a flat object):
    close enough, so the follower turns to the goal heading and reports reached, not stuck."""
    cfg = FollowerConfig(stuck_window_s=1.0)
    follower = PathFollower(cfg)
    follower.set_path(np.array([[0.5, 1.5], [1.0, 1.5], [1.48, 1.5]]), goal_yaw=math.pi / 2)
    robot = Unicycle(Pose2D(1.3, 1.5, 0.0))
    grid = World.empty(6.0, 3.0).truth_cost_grid()
    t, statuses = 0.0, []
    while t < 20.0:
        cmd = follower.step(robot.pose, t, grid)
        statuses.append(cmd.status)
        if cmd.done:
            break
        robot.step(0.0, cmd.w, DT)  # the wheels turn the robot but cannot move it forward
        t += DT
    assert cmd.status == REACHED and RECOVERING not in statuses
    assert abs(math.remainder(robot.pose.yaw - math.pi / 2, 2 * math.pi)) <= cfg.goal_yaw_tol_rad
    # Far from the goal the same stall is still a recovery, then stuck.
    far = PathFollower(cfg)
    far.set_path(np.array([[0.5, 1.5], [1.0, 1.5], [1.48, 1.5]]), goal_yaw=math.pi / 2)
    cmd, statuses, _ = drive(far, Unicycle(Pose2D(0.6, 1.5, 0.0)), grid, max_t=30.0, moves=False)
    assert RECOVERING in statuses and cmd.status == STUCK


def test_arriving_with_the_heading_far_off_turns_instead_of_declaring_stuck():
    """The final rotation measures progress in heading, the drive in path length: arriving
    0.1 m from the goal, the last seconds of the drive must not count as a rotation without
    progress (in studio 302 such arrivals ended "stuck" 9.8 cm from the goal)."""
    # A slow approach (beside furniture the follower slows to ~0.1 m/s), and no recovery left
    # to hide a stall.
    cfg = FollowerConfig(max_recoveries=0, v_max=0.12)
    follower = PathFollower(cfg)
    follower.set_path(np.array([[0.5, 1.5], [1.5, 1.5], [2.5, 1.5]]), goal_yaw=math.pi)
    robot = Unicycle(Pose2D(0.5, 1.5, 0.0))
    cmd, statuses, _ = drive(follower, robot, World.empty(6.0, 3.0).truth_cost_grid())
    assert cmd.status == REACHED, cmd
    assert abs(math.remainder(robot.pose.yaw - math.pi, 2 * math.pi)) <= cfg.goal_yaw_tol_rad
