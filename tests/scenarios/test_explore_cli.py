import json

from scenarios.cli import main


def test_explore_cli_short_run_reports_the_figures(capsys, tmp_path):
    out_png = tmp_path / "map.png"
    assert main(["explore", "--seed", "3", "--max-sim-s", "6", "--no-camera", "--map", str(out_png), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("coverage", "sim_time_s", "wall_time_s", "path_length_m", "collisions", "plans", "plan_ms_p50"):
        assert key in result
    assert result["collisions"] == 0 and result["plans"] >= 1
    assert 0.3 < result["coverage"] <= 1.0 and result["sim_time_s"] <= 6.1
    assert out_png.stat().st_size > 0


def test_explore_cli_names_the_bad_waypoint(capsys, tmp_path):
    bad = tmp_path / "wp.yaml"
    bad.write_text("- [1.0, 2.0]\n- [1.0, nope]\n")
    assert main(["explore", "--seed", "3", "--waypoints", str(bad), "--json"]) == 2
    err = capsys.readouterr().err
    assert "wp.yaml: waypoint 1 must be [x, y] or [x, y, yaw] numbers" in err
