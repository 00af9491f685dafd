"""`falh-sim demo`: the README's main job, a default dynamic scenario end to end.

Builds the apartment, explores it with the memory thread running, relocates objects, answers
text and reference-image queries coarse-to-fine, prints a summary table and writes
falh-demo.rrd (open it with `falh-sim replay falh-demo.rrd`).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from scenarios.commands._progress import reporter
from scenarios.evaluate import evaluate, markdown_table

NAME = "demo"
HELP = "run the default dynamic scenario end to end and write falh-demo.rrd"
DEMO_SCENARIO = Path(__file__).resolve().parents[1] / "demo.yaml"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default=str(DEMO_SCENARIO), help="scenario file (default: the built-in demo)")
    p.add_argument("--rrd", default="falh-demo.rrd", help="recording to write")
    p.add_argument("--out", default="falh-results/demo", help="folder for queries.jsonl and summaries")
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict:
    progress = reporter(args)
    if progress is not None:
        progress(f"demo: {args.scenario} -> {args.rrd}")
    result = evaluate([Path(args.scenario)], Path(args.out), progress=progress, single_rrd=Path(args.rrd))
    if not args.json:
        print(markdown_table(result.summary, result.records))
        print(f"recording: {args.rrd}  (falh-sim replay {args.rrd})")
    summary = dict(result.summary)
    summary["rrd"] = args.rrd
    return summary


def format_human(result: dict) -> str:
    return f"success rate {result['success_rate']} over {result['queries']} queries in {result['wall_s']} s"
