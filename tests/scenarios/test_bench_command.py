"""The bench subcommand: dispatch by name through BENCHES, one JSON object on the last line."""
import json

import pytest

import scenarios.cli as cli
from scenarios.commands import bench


@pytest.fixture
def only_bench(monkeypatch):
    # Build the CLI from the bench module alone, so this test does not depend on other commands.
    monkeypatch.setattr(cli, "command_modules", lambda: ["bench"])


def test_bench_is_a_registered_command():
    assert "bench" in cli.command_modules()
    assert bench.NAME == "bench" and "memory" in bench.BENCHES


def test_json_is_the_last_line_and_benches_dispatch_by_name(only_bench, monkeypatch, capsys):
    monkeypatch.setitem(bench.BENCHES, "fake", bench.Bench("a fake", lambda args: {"seed": args.seed, "x": 1.5}))
    assert cli.main(["bench", "fake", "--json", "--seed", "7"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == {"seed": 7, "x": 1.5}


def test_unknown_bench_and_unknown_preset_are_one_line_errors(only_bench, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["bench", "nope"])
    assert info.value.code == 2 and "invalid choice" in capsys.readouterr().err
    assert cli.main(["bench", "memory", "--preset", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown FALH preset 'nope'; valid presets: default," in err
