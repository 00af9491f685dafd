"""`falh-sim bench planner`: OMPL planning on ground-truth grids of seeded apartments.

Ground truth is right here: the bench measures the planner, not the map."""
from __future__ import annotations

import argparse
import os

from navigation.bench import bench_planner
from navigation.planning import PLANNERS, PlannerConfig
from robot_sim.world import TEMPLATES, ApartmentConfig, build_apartment
from scenarios.commands._args import non_negative_int, positive_float
from scenarios.nav_adapter import cost_grid_from_free_space


def add_planner_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("planner bench (--seed seeds the start/goal sampler)")
    g.add_argument("--planner-apartment-seeds", type=non_negative_int, nargs="+", default=[0, 1, 2],
                   metavar="SEED", help="apartment seeds")
    g.add_argument("--planner-templates", nargs="+", default=sorted(TEMPLATES), choices=sorted(TEMPLATES),
                   metavar="TEMPLATE", help="layout templates (each seed is built with each template)")
    g.add_argument("--planner-pairs", type=non_negative_int, default=20, help="reachable pairs per apartment")
    g.add_argument("--planner-unreachable", type=non_negative_int, default=3, help="sealed-goal pairs per apartment")
    g.add_argument("--planner", default=PlannerConfig.planner, choices=sorted(PLANNERS), help="OMPL planner")
    g.add_argument("--planner-budget", type=positive_float, default=PlannerConfig.time_budget_s,
                   help="time budget per plan (s)")


def run_planner_bench(args: argparse.Namespace) -> dict:
    grids, areas = [], []
    for template in args.planner_templates:
        for seed in args.planner_apartment_seeds:
            with build_apartment(ApartmentConfig(seed=seed, template=template)) as apt:
                grids.append(cost_grid_from_free_space(apt.free_space_grid(resolution=0.05)))
                areas.append(round(apt.area_m2, 1))
    result = bench_planner(grids, args.planner_pairs, args.planner_unreachable, args.seed,
                           PlannerConfig(planner=args.planner, time_budget_s=args.planner_budget))
    result["cpu_count"] = os.cpu_count()
    result["load_average_1m"] = round(os.getloadavg()[0], 2)
    result["apartments"] = [f"{t}/{s}" for t in args.planner_templates for s in args.planner_apartment_seeds]
    result["apartment_area_m2"] = areas
    result["unreachable_how"] = ("goals sealed by a closed ring wall; reported by the grid "
                                 "reachability pre-check as status 'unreachable'")
    return result

