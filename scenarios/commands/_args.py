"""Argument types shared by subcommands."""
from __future__ import annotations

import argparse


def non_negative_int(text: str) -> int:
    """Seeds and counts: integers >= 0, refused with the offending text otherwise."""
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """Worker counts: integers >= 1."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def seed_ranges(text: str) -> tuple[int, ...]:
    """Seed lists as people write them: '0-3,20-35' or '5'."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first = non_negative_int(lo)
            last = non_negative_int(hi) if sep else first
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"expected seeds like '0-3,20-35', got {text!r}") from None
        if last < first:
            raise argparse.ArgumentTypeError(f"seed range {part.strip()!r} runs backwards")
        seeds.extend(range(first, last + 1))
    return tuple(seeds)


def add_runner_arguments(p: argparse.ArgumentParser) -> None:
    """The closed-loop runner's options that `run` and `eval` share."""
    from scenarios.runner import RUNNER_PRESETS

    p.add_argument("--falh-preset", metavar="NAME", help="FALH config preset for every scenario, replacing their own (e.g. retain)")
    p.add_argument("--runner-preset", metavar="NAME", default="default",
                   help=f"closed-loop runner config by name ({', '.join(sorted(RUNNER_PRESETS))})")
    p.add_argument("--independent-queries", action="store_true",
                   help="start every query from the state after exploration, not where the last one ended "
                        "(a screening protocol; the reported suites run in sequence)")


def runner_config_from(args: argparse.Namespace):
    """The RunnerConfig that add_runner_arguments' options name; the summary says which it was."""
    import dataclasses

    from scenarios.runner import runner_preset

    config = runner_preset(args.runner_preset)
    if args.independent_queries:
        config = dataclasses.replace(config, independent_queries=True)
    return config
