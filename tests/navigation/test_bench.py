from navigation.bench import bench_planner
from navigation.planning import PlannerConfig
from tests.navigation.synthetic import apartment


def test_bench_reports_success_length_ratio_and_sealed_goals_as_unreachable():
    grids = [apartment(s).truth_cost_grid() for s in (0, 1)]
    r = bench_planner(grids, pairs_per_grid=6, unreachable_per_grid=2, seed=0,
                      config=PlannerConfig(time_budget_s=0.2))
    assert r["reachable_pairs"] == 12 and r["success_rate"] == 1.0
    assert 0.5 < r["length_ratio_p50"] <= 1.15
    assert r["unreachable_pairs"] == 4 and r["unreachable_statuses"] == {"unreachable": 4}
    assert r["unreachable_within_budget"]
    assert r["plan_ms_p50"] <= r["plan_ms_p95"]
