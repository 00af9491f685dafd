"""`falh-sim bench <name>`: speed and quality benchmarks, one module per bench."""
from __future__ import annotations

import argparse
import importlib

NAME = "bench"
HELP = "run a benchmark (planner, ...)"

# bench name -> module under scenarios.commands defining HELP, add_arguments(p), run(args)
BENCHES = {"planner": "bench_planner"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="bench", required=True, parser_class=type(p))
    for name, module_name in BENCHES.items():
        module = importlib.import_module(f"scenarios.commands.{module_name}")
        q = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(q)
        q.set_defaults(_bench_run=module.run)


def run(args: argparse.Namespace) -> dict:
    return {"bench": args.bench, **args._bench_run(args)}


def format_human(result: dict) -> str:
    module = importlib.import_module(f"scenarios.commands.{BENCHES[result['bench']]}")
    if hasattr(module, "format_human"):
        return module.format_human(result)
    return "\n".join(f"{k}: {v}" for k, v in result.items())
