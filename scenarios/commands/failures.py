"""`falh-sim failures RECORDS`: the stage at which each failed query of a run was lost."""
from __future__ import annotations

import argparse
from pathlib import Path

from scenarios.compare import read_query_records
from scenarios.errors import ScenarioError
from scenarios.failures import failure_table, stage_markdown
from scenarios.spec import Tolerances

NAME = "failures"
HELP = "where a run's failed queries were lost: not stored, never visited, not seen, passed over, stopped too far"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("records", help="a run's queries.jsonl, its .jsonl.gz copy, or its results folder")
    p.add_argument("--goal-tolerance", type=float, default=Tolerances.goal_to_target_m,
                   help="metres from the target's box that count as a goal on it, for records that carry no goal_tolerance_m "
                        "(those written before session 33)")
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict:
    records = read_query_records(Path(args.records))
    if not records:
        raise ScenarioError(f"{args.records}: holds no query records")
    if args.goal_tolerance <= 0:
        raise ScenarioError(f"--goal-tolerance: need a positive distance, got {args.goal_tolerance}")
    return failure_table(records, Tolerances(goal_to_target_m=args.goal_tolerance))


def format_human(result: dict) -> str:
    lines = stage_markdown(result) + [""]
    lines += [f"{f['stage']:18s} {f['episode']} q{f['query_index']} {f['query']!s} (rank {f['target_memory_rank']}): {f['reason']}"
              for f in result["failed"]]
    return "\n".join(lines)
