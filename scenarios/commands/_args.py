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
