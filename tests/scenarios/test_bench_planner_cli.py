import json

from scenarios.cli import main


def test_bench_planner_cli_prints_one_json_object(capsys):
    assert main(["bench", "planner", "--planner-apartment-seeds", "0", "--planner-templates", "studio",
                 "--planner-pairs", "4", "--planner-unreachable", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["planner"] == "rrt_connect" and result["reachable_pairs"] == 4
    assert result["success_rate"] == 1.0 and result["unreachable_statuses"] == {"unreachable": 1}


def test_bench_planner_cli_refuses_unknown_planner(capsys):
    try:
        main(["bench", "planner", "--planner", "astar"])
    except SystemExit as exc:
        assert exc.code == 2
    assert "invalid choice: 'astar'" in capsys.readouterr().err
