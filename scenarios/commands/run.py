"""`falh-sim run FILE.yaml`: one scenario end to end; per-query JSONL plus a summary."""
from __future__ import annotations

import argparse
from pathlib import Path

from scenarios.commands._args import add_runner_arguments, runner_config_from
from scenarios.commands._progress import reporter
from scenarios.evaluate import evaluate, markdown_table

NAME = "run"
HELP = "run one scenario file end to end (closed loop) and score it"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="scenario YAML (see docs/scenarios.md)")
    p.add_argument("--rrd", help="write a Rerun recording of the episode here")
    p.add_argument("--out", default="falh-results", help="folder for queries.jsonl, summary.json, summary.md")
    add_runner_arguments(p)
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict:
    path = Path(args.file)
    result = evaluate([path], Path(args.out), workers=1, progress=reporter(args),
                      single_rrd=Path(args.rrd) if args.rrd else None, falh_preset=args.falh_preset,
                      runner_config=runner_config_from(args))
    result.summary["runner_preset"] = args.runner_preset
    if args.independent_queries:
        result.summary["independent_queries"] = True
    if not args.json:
        print(markdown_table(result.summary, result.records))
    return result.summary


def format_human(result: dict) -> str:
    return f"success rate {result['success_rate']}, SPL {result['spl']} over {result['queries']} queries ({result['wall_s']} s)"
