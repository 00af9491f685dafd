"""`falh-sim compare BASE NEW`: which queries a change gained and lost, with a sign test."""
from __future__ import annotations

import argparse
from pathlib import Path

from scenarios.compare import compare_runs, read_query_records

NAME = "compare"
HELP = "compare two runs of one suite query by query (gained, lost, sign test)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("base", help="the baseline's queries.jsonl, its .jsonl.gz copy, or its results folder")
    p.add_argument("new", help="the changed run's records, in the same forms")
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict:
    return compare_runs(read_query_records(Path(args.base)), read_query_records(Path(args.new)))


def format_human(result: dict) -> str:
    lines = [f"{c['change'].upper():6s} {c['episode']} q{c['query_index']} {c['query']!s}: "
             f"{c['base_reason']} -> {c['new_reason']}" for c in result["changed"]]

    def line(name: str, b: dict) -> str:
        return (f"{name}: {b['base_successes']} -> {b['new_successes']} of {b['queries']} "
                f"(+{b['gained']} -{b['lost']}, sign test p = {b['sign_test_p']})")

    lines += [line("all", result), line("static", result["static"]), line("relocated", result["relocated"]),
              f"{result['identical']} of {result['queries']} queries ran identically"]
    if result["only_in_base"] or result["only_in_new"]:
        lines.append(f"unpaired: {result['only_in_base']} only in the base run, {result['only_in_new']} only in the new one")
    return "\n".join(lines)
