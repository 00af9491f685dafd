"""Per-query metrics as small measure objects with declared dependencies (habitat-lab style).

Each measure is reset at the start of a query with the ground truth needed to score it, updated
on every control step with the robot's TRUE pose (scoring only; the robot never sees it), and
finalised when the query ends. `MeasureSet` orders measures so that each runs after the measures it
depends on (Success after GoalError and RobotToTarget, SPL after Success and the path lengths).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

AABB = tuple[tuple[float, float, float], tuple[float, float, float]]


def point_to_aabb(point: Sequence[float], aabb: AABB, dims: int = 3) -> float:
    lo, hi = np.asarray(aabb[0][:dims]), np.asarray(aabb[1][:dims])
    p = np.asarray(point[:dims], dtype=float)
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi))))


@dataclass
class QueryTruth:
    """Ground truth for one query, fixed at its start (and updated if an event moves the target)."""

    target_aabbs: list[AABB]
    start_xy: tuple[float, float]
    shortest_path_m: float  # geodesic from start to the nearest pose within the success radius
    relocated: bool  # the target was moved / added after exploration


@dataclass
class QueryOutcome:
    """What the robot produced: its 3D goal (None if it gave up) and how it got there."""

    goal_xyz: tuple[float, float, float] | None = None
    final_xy: tuple[float, float] | None = None
    final_est_xy: tuple[float, float] | None = None  # where the robot believes it stopped (odometry)
    stopped: bool = False
    time_s: float = 0.0
    candidates_visited: int = 0
    memory_bytes: int = 0
    perception_fps: float = 0.0
    reason: str = ""


class Measure:
    name: str = ""
    depends_on: tuple[str, ...] = ()

    def reset(self, truth: QueryTruth) -> None:
        self.value: float | None = None
        self.truth = truth

    def update(self, true_xy: tuple[float, float]) -> None:
        """Called every control step; most measures only need the end."""

    def finish(self, outcome: QueryOutcome, done: dict[str, float | None]) -> None:
        raise NotImplementedError


class PathLength(Measure):
    name = "path_length_m"

    def reset(self, truth):
        super().reset(truth)
        self._last = truth.start_xy
        self._total = 0.0

    def update(self, true_xy):
        self._total += math.dist(self._last, true_xy)
        self._last = true_xy

    def finish(self, outcome, done):
        self.value = self._total


class ShortestPath(Measure):
    name = "shortest_path_m"

    def finish(self, outcome, done):
        self.value = self.truth.shortest_path_m


class GoalError(Measure):
    """Distance of the reported 3D goal from the nearest target instance's AABB (0 inside it)."""

    name = "goal_error_m"

    def finish(self, outcome, done):
        if outcome.goal_xyz is None or not self.truth.target_aabbs:
            self.value = None
        else:
            self.value = min(point_to_aabb(outcome.goal_xyz, a) for a in self.truth.target_aabbs)


class RobotToTarget(Measure):
    name = "robot_to_target_m"

    def finish(self, outcome, done):
        if outcome.final_xy is None or not self.truth.target_aabbs:
            self.value = None
        else:
            self.value = min(point_to_aabb(outcome.final_xy, a, dims=2) for a in self.truth.target_aabbs)


class Success(Measure):
    name = "success"
    depends_on = ("goal_error_m", "robot_to_target_m")

    def __init__(self, goal_tolerance_m: float = 0.5, robot_tolerance_m: float = 1.5):
        self.goal_tolerance_m = goal_tolerance_m
        self.robot_tolerance_m = robot_tolerance_m

    def finish(self, outcome, done):
        g, r = done["goal_error_m"], done["robot_to_target_m"]
        ok = outcome.stopped and g is not None and r is not None and g <= self.goal_tolerance_m and r <= self.robot_tolerance_m
        self.value = 1.0 if ok else 0.0


class SPL(Measure):
    """Success weighted by (shortest path / max(shortest, travelled)), Anderson et al. 2018."""

    name = "spl"
    depends_on = ("success", "path_length_m", "shortest_path_m")

    def finish(self, outcome, done):
        s, p, l = done["success"], done["path_length_m"], done["shortest_path_m"]
        if not s or l is None or not math.isfinite(l):
            self.value = 0.0
        else:
            self.value = float(s * l / max(l, p, 1e-9))


class _FromOutcome(Measure):
    attribute = ""

    def finish(self, outcome, done):
        self.value = float(getattr(outcome, self.attribute))


class TimeToGoal(_FromOutcome):
    name, attribute = "time_s", "time_s"


class CandidatesVisited(_FromOutcome):
    name, attribute = "candidates_visited", "candidates_visited"


class PerceptionFPS(_FromOutcome):
    name, attribute = "perception_fps", "perception_fps"


class PoseError(Measure):
    """How far the robot's pose estimate is from the truth when the query ends: a lost LiDAR
    odometry corrupts the map, and every later query of the episode then plans on it."""
    name = "pose_error_m"

    def finish(self, outcome, done):
        if outcome.final_xy is None or outcome.final_est_xy is None:
            self.value = None
            return
        self.value = float(np.hypot(outcome.final_est_xy[0] - outcome.final_xy[0], outcome.final_est_xy[1] - outcome.final_xy[1]))


class MemoryMB(Measure):
    name = "memory_mb"

    def finish(self, outcome, done):
        self.value = outcome.memory_bytes / 1e6


@dataclass
class MeasureSet:
    measures: list[Measure] = field(default_factory=list)

    @classmethod
    def default(cls, goal_tolerance_m: float = 0.5, robot_tolerance_m: float = 1.5) -> "MeasureSet":
        return cls([SPL(), Success(goal_tolerance_m, robot_tolerance_m), PathLength(), ShortestPath(), GoalError(),
                    RobotToTarget(), TimeToGoal(), CandidatesVisited(), MemoryMB(), PerceptionFPS(), PoseError()])

    def __post_init__(self) -> None:
        self.measures = self._ordered(self.measures)

    @staticmethod
    def _ordered(measures: list[Measure]) -> list[Measure]:
        by_name = {m.name: m for m in measures}
        order, state = [], {}

        def visit(m: Measure) -> None:
            if state.get(m.name) == "done":
                return
            if state.get(m.name) == "visiting":
                raise ValueError(f"measure dependency cycle at {m.name!r}")
            state[m.name] = "visiting"
            for dep in m.depends_on:
                if dep not in by_name:
                    raise ValueError(f"measure {m.name!r} depends on missing measure {dep!r}")
                visit(by_name[dep])
            state[m.name] = "done"
            order.append(m)

        for m in measures:
            visit(m)
        return order

    def reset(self, truth: QueryTruth) -> None:
        for m in self.measures:
            m.reset(truth)

    def update(self, true_xy: tuple[float, float]) -> None:
        for m in self.measures:
            m.update(true_xy)

    def finish(self, outcome: QueryOutcome) -> dict[str, float | None]:
        done: dict[str, float | None] = {}
        for m in self.measures:
            m.finish(outcome, done)
            done[m.name] = m.value
        return done


def geodesic_to_targets(free: np.ndarray, origin_xy: tuple[float, float], resolution: float,
                        start_xy: tuple[float, float], target_aabbs: list[AABB], radius_m: float) -> float:
    """Shortest 8-connected path length on the ground-truth free grid from start to any free cell within
    `radius_m` of a target AABB (in the plane). Infinite when no such cell is reachable. `free`
    already holds where the robot centre fits, so it is the blocked layer as it is: inflating it
    again (even by 0 m, which blocks every cell touching an obstacle) cut one-cell passages that
    the robot drives through, and made the studio's shortest paths infinite (SPL 0 on success)."""
    from navigation.grid import FREE, OCCUPIED, CostGrid, geodesic_distance

    ny, nx = free.shape
    gx, gy = np.meshgrid(origin_xy[0] + (np.arange(nx) + 0.5) * resolution, origin_xy[1] + (np.arange(ny) + 0.5) * resolution)
    goal = np.zeros_like(free)
    for (lo, hi) in target_aabbs:
        dx = np.maximum(0, np.maximum(lo[0] - gx, gx - hi[0]))
        dy = np.maximum(0, np.maximum(lo[1] - gy, gy - hi[1]))
        goal |= np.hypot(dx, dy) <= radius_m
    goal &= free
    sy, sx = int((start_xy[1] - origin_xy[1]) // resolution), int((start_xy[0] - origin_xy[0]) // resolution)
    if not (0 <= sy < ny and 0 <= sx < nx) or not goal.any():
        return math.inf
    passable = free.copy()
    passable[sy, sx] = True  # the robot's centre may sit in the clearance band: start from it anyway
    grid = CostGrid(blocked=~passable, clearance_m=np.zeros(free.shape), state=np.where(free, FREE, OCCUPIED).astype(np.int8),
                    origin_xy=tuple(origin_xy), resolution=resolution, inflation_radius_m=0.0)
    dist = geodesic_distance(grid, (sy, sx))
    return float(dist[goal].min())


def memory_rank_of_target(similarity: np.ndarray, points: np.ndarray, target_aabbs: list[AABB],
                          same_object_m: float = 0.5, near_m: float = 0.5) -> tuple[int | None, float | None]:
    """Scoring side: where the memory itself ranks the target, as (1-based object rank, score).
    Stored masks are taken best first and grouped into objects (a mask within same_object_m of
    a better group's first mask is that object); the target's rank is that of the first group
    whose first mask lies within near_m of a target's box. No stored mask near a target gives
    (None, None): the memory never saw it, so no visit order can find it; masks near it that all
    fall in a better neighbour's group give (None, their best score). Separates a failure of the
    memory from one of the search that follows."""
    finite = np.isfinite(similarity) & np.isfinite(points).all(axis=1)
    order = np.flatnonzero(finite)[np.argsort(-similarity[finite], kind="stable")]
    if not target_aabbs or not len(order):
        return None, None
    near = np.array([min(point_to_aabb(p, a) for a in target_aabbs) <= near_m for p in points[order]])
    if not near.any():
        return None, None
    seeds: list[np.ndarray] = []
    for i, is_target in zip(order, near):
        p = points[i]
        if seeds and np.min(np.linalg.norm(np.asarray(seeds) - p, axis=1)) <= same_object_m:
            continue
        seeds.append(p)
        if is_target:
            return len(seeds), float(similarity[i])
    return None, float(similarity[order[near][0]])  # only ever seen inside a neighbour's group


def summarise(records: list[dict]) -> dict:
    """Success rate, SPL and goal error over query records; also split static / relocated."""
    def block(rs: list[dict]) -> dict:
        errors = [r["goal_error_m"] for r in rs if r.get("goal_error_m") is not None]
        pose_errors = [r["pose_error_m"] for r in rs if r.get("pose_error_m") is not None]
        ranks = [r["target_memory_rank"] == 1 for r in rs if "target_memory_rank" in r]
        return {
            "queries": len(rs),
            "success_rate": round(float(np.mean([r["success"] for r in rs])), 4) if rs else None,
            "spl": round(float(np.mean([r["spl"] for r in rs])), 4) if rs else None,
            "mean_goal_error_m": round(float(np.mean(errors)), 4) if errors else None,
            "mean_candidates_visited": round(float(np.mean([r["candidates_visited"] for r in rs])), 3) if rs else None,
            "mean_time_s": round(float(np.mean([r["time_s"] for r in rs])), 2) if rs else None,
            "max_pose_error_m": round(float(max(pose_errors)), 4) if pose_errors else None,
            # The memory's own answer at the query's start was the target: the ceiling a perfect
            # search would reach with this memory (success rate below it: the search lost it).
            "memory_first_rate": round(float(np.mean(ranks)), 4) if ranks else None,
        }

    out = block(records)
    out["episodes"] = len({r["episode"] for r in records})
    out["static"] = block([r for r in records if not r["relocated"]])
    out["relocated"] = block([r for r in records if r["relocated"]])
    return out
