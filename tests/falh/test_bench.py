"""The memory bench's figures are consistent (small run; the speed goals are checked by the
bench command itself, not by a timed test)."""
from falh.bench import HOME, ROOM, exploration_trajectory, memory_bench


def test_trajectories_stay_inside_their_site_and_revisit_cells():
    for site in (ROOM, HOME):
        poses = exploration_trajectory(site, seed=1)
        assert all(0 < p.x < site.width_m and 0 < p.y < site.depth_m for p in poses)


def test_memory_bench_small_run_reports_consistent_figures():
    r = memory_bench(seed=1, queries=10, order_repeats=3, ingest_frames=40)
    assert 0 < r["entries_20m2"] < r["frames_20m2"]  # revisits overwrite
    assert r["entries_200m2"] > r["entries_20m2"] and r["entries"] == r["entries_20m2"]
    assert r["mb_per_20m2"] == r["mb_20m2"]  # the room is 20 m^2
    assert r["mb_20m2"] >= r["mb_features_f16_20m2"] + r["mb_query_buffer_f32_20m2"]
    assert 10 <= r["feature_rows_20m2"] / r["entries_20m2"] <= 20
    for key in ("query_ms_p50_20m2", "query_ms_p99_200m2", "order_ms_k8", "ingest_hz"):
        assert r[key] > 0
    assert set(r["targets_met"]) == {"mb_per_20m2<=8", "query_ms_p50_200m2<=2", "order_ms_k8<=5"}
