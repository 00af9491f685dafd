"""Scenario validation names file and field; measures score hand-made cases."""
from __future__ import annotations

import math

import numpy as np
import pytest

from scenarios.errors import ScenarioError
from scenarios.metrics import (MeasureSet, QueryOutcome, QueryTruth, geodesic_to_targets, memory_rank_of_target, point_to_aabb,
                               summarise)
from scenarios.spec import categories_named, load_scenario, parse_scenario, uncounted_categories

GOOD = {
    "name": "t",
    "world": {"seed": 3, "template": "two_room"},
    "queries": [{"text": "a red mug", "target": {"category": "mug"}},
                {"image": {"category": "banana"}, "target": {"category": "banana"}}],
    "events": [{"action": "move", "object": "mug_01", "at": "before_query", "query": 1}],
}


def with_(path: list, value):
    import copy

    d = copy.deepcopy(GOOD)
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


def test_good_scenario_parses():
    s = parse_scenario(GOOD, "good.yaml")
    assert s.world.seed == 3 and len(s.queries) == 2 and s.events[0].query == 1


@pytest.mark.parametrize("data,needle", [
    (with_(["world", "colour"], 3), "world: unknown field 'colour'"),
    (with_(["world", "seed"], "three"), "world.seed: expected an integer"),
    (with_(["world", "template"], "castle"), "unknown template 'castle'"),
    (with_(["queries", 0, "target"], {"category": "unicorn"}), "queries[0]: unknown object category 'unicorn'"),
    (with_(["queries", 0, "target"], {}), "queries[0].target: give exactly one"),
    (with_(["queries", 0, "text"], "  "), "queries[0].text: empty query"),
    (with_(["events", 0, "query"], 7), "events[0].query"),
    (with_(["events", 0, "action"], "teleport"), "events[0].action: 'teleport' is not one of"),
    (with_(["queries"], []), "at least one query"),
    (with_(["queries", 0, "target"], {"category": "mug", "also": ["unicorn"]}), "queries[0].target.also: unknown object category"),
    (with_(["queries", 0, "target"], {"object": "mug_01", "also": ["bowl"]}), "queries[0].target.also: only a category target"),
])
def test_bad_scenarios_name_the_field(data, needle):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "bad.yaml")
    assert needle in str(err.value) and "bad.yaml" in str(err.value)


def test_bad_yaml_names_file_and_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nqueries: [\n  - text: a\n")
    with pytest.raises(ScenarioError, match=r"broken.yaml: line \d+ is not valid YAML"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "missing.yaml")


def test_built_in_suites_parse_and_use_flats_of_their_own():
    """Tuning on the tuning suite says nothing about the reported suites only if no flat is shared."""
    from scenarios.evaluate import BUILTIN_SUITES, resolve_suite

    seeds = {}
    for suite in BUILTIN_SUITES:
        files = resolve_suite(suite)
        assert len(files) >= 5, suite
        seeds[suite] = {load_scenario(f).world.seed for f in files}
        assert len(seeds[suite]) == len(files), f"{suite}: two files share a flat"
    for a in BUILTIN_SUITES:
        for b in BUILTIN_SUITES:
            assert a == b or not seeds[a] & seeds[b], f"{a} and {b} share flats {seeds[a] & seeds[b]}"


def test_a_text_naming_several_present_categories_must_count_them_all():
    assert categories_named(" Ball ") == {"tennis ball", "soccer ball"} and categories_named("mug") == {"mug"}
    ball = {"text": "ball", "target": {"category": "tennis ball"}}
    s = parse_scenario(dict(GOOD, queries=[ball, dict(ball, target={"category": "tennis ball", "also": ["soccer ball"]}),
                                           {"text": "a round ball", "target": {"category": "tennis ball"}}]))
    assert uncounted_categories(s.queries[0], {"tennis ball", "soccer ball", "mug"}) == ["soccer ball"]
    assert uncounted_categories(s.queries[0], {"tennis ball", "mug"}) == []  # no soccer ball in this flat
    assert uncounted_categories(s.queries[1], {"tennis ball", "soccer ball"}) == []
    assert uncounted_categories(s.queries[2], {"tennis ball", "soccer ball"}) == []  # a description, not a name


def test_point_to_aabb():
    box = ((0, 0, 0), (1, 1, 1))
    assert point_to_aabb((0.5, 0.5, 0.5), box) == 0
    assert point_to_aabb((2, 0.5, 0.5), box) == pytest.approx(1)
    assert point_to_aabb((2, 2, 0.5), box) == pytest.approx(math.sqrt(2))
    assert point_to_aabb((-1, 0.5, 5), box, dims=2) == pytest.approx(1)


def test_measures_success_and_spl():
    truth = QueryTruth(target_aabbs=[((2, 0, 0.7), (2.1, 0.1, 0.8))], start_xy=(0, 0), shortest_path_m=1.0, relocated=False)
    ms = MeasureSet.default()
    ms.reset(truth)
    for x in np.linspace(0, 1, 11)[1:]:
        ms.update((x, 0.0))
    ms.update((1.0, 1.0))  # a detour: travelled 2 m in all
    ms.update((1.0, 0.0))
    out = ms.finish(QueryOutcome(goal_xyz=(2.05, 0.05, 0.75), final_xy=(1.0, 0.0), stopped=True, time_s=12.0, candidates_visited=2))
    assert out["success"] == 1.0 and out["goal_error_m"] == 0.0
    assert out["path_length_m"] == pytest.approx(3.0)
    assert out["spl"] == pytest.approx(1.0 / 3.0)
    # Too far away, or no goal at all: failure, SPL 0.
    ms.reset(truth)
    out = ms.finish(QueryOutcome(goal_xyz=(2.05, 0.05, 0.75), final_xy=(0.0, 0.0), stopped=True))
    assert out["success"] == 0.0 and out["spl"] == 0.0 and out["robot_to_target_m"] == pytest.approx(2.0)
    ms.reset(truth)
    out = ms.finish(QueryOutcome(goal_xyz=None, final_xy=(1.9, 0.0), stopped=True, reason="no candidate accepted"))
    assert out["success"] == 0.0 and out["goal_error_m"] is None and out["pose_error_m"] is None


def test_pose_error_is_the_distance_between_belief_and_truth():
    truth = QueryTruth(target_aabbs=[((2, 0, 0.7), (2.1, 0.1, 0.8))], start_xy=(0, 0), shortest_path_m=1.0, relocated=False)
    ms = MeasureSet.default()
    ms.reset(truth)
    out = ms.finish(QueryOutcome(goal_xyz=None, final_xy=(1.0, 0.5), final_est_xy=(1.0, -1.0), stopped=True))
    assert out["pose_error_m"] == pytest.approx(1.5)
    recs = [{"episode": "a", "success": 0.0, "spl": 0.0, "goal_error_m": None, "relocated": False, "candidates_visited": 1,
             "time_s": 5, "pose_error_m": e} for e in (0.1, 1.5, None)]
    assert summarise(recs)["max_pose_error_m"] == 1.5


def test_memory_rank_groups_masks_into_objects():
    target = [((2.0, 0.0, 0.7), (2.1, 0.1, 0.8))]
    # Two views of a distractor at (0, 0) outscore the target; a third mask 0.3 m from the
    # distractor is the same object; the target's own masks come next.
    sims = np.array([0.9, 0.8, 0.7, 0.6, 0.5])
    pts = np.array([[0, 0, 0.7], [0.05, 0, 0.7], [0.3, 0, 0.7], [2.05, 0.05, 0.75], [np.nan] * 3])
    assert memory_rank_of_target(sims, pts, target) == (2, pytest.approx(0.6))
    assert memory_rank_of_target(sims[:3], pts[:3], target) == (None, None)  # never stored near it
    # Seen only merged into a neighbour's group: no rank of its own, but its score is kept.
    assert memory_rank_of_target(np.array([0.9, 0.4]), np.array([[1.7, 0, 0.7], [2.05, 0.05, 0.75]]), target,
                                 near_m=0.1) == (None, pytest.approx(0.4))
    recs = [{"episode": "a", "success": 0.0, "spl": 0.0, "goal_error_m": None, "relocated": False, "candidates_visited": 1,
             "time_s": 5, "target_memory_rank": r} for r in (1, 2, None, 1)]
    assert summarise(recs)["memory_first_rate"] == 0.5


def test_measure_dependencies_are_ordered():
    names = [m.name for m in MeasureSet.default().measures]
    assert names.index("success") > names.index("goal_error_m")
    assert names.index("spl") > names.index("success") and names.index("spl") > names.index("shortest_path_m")


def test_geodesic_goes_around_walls():
    free = np.ones((20, 20), dtype=bool)
    free[0:15, 10] = False  # a wall with a gap at the top
    d = geodesic_to_targets(free, (0.0, 0.0), 0.1, (0.55, 0.55), [((1.5, 0.5, 0), (1.6, 0.6, 1))], radius_m=0.05)
    assert d > 1.5  # straight line is ~1 m; around the wall is longer
    assert math.isinf(geodesic_to_targets(free, (0, 0), 0.1, (0.55, 0.55), [((50, 50, 0), (51, 51, 1))], 0.1))


def test_summary_splits_static_and_relocated():
    recs = [{"episode": "a", "success": 1.0, "spl": 0.5, "goal_error_m": 0.1, "relocated": False, "candidates_visited": 1, "time_s": 5},
            {"episode": "a", "success": 0.0, "spl": 0.0, "goal_error_m": None, "relocated": True, "candidates_visited": 3, "time_s": 9},
            {"episode": "b", "success": 1.0, "spl": 1.0, "goal_error_m": 0.3, "relocated": True, "candidates_visited": 1, "time_s": 4}]
    s = summarise(recs)
    assert s["episodes"] == 2 and s["queries"] == 3
    assert s["success_rate"] == pytest.approx(2 / 3, abs=1e-4) and s["static"]["success_rate"] == 1.0
    assert s["relocated"]["success_rate"] == 0.5 and s["mean_goal_error_m"] == pytest.approx(0.2)


def test_geodesic_passes_one_cell_passages():
    """`free` already says where the robot centre fits: a one-cell-wide passage is drivable."""
    free = np.zeros((10, 30), dtype=bool)
    free[5, :] = True  # a corridor one cell wide
    d = geodesic_to_targets(free, (0.0, 0.0), 0.1, (0.05, 0.55), [((2.8, 0.5, 0), (2.9, 0.6, 1))], radius_m=0.05)
    assert abs(d - 2.7) < 1e-6  # to the cell centre 0.05 m short of the target
