"""`falh-sim bench planner`: OMPL planning on ground-truth grids of seeded apartments."""
from __future__ import annotations

import argparse

from navigation.bench import bench_planner
from navigation.planning import PLANNERS, PlannerConfig
from robot_sim.world import TEMPLATES, ApartmentConfig, build_apartment
from scenarios.commands._args import non_negative_int, positive_float
from scenarios.nav_adapter import cost_grid_from_free_space

NAME = "planner"
HELP = "random start/goal pairs on seeded apartments: plan time, success, length vs grid shortest path"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=non_negative_int, nargs="+", default=[0, 1, 2], help="apartment seeds")
    p.add_argument("--templates", nargs="+", default=sorted(TEMPLATES), choices=sorted(TEMPLATES),
                   help="layout templates (each seed is built with each template)")
    p.add_argument("--pairs", type=non_negative_int, default=20, help="reachable pairs per apartment")
    p.add_argument("--unreachable", type=non_negative_int, default=3, help="sealed-goal pairs per apartment")
    p.add_argument("--planner", default=PlannerConfig.planner, choices=sorted(PLANNERS))
    p.add_argument("--budget", type=positive_float, default=PlannerConfig.time_budget_s, help="time budget per plan (s)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the pair sampler")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")


def run(args: argparse.Namespace) -> dict:
    grids, areas = [], []
    for template in args.templates:
        for seed in args.seeds:
            with build_apartment(ApartmentConfig(seed=seed, template=template)) as apt:
                grids.append(cost_grid_from_free_space(apt.free_space_grid(resolution=0.05)))
                areas.append(round(apt.area_m2, 1))
    result = bench_planner(grids, args.pairs, args.unreachable, args.seed,
                           PlannerConfig(planner=args.planner, time_budget_s=args.budget))
    result["apartments"] = [f"{t}/{s}" for t in args.templates for s in args.seeds]
    result["apartment_area_m2"] = areas
    result["unreachable_how"] = ("goals sealed by a closed ring wall; reported by the grid "
                                 "reachability pre-check as status 'unreachable'")
    return result


def format_human(r: dict) -> str:
    return (f"{r['planner']} on {r['grids']} apartments: success {r['success_rate']} of {r['reachable_pairs']}, "
            f"plan ms p50 {r['plan_ms_p50']} p95 {r['plan_ms_p95']}, length ratio p50 {r['length_ratio_p50']} "
            f"p95 {r['length_ratio_p95']}; unreachable {r['unreachable_statuses']} max {r['unreachable_ms_max']} ms")
