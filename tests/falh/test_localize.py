"""Equation (4) visit order (exact vs heuristic) and the coarse localizer end to end."""
from dataclasses import replace
import itertools
import math

import numpy as np
import pytest

from falh.config import TEST_DOUBLES_PERCEPTION, LocalizerConfig, MemoryConfig
from falh.errors import FalhError
from falh.geometry import Pose2D, camera_pose_from_ground
from falh.localize import (
    CoarseLocalizer, Query, greedy_order, held_karp, improve_order, order_cost, passed_over, solve_visit_order,
    step_costs,
)
from falh.memory import Memory
from falh.perception import IMAGE_ENCODERS, TEXT_ENCODERS
from falh.perception.doubles import COLOR_NAMES, PALETTE
from tests.falh.scene import unit

LAM = 0.5


def test_equation_4_cost_by_hand():
    start = Pose2D(0.0, 0.0, 0.0)
    poses = [Pose2D(2.0, 0.0, 0.0), Pose2D(-1.0, 0.0, 0.0), Pose2D(2.0, 3.0, 0.0)]
    scores = [0.3, 0.5, 0.1]
    C0, C = step_costs(start, poses, scores, LAM)
    # order (1, 0, 2): 0.5*1 - 0.5 + 0.5*3 - 0.3 + 0.5*3 - 0.1 = 2.6
    assert order_cost([1, 0, 2], C0, C) == pytest.approx(2.6)
    # order (0, 2, 1): 0.5*2 - 0.3 + 0.5*3 - 0.1 + 0.5*sqrt(18) - 0.5
    assert order_cost([0, 2, 1], C0, C) == pytest.approx(1.0 - 0.3 + 1.5 - 0.1 + 0.5 * math.sqrt(18) - 0.5)
    order, cost, method = solve_visit_order(start, poses, scores, LAM)
    assert method == "exact" and order == [1, 0, 2] and cost == pytest.approx(2.6)


def _random_case(rng, k):
    poses = [Pose2D(*rng.uniform(-5, 5, 2), 0.0) for _ in range(k)]
    return Pose2D(*rng.uniform(-5, 5, 2), 0.0), poses, rng.uniform(0, 1, k)


@pytest.mark.parametrize("seed", range(5))
def test_exact_matches_brute_force_and_heuristic_is_exact_on_small_cases(seed):
    rng = np.random.default_rng(seed)
    start, poses, scores = _random_case(rng, 6)
    C0, C = step_costs(start, poses, scores, LAM)
    brute = min(order_cost(p, C0, C) for p in itertools.permutations(range(6)))
    assert order_cost(held_karp(C0, C), C0, C) == pytest.approx(brute)
    _, heuristic_cost, method = solve_visit_order(start, poses, scores, LAM, exact_max_k=0)
    assert method == "heuristic" and heuristic_cost == pytest.approx(brute)


@pytest.mark.parametrize("seed", range(3))
def test_heuristic_never_worse_than_greedy_on_large_cases(seed):
    start, poses, scores = _random_case(np.random.default_rng(100 + seed), 14)
    C0, C = step_costs(start, poses, scores, LAM)
    greedy = greedy_order(C0, C)
    improved = improve_order(greedy, C0, C)
    assert sorted(improved) == list(range(14))
    assert order_cost(improved, C0, C) <= order_cost(greedy, C0, C) + 1e-12
    order, _, method = solve_visit_order(start, poses, scores, LAM)
    assert method == "heuristic" and sorted(order) == list(range(14))


def test_callable_distance_changes_the_order_and_bad_distances_refused():
    start = Pose2D(0.0, 0.0, 0.0)
    poses = [Pose2D(1.0, 0.0, 0.0), Pose2D(-1.0, 0.0, 0.0)]
    # a wall: going to +x costs 10 m of path from anywhere
    def path_length(a, b):
        return 10.0 if (a.x < 0.5) != (b.x < 0.5) else a.distance_to(b)
    assert solve_visit_order(start, poses, [0.5, 0.5], LAM)[0] in ([0, 1], [1, 0])
    assert solve_visit_order(start, poses, [0.5, 0.5], LAM, distance=path_length)[0] == [1, 0]
    with pytest.raises(FalhError, match="unreachable"):
        solve_visit_order(start, poses, [0.5, 0.5], LAM, distance=lambda a, b: math.inf)


def _localizer(memory, k=3):
    pc = replace(TEST_DOUBLES_PERCEPTION, feature_dim=16)
    return CoarseLocalizer(memory, IMAGE_ENCODERS.create("test-color-encoder", pc),
                           TEXT_ENCODERS.create("test-color-text-encoder", pc), LocalizerConfig(top_k=k))


def _colour(name):
    return unit(16, (COLOR_NAMES.index(name), 1.0))


def _cam(x, y):
    return camera_pose_from_ground(Pose2D(x, y, 0.0), 1.0)


def test_localizer_text_and_image_queries_and_online_refresh():
    mem = Memory(MemoryConfig(), 16)
    loc = _localizer(mem)
    assert loc.candidates("the red mug") == []  # no memory yet: a well-defined empty answer
    assert loc.plan("the red mug", Pose2D(0, 0, 0)).method == "empty"
    red_key = mem.insert(_colour("red")[None], _cam(4.0, 0.0), 1.0)
    mem.insert(_colour("blue")[None], _cam(-2.0, 1.0), 2.0)
    mem.insert(np.stack([_colour("green"), unit(16, (0, 1), (1, 1))]), _cam(1.0, -3.0), 3.0)
    ranked = loc.candidates("the red mug")
    assert ranked[0].key == red_key and ranked[0].rank == 0 and ranked[0].score == pytest.approx(1.0, abs=1e-3)
    assert ranked[1].score == pytest.approx(1 / math.sqrt(2), abs=1e-3)  # the red-green mixture
    crop = np.empty((6, 6, 3), np.uint8)
    crop[:] = PALETTE["blue"]
    assert loc.candidates(Query(image=crop))[0].pose.x == pytest.approx(-2.0)
    plan = loc.plan("red", Pose2D(0.0, 0.0, 0.0))
    assert plan.method == "exact" and len(plan.candidates) == 3
    # online refresh: the red object moved; the same query re-ranks against the current memory
    mem.insert(_colour("yellow")[None], _cam(4.0, 0.0), 4.0)
    refreshed = loc.plan("red", Pose2D(0.0, 0.0, 0.0), visited={ranked[1].key})
    assert refreshed.memory_version > plan.memory_version
    assert red_key not in [c.key for c in refreshed.candidates[:1]] and ranked[1].key not in [c.key for c in refreshed.candidates]


@pytest.mark.parametrize("bad", ["", "   ", np.zeros((0, 4, 3), np.uint8), np.zeros((4, 4), np.uint8), 3])
def test_empty_or_malformed_query_refused(bad):
    with pytest.raises(FalhError, match="query"):
        _localizer(Memory(MemoryConfig(), 16)).candidates(bad)


def test_over_complete_orderings_scores_only_shift_the_cost():
    """Documented property of equation (4): sum_k s_k is the same for every complete ordering,
    so the exact order depends on the positions only and J moves by -sum(s)."""
    rng = np.random.default_rng(11)
    start, poses, scores = _random_case(rng, 6)
    order_a, cost_a, _ = solve_visit_order(start, poses, scores, LAM)
    order_b, cost_b, _ = solve_visit_order(start, poses, np.zeros(6), LAM)
    assert order_a == order_b
    assert cost_a == pytest.approx(cost_b - float(np.sum(scores)))


def _mix(a, b, w):
    v = w * a + (1.0 - w) * b
    return (v / np.linalg.norm(v))[None]


def test_views_of_one_object_collapse_into_one_candidate():
    """Three cells see the red mug (points within 0.4 m): one candidate, at its best view; an
    object already checked is skipped; separation 0 gives the paper's top-K cells."""
    mem = Memory(MemoryConfig(), 16)
    red, blue = _colour("red"), _colour("blue")
    mug = np.array([3.0, 0.0, 0.8])
    best_view = mem.insert(red[None], _cam(1.0, 0.0), 1.0, points=mug[None])
    mem.insert(_mix(red, blue, 0.9), _cam(2.0, 1.0), 2.0, points=(mug + 0.2)[None])
    mem.insert(_mix(red, blue, 0.8), _cam(-1.0, 0.0), 3.0, points=(mug - 0.1)[None])
    other = mem.insert(_mix(red, blue, 0.5), _cam(0.0, 2.0), 4.0, points=np.array([[-2.0, 3.0, 0.5]]))
    paper = _localizer(mem)
    loc = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder, LocalizerConfig(top_k=3, object_separation_m=0.4))
    ranked = loc.candidates("red")
    assert [c.key for c in ranked] == [best_view, other]
    assert np.allclose(ranked[0].object_xyz, mug)
    assert [c.key for c in loc.candidates("red", checked_xyz=[mug + 0.1])] == [other]
    paper_ranked = paper.candidates("red")  # the paper's top-K cells: every view, each with its best mask's point
    assert len(paper_ranked) == 3 and paper_ranked[0].key == best_view and np.allclose(paper_ranked[0].object_xyz, mug)
    plan = loc.plan("red", Pose2D(0.0, 0.0, 0.0), checked_xyz=[mug])
    assert [c.key for c in plan.candidates] == [other]


def test_an_object_looked_at_max_looks_times_stops_being_a_candidate():
    """Three cells see the red mug: after two looks at it (max_looks_per_object 2) only the other
    object's cell is left, one look keeps every view, and 0 (the paper) ignores the looks."""
    mem = Memory(MemoryConfig(), 16)
    red, blue = _colour("red"), _colour("blue")
    mug = np.array([3.0, 0.0, 0.8])
    views = [mem.insert(red[None], _cam(1.0, 0.0), 1.0, points=mug[None]),
             mem.insert(_mix(red, blue, 0.9), _cam(2.0, 1.0), 2.0, points=(mug + 0.2)[None]),
             mem.insert(_mix(red, blue, 0.8), _cam(-1.0, 0.0), 3.0, points=(mug - 0.1)[None])]
    other = mem.insert(_mix(red, blue, 0.5), _cam(0.0, 2.0), 4.0, points=np.array([[-2.0, 3.0, 0.5]]))
    paper = _localizer(mem)
    loc = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder, LocalizerConfig(top_k=3, max_looks_per_object=2))
    assert [c.key for c in loc.candidates("red")] == views
    assert [c.key for c in loc.candidates("red", visited=views[:1], looked_xyz=[mug])] == views[1:] + [other]
    assert [c.key for c in loc.candidates("red", visited=views[:2], looked_xyz=[mug, mug + 0.1])] == [other]
    plan = loc.plan("red", Pose2D(0.0, 0.0, 0.0), visited=views[:2], looked_xyz=[mug, mug + 0.1])
    assert [c.key for c in plan.candidates] == [other]
    every = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder, LocalizerConfig(top_k=3, max_looks_per_object=0))
    assert [c.key for c in every.candidates("red", visited=views[:2], looked_xyz=[mug, mug])] == [views[2], other]


def test_a_much_better_view_of_an_object_looked_at_from_weak_views_stays_a_candidate():
    """Two looks at the mug from its weak views (s 0.83 and 0.71) found nothing; its best view
    (s 1.0) was never visited. With relook_margin 0.1 that view stays a candidate; with 0.2, or
    without the option, the two looks rule the mug out."""
    mem = Memory(MemoryConfig(), 16)
    red, blue = _colour("red"), _colour("blue")
    mug = np.array([3.0, 0.0, 0.8])
    best = mem.insert(red[None], _cam(1.0, 0.0), 1.0, points=mug[None])
    weak = [mem.insert(_mix(red, blue, 0.6), _cam(2.0, 1.0), 2.0, points=(mug + 0.2)[None]),
            mem.insert(_mix(red, blue, 0.5), _cam(-1.0, 0.0), 3.0, points=(mug - 0.1)[None])]
    other = mem.insert(_mix(red, blue, 0.3), _cam(0.0, 2.0), 4.0, points=np.array([[-2.0, 3.0, 0.5]]))
    paper = _localizer(mem)
    looks = dict(visited=weak, looked_xyz=[mug + 0.2, mug - 0.1])
    scores = {c.key: c.score for c in paper.candidates("red")}
    assert scores[weak[0]] == pytest.approx(0.6 / math.sqrt(0.52), abs=1e-3)

    def ranked(margin):
        loc = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder,
                              LocalizerConfig(top_k=3, max_looks_per_object=2, relook_margin=margin))
        return [c.key for c in loc.candidates("red", looked_scores=[scores[k] for k in weak], **looks)]

    assert ranked(0.1) == [best, other]
    assert ranked(0.2) == [other] and ranked(None) == [other]
    strict = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder,
                             LocalizerConfig(top_k=3, max_looks_per_object=2, relook_margin=0.1))
    with pytest.raises(FalhError, match="look scores"):
        strict.candidates("red", **looks)  # the option needs each look's score
    with pytest.raises(FalhError, match="relook_margin"):
        LocalizerConfig(relook_margin=-0.1)


def test_object_views_rank_an_object_by_the_mean_of_its_best_views():
    """One odd view makes the lamp the best single match, but the mug is matched well in two
    views: by the max (object_views 1) the lamp comes first, by the mean of two views the mug."""
    mem = Memory(MemoryConfig(), 16)
    red, blue = _colour("red"), _colour("blue")
    mug, lamp = np.array([3.0, 0.0, 0.8]), np.array([-2.0, 3.0, 0.5])
    mug_views = [mem.insert(_mix(red, blue, 0.9), _cam(1.0, 0.0), 1.0, points=mug[None]),
                 mem.insert(_mix(red, blue, 0.85), _cam(2.0, 1.0), 2.0, points=(mug + 0.1)[None])]
    lamp_view = mem.insert(_mix(red, blue, 0.95), _cam(0.0, 2.0), 3.0, points=lamp[None])
    mem.insert(_mix(red, blue, 0.2), _cam(-1.0, 2.0), 4.0, points=(lamp + 0.1)[None])
    paper = _localizer(mem)
    by_max = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder, LocalizerConfig(top_k=2, object_separation_m=0.4))
    assert [c.key for c in by_max.candidates("red")] == [lamp_view, mug_views[0]]
    by_two = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder,
                             LocalizerConfig(top_k=2, object_separation_m=0.4, object_views=2))
    ranked = by_two.candidates("red")
    assert [c.key for c in ranked] == [mug_views[0], lamp_view] and [c.rank for c in ranked] == [0, 1]
    scores = {c.key: c.score for c in ranked}
    two_mug = [float(f @ red) for f in (_mix(red, blue, 0.9)[0], _mix(red, blue, 0.85)[0])]
    assert scores[mug_views[0]] == pytest.approx(np.mean(two_mug), abs=1e-3)
    with pytest.raises(FalhError, match="object_views"):
        LocalizerConfig(object_views=0)


def test_greedy_visit_order_goes_first_to_a_much_better_match_a_little_farther_away():
    """The shortest path visits the near weak match first; equation (4)'s greedy step (lambda
    0.05 per m) goes first to the strong match 2 m farther, as a score gap of 0.3 is worth it."""
    start = Pose2D(0.0, 0.0, 0.0)
    poses = [Pose2D(1.0, 0.0, 0.0), Pose2D(-3.0, 0.0, 0.0)]
    scores = [0.2, 0.5]
    assert solve_visit_order(start, poses, scores, 0.05)[0] == [0, 1]
    order, cost, method = solve_visit_order(start, poses, scores, 0.05, visit_order="greedy")
    assert (order, method) == ([1, 0], "greedy")
    assert cost == pytest.approx(0.05 * 3 - 0.5 + 0.05 * 4 - 0.2)
    with pytest.raises(FalhError, match="visit_order"):
        LocalizerConfig(visit_order="best")


def test_replanning_after_each_visit_starves_the_best_cell_under_the_shortest_path_order():
    """The runner re-plans after every candidate and drives to the first stop only. Under the
    shortest-path order the first stop is the nearest of the top-K, and each visit pulls in the
    next weak cell along the way, so the best cell (6 m behind the robot) is never reached
    (static/305: a tennis ball ranked first in memory, unvisited after 8 candidates). The greedy
    step of equation (4) goes to it first: its score lead of ~0.5 outweighs 0.05 per metre."""
    mem = Memory(MemoryConfig(), 16)
    red, blue = _colour("red"), _colour("blue")
    best = mem.insert(red[None], _cam(-6.0, 0.0), 0.0)
    for i in range(1, 8):
        mem.insert(_mix(red, blue, 0.4 - 0.02 * i), _cam(float(i), 0.0), float(i))  # s 0.52 .. 0.34
    paper = _localizer(mem)

    def first_visits(order, n):
        loc = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder,
                              LocalizerConfig(top_k=3, max_looks_per_object=0, visit_order=order, max_waits=0))
        pose, visited = Pose2D(0.0, 0.0, 0.0), []
        for _ in range(n):
            cand = loc.plan("red", pose, visited).candidates[0]
            visited.append(cand.key)
            pose = cand.pose
        return visited

    assert best not in first_visits("path", 6)
    assert first_visits("greedy", 1) == [best]


def test_a_cell_that_waited_max_waits_plans_goes_first_and_the_nearest_stops_still_lead():
    """The starvation case above with max_waits 2: the first two visits follow the shortest
    path, then the best cell, which waited behind both, goes first."""
    mem = Memory(MemoryConfig(), 16)
    red, blue = _colour("red"), _colour("blue")
    best = mem.insert(red[None], _cam(-6.0, 0.0), 0.0)
    near = [mem.insert(_mix(red, blue, 0.4 - 0.02 * i), _cam(float(i), 0.0), float(i)) for i in range(1, 8)]
    paper = _localizer(mem)
    loc = CoarseLocalizer(mem, paper.image_encoder, paper.text_encoder,
                          LocalizerConfig(top_k=3, max_looks_per_object=0, visit_order="path", max_waits=2))
    pose, visited, waits, methods = Pose2D(0.0, 0.0, 0.0), [], {}, []
    for _ in range(3):
        plan = loc.plan("red", pose, visited, waits=waits)
        passed_over(plan, waits)
        visited.append(plan.candidates[0].key)
        methods.append(plan.method)
        pose = plan.candidates[0].pose
    assert set(visited[:2]) <= set(near)  # the nearest stops first, as without max_waits
    assert visited[2] == best and methods[2].endswith("overdue first")
    assert waits[best] == 2


def test_a_forced_first_stop_orders_the_rest_optimally_after_it():
    start = Pose2D(0.0, 0.0, 0.0)
    poses = [Pose2D(float(x), 0.0, 0.0) for x in (1.0, 2.0, -3.0, 4.0)]
    scores = [0.3, 0.3, 0.3, 0.3]
    for k_exact in (8, 1):  # Held-Karp and the heuristic
        order, cost, _ = solve_visit_order(start, poses, scores, 0.05, exact_max_k=k_exact, first=2)
        assert order == [2, 0, 1, 3]
        assert np.isfinite(cost)
    with pytest.raises(FalhError, match="forced first stop 4"):
        solve_visit_order(start, poses, scores, 0.05, first=4)


class _SidedEncoder:
    """Embeds which half of a crop is brighter: a crop and its mirror image disagree."""

    dim = 2

    def encode_images(self, crops):
        out = []
        for c in crops:
            half = c.shape[1] // 2
            left, right = float(c[:, :half].mean()), float(c[:, half:].mean())
            v = np.array([1.0 + left, 1.0 + right])
            out.append(v / np.linalg.norm(v))
        return np.asarray(out, np.float32)


def test_a_reference_image_is_encoded_with_its_mirror_image():
    from falh.localize import encode_query

    crop = np.zeros((4, 6, 3), np.uint8)
    crop[:, :3] = 3  # left half brighter
    enc = _SidedEncoder()
    alone = encode_query(Query(image=crop), enc, None, mirror_reference=False).vector
    both = encode_query(Query(image=crop), enc, None).vector
    assert alone[0] > alone[1]
    assert both == pytest.approx(np.full(2, 1 / math.sqrt(2)), abs=1e-6)  # the two sides weigh the same
    assert both.dtype == np.float32
