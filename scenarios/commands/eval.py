"""`falh-sim eval SUITE`: every scenario of a suite, in local worker processes (or on Ray)."""
from __future__ import annotations

import argparse
from pathlib import Path

from scenarios.commands._args import add_runner_arguments, non_negative_int, runner_config_from
from scenarios.commands._progress import reporter
from scenarios.evaluate import evaluate, markdown_table, resolve_suite
from scenarios.errors import ScenarioError

NAME = "eval"
HELP = "evaluate a suite (static, dynamic, tuning, tuning-b, or a folder of scenario files)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("suite", help="static, dynamic, tuning, tuning-b, a folder of *.yaml, or one file")
    p.add_argument("--workers", type=non_negative_int, default=1, help="local worker processes (results do not depend on it)")
    p.add_argument("--ray", metavar="ADDRESS", help="run episodes on a Ray cluster (pip install 'falh-sim[ray]')")
    p.add_argument("--out", default=None, help="results folder (default falh-results/<suite>)")
    p.add_argument("--resume", action="store_true", help="keep finished episodes in the results folder and run the rest")
    p.add_argument("--rrd-dir", help="write one Rerun recording per episode into this folder")
    add_runner_arguments(p)
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict:
    files = resolve_suite(args.suite)
    if args.workers < 1:
        raise ScenarioError("--workers must be >= 1")
    out = Path(args.out) if args.out else Path("falh-results") / Path(args.suite.rstrip("/")).name
    result = evaluate(files, out, workers=args.workers, resume=args.resume, progress=reporter(args),
                      rrd_dir=Path(args.rrd_dir) if args.rrd_dir else None, ray_address=args.ray,
                      falh_preset=args.falh_preset,
                      runner_config=runner_config_from(args))
    result.summary["runner_preset"] = args.runner_preset
    if args.independent_queries:
        result.summary["independent_queries"] = True
    if not args.json:
        print(markdown_table(result.summary, result.records))
    return result.summary


def format_human(result: dict) -> str:
    return (f"{result['episodes']} episodes, {result['queries']} queries: success rate {result['success_rate']}, "
            f"SPL {result['spl']} (static {result['static']['success_rate']}, relocated {result['relocated']['success_rate']}); "
            f"{result['wall_s']} s")
