"""Coarse localization (paper III-B): query -> t, equation (3) scores, top-K cells, and the
visit order of equation (4).

Equation (4) is implemented literally as the cost of an ordering pi of the K candidates,
    J(pi) = sum_k ( lambda * Dist(p_pi(k-1), p_pi(k)) - s_pi(k) ),   p_pi(0) = robot pose.
Over complete orderings the sum of -s is the same for every pi, so pi* is the shortest open path
from the robot through the K candidates: the scores act through *which* K cells are candidates
(top-K by s) and through the online refresh, and J still reports the paper's value. The greedy
heuristic (next stop minimising lambda*Dist - s) is where s changes the order; local search then
only shortens the path (multi-start greedy + 2-opt / or-opt). Dist is planar Euclidean unless a callable (e.g. planner path length)
is given.
"""
from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from falh.config import LocalizerConfig
from falh.errors import FalhError
from falh.geometry import Pose2D
from falh.memory import CellKey, MemorySnapshot
from falh.perception.interfaces import ImageEncoder, TextEncoder, check_features

Distance = Callable[[Pose2D, Pose2D], float]


def euclidean(a: Pose2D, b: Pose2D) -> float:
    return a.distance_to(b)


@dataclass(frozen=True)
class Query:
    """A text query or a reference-image crop (h, w, 3) uint8; the paper treats both alike."""

    text: str | None = None
    image: np.ndarray | None = None

    def __post_init__(self) -> None:
        if (self.text is None) == (self.image is None):
            raise FalhError("query: give exactly one of text or image")
        if self.text is not None and (not isinstance(self.text, str) or not self.text.strip()):
            raise FalhError("query: empty text")
        if self.image is not None:
            img = np.asarray(self.image)
            if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or img.shape[0] == 0 or img.shape[1] == 0:
                raise FalhError(f"query: image must be a non-empty (h, w, 3) uint8 crop, got {img.shape} {img.dtype}")

    @property
    def is_text(self) -> bool:
        return self.text is not None


@dataclass(frozen=True)
class EncodedQuery:
    """t, computed once per query so online refreshes do not re-run the encoder."""

    query: Query
    vector: np.ndarray  # (D,) float32 unit norm


QueryLike = Query | EncodedQuery | str | np.ndarray


def as_query(query: QueryLike) -> Query | EncodedQuery:
    if isinstance(query, (Query, EncodedQuery)):
        return query
    if isinstance(query, str):
        return Query(text=query)
    if isinstance(query, np.ndarray):
        return Query(image=query)
    raise FalhError(f"query: expected text, an image crop or a Query, got {type(query).__name__}")


def encode_query(query: QueryLike, image_encoder: ImageEncoder, text_encoder: TextEncoder,
                 mirror_reference: bool = True) -> EncodedQuery:
    """t = phi_T(q_text) or phi_I(c_ref). A reference image is encoded together with its mirror
    image and the two embeddings averaged (mirror_reference): the photo shows one side of the
    object, the robot may see the other, and one extra crop per query is cheap. Chosen on
    benchmark seeds 4-19, never the reported ones: reference-image top-1 +3 of 349 queries on
    clean renders, +1 through the D435i model."""
    q = as_query(query)
    if isinstance(q, EncodedQuery):
        return q
    if q.is_text:
        t = check_features(text_encoder.encode_texts([q.text]), 1, text_encoder.dim, "text encoder")[0]
    else:
        image = np.asarray(q.image)
        crops = [image, np.ascontiguousarray(image[:, ::-1])] if mirror_reference else [image]
        views = check_features(image_encoder.encode_images(crops), len(crops), image_encoder.dim, "image encoder")
        t = views.sum(axis=0)
        norm = float(np.linalg.norm(t))
        if norm == 0.0:
            raise FalhError("image encoder: the reference image and its mirror image have opposite embeddings")
        t = (t / norm).astype(np.float32)
    return EncodedQuery(q, t)


@dataclass(frozen=True)
class Candidate:
    key: CellKey
    pose: Pose2D  # where the view was taken: the navigation target (position + heading)
    T_world_cam: np.ndarray
    score: float  # s_i of equation (3)
    rank: int  # 0 = best score
    stamp: float
    object_xyz: np.ndarray | None = None  # world point of the best-matching mask, when known


@dataclass(frozen=True)
class VisitPlan:
    candidates: tuple[Candidate, ...]  # in visit order
    cost: float  # J(pi) of equation (4); 0.0 when empty
    method: str  # "exact", "heuristic" or "empty"
    memory_version: int


# ---- equation (4) solvers ------------------------------------------------------------------
def step_costs(start: Pose2D, poses: Sequence[Pose2D], scores: Sequence[float], lam: float,
               distance: Distance = euclidean) -> tuple[np.ndarray, np.ndarray]:
    """C0[j] = lambda*Dist(start, p_j) - s_j and C[i, j] = lambda*Dist(p_i, p_j) - s_j."""
    k = len(poses)
    s = np.asarray(scores, dtype=np.float64)

    def dist(a: Pose2D, b: Pose2D, what: str) -> float:
        d = float(distance(a, b))
        if not np.isfinite(d) or d < 0:
            raise FalhError(f"distance {what} is {d}; drop unreachable candidates before ordering")
        return d

    if distance is euclidean:
        xy = np.array([[p.x, p.y] for p in poses]).reshape(k, 2)
        D0 = np.hypot(xy[:, 0] - start.x, xy[:, 1] - start.y)
        D = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    else:
        D0 = np.array([dist(start, p, f"start->{j}") for j, p in enumerate(poses)])
        D = np.zeros((k, k))
        for i, j in itertools.permutations(range(k), 2):
            D[i, j] = dist(poses[i], poses[j], f"{i}->{j}")
    return lam * D0 - s, lam * D - s[None, :]


def order_cost(order: Sequence[int], C0: np.ndarray, C: np.ndarray) -> float:
    """J(pi) for a complete ordering."""
    if len(order) == 0:
        return 0.0
    idx = np.asarray(order)
    return float(C0[idx[0]] + C[idx[:-1], idx[1:]].sum())


def held_karp(C0: np.ndarray, C: np.ndarray) -> list[int]:
    """Exact argmin of J over all K! orderings by dynamic programming over subsets (open path),
    vectorised per (subset size, last stop): O(2^K K^2) work in K^2 numpy steps."""
    k = len(C0)
    full = 1 << k
    dp = np.full((full, k), np.inf)
    parent = np.full((full, k), -1, dtype=np.int64)
    for j in range(k):
        dp[1 << j, j] = C0[j]
    subsets = np.arange(full)
    popcount = np.array([bin(m).count("1") for m in range(full)])
    for size in range(2, k + 1):
        layer = subsets[popcount == size]
        for j in range(k):
            sel = layer[(layer >> j) & 1 == 1]
            cand = dp[sel ^ (1 << j)] + C[:, j]
            best = np.argmin(cand, axis=1)
            dp[sel, j] = cand[np.arange(len(sel)), best]
            parent[sel, j] = best
    order = [int(np.argmin(dp[full - 1]))]
    mask = full - 1
    while parent[mask, order[-1]] >= 0:
        prev = int(parent[mask, order[-1]])
        mask ^= 1 << order[-1]
        order.append(prev)
    return order[::-1]


def greedy_order(C0: np.ndarray, C: np.ndarray, first: int | None = None) -> list[int]:
    """Repeatedly go to the stop with the lowest lambda*Dist - s from where the robot is
    (optionally forcing the first stop, for multi-start search)."""
    remaining = list(range(len(C0)))
    order: list[int] = []
    costs = C0
    while remaining:
        nxt = first if (first is not None and not order) else min(remaining, key=lambda j: (costs[j], j))
        order.append(nxt)
        remaining.remove(nxt)
        costs = C[nxt]
    return order


def _order_costs(orders: np.ndarray, C0: np.ndarray, C: np.ndarray) -> np.ndarray:
    """J for each row of an (M, K) array of orderings, in one vectorised pass."""
    return C0[orders[:, 0]] + C[orders[:, :-1], orders[:, 1:]].sum(axis=1)


def _neighbourhood(order: list[int]) -> np.ndarray:
    """All 2-opt reversals and or-opt moves (a segment of 1-3 stops moved elsewhere)."""
    n = len(order)
    moves = [order[:i] + order[i : j + 1][::-1] + order[j + 1 :] for i in range(n - 1) for j in range(i + 1, n)]
    for seg in (1, 2, 3):
        for i in range(n - seg + 1):
            rest = order[:i] + order[i + seg :]
            moves += [rest[:p] + order[i : i + seg] + rest[p:] for p in range(len(rest) + 1) if p != i]
    return np.array(moves, dtype=np.int64).reshape(-1, n)


def improve_order(order: list[int], C0: np.ndarray, C: np.ndarray) -> list[int]:
    """Best-improvement 2-opt + or-opt until a local optimum: never worse than the input."""
    best = list(order)
    best_cost = order_cost(best, C0, C)
    while len(best) > 1:
        moves = _neighbourhood(best)
        costs = _order_costs(moves, C0, C)
        i = int(np.argmin(costs))
        if costs[i] >= best_cost - 1e-12:
            break
        best, best_cost = moves[i].tolist(), float(costs[i])
    return best


def heuristic_order(C0: np.ndarray, C: np.ndarray) -> list[int]:
    """Local search from the greedy order and from greedy orders forced to start at each stop;
    the best local optimum wins, so the result is never worse than plain greedy."""
    starts = [greedy_order(C0, C)] + [greedy_order(C0, C, first=j) for j in range(len(C0))]
    results = [improve_order(o, C0, C) for o in starts]
    return min(results, key=lambda o: order_cost(o, C0, C))


def solve_visit_order(start: Pose2D, poses: Sequence[Pose2D], scores: Sequence[float], lam: float,
                      distance: Distance = euclidean, exact_max_k: int = 8,
                      visit_order: str = "path", first: int | None = None) -> tuple[list[int], float, str]:
    """(order, J, method): exact for K <= exact_max_k, greedy + local search beyond; with
    visit_order "greedy", plain greedy steps of equation (4). `first` forces the first stop
    (the rest in the best order after it)."""
    if len(poses) != len(scores):
        raise FalhError(f"visit order: {len(poses)} poses but {len(scores)} scores")
    if not poses:
        return [], 0.0, "empty"
    C0, C = step_costs(start, poses, scores, lam, distance)
    if first is not None:
        if not 0 <= first < len(poses):
            raise FalhError(f"visit order: forced first stop {first} of {len(poses)} candidates")
        forced = np.full_like(C0, np.inf)
        forced[first] = C0[first]
        C0 = forced  # every ordering that starts elsewhere costs infinity
    if visit_order == "greedy":
        order, method = greedy_order(C0, C), "greedy"
    elif len(poses) <= exact_max_k:
        order, method = held_karp(C0, C), "exact"
    else:
        order, method = heuristic_order(C0, C), "heuristic"
    return order, order_cost(order, C0, C), method


# ---- the localizer --------------------------------------------------------------------------
class CoarseLocalizer:
    """Reads whatever `source.snapshot()` returns (a Memory or a MemoryThread), so every call
    ranks against the memory as it is now: calling plan() again is the online refresh."""

    def __init__(self, source, image_encoder: ImageEncoder, text_encoder: TextEncoder,
                 config: LocalizerConfig, distance: Distance = euclidean) -> None:
        if image_encoder.dim != text_encoder.dim:
            raise FalhError(f"encoders disagree: image dim {image_encoder.dim}, text dim {text_encoder.dim}")
        self.source = source
        self.image_encoder = image_encoder
        self.text_encoder = text_encoder
        self.config = config
        self.distance = distance

    def encode(self, query: QueryLike) -> EncodedQuery:
        return encode_query(query, self.image_encoder, self.text_encoder)

    def _ranked(self, snap: MemorySnapshot, query: QueryLike, visited: Iterable[CellKey],
                checked_xyz: Sequence[np.ndarray] = (), looked_xyz: Sequence[np.ndarray] = (),
                looked_scores: Sequence[float] = ()) -> list[Candidate]:
        """Top-K cells by s_i; with object_separation_m > 0, at most one cell per object (the best
        view of it), and none whose object lies near a point already checked."""
        encoded = self.encode(query)
        k, sep = self.config.top_k, self.config.object_separation_m
        if sep <= 0 and self.config.max_looks_per_object > 0 and len(looked_xyz):
            return self._ranked_unless_looked_at(snap, encoded.vector, frozenset(visited), looked_xyz, looked_scores)
        if sep <= 0:
            best, scores = snap.top_k_indices(encoded.vector, k, frozenset(visited))
            points = snap.best_points(encoded.vector, best)  # only the K candidates' rows
            return [Candidate(e.key, e.pose, e.T_world_cam, float(scores[i]), rank, e.stamp, _known(points[i]))
                    for rank, (i, e) in enumerate((i, snap.entries[i]) for i in best)]
        scores = snap.scores(encoded.vector)
        points = snap.best_points(encoded.vector)
        skip = frozenset(visited)
        taken = [np.asarray(p, dtype=float) for p in checked_xyz]
        out: list[Candidate] = []
        for i in sorted(np.flatnonzero(np.isfinite(scores)), key=lambda i: (-scores[i], snap.entries[i].key)):
            e, point = snap.entries[i], points[i]
            if e.key in skip:
                continue
            known = bool(np.isfinite(point).all())
            if known and any(np.linalg.norm(point - t) <= sep for t in taken):
                continue  # another view of an object already a candidate (or already checked)
            if known:
                taken.append(point)
            out.append(Candidate(e.key, e.pose, e.T_world_cam, float(scores[i]), len(out), e.stamp, _known(point)))
            if len(out) == (k if self.config.object_views == 1 else 2 * k):
                break
        if self.config.object_views > 1:
            out = self._rescored_by_views(snap, encoded.vector, out)[:k]
        return out

    def _rescored_by_views(self, snap: MemorySnapshot, vector: np.ndarray, objects: list[Candidate]) -> list[Candidate]:
        """Object candidates scored by the mean of their object_views best views (each view's
        best mask within object_separation_m of the object's point), best first."""
        m, radius = self.config.object_views, self.config.object_separation_m
        rescored = []
        for c in objects:
            if c.object_xyz is None:
                rescored.append(c)
                continue
            views = snap.views_near(vector, c.object_xyz, radius)
            views = np.sort(views[np.isfinite(views)])[::-1][:m]
            rescored.append(dataclasses.replace(c, score=float(views.mean()) if len(views) else c.score))
        rescored.sort(key=lambda c: (-c.score, c.key))
        return [dataclasses.replace(c, rank=r) for r, c in enumerate(rescored)]

    def _ranked_unless_looked_at(self, snap: MemorySnapshot, vector: np.ndarray, skip: frozenset,
                                 looked_xyz: Sequence[np.ndarray], looked_scores: Sequence[float] = ()) -> list[Candidate]:
        """The paper's top-K cells, less those whose best mask lies on an object already looked at
        max_looks_per_object times (unless, with relook_margin, the cell's view is that much better
        than every view the object was looked from; looked_scores holds each look's s_i)."""
        cfg = self.config
        looked = np.asarray(looked_xyz, dtype=float).reshape(-1, 3)
        if cfg.relook_margin is not None and len(looked_scores) != len(looked):
            raise FalhError(f"localizer: {len(looked)} looks but {len(looked_scores)} look scores")
        look_scores = np.asarray(looked_scores, dtype=float) if cfg.relook_margin is not None else None
        scores = snap.scores(vector)
        order = sorted((i for i in np.flatnonzero(np.isfinite(scores)) if snap.entries[i].key not in skip),
                       key=lambda i: (-scores[i], snap.entries[i].key))
        out: list[Candidate] = []
        for start in range(0, len(order), 4 * cfg.top_k):  # best points for a block of cells at a time
            block = order[start : start + 4 * cfg.top_k]
            points = snap.best_points(vector, block)
            for i in block:
                e, point = snap.entries[i], points[i]
                if np.isfinite(point).all():
                    near = np.linalg.norm(looked - point, axis=1) <= cfg.look_radius_m
                    if int(near.sum()) >= cfg.max_looks_per_object and (
                            look_scores is None or scores[i] <= look_scores[near].max() + cfg.relook_margin):
                        continue
                out.append(Candidate(e.key, e.pose, e.T_world_cam, float(scores[i]), len(out), e.stamp, _known(point)))
                if len(out) == cfg.top_k:
                    return out
        return out

    def candidates(self, query: QueryLike, visited: Iterable[CellKey] = (),
                   checked_xyz: Sequence[np.ndarray] = (), looked_xyz: Sequence[np.ndarray] = (),
                   looked_scores: Sequence[float] = ()) -> list[Candidate]:
        """Top-K candidates by s_i, best first; [] when the memory is empty."""
        return self._ranked(self.source.snapshot(), query, visited, checked_xyz, looked_xyz, looked_scores)

    def plan(self, query: QueryLike, robot_pose: Pose2D, visited: Iterable[CellKey] = (),
             checked_xyz: Sequence[np.ndarray] = (), looked_xyz: Sequence[np.ndarray] = (),
             looked_scores: Sequence[float] = (), waits: Mapping[CellKey, int] | None = None) -> VisitPlan:
        """Candidates in the order minimising equation (4) from `robot_pose`, skipping visited
        cells, objects near the world points in checked_xyz (already verified or rejected) and,
        with max_looks_per_object, objects looked at that often (one entry of looked_xyz a look,
        looked_scores the s_i of the cell it was looked from, needed with relook_margin).
        `waits` counts, per cell, the earlier plans of this query that listed it but not first
        (see passed_over); with max_waits, the best cell that waited that often goes first."""
        snap = self.source.snapshot()
        ranked = self._ranked(snap, query, visited, checked_xyz, looked_xyz, looked_scores)
        first = None
        if self.config.max_waits > 0 and waits:
            overdue = [i for i, c in enumerate(ranked) if waits.get(c.key, 0) >= self.config.max_waits]
            first = min(overdue, key=lambda i: (-ranked[i].score, ranked[i].key)) if overdue else None
        order, cost, method = solve_visit_order(
            robot_pose, [c.pose for c in ranked], [c.score for c in ranked],
            self.config.lambda_per_m, self.distance, self.config.exact_max_k, self.config.visit_order, first,
        )
        return VisitPlan(tuple(ranked[i] for i in order), cost, method if first is None else f"{method}, overdue first",
                         snap.version)


def passed_over(plan: VisitPlan, waits: dict[CellKey, int]) -> None:
    """Count the plan's candidates that wait behind its first stop (the runner visits only the
    first, then plans again)."""
    for c in plan.candidates[1:]:
        waits[c.key] = waits.get(c.key, 0) + 1


def _known(point: np.ndarray) -> np.ndarray | None:
    return point.copy() if np.isfinite(point).all() else None
