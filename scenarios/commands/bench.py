"""`falh-sim bench NAME [--json]`: run one named benchmark and report its figures.

Speed and size goals live here, not in timed tests. Each benchmark is one entry of BENCHES
(name -> Bench); adding the planner, retrieval or perception bench means adding an entry.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from typing import Callable

from scenarios.commands._args import non_negative_int, positive_int, seed_ranges

NAME = "bench"
HELP = "run a benchmark (memory, ...) and report its figures"


@dataclass(frozen=True)
class Bench:
    help: str
    run: Callable[[argparse.Namespace], dict]
    # options only this bench reads (prefix them with the bench name to keep them apart)
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None


def _memory(args: argparse.Namespace) -> dict:
    from falh.bench import memory_bench
    from falh.config import preset

    result = memory_bench(seed=args.seed, config=preset(args.preset))
    result["preset"] = args.preset
    return result


def _planner(args: argparse.Namespace) -> dict:
    from scenarios.planner_bench import run_planner_bench

    return run_planner_bench(args)


def _planner_arguments(parser: argparse.ArgumentParser) -> None:
    from scenarios.planner_bench import add_planner_arguments

    add_planner_arguments(parser)


def _perception_config(args: argparse.Namespace):
    from falh.config import preset

    name = "embedded" if args.preset == "default" else args.preset
    return name, preset(name).perception


def _retrieval(args: argparse.Namespace) -> dict:
    from scenarios.bench_perception import BenchConfig, run_retrieval_bench

    name, perception = _perception_config(args)
    cfg = BenchConfig(perception=perception, sensor_noise=args.sensor_noise)
    if args.seeds is not None:
        cfg = replace(cfg, seeds=args.seeds)
    result = run_retrieval_bench(cfg)
    result["preset"] = name
    return result


def _retrieval_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sensor-noise", action="store_true",
                        help="retrieval: pass the frames through the robot's D435i sensor model (depth noise, "
                             "holes, RGB noise), as the closed loop sees them")
    parser.add_argument("--seeds", type=seed_ranges, default=None, metavar="LIST",
                        help="retrieval: apartment seeds, e.g. '0-3,20-35' (default: the reported set "
                             "0-3,20-35; settings are tuned on 4-19, never on the reported set)")


def _perception(args: argparse.Namespace) -> dict:
    from scenarios.bench_perception import BenchConfig, run_perception_bench

    name, perception = _perception_config(args)
    result = run_perception_bench(BenchConfig(seeds=(0, 1), views_per_apartment=10, perception=perception),
                                  workers=args.perception_workers)
    result["preset"] = name
    return result


def _perception_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--perception-workers", type=positive_int, default=2, metavar="N",
                        help="perception: processes taking frames in turn for the throughput figure `fps` "
                             "(default 2, one per core of the 2-core target machine; 1 = one process only). "
                             "`ms_per_frame` and `fps_one_process` are always one process")


BENCHES: dict[str, Bench] = {
    "memory": Bench("FALH grid memory: MB per 20 m^2, query / visit-order latency, thread ingest rate", _memory),
    "planner": Bench("OMPL planning on seeded apartments: plan ms p50/p95, success on reachable pairs, length "
                     "vs grid shortest path, unreachable pairs", _planner, _planner_arguments),
    "retrieval": Bench("held-out renders: ap50, text top1/top3, paraphrase, image and novel-mesh top1, fps "
                       "(preset 'default' means the embedded models)", _retrieval, _retrieval_arguments),
    "perception": Bench("masks + encoding per 424x240 frame: fps (N processes), ms_per_frame and fps_one_process "
                        "(one), masks_per_frame", _perception, _perception_arguments),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    lines = "; ".join(f"{name}: {bench.help}" for name, bench in BENCHES.items())
    parser.add_argument("name", choices=sorted(BENCHES), help=lines)
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the synthetic data")
    parser.add_argument("--preset", default="default", help="FALH config preset (memory bench)")
    for bench in BENCHES.values():
        if bench.add_arguments is not None:
            bench.add_arguments(parser)


def run(args: argparse.Namespace) -> dict:
    return BENCHES[args.name].run(args)


def format_human(result: dict) -> str:
    width = max(len(k) for k in result)
    return "\n".join(f"{key:<{width}}  {value}" for key, value in result.items())
