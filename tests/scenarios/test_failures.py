"""`falh-sim failures`: each failed query counted at the first stage it failed."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from scenarios.failures import failure_stage, failure_table
from scenarios.spec import Tolerances


def _record(index: int, success: float = 0.0, goal_error_m=None, visits=(), rank=None, relocated=False) -> dict:
    return {"episode": "e", "query_index": index, "query": f"q{index}", "success": success, "relocated": relocated,
            "reason": "best of 2 possible goals", "goal_error_m": goal_error_m, "target_memory_rank": rank,
            "visits": list(visits)}


def _visit(memory_error_m=None, goal_error_m=None) -> dict:
    return {"memory_error_m": memory_error_m, "goal_error_m": goal_error_m}


@pytest.mark.parametrize("record, stage", [
    (_record(0, success=1.0, goal_error_m=0.0), None),
    (_record(0, goal_error_m=0.0, rank=1), "stopped_too_far"),  # right goal, so it failed on the stop
    (_record(0, goal_error_m=4.0, visits=[_visit(0.0, 0.2), _visit(4.0, 4.0)], rank=1), "passed_over"),
    (_record(0, goal_error_m=0.8, visits=[_visit(0.0, 0.8)], rank=2), "goal_beside_target"),
    (_record(0, goal_error_m=3.0, visits=[_visit(0.1, None), _visit(3.0, 3.0)], rank=1), "looked_not_seen"),
    (_record(0, goal_error_m=3.0, visits=[_visit(2.0, 3.0)], rank=4), "never_visited"),
    # ranked first where it stood when the query began, then moved: not a search that missed it
    (dict(_record(0, goal_error_m=3.0, visits=[_visit(2.0, 3.0)], rank=1), target_moved_during_query=True), "moved_away"),
    (dict(_record(0, goal_error_m=3.0, visits=[_visit(0.1, None)], rank=1), target_moved_during_query=True), "looked_not_seen"),
    (_record(0, goal_error_m=None, visits=[_visit(2.0, None)], rank=None), "not_in_memory"),
])
def test_a_failure_is_counted_at_the_first_stage_it_failed(record, stage):
    assert failure_stage(record) == stage


def test_the_goal_tolerance_moves_the_stage_boundaries():
    record = _record(0, goal_error_m=0.7, visits=[_visit(0.7, 0.7)], rank=1)
    assert failure_stage(record) == "goal_beside_target"
    assert failure_stage(record, Tolerances(goal_to_target_m=0.8)) == "stopped_too_far"
    assert failure_stage(dict(record, goal_tolerance_m=0.8)) == "stopped_too_far"  # the record's own wins
    assert failure_stage(dict(record, goal_tolerance_m=0.5), Tolerances(goal_to_target_m=0.8)) == "goal_beside_target"


def test_the_table_splits_static_from_relocated_and_buckets_the_memory_rank():
    records = {("e", i): r for i, r in enumerate([
        _record(0, success=1.0, goal_error_m=0.0, rank=1),
        _record(1, goal_error_m=3.0, visits=[_visit(2.0, 3.0)], rank=12, relocated=True),
        _record(2, goal_error_m=3.0, visits=[_visit(2.0, 3.0)], rank=2),
        _record(3, goal_error_m=None, rank=None),
    ])}
    table = failure_table(records)
    assert (table["queries"], table["failures"]) == (4, 3)
    assert table["stages"]["never_visited"] == {"all": 2, "static": 1, "relocated": 1}
    assert table["stages"]["not_in_memory"]["all"] == 1
    assert table["failures_by_memory_rank"] == {"1": 0, "2-3": 1, "4-8": 0, ">8": 1, "none": 1}
    assert [(f["query_index"], f["stage"]) for f in table["failed"]] == [(1, "never_visited"), (2, "never_visited"),
                                                                         (3, "not_in_memory")]


def test_the_command_prints_one_json_line_and_names_an_empty_file(tmp_path):
    path = tmp_path / "queries.jsonl"
    path.write_text(json.dumps(_record(0, goal_error_m=0.0, rank=1)) + "\n")
    done = subprocess.run([sys.executable, "-m", "scenarios.cli", "failures", str(tmp_path), "--json"],
                          capture_output=True, text=True, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["stages"]["stopped_too_far"]["all"] == 1
    path.write_text("")
    done = subprocess.run([sys.executable, "-m", "scenarios.cli", "failures", str(path)], capture_output=True, text=True)
    assert done.returncode != 0 and "holds no query records" in done.stderr
