"""The `falh-sim` console entry point.

Each subcommand lives in its own module under `scenarios.commands`. A command returns a dict of
figures; with `--json` that dict is printed as one JSON object on the last line of stdout.
User mistakes (errors derived from the packages' error bases) print one line and exit 2; any
other exception is a bug and keeps its traceback.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from typing import Any

from falh.errors import FalhError
from navigation.errors import NavigationError
from robot_sim.errors import SimError
from scenarios.errors import ScenarioError


def command_modules() -> list[str]:
    """Every public module in scenarios.commands is a subcommand (no list to edit, no merge conflicts)."""
    import pkgutil

    import scenarios.commands

    return sorted(m.name for m in pkgutil.iter_modules(scenarios.commands.__path__) if not m.name.startswith("_"))


USER_ERRORS = (SimError, FalhError, NavigationError, ScenarioError, FileNotFoundError)


class OneLineParser(argparse.ArgumentParser):
    """argparse prints usage plus the error; users asked for one line naming the problem."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="falh-sim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name in command_modules():
        module = importlib.import_module(f"scenarios.commands.{name}")
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.add_argument("--debug", action="store_true", help="show tracebacks for input errors too")
        p.set_defaults(_run=module.run, _format=getattr(module, "format_human", None))
    return parser


def emit(result: dict[str, Any], as_json: bool, formatter=None) -> None:
    if as_json:
        print(json.dumps(result, sort_keys=False))
    elif formatter is not None:
        print(formatter(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        result = args._run(args)
    except USER_ERRORS as exc:
        if args.debug:
            raise
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        sys.stderr.write(f"falh-sim {args.command}: error: {message}\n")
        return 2
    if result is not None:
        emit(result, getattr(args, "json", False), args._format)
    return 0


if __name__ == "__main__":
    sys.exit(main())
