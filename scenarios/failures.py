"""Where a run's queries were lost, read from its per-query records after the fact.

Every screen since session 8 began by sorting the failures by hand: did the memory ever store the
target, did the search go and look at it, did fine search lift a goal on it, and was that goal
then passed over for another one? The records already say all of it (docs/scenarios.md, "Reading a
query record"); this module names the first stage at which each failed query went wrong, so that
a change can be aimed at the stage that loses the most queries. It reads scoring-side fields
only: nothing here is known to the robot.
"""
from __future__ import annotations

from scenarios.compare import Key
from scenarios.spec import Tolerances

# The stages, in the order a query passes them; a failure is counted at the first one it fails.
STAGES: dict[str, str] = {
    "stopped_too_far": "the chosen goal was on the target, and the robot did not stop within the stop radius of it",
    "passed_over": "fine search lifted a goal on the target, and another goal was chosen",
    "goal_beside_target": "the chosen goal was within twice the goal tolerance of the target, not within it",
    "looked_not_seen": "a candidate's memory point lay on the target, and fine search lifted no goal on it",
    "moved_away": "the target moved during the query, and no candidate visited lay on it where it went",
    "never_visited": "the memory held the target when the query began, and no candidate visited lay on it",
    "not_in_memory": "the memory held no mask near the target when the query began",
}
RANK_BUCKETS = ("1", "2-3", "4-8", ">8", "none")


def _within(value, limit: float) -> bool:
    return value is not None and value <= limit


def failure_stage(record: dict, tolerances: Tolerances = Tolerances()) -> str | None:
    """The first stage at which a query was lost (a key of STAGES), None for a success. The goal
    tolerance is the record's own (its scenario's); records written before session 33 carry
    none and are read with `tolerances`."""
    if record["success"]:
        return None
    goal_m = record.get("goal_tolerance_m", tolerances.goal_to_target_m)
    visits = record.get("visits") or []
    if _within(record.get("goal_error_m"), goal_m):
        return "stopped_too_far"
    if any(_within(v.get("goal_error_m"), goal_m) for v in visits):
        return "passed_over"
    if _within(record.get("goal_error_m"), 2 * goal_m):
        return "goal_beside_target"
    if any(_within(v.get("memory_error_m"), goal_m) for v in visits):
        return "looked_not_seen"
    if record.get("target_moved_during_query"):  # the memory's rank at the start was of its old place
        return "moved_away"
    if record.get("target_memory_rank") is None:
        return "not_in_memory"
    return "never_visited"


def rank_bucket(rank) -> str:
    if rank is None:
        return "none"
    return "1" if rank <= 1 else "2-3" if rank <= 3 else "4-8" if rank <= 8 else ">8"


def failure_table(records: dict[Key, dict], tolerances: Tolerances = Tolerances()) -> dict:
    """Failures counted by stage (all, static and relocated targets), by the memory's rank for
    the target when the query began, and listed query by query."""
    stages = {name: {"all": 0, "static": 0, "relocated": 0} for name in STAGES}
    ranks = {bucket: 0 for bucket in RANK_BUCKETS}
    listed = []
    for key in sorted(records):
        record = records[key]
        stage = failure_stage(record, tolerances)
        if stage is None:
            continue
        stages[stage]["all"] += 1
        stages[stage]["relocated" if record["relocated"] else "static"] += 1
        ranks[rank_bucket(record.get("target_memory_rank"))] += 1
        listed.append({"episode": key[0], "query_index": key[1], "query": record.get("query"), "stage": stage,
                       "relocated": bool(record["relocated"]), "target_memory_rank": record.get("target_memory_rank"),
                       "reason": record.get("reason")})
    return {"queries": len(records), "failures": len(listed), "stages": stages,
            "failures_by_memory_rank": ranks, "failed": listed}


def stage_markdown(table: dict) -> list[str]:
    """The stage counts as a markdown table, for `falh-sim failures` and the eval's summary.md."""
    lines = [f"{table['failures']} of {table['queries']} queries failed", "",
             "| stage | all | static | relocated | meaning |", "| --- | --- | --- | --- | --- |"]
    lines += [f"| {name} | {n['all']} | {n['static']} | {n['relocated']} | {STAGES[name]} |"
              for name, n in table["stages"].items()]
    ranks = ", ".join(f"{bucket}: {n}" for bucket, n in table["failures_by_memory_rank"].items())
    return lines + ["", f"the memory's rank for the target when the failed queries began: {ranks}"]
