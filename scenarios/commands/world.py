"""`falh-sim world`: build an apartment headless and print its ground-truth registry."""
from __future__ import annotations

import argparse
import time

from robot_sim.world import TEMPLATES, ApartmentConfig, build_apartment
from scenarios.commands._args import non_negative_int
from scenarios.errors import ScenarioError

NAME = "world"
HELP = "build a seeded apartment headless and print its registry summary"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=non_negative_int, required=True, help="apartment seed (integer >= 0)")
    p.add_argument("--template", default=ApartmentConfig.template, help=f"layout template: {', '.join(sorted(TEMPLATES))}")
    p.add_argument("--relocate", type=non_negative_int, default=0, metavar="N", help="move N objects to other supports")
    p.add_argument("--move", action="append", default=[], metavar="OBJECT_ID=SUPPORT_ID",
                   help="move one object to a named support (repeatable); see the summary's supports")
    p.add_argument("--topdown", metavar="FILE.png", help="save a labelled top-down picture")
    p.add_argument("--registry", metavar="FILE.json", help="save the full ground-truth registry as JSON")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def run(args: argparse.Namespace) -> dict:
    t0 = time.perf_counter()
    with build_apartment(ApartmentConfig(seed=args.seed, template=args.template)) as apt:
        build_s = apt.build_s
        relocations = apt.relocate_random(args.relocate, seed=args.seed) if args.relocate else []
        for spec in args.move:
            object_id, sep, support_id = spec.partition("=")
            if not sep or not object_id or not support_id:
                raise ScenarioError(f"--move expects OBJECT_ID=SUPPORT_ID, got {spec!r}")
            relocations.append(apt.move_object(object_id, to_support=support_id))
        summary = apt.summary()
        if args.topdown:
            from robot_sim.world.topdown import render_topdown

            render_topdown(apt, args.topdown)
        if args.registry:
            apt.registry.save(args.registry)
    keep = ("id", "category", "variant", "colour", "room", "support", "position", "aabb")
    summary["objects"] = [{k: o[k] for k in keep} for o in summary["objects"]]
    summary["relocations"] = [r.to_json() for r in relocations]
    summary["build_s"] = round(build_s, 3)
    summary["total_s"] = round(time.perf_counter() - t0, 3)
    return summary


def format_human(result: dict) -> str:
    lines = [f"apartment seed {result['seed']} ({result['template']}), {result['area_m2']} m2, built in {result['build_s']} s"]
    for room in result["rooms"]:
        n = sum(1 for o in result["objects"] if o["room"] == room["name"])
        lines.append(f"  {room['name']:<12} {room['kind']:<9} {room['area_m2']:6.1f} m2  {n:2d} objects")
    for r in result["relocations"]:
        lines.append(f"  moved {r['id']}: {r['from']['support']} -> {r['to']['support']}")
    return "\n".join(lines)
