"""Query by query, what a change did to a suite: two runs' records paired on (episode, query).

A suite's success rate moves by about three queries in fifty when only the robot's path changes
(every query starts where the last one ended), so two success rates say little. The queries that
changed say more: the gained and lost ones, and an exact two-sided sign test on them, which asks
how often a coin would split the changed queries at least this unevenly.
"""
from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

from scenarios.errors import ScenarioError

Key = tuple[str, int]


def read_query_records(path: Path) -> dict[Key, dict]:
    """A run's per-query records by (episode, query_index), from `queries.jsonl`, a gzipped copy
    (docs/records/) or a results folder holding `queries.jsonl`."""
    path = Path(path)
    if path.is_dir():
        path = path / "queries.jsonl"
    if not path.is_file():
        raise ScenarioError(f"{path}: no such query-record file")
    opener = gzip.open if path.suffix == ".gz" else open
    records: dict[Key, dict] = {}
    with opener(path, "rt", encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                raise ScenarioError(f"{path}: line {n} is not JSON") from None
            missing = [k for k in ("episode", "query_index", "success", "relocated") if k not in record]
            if missing:
                raise ScenarioError(f"{path}: line {n} is no query record (no {', '.join(missing)})")
            key = (str(record["episode"]), int(record["query_index"]))
            if key in records:
                raise ScenarioError(f"{path}: line {n} repeats episode {key[0]} query {key[1]}")
            records[key] = record
    return records


def sign_test_p(gained: int, lost: int) -> float:
    """Two-sided exact sign test: the chance that a fair coin splits gained + lost changed
    queries at least as unevenly (1.0 when nothing changed)."""
    n = gained + lost
    if n == 0:
        return 1.0
    k = min(gained, lost)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def _same_run(a: dict, b: dict) -> bool:
    """The query went the same way in both runs: same outcome, reason, time and path."""
    return all(a.get(k) == b.get(k) for k in ("success", "reason", "time_s", "path_length_m"))


def compare_runs(base: dict[Key, dict], new: dict[Key, dict]) -> dict:
    common = sorted(set(base) & set(new))
    if not common:
        raise ScenarioError("the two runs share no (episode, query_index): are they runs of the same suite?")

    def block(keys: list[Key]) -> dict:
        gained = [k for k in keys if new[k]["success"] > base[k]["success"]]
        lost = [k for k in keys if new[k]["success"] < base[k]["success"]]
        return {"queries": len(keys), "base_successes": int(sum(base[k]["success"] for k in keys)),
                "new_successes": int(sum(new[k]["success"] for k in keys)), "gained": len(gained),
                "lost": len(lost), "sign_test_p": round(sign_test_p(len(gained), len(lost)), 4)}

    out = block(common)
    out["identical"] = sum(_same_run(base[k], new[k]) for k in common)
    # Split by the base run's label: a relocation is a property of the scenario, not of the run.
    out["static"] = block([k for k in common if not base[k]["relocated"]])
    out["relocated"] = block([k for k in common if base[k]["relocated"]])
    out["only_in_base"] = len(set(base) - set(new))
    out["only_in_new"] = len(set(new) - set(base))
    out["changed"] = [{"episode": k[0], "query_index": k[1], "query": base[k].get("query"),
                       "change": "gained" if new[k]["success"] > base[k]["success"] else "lost",
                       "base_reason": base[k].get("reason"), "new_reason": new[k].get("reason")}
                      for k in common if new[k]["success"] != base[k]["success"]]
    return out
