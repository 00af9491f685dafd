import json

import pytest

from scenarios.cli import main

REQUIRED = ["distance_m", "lidar_odom_error_m", "lidar_odom_error_pct", "wheel_odom_error_pct",
            "heading_error_deg", "sim_time_s", "wall_time_s", "realtime_factor", "camera_hz", "collisions"]


def test_short_drive_prints_the_figures_as_one_json_line(capsys, tmp_path):
    assert main(["drive", "--seed", "3", "--distance", "3", "--camera-hz", "2", "--json",
                 "--snapshot", str(tmp_path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    result = json.loads(out[-1])
    assert list(result)[:len(REQUIRED)] == REQUIRED
    assert result["distance_m"] >= 3.0 and result["collisions"] == 0
    assert result["lidar_odom_error_pct"] < 1.0
    assert 1.5 < result["camera_hz"] < 2.5
    names = {p.name for p in tmp_path.iterdir()}
    assert {"rgb_00.png", "depth_00.png", "lidar_00.png", "route.png"} <= names


def test_bad_distance_is_a_one_line_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["drive", "--distance", "-2"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "positive" in err[0]
