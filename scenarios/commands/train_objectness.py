"""`falh-sim train-objectness`: render labelled frames from the training apartments and train the
objectness map of the full-image source, then write its weights atomically."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from falh.models.config import DEFAULT_OBJECTNESS
from scenarios.commands._args import non_negative_int, positive_int
from scenarios.objectness_data import ObjectnessDataConfig
from scenarios.objectness_training import ObjectnessTrainConfig, run_objectness_training

NAME = "train-objectness"
HELP = "train the objectness map (things against structure) on frames rendered from the training apartments"
DEFAULT_CACHE = Path.home() / ".cache" / "falh-sim" / "objectness"


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = ObjectnessTrainConfig()
    p.add_argument("--seed", type=non_negative_int, default=d.seed, help="training seed (initialisation, batches, flips)")
    p.add_argument("--train-apartments", type=non_negative_int, default=d.n_train_apartments, help="training apartments")
    p.add_argument("--val-apartments", type=non_negative_int, default=d.n_val_apartments, help="validation apartments")
    p.add_argument("--epochs", type=non_negative_int, default=d.epochs)
    p.add_argument("--views", type=positive_int, default=d.data.views_per_apartment,
                   help="views rendered per apartment (a new count renders, and caches, new frames)")
    p.add_argument("--widths", type=lambda v: tuple(int(x) for x in v.split(",")), default=d.widths,
                   help="channels of the network's four levels, comma-separated (e.g. 16,24,32,48)")
    p.add_argument("--out", type=Path, default=DEFAULT_OBJECTNESS, help="where to write the weights (.npz)")
    p.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE, help="rendered-frame cache")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def run(args: argparse.Namespace) -> dict:
    cfg = ObjectnessTrainConfig(seed=args.seed, n_train_apartments=args.train_apartments,
                                n_val_apartments=args.val_apartments, epochs=args.epochs, widths=args.widths,
                                data=ObjectnessDataConfig(views_per_apartment=args.views))
    return run_objectness_training(cfg, args.cache_dir, args.out, log=lambda msg: print(msg, file=sys.stderr, flush=True))
