"""`falh-sim train-encoder`: render labelled crops from the asset library and train the image
encoder's projection head (EfficientNet-Lite0 -> MiniLM space), then write it atomically."""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from falh.models.config import DEFAULT_HEAD
from scenarios.commands._args import non_negative_int
from scenarios.encoder_data import CropDataConfig
from scenarios.encoder_training import MASK_PASSES, TrainConfig, run_training

NAME = "train-encoder"
HELP = "train the default image encoder's projection head on crops rendered from the asset library"
DEFAULT_CACHE = Path.home() / ".cache" / "falh-sim" / "encoder"


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    p.add_argument("--seed", type=non_negative_int, default=d.seed, help="training seed (head init, batches, calibration)")
    p.add_argument("--train-apartments", type=non_negative_int, default=d.n_train_apartments, help="training apartments")
    p.add_argument("--augment-apartments", type=non_negative_int, default=d.n_augment_apartments,
                   help="training apartments also rendered in the augmented pass (recoloured objects, procedural stand-ins)")
    p.add_argument("--mask-apartments", type=non_negative_int, default=d.n_mask_apartments,
                   help="training apartments also rendered as crops of the pipeline's own masks")
    p.add_argument("--mask-pass", choices=sorted(MASK_PASSES), default=d.mask_pass,
                   help="how the mask pass segments and cuts its views (session-3 reproduces the committed head)")
    p.add_argument("--val-apartments", type=non_negative_int, default=d.n_val_apartments, help="validation apartments")
    p.add_argument("--views", type=non_negative_int, default=CropDataConfig.views_per_apartment, help="views per apartment")
    p.add_argument("--detail-fraction", type=float, default=CropDataConfig.detail_fraction,
                   help="share of crops cut from each view's colour detail image (perception.detail_crops; 0 = none)")
    p.add_argument("--crop-size", type=non_negative_int, default=d.crop_size_px,
                   help="encoder input size in px (perception.models.crop_size_px must match the head)")
    p.add_argument("--epochs", type=non_negative_int, default=d.epochs)
    p.add_argument("--hidden", type=non_negative_int, default=d.hidden, help="hidden width of the head (0 = linear)")
    p.add_argument("--ensemble", type=non_negative_int, default=d.ensemble, help="heads trained from consecutive seeds and merged")
    p.add_argument("--tune-from-block", type=non_negative_int, default=d.tune_from_block,
                   help="fine-tune the backbone's MBConv blocks from this one on (0 = frozen backbone, 15 = last block only)")
    p.add_argument("--tune-lr", type=float, default=d.tune_lr, help="learning rate of the fine-tuned backbone layers")
    p.add_argument("--text-pool", type=non_negative_int, default=d.text_pool,
                   help="negative texts drawn per step for the image -> text term (0 = every training text)")
    p.add_argument("--positive-margin", type=float, default=d.positive_margin,
                   help="cosine margin a crop's positive texts must win by in the image -> text term (0 = none)")
    p.add_argument("--out", type=Path, default=DEFAULT_HEAD, help="where to write the head (.npz)")
    p.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE, help="backbone-feature cache")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def run(args: argparse.Namespace) -> dict:
    cfg = TrainConfig(seed=args.seed, n_train_apartments=args.train_apartments, n_val_apartments=args.val_apartments,
                      data=dataclasses.replace(CropDataConfig(), views_per_apartment=args.views,
                                               detail_fraction=args.detail_fraction), epochs=args.epochs,
                      hidden=args.hidden, n_augment_apartments=args.augment_apartments,
                      n_mask_apartments=args.mask_apartments, mask_pass=args.mask_pass, ensemble=max(1, args.ensemble),
                      tune_from_block=args.tune_from_block, tune_lr=args.tune_lr, crop_size_px=args.crop_size,
                      text_pool=args.text_pool, positive_margin=args.positive_margin)
    return run_training(cfg, args.cache_dir, args.out, log=lambda msg: print(msg, file=sys.stderr, flush=True))
