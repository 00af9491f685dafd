"""`falh-sim demo`: the README's main job.

Until the closed-loop runner lands (issue 7) this builds the default dynamic-scenario apartment,
relocates objects as the dynamic suite does and records the world before and after to Rerun.
"""
from __future__ import annotations

import argparse
import time

import numpy as np


from robot_sim.world import ApartmentConfig, build_apartment
from robot_sim.world.topdown import render_topdown
from scenarios.commands._args import non_negative_int
from scenarios.viz import rerun_log

NAME = "demo"
HELP = "run the default scenario and write falh-demo.rrd"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=non_negative_int, default=3)
    p.add_argument("--template", default="two_room")
    p.add_argument("--relocate", type=non_negative_int, default=5)
    p.add_argument("--rrd", default="falh-demo.rrd", help="recording to write")
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict:
    t0 = time.perf_counter()
    rec = rerun_log.open_recording(args.rrd)
    try:
        with build_apartment(ApartmentConfig(seed=args.seed, template=args.template)) as apt:
            rec.set_time("step", sequence=0)
            rerun_log.log_apartment(rec, apt)
            rerun_log.log_objects(rec, apt.registry)
            rerun_log.log_image(rec, rerun_log.TOPDOWN, np.asarray(render_topdown(apt)))
            rerun_log.log_event(rec, f"built apartment seed {args.seed} ({args.template}) with {len(apt.registry)} objects")
            moves = apt.relocate_random(args.relocate, seed=args.seed)
            rec.set_time("step", sequence=1)
            for m in moves:
                rerun_log.log_event(rec, f"moved {m.id}: {m.from_support} -> {m.to_support}")
            rerun_log.log_objects(rec, apt.registry)
            rerun_log.log_image(rec, rerun_log.TOPDOWN, np.asarray(render_topdown(apt)))
            objects = len(apt.registry)
    finally:
        rerun_log.close_recording(rec)
    return {"rrd": args.rrd, "objects": objects, "relocations": len(moves), "wall_s": round(time.perf_counter() - t0, 2)}



