"""`falh-sim compare`: two runs of a suite paired query by query, with an exact sign test."""
from __future__ import annotations

import gzip
import json
import subprocess
import sys

import pytest

from scenarios.compare import compare_runs, read_query_records, sign_test_p
from scenarios.errors import ScenarioError


def _record(episode: str, index: int, success: float, relocated: bool = False, reason: str = "confident match",
            time_s: float = 10.0) -> dict:
    return {"episode": episode, "query_index": index, "query": f"q{index}", "success": success, "relocated": relocated,
            "reason": reason, "time_s": time_s, "path_length_m": 2.0}


def _write(path, records, gz: bool = False) -> None:
    text = "".join(json.dumps(r) + "\n" for r in records)
    if gz:
        with gzip.open(path, "wt", encoding="utf-8") as f:
            f.write(text)
    else:
        path.write_text(text)


def test_the_sign_test_is_the_exact_binomial_tail():
    assert sign_test_p(0, 0) == 1.0
    assert sign_test_p(0, 9) == pytest.approx(2 / 2 ** 9)
    assert sign_test_p(3, 9) == pytest.approx(2 * sum((1, 12, 66, 220)) / 2 ** 12)  # 0.146, the session 31 head
    assert sign_test_p(5, 5) == 1.0


def test_runs_pair_on_episode_and_query_and_split_static_from_relocated(tmp_path):
    base = [_record("a", 0, 1.0), _record("a", 1, 0.0, relocated=True), _record("a", 2, 1.0), _record("b", 0, 1.0)]
    new = [_record("a", 0, 1.0), _record("a", 1, 1.0, relocated=True, reason="best of 2", time_s=30.0),
           _record("a", 2, 0.0, reason="best of 8", time_s=90.0)]
    _write(tmp_path / "base.jsonl.gz", base, gz=True)
    (tmp_path / "new").mkdir()
    _write(tmp_path / "new" / "queries.jsonl", new)  # a results folder works too
    result = compare_runs(read_query_records(tmp_path / "base.jsonl.gz"), read_query_records(tmp_path / "new"))
    assert (result["queries"], result["base_successes"], result["new_successes"]) == (3, 2, 2)
    assert (result["gained"], result["lost"], result["identical"]) == (1, 1, 1)
    assert (result["static"]["gained"], result["static"]["lost"]) == (0, 1)
    assert (result["relocated"]["gained"], result["relocated"]["lost"]) == (1, 0)
    assert (result["only_in_base"], result["only_in_new"]) == (1, 0)
    assert [(c["episode"], c["query_index"], c["change"]) for c in result["changed"]] == [("a", 1, "gained"), ("a", 2, "lost")]


def test_bad_record_files_name_the_file_and_line(tmp_path):
    path = tmp_path / "q.jsonl"
    path.write_text(json.dumps(_record("a", 0, 1.0)) + "\n{broken\n")
    with pytest.raises(ScenarioError, match=r"q.jsonl: line 2 is not JSON"):
        read_query_records(path)
    path.write_text(json.dumps({"episode": "a", "query_index": 0}) + "\n")
    with pytest.raises(ScenarioError, match=r"line 1 is no query record \(no success, relocated\)"):
        read_query_records(path)
    path.write_text(json.dumps(_record("a", 0, 1.0)) + "\n" + json.dumps(_record("a", 0, 0.0)) + "\n")
    with pytest.raises(ScenarioError, match="line 2 repeats episode a query 0"):
        read_query_records(path)
    with pytest.raises(ScenarioError, match="no such query-record file"):
        read_query_records(tmp_path / "missing.jsonl")
    _write(path, [_record("a", 0, 1.0)])
    other = tmp_path / "other.jsonl"
    _write(other, [_record("b", 0, 1.0)])
    with pytest.raises(ScenarioError, match="share no"):
        compare_runs(read_query_records(path), read_query_records(other))


def test_the_command_prints_one_json_object_last_and_one_line_errors(tmp_path):
    _write(tmp_path / "base.jsonl", [_record("a", 0, 1.0), _record("a", 1, 1.0)])
    _write(tmp_path / "new.jsonl", [_record("a", 0, 0.0), _record("a", 1, 1.0)])
    cmd = [sys.executable, "-m", "scenarios.cli", "compare", str(tmp_path / "base.jsonl"), str(tmp_path / "new.jsonl")]
    done = subprocess.run(cmd + ["--json"], capture_output=True, text=True, check=True)
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert (summary["gained"], summary["lost"], summary["sign_test_p"]) == (0, 1, 1.0)
    human = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    assert "LOST   a q0" in human and "all: 2 -> 1 of 2 (+0 -1" in human
    bad = subprocess.run(cmd[:4] + [str(tmp_path / "nope.jsonl"), str(tmp_path / "new.jsonl")], capture_output=True, text=True)
    assert bad.returncode == 2 and "nope.jsonl: no such query-record file" in bad.stderr
