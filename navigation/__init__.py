"""Occupancy mapping, OMPL planning, path following and exploration on grids and poses.

Public entry points (navigation never imports robot_sim; scenarios adapts the robot's types):
- types: Pose2D, Scan, DepthPoints
- occupancy: OccupancyConfig, OccupancyMap (integrate_scan, integrate_depth, cost_grid, camera_seen)
- grid: CostGrid (the inflated planning snapshot), build_cost_grid, grid searches
- planning: PlannerConfig, Planner.plan -> PlanResult, PLANNERS (name -> OMPL planner), goal_problem
- follower: FollowerConfig, PathFollower.step -> FollowCommand
- navigator: NavigatorConfig, Navigator (observe_scan / observe_depth / set_goal / step -> NavCommand)
- exploration: FrontierExplorer, CameraCoverageExplorer, WaypointExplorer, ExplorationSession
- candidate_goal: candidate_goal(grid, camera_pose, robot_xy, look_at_xy) -> CandidateGoal
- bench: bench_planner(grids, ...) -> figures dict
"""
