"""Suites of scenarios: run episodes in local worker processes, write per-query JSONL, resume.

Results do not depend on the worker count: each episode is deterministic on its own (its own
PyBullet client, seeded sensors, the memory thread in deterministic mode), and records are
sorted by (episode, query) before summarising. Every finished episode's records are appended
to the JSONL file at once (fsync'd), so an interrupted evaluation keeps them and `--resume`
skips those episodes.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from falh.config import preset
from scenarios.errors import ScenarioError
from scenarios.failures import failure_stage, failure_table, stage_markdown
from scenarios.metrics import summarise
from scenarios.orphans import exit_with_parent
from scenarios.runner import EpisodeRunner, RunnerConfig
from scenarios.spec import Scenario, load_scenario

SUITES_DIR = Path(__file__).parent  # built-in suites: scenarios/static, dynamic, tuning, tuning-b
BUILTIN_SUITES = ("static", "dynamic", "tuning", "tuning-b")


def resolve_suite(name_or_path: str) -> list[Path]:
    """A folder of YAML files, one YAML file, or a built-in suite name (`static`, `dynamic`, `tuning`, `tuning-b`)."""
    path = Path(name_or_path)
    if not path.exists() and name_or_path in BUILTIN_SUITES:
        path = SUITES_DIR / name_or_path
    if path.is_file():
        return [path]
    if path.is_dir():
        files = sorted(path.glob("*.yaml"))
        if not files:
            raise ScenarioError(f"{path}: no scenario files (*.yaml) in this folder")
        return files
    raise ScenarioError(f"{name_or_path}: no such suite or scenario file; built-in suites: {list(BUILTIN_SUITES)}")


def _episode_id(path: Path) -> str:
    return path.stem


def _print_progress(message: str) -> None:
    print(f"  {message}", file=sys.stderr, flush=True)


def _run_one(path: str, runner_config: RunnerConfig, rrd_dir: str | None, rrd_file: str | None = None,
             verbose: bool = False, falh_preset: str | None = None) -> tuple[str, list[dict], dict, float]:
    scenario = load_scenario(path)
    if falh_preset is not None:
        scenario = dataclasses.replace(scenario, falh_preset=falh_preset)
    eid = _episode_id(Path(path))
    rrd = rrd_file or (os.path.join(rrd_dir, f"{eid}.rrd") if rrd_dir else None)
    result = EpisodeRunner(scenario, runner_config, rrd=rrd, episode_id=eid,
                           progress=_print_progress if verbose else None).run()
    return eid, result.records, result.exploration, result.wall_s


def _append_jsonl(path: Path, records: list[dict]) -> None:
    with open(path, "a", encoding="utf-8") as f:
        for r in records:
            f.write(json.dumps(r, sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _write_jsonl(path: Path, records: list[dict]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
    os.replace(tmp, path)


def read_jsonl(path: Path) -> list[dict]:
    records = []
    if not path.exists():
        return records
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            raise ScenarioError(f"{path}: line {n} is not JSON (a run was cut mid-write?); delete that line to resume") from None
    return records


@dataclass
class EvalResult:
    records: list[dict]
    summary: dict


def evaluate(files: list[Path], out_dir: Path, workers: int = 1, resume: bool = False, runner_config: RunnerConfig | None = None,
             rrd_dir: Path | None = None, progress: Callable[[str], None] | None = None, single_rrd: Path | None = None,
             ray_address: str | None = None, falh_preset: str | None = None) -> EvalResult:
    """falh_preset, when given, replaces every scenario's own (an ablation over a whole suite)."""
    if falh_preset is not None:
        preset(falh_preset)  # an unknown name fails here, listing the valid ones
    verbose = progress is not None  # episodes in worker processes report their own steps then
    progress = progress or (lambda m: None)
    runner_config = runner_config or RunnerConfig()
    # Validate every file before spending minutes on the first episode.
    scenarios: dict[str, Scenario] = {}
    for f in files:
        scenarios[_episode_id(f)] = load_scenario(f)
    if len(scenarios) != len(files):
        raise ScenarioError("two scenario files share a file name; episode ids must be unique")
    out_dir.mkdir(parents=True, exist_ok=True)
    jsonl = out_dir / "queries.jsonl"
    done_records = read_jsonl(jsonl) if resume else []
    if not resume and jsonl.exists():
        jsonl.unlink()
    done = {r["episode"] for r in done_records}
    expected = {eid: len(s.queries) for eid, s in scenarios.items()}
    complete = {e for e in done if sum(1 for r in done_records if r["episode"] == e) == expected.get(e, -1)}
    if len(complete) != len(done):  # an episode cut mid-way: drop its partial records and run it again
        done_records = [r for r in done_records if r["episode"] in complete]
        _write_jsonl(jsonl, done_records)
    # Per episode, what its exploration did (sim time, memory cells, frames): kept beside the
    # query records, for the complete episodes only.
    explorations = out_dir / "explorations.jsonl"
    _write_jsonl(explorations, [e for e in read_jsonl(explorations) if e["episode"] in complete] if resume else [])
    todo = [f for f in files if _episode_id(f) not in complete]
    if rrd_dir is not None:
        rrd_dir.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    records = list(done_records)
    if complete:
        progress(f"resuming: {len(complete)} episodes already done, {len(todo)} to run")
    def collect(outcome) -> None:
        eid, recs, expl, wall = outcome
        _append_jsonl(jsonl, recs)  # on disk at once: kept even if a later episode fails
        records.extend(recs)
        _append_jsonl(explorations, [{"episode": eid, "wall_s": round(wall, 1), **expl}])
        progress(f"{eid}: {sum(r['success'] for r in recs):.0f}/{len(recs)} found ({wall:.0f} s)")

    rrd = str(rrd_dir) if rrd_dir else None
    if ray_address is not None:
        for outcome in _run_on_ray(ray_address, [str(f) for f in todo], runner_config, rrd, falh_preset):
            collect(outcome)
    else:
        # One fresh process per episode, whatever the worker count: no simulator, planner or
        # encoder state carries from one episode to the next.
        with ProcessPoolExecutor(max_workers=max(1, workers), max_tasks_per_child=1, initializer=exit_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(_run_one, str(f), runner_config, rrd, str(single_rrd) if single_rrd else None, verbose,
                                   falh_preset) for f in todo]
            try:
                for fut in as_completed(futures):
                    collect(fut.result())
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
    records.sort(key=lambda r: (r["episode"], r["query_index"]))
    summary = summarise(records)
    summary["wall_s"] = round(time.perf_counter() - wall0, 1)
    summary["workers"] = workers
    summary["falh_preset"] = falh_preset  # None: each scenario's own
    summary["jsonl"] = str(jsonl)
    write_summary(out_dir, summary, records)
    return EvalResult(records, summary)


def _run_on_ray(address: str, paths: list[str], runner_config: RunnerConfig, rrd_dir: str | None,
                falh_preset: str | None = None):
    """The same episodes as remote tasks; `address` is a Ray cluster address or "local"."""
    try:
        import ray
    except ImportError:
        raise ScenarioError("--ray needs the optional extra: pip install 'falh-sim[ray]'") from None
    ray.init(address=None if address == "local" else address, ignore_reinit_error=True, log_to_driver=False)
    # max_calls=1: a fresh worker process per episode, as locally.
    remote = ray.remote(max_calls=1)(_run_one)
    pending = [remote.remote(p, runner_config, rrd_dir, None, False, falh_preset) for p in paths]
    while pending:  # yield each episode as it ends, so its records reach the JSONL at once
        ready, pending = ray.wait(pending, num_returns=1)
        yield ray.get(ready[0])


def write_summary(out_dir: Path, summary: dict, records: list[dict]) -> None:
    tmp = out_dir / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1))
    os.replace(tmp, out_dir / "summary.json")
    tmp = out_dir / "summary.md.tmp"
    tmp.write_text(markdown_table(summary, records))
    os.replace(tmp, out_dir / "summary.md")


def markdown_table(summary: dict, records: list[dict]) -> str:
    def fmt(v):
        return "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))

    lines = ["| targets | queries | success rate | SPL | mean goal error (m) | mean candidates | mean time (s) | max pose error (m) | memory ranks target first |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, block in (("all", summary), ("static", summary["static"]), ("relocated", summary["relocated"])):
        lines.append(f"| {name} | {block['queries']} | {fmt(block['success_rate'])} | {fmt(block['spl'])} | "
                     f"{fmt(block['mean_goal_error_m'])} | {fmt(block['mean_candidates_visited'])} | {fmt(block['mean_time_s'])} | "
                     f"{fmt(block.get('max_pose_error_m'))} | {fmt(block.get('memory_first_rate'))} |")
    if records:  # where the failures were lost (`falh-sim failures`)
        lines += [""] + stage_markdown(failure_table({(str(r["episode"]), int(r["query_index"])): r for r in records}))
    lines += ["", "| episode | # | query | kind | target | relocated | success | SPL | goal error | lost at | reason |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in records:
        lines.append(f"| {r['episode']} | {r['query_index']} | {r['query']} | {r['kind']} | {r['target']} | {r['relocated']} | "
                     f"{fmt(r['success'])} | {fmt(r['spl'])} | {fmt(r['goal_error_m'])} | {failure_stage(r) or '-'} | {r['reason']} |")
    return "\n".join(lines) + "\n"
