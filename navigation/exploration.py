"""Frontier exploration (free cells next to unknown, clustered, scored by gain against path
cost) and a scripted-waypoints mode behind the same `next_goal` interface."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from navigation.candidate_goal import CandidateGoalConfig, candidate_goal
from navigation.errors import NavigationError
from navigation.grid import FREE, UNKNOWN, CostGrid, free_components, geodesic_distance, nearest_unblocked_cell
from navigation.planning import goal_problem
from navigation.types import Pose2D, as_pose

_CROSS = ndimage.generate_binary_structure(2, 1)
_SQUARE = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class ExplorationConfig:
    min_frontier_cells: int = 5          # smaller clusters are map noise
    gain_weight: float = 1.0             # score per metre of frontier...
    gain_cap_m: float = 3.0              # ...counted up to this length
    distance_weight: float = 1.0         # score lost per metre of path
    min_goal_distance_m: float = 0.25    # a goal under the robot reveals nothing
    failed_radius_m: float = 0.4         # goals near a failed one are skipped
    revealed_radius_m: float = 0.3       # a goal is spent when no frontier is this close
    goal_extra_clearance_m: float = 0.1  # prefer goal cells this much clearer than the inflation

    def __post_init__(self) -> None:
        if self.min_frontier_cells < 1:
            raise NavigationError("ExplorationConfig.min_frontier_cells must be >= 1")


@dataclass(frozen=True)
class Frontier:
    cells: np.ndarray            # (K, 2) cell indices (iy, ix)
    size_m: float
    centroid_xy: np.ndarray
    goal_xy: np.ndarray          # reachable, unblocked frontier cell nearest the robot by path
    path_m: float
    score: float


def _search_start(grid: CostGrid, robot_xy) -> tuple[int, int]:
    """The robot's cell, or the nearest free one when it stands in inflation (the navigator
    backs it out there first)."""
    robot_xy = np.asarray(robot_xy, dtype=float)
    start = grid.world_to_cell(robot_xy)
    if not grid.inside(*start):
        raise NavigationError(f"robot ({robot_xy[0]:.2f}, {robot_xy[1]:.2f}) is outside the map")
    if grid.blocked[start]:
        return nearest_unblocked_cell(grid, start) or start
    return start


def frontier_mask(grid: CostGrid) -> np.ndarray:
    """Known-free cells with an unknown 4-neighbour."""
    unknown = grid.state == UNKNOWN
    return (grid.state == FREE) & ndimage.binary_dilation(unknown, structure=_CROSS)


def find_frontiers(grid: CostGrid, robot_xy, config: ExplorationConfig | None = None,
                   failed_xy: list[np.ndarray] | None = None) -> list[Frontier]:
    """Frontier clusters reachable from the robot, best score first."""
    cfg = config or ExplorationConfig()
    robot_xy = np.asarray(robot_xy, dtype=float)
    mask = frontier_mask(grid)
    labels, n = ndimage.label(mask, structure=_SQUARE)
    if n == 0:
        return []
    start = _search_start(grid, robot_xy)
    component = free_components(grid)
    reach_label = component[start]
    dist = geodesic_distance(grid, start)
    failed = np.array(failed_xy, dtype=float).reshape(-1, 2) if failed_xy else np.empty((0, 2))
    out = []
    for k in range(1, n + 1):
        cells = np.argwhere(labels == k)
        if len(cells) < cfg.min_frontier_cells:
            continue
        iy, ix = cells[:, 0], cells[:, 1]
        ok = (component[iy, ix] == reach_label) & (reach_label != 0) & np.isfinite(dist[iy, ix])
        if not ok.any():
            continue
        centres = grid.cell_to_world(iy, ix)
        far_enough = np.linalg.norm(centres - robot_xy, axis=1) >= cfg.min_goal_distance_m
        if len(failed):
            near_failed = np.min(np.linalg.norm(centres[:, None] - failed[None], axis=2), axis=1) < cfg.failed_radius_m
            ok &= ~near_failed
        ok &= far_enough
        if not ok.any():
            continue
        roomy = ok & (grid.clearance_m[iy, ix] >= grid.inflation_radius_m + cfg.goal_extra_clearance_m)
        if roomy.any():  # a goal next to unseen space may turn out to touch an obstacle
            ok = roomy
        d = np.where(ok, dist[iy, ix], np.inf)
        best = int(np.argmin(d))
        size_m = len(cells) * grid.resolution
        score = cfg.gain_weight * min(size_m, cfg.gain_cap_m) - cfg.distance_weight * float(d[best])
        out.append(Frontier(cells=cells, size_m=size_m, centroid_xy=centres.mean(axis=0),
                            goal_xy=centres[best], path_m=float(d[best]), score=score))
    out.sort(key=lambda f: -f.score)
    return out


@dataclass
class FrontierExplorer:
    """Picks the next frontier goal; remembers goals that failed so it does not retry them."""

    config: ExplorationConfig = field(default_factory=ExplorationConfig)
    failed: list[np.ndarray] = field(default_factory=list)
    done_reason: str = "no reachable frontier left"
    look_around_before_done: bool = True

    def next_goal(self, grid: CostGrid, robot_pose, camera_seen: np.ndarray | None = None) -> Pose2D | None:
        """None when no reachable frontier is left: exploration is complete."""
        pose = as_pose(robot_pose, "robot_pose")
        frontiers = find_frontiers(grid, pose.xy, self.config, self.failed)
        if not frontiers:
            return None
        f = frontiers[0]
        heading = f.centroid_xy - f.goal_xy
        yaw = math.atan2(heading[1], heading[0]) if np.hypot(*heading) > 1e-6 else pose.yaw
        return Pose2D(float(f.goal_xy[0]), float(f.goal_xy[1]), yaw)

    def goal_spent(self, grid: CostGrid, goal_xy, camera_seen: np.ndarray | None = None) -> bool:
        """The frontier around the goal has been seen already (switch goals early)."""
        mask = frontier_mask(grid)
        r = int(math.ceil(self.config.revealed_radius_m / grid.resolution))
        iy, ix = grid.world_to_cell(np.asarray(goal_xy, dtype=float))
        window = mask[max(0, iy - r): iy + r + 1, max(0, ix - r): ix + r + 1]
        return not window.any()

    def mark_failed(self, goal_xy) -> None:
        self.failed.append(np.asarray(goal_xy, dtype=float))

    def mark_visited(self, goal_xy) -> None:
        """Reached, yet the frontier is still there: standing here again would not help."""
        self.mark_failed(goal_xy)


@dataclass
class WaypointExplorer:
    """Scripted mode: visits the given poses in order (same interface as FrontierExplorer)."""

    waypoints: list[Pose2D]
    index: int = 0
    done_reason: str = "all scripted waypoints handled"
    look_around_before_done: bool = False

    def __post_init__(self) -> None:
        self.waypoints = [as_pose(p, f"waypoints[{i}]") for i, p in enumerate(self.waypoints)]
        if not self.waypoints:
            raise NavigationError("WaypointExplorer needs at least one waypoint")

    def next_goal(self, grid: CostGrid, robot_pose, camera_seen: np.ndarray | None = None) -> Pose2D | None:
        if self.index >= len(self.waypoints):
            return None
        self.index += 1
        return self.waypoints[self.index - 1]

    def goal_spent(self, grid: CostGrid, goal_xy, camera_seen: np.ndarray | None = None) -> bool:
        return False

    def mark_failed(self, goal_xy) -> None:
        """A scripted waypoint that failed is skipped, and the next one follows."""

    def mark_visited(self, goal_xy) -> None:
        """Scripted waypoints are visited once anyway."""


@dataclass(frozen=True)
class CameraCoverageConfig:
    min_unseen_cells: int = 60           # unseen patches smaller than this (0.15 m^2) are ignored
    view_distance_m: float = 2.4         # stand this far from the patch: a downward-pitched camera
                                         # misses the floor close in front (~1.7 m on the D435i mast)
    spent_fraction: float = 0.8          # a patch is done once this share of it has been seen
    min_view_distance_m: float = 1.9     # ...and never closer than this
    view_search_radius_m: float = 1.5    # how far from the ideal viewpoint a free one may be
    max_attempts: int = 2                # visits to a patch before it counts as unseeable
    same_patch_m: float = 0.3            # targets closer than this are the same target
    targets_per_patch: int = 1           # cells of a patch tried as the target when no pose sees the nearest
    target_spacing_m: float = 1.0        # ...this far apart


@dataclass
class CameraCoverageExplorer:
    """LiDAR frontiers first (the map), then free patches the depth camera has not seen yet, so
    that a pre-explore run also gives the memory pictures of every room, not just a map."""

    config: ExplorationConfig = field(default_factory=ExplorationConfig)
    camera: CameraCoverageConfig = field(default_factory=CameraCoverageConfig)
    failed: list[np.ndarray] = field(default_factory=list)
    _frontiers: FrontierExplorer | None = None
    _target_cells: np.ndarray | None = None
    _attempted: list[np.ndarray] = field(default_factory=list)
    done_reason: str = "no reachable frontier and no camera-unseen free patch left"
    look_around_before_done: bool = True

    def __post_init__(self) -> None:
        self._frontiers = FrontierExplorer(self.config, self.failed)

    def next_goal(self, grid: CostGrid, robot_pose, camera_seen: np.ndarray | None = None) -> Pose2D | None:
        goal = self._frontiers.next_goal(grid, robot_pose)
        self._target_cells = None
        if goal is not None or camera_seen is None:
            return goal
        if camera_seen.shape != grid.shape:
            raise NavigationError(f"camera_seen {camera_seen.shape} does not match the grid {grid.shape}")
        pose = as_pose(robot_pose, "robot_pose")
        unseen = (grid.state == FREE) & ~camera_seen
        labels, n = ndimage.label(unseen, structure=_SQUARE)
        if n == 0:
            return None
        sizes = np.bincount(labels.ravel())
        start = _search_start(grid, pose.xy)
        dist = geodesic_distance(grid, start)
        view_cfg = CandidateGoalConfig(max_radius_m=self.camera.view_search_radius_m,
                                       min_view_distance_m=self.camera.min_view_distance_m)
        exhausted = self._exhausted_targets()
        best = None
        for k in np.flatnonzero(sizes >= self.camera.min_unseen_cells):
            if k == 0:
                continue
            cells = np.argwhere(labels == k)
            cells_xy = grid.cell_to_world(cells[:, 0], cells[:, 1])
            # look at the patch's edge nearest the robot: each view then eats into the patch from
            # the near side, so a large patch shrinks view by view instead of being aimed at its
            # (possibly hidden, or outside an L-shaped patch) centre again
            # (cells right around the robot are in the camera's blind zone: skip those)
            # (and targets viewed max_attempts times without success are passed over: the next
            # nearest cell of the patch is tried instead)
            d_robot = np.linalg.norm(cells_xy - pose.xy, axis=1)
            usable = d_robot >= self.camera.min_view_distance_m
            if exhausted is not None and len(exhausted):
                usable &= np.min(np.linalg.norm(cells_xy[:, None] - exhausted[None], axis=2), axis=1) \
                    >= self.camera.same_patch_m
            if not usable.any():
                continue
            view, target = None, None
            for target in self._patch_targets(cells_xy[usable], d_robot[usable]):
                # ideal viewpoint: view_distance short of the target, coming from the robot's side
                away = pose.xy - target
                norm = float(np.hypot(*away))
                direction = away / norm if norm > 1e-6 else np.array([1.0, 0.0])
                ideal = target + self.camera.view_distance_m * direction
                view = candidate_goal(grid, Pose2D(float(ideal[0]), float(ideal[1]), math.atan2(-direction[1], -direction[0])),
                                      robot_xy=pose.xy, look_at_xy=target, config=view_cfg)
                if view.pose is not None:
                    break
            if view is None or view.pose is None:
                continue
            if any(np.hypot(*(f - view.pose.xy)) < self.config.failed_radius_m for f in self.failed):
                continue
            path_m = float(dist[grid.world_to_cell(view.pose.xy)])
            if not math.isfinite(path_m):
                continue
            score = self.config.gain_weight * min(len(cells) * grid.resolution ** 2, self.config.gain_cap_m) \
                - self.config.distance_weight * path_m
            if best is None or score > best[0]:
                best = (score, view.pose, target, cells)
        if best is None:
            return None
        _, goal, target, cells = best
        self._target_cells = cells
        self._attempted.append(target)
        return goal

    def _patch_targets(self, cells_xy: np.ndarray, d_robot: np.ndarray):
        """A patch's cells to aim at, nearest the robot first: its nearest cell, then (with
        targets_per_patch > 1) the nearest ones at least target_spacing_m from those tried, for a
        patch whose nearest cell no free pose sees (behind a wall, when the patch is a whole flat)."""
        tried: list[np.ndarray] = []
        for i in np.argsort(d_robot, kind="stable"):
            if len(tried) >= self.camera.targets_per_patch:
                return
            if any(np.hypot(*(cells_xy[i] - t)) < self.camera.target_spacing_m for t in tried):
                continue
            tried.append(cells_xy[i])
            yield cells_xy[i]

    def _exhausted_targets(self) -> np.ndarray:
        """Targets looked at max_attempts times (within same_patch_m) that stayed unseen."""
        if not self._attempted:
            return np.empty((0, 2))
        pts = np.array(self._attempted)
        counts = (np.linalg.norm(pts[:, None] - pts[None], axis=2) < self.camera.same_patch_m).sum(axis=1)
        return pts[counts >= self.camera.max_attempts]

    def goal_spent(self, grid: CostGrid, goal_xy, camera_seen: np.ndarray | None = None) -> bool:
        if self._target_cells is None:
            return self._frontiers.goal_spent(grid, goal_xy)
        if camera_seen is None or camera_seen.shape != grid.shape:
            return False  # the map grew: cell indices moved; let the navigator finish this goal
        iy, ix = self._target_cells[:, 0], self._target_cells[:, 1]
        return bool(camera_seen[iy, ix].mean() >= self.camera.spent_fraction)

    def mark_failed(self, goal_xy) -> None:
        self.failed.append(np.asarray(goal_xy, dtype=float))

    def mark_visited(self, goal_xy) -> None:
        """A viewpoint reached without seeing the whole patch: the patch's attempt count already
        limits retries; a frontier goal is handled like the frontier explorer does."""
        if self._target_cells is None:
            self._frontiers.mark_visited(goal_xy)


EXPLORERS = {"frontier": FrontierExplorer, "camera": CameraCoverageExplorer, "waypoints": WaypointExplorer}


@dataclass
class ExplorationStats:
    goals: int = 0
    failed_goals: int = 0
    early_switches: int = 0
    skipped: list[tuple[Pose2D, str]] = field(default_factory=list)   # goals refused before driving


class ExplorationSession:
    """Drives a Navigator from goal to goal until the explorer has none left.

    `step` returns the navigator's command, or a stop with status "done" (nothing left to
    explore) or "stuck" (too many goals failed in a row).
    """

    def __init__(self, navigator, explorer=None, reselect_period_s: float = 1.0,
                 max_consecutive_failures: int = 6, use_goal_yaw: bool = False, max_lookarounds: int = 2,
                 seen_since: int | None = None) -> None:
        from navigation.navigator import NavCommand

        self._NavCommand = NavCommand
        self.navigator = navigator
        self.explorer = explorer or FrontierExplorer()
        self.reselect_period_s = reselect_period_s
        self.max_consecutive_failures = max_consecutive_failures
        self.use_goal_yaw = use_goal_yaw    # turn to face the target at each goal (camera coverage)
        self.max_lookarounds = max_lookarounds
        # Count only what the camera saw from depth frame `seen_since` on (OccupancyMap.depth_frames
        # at the time): a second search of a mapped flat, for things that may have moved since.
        self.seen_since = seen_since
        self.lookaround_w = 0.8             # rad/s
        self._lookarounds = 0
        self._look_until = -math.inf
        self.stats = ExplorationStats()
        self.status = "exploring"
        self.reason = ""
        self._goal: Pose2D | None = None
        self._last_check = -math.inf
        self._failures_in_row = 0

    def _seen(self) -> np.ndarray:
        m = self.navigator.map
        return m.camera_seen if self.seen_since is None else m.camera_seen_since(self.seen_since)

    def step(self, pose, t: float):
        nav = self.navigator
        pose = as_pose(pose, "pose")
        if self.status != "exploring":
            return self._NavCommand(0.0, 0.0, self.status, self.reason)
        if self._goal is not None and nav.status in ("reached", "unreachable", "stuck"):
            spent = self.explorer.goal_spent(nav.map.cost_grid(), self._goal.xy, self._seen())
            if nav.status == "reached" or spent:
                self._failures_in_row = 0
                if not spent:  # arrived and still unseen: do not offer the same goal again
                    self.explorer.mark_visited(self._goal.xy)
            elif nav.goal_blocked:
                # a frontier goal that turned out blocked once the unknown beyond it was seen
                # has done its job: progress, not a failure; just never offer it again
                self.explorer.mark_failed(self._goal.xy)
                self._failures_in_row = 0
            else:
                self.stats.failed_goals += 1
                self._failures_in_row += 1
                self.explorer.mark_failed(self._goal.xy)
            self._goal = None
        if self._failures_in_row >= self.max_consecutive_failures:
            self.status, self.reason = "stuck", f"{self._failures_in_row} exploration goals failed in a row ({nav.reason})"
            return self._NavCommand(0.0, 0.0, self.status, self.reason)
        if self._goal is not None and t - self._last_check >= self.reselect_period_s:
            self._last_check = t
            if self.explorer.goal_spent(nav.map.cost_grid(), self._goal.xy, self._seen()):
                self.stats.early_switches += 1
                self._goal = None
        if t < self._look_until:
            return self._NavCommand(0.0, self.lookaround_w, "exploring", "looking around")
        while self._goal is None:
            grid = nav.map.cost_grid()
            goal = self.explorer.next_goal(grid, pose, self._seen())
            if goal is None:
                if (self.explorer.look_around_before_done and self._lookarounds < self.max_lookarounds
                        and frontier_mask(grid).any()):
                    # unknown space is left but cannot be reached on this map (a doorway may look
                    # narrower than it is): turn once on the spot to look again before giving up
                    self._lookarounds += 1
                    self._look_until = t + 2 * math.pi / self.lookaround_w
                    nav.cancel()
                    return self._NavCommand(0.0, self.lookaround_w, "exploring", "looking around")
                nav.cancel()
                self.status, self.reason = "done", self.explorer.done_reason
                return self._NavCommand(0.0, 0.0, self.status, self.reason)
            problem = goal_problem(grid, goal.x, goal.y)
            if problem:  # e.g. a scripted waypoint in a room not mapped yet: skipped, and said so
                self.stats.skipped.append((goal, problem))
                self.explorer.mark_failed(goal.xy)
                continue
            self.stats.goals += 1
            self._goal = goal
            self._last_check = t
            nav.set_goal(goal, use_yaw=self.use_goal_yaw)
        return nav.step(pose, t)
