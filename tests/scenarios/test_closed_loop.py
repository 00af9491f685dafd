"""A tiny scenario end to end: real PyBullet, real OMPL, real memory thread, real Rerun file."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from rerun.chunk import RrdReader

from scenarios.errors import ScenarioError
from scenarios.evaluate import evaluate, read_jsonl
from scenarios.spec import parse_scenario

TINY = {
    "name": "tiny",
    "world": {"seed": 4, "template": "studio", "n_objects": 25},
    "explore": {"mode": "waypoints", "waypoints": [[-1.0, 0.5], [-2.0, -1.0]], "time_limit_s": 40.0},
    "falh_preset": "test-doubles",
    # `also` so that the record shows every category that counts ("bowl" names no mug).
    "queries": [{"text": "bowl", "target": {"category": "bowl", "also": ["mug"]}, "time_limit_s": 25.0}],
    "events": [{"action": "move", "at": "after_exploration", "object": "bowl_01"}],
}
# Close looks (on by default) drive to each far-seen place after exploration. Tests of other
# features turn them off, so that each episode exercises what its test names (close looks have
# their own test); the tiny fixture and the worker tests keep the default runner.
WITHOUT_CLOSE_LOOKS = {"close_look_m": 0.0}
# The last approach squeezed within end_within_m (on by default), turned off where a test measures
# what happens before it.
WITHOUT_END_WITHIN = {"end_within_m": None, "squeeze_approaches": "none"}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    import yaml

    folder = tmp_path_factory.mktemp("tiny")
    path = folder / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    parse_scenario(TINY)  # the fixture itself is valid
    result = evaluate([path], folder / "out", single_rrd=folder / "tiny.rrd")
    return folder, result


def test_tiny_episode_is_scored_and_written(tiny_run):
    folder, result = tiny_run
    assert len(result.records) == 1
    rec = result.records[0]
    assert rec["relocated"] is True  # the bowl moved after exploration
    assert rec["target"] == "bowl" and rec["also"] == ["mug"]  # every category that counted
    for key in ("success", "spl", "goal_error_m", "candidates_visited", "time_s", "path_length_m", "memory_mb", "reason"):
        assert key in rec
    assert rec["time_s"] <= 25.0 + 1.0 and rec["memory_mb"] > 0
    assert rec["target_memory_rank"] is None or rec["target_memory_rank"] >= 1
    assert rec["target_memory_rank_end"] is None or rec["target_memory_rank_end"] >= 1
    assert isinstance(rec["odometry_recoveries"], int) and rec["odometry_recoveries"] >= 0
    assert rec["target_moved_during_query"] is False  # the bowl moved before the query, not during it
    assert read_jsonl(folder / "out" / "queries.jsonl") == [json.loads(json.dumps(rec, sort_keys=True))]
    summary = json.loads((folder / "out" / "summary.json").read_text())
    for key in ("episodes", "queries", "success_rate", "spl", "mean_goal_error_m", "wall_s", "static", "relocated"):
        assert key in summary
    assert summary["relocated"]["queries"] == 1 and summary["static"]["queries"] == 0
    assert rec["goal_tolerance_m"] == 0.5  # the scenario's, for `falh-sim failures`
    markdown = (folder / "out" / "summary.md").read_text()
    assert f"{int(rec['success'] == 0)} of 1 queries failed" in markdown and "| stage | all | static | relocated |" in markdown
    (explored,) = read_jsonl(folder / "out" / "explorations.jsonl")  # one line per episode
    assert explored["episode"] == "tiny" and explored["mode"] == "waypoints" and explored["wall_s"] > 0
    assert 0 < explored["sim_time_s"] <= 40.0 + 1.0 and explored["memory_entries"] > 0


def test_a_target_box_that_moved_came_or_went_during_the_query_is_told_apart_from_one_settling():
    from scenarios.runner import _boxes_moved

    bowl, mug = ((1.0, 1.0, 0.7), (1.2, 1.2, 0.8)), ((3.0, 0.0, 0.7), (3.1, 0.1, 0.8))
    settled = ((1.02, 1.0, 0.69), (1.22, 1.2, 0.79))
    assert not _boxes_moved([bowl, mug], [mug, settled])  # any order; 2 cm is settling
    assert _boxes_moved([bowl, mug], [mug, ((2.0, 1.0, 0.7), (2.2, 1.2, 0.8))])
    assert _boxes_moved([bowl, mug], [mug]) and _boxes_moved([bowl], [])  # one went


def test_recording_has_the_episode_streams(tiny_run):
    folder, _ = tiny_run
    entities = {str(c.entity_path) for c in RrdReader(str(folder / "tiny.rrd")).stream().to_chunks()}
    for expected in ("/world/apartment/walls", "/world/objects", "/world/robot/true", "/world/robot/estimated",
                     "/world/trajectory/true", "/world/trajectory/estimated", "/world/lidar/scan", "/world/robot/camera/rgb",
                     "/world/robot/camera/depth", "/world/map/occupancy/occupied", "/world/memory/cells", "/world/candidates",
                     "/events"):
        assert expected in entities, f"missing stream {expected}"


def test_missing_event_object_is_a_clear_error(tmp_path):
    import yaml

    from scenarios.errors import ScenarioError

    bad = dict(TINY, events=[{"action": "remove", "object": "unicorn_09"}])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ScenarioError, match=r"events\[0\].object: no object 'unicorn_09'"):
        evaluate([path], tmp_path / "out")


def test_an_event_the_world_refuses_names_the_file_and_the_event(tmp_path):
    """tuning-b/410's first draft moved a backpack where no free spot was left: the eval stopped
    on a world error that named neither the scenario nor the event."""
    import yaml

    bad = dict(TINY, explore={"mode": "waypoints", "waypoints": [[-1.0, 0.5]], "time_limit_s": 5.0},
               events=[{"action": "move", "at": "before_query", "query": 0, "object": "bowl_01",
                        "to_support": "kitchen/floor"}])
    path = tmp_path / "refused.yaml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ScenarioError, match=r"refused.yaml: events\[0\] \(move bowl_01, before query 0\): "
                                            r"support 'kitchen/floor' cannot host 'bowl_01': a bowl belongs on furniture"):
        evaluate([path], tmp_path / "out")


def test_an_ambiguous_query_text_is_refused_before_exploring(tmp_path):
    """Flat 202 holds a tennis ball and a soccer ball, so "ball" scored against one would fail a right answer."""
    import yaml

    bad = dict(TINY, world={"seed": 202, "template": "studio"}, events=[],
               queries=[{"text": "ball", "kind": "synonym", "target": {"category": "tennis ball"}}])
    path = tmp_path / "ball.yaml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ScenarioError, match=r"queries\[0\].target.also: the text 'ball' also names soccer ball \(soccer_ball_01\)"):
        evaluate([path], tmp_path / "out")


def _two_short_episodes(tmp_path):
    import yaml

    files = []
    for seed in (3, 5):
        data = dict(TINY, name=f"w{seed}", world={"seed": seed, "template": "studio", "n_objects": 25},
                    explore={"mode": "waypoints", "waypoints": [[-1.5, 0.0]], "time_limit_s": 15.0},
                    queries=[{"text": "book", "target": {"category": "book"}, "time_limit_s": 8.0}], events=[])
        path = tmp_path / f"w{seed}.yaml"
        path.write_text(yaml.safe_dump(data))
        files.append(path)
    return files


def _results(files, out_dir, **kwargs):
    speed_fields = {"perception_fps"}  # wall-clock speed, not a result
    out = evaluate(files, out_dir, **kwargs)
    return [{k: v for k, v in r.items() if k not in speed_fields} for r in out.records]


def test_worker_count_does_not_change_results(tmp_path):
    """Two short episodes with one and with two workers: identical per-query results."""
    files = _two_short_episodes(tmp_path)
    assert _results(files, tmp_path / "out1", workers=1) == _results(files, tmp_path / "out2", workers=2)


def test_perception_in_a_child_process_gives_the_in_process_results(tmp_path):
    """The memory's perception on a second core (the default) changes timing, never results."""
    from scenarios.runner import RunnerConfig

    files = _two_short_episodes(tmp_path)[:1]
    in_process = _results(files, tmp_path / "inline", runner_config=RunnerConfig(perception_process=False))
    assert RunnerConfig().perception_process
    assert _results(files, tmp_path / "child", runner_config=RunnerConfig()) == in_process


def test_ray_backend_gives_the_local_results(tmp_path):
    """The optional Ray backend (pip install 'falh-sim[ray]') on a local Ray instance."""
    pytest.importorskip("ray")
    files = _two_short_episodes(tmp_path)
    assert _results(files, tmp_path / "ray", ray_address="local") == _results(files, tmp_path / "local", workers=1)


def test_independent_queries_start_from_the_explored_state(tmp_path):
    """Each query runs in a forked copy of the explored episode: the first query is the
    sequential run's own, the second starts where the first did, with the events scheduled before
    it applied (the first query's during-query move at once); a failure in a copy reaches the caller."""
    import dataclasses

    from scenarios.runner import EpisodeRunner, RunnerConfig

    spec = dict(TINY, queries=[dict(TINY["queries"][0], time_limit_s=15.0),
                               {"text": "can", "target": {"category": "can"}, "time_limit_s": 15.0}],
                events=TINY["events"] + [{"action": "move", "at": "during_query", "query": 0, "after_s": 2.0,
                                          "object": "can_01", "seed": 3}])
    scenario = parse_scenario(spec)
    sequential = EpisodeRunner(scenario, RunnerConfig(**WITHOUT_CLOSE_LOOKS)).run().records
    independent = EpisodeRunner(scenario, RunnerConfig(independent_queries=True, **WITHOUT_CLOSE_LOOKS)).run().records
    def result(record):
        return {k: v for k, v in json.loads(json.dumps(record)).items() if k != "perception_fps"}  # wall-clock speed

    assert result(independent[0]) == result(sequential[0])
    # Where exploration left the robot (the move before query 1 settles the world for a moment).
    assert independent[1]["start_xy"] == pytest.approx(independent[0]["start_xy"], abs=0.05)
    assert math.dist(sequential[1]["start_xy"], independent[0]["start_xy"]) > 0.2
    assert independent[1]["relocated"] is True  # the can moved during query 0, before query 1 began

    with pytest.raises(ScenarioError, match="Rerun recording"):
        EpisodeRunner(scenario, RunnerConfig(independent_queries=True), rrd=tmp_path / "x.rrd")

    class Failing(EpisodeRunner):
        def _query(self, index, spec):
            raise ValueError("the query broke")

    one = dataclasses.replace(scenario, queries=scenario.queries[:1])
    with pytest.raises(RuntimeError, match="query 0 .independent. failed in its forked copy: ValueError: the query broke"):
        Failing(one, RunnerConfig(independent_queries=True)).run()


def test_a_forked_query_copy_runs_torch_after_the_parent_ran_it_on_two_threads():
    """OpenMP's thread pool does not survive fork: without the copy's switch to one thread its
    first convolution never returns (the encoders load torch on two threads)."""
    import os
    import select

    import torch

    from scenarios.runner import _torch_single_threaded_after_fork

    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        x, w = torch.randn(4, 3, 96, 96), torch.randn(16, 3, 3, 3)
        expected = torch.nn.functional.conv2d(x, w)  # the parent's pool is up
        read_fd, write_fd = os.pipe()
        pid = os.fork()
        if pid == 0:
            try:
                _torch_single_threaded_after_fork()
                same = torch.equal(torch.nn.functional.conv2d(x, w), expected)
                os.write(write_fd, b"same" if same else b"differs")
            finally:
                os._exit(0)
        os.close(write_fd)
        ready, _, _ = select.select([read_fd], [], [], 60.0)
        if not ready:
            os.kill(pid, 9)
        answer = os.read(read_fd, 16) if ready else b"hung"
        os.waitpid(pid, 0)
        os.close(read_fd)
        assert answer == b"same"
    finally:
        torch.set_num_threads(threads)


def test_resume_keeps_finished_episodes_and_refuses_a_cut_line(tiny_run):
    from scenarios.errors import ScenarioError

    folder, first = tiny_run
    explored = read_jsonl(folder / "out" / "explorations.jsonl")
    again = evaluate([folder / "tiny.yaml"], folder / "out", resume=True)  # nothing left to run
    assert again.records == first.records
    assert read_jsonl(folder / "out" / "explorations.jsonl") == explored  # kept for the finished episode
    jsonl = folder / "out" / "queries.jsonl"
    jsonl.write_text(jsonl.read_text() + '{"episode": "tiny", "query_in')
    with pytest.raises(ScenarioError, match="is not JSON"):
        evaluate([folder / "tiny.yaml"], folder / "out", resume=True)


def test_object_candidates_are_approached_and_confirmed(monkeypatch):
    """candidate_check="object": each candidate carries its object's world point from the memory;
    the robot approaches it and fine search looks for a mask there, confirmed or not."""
    import dataclasses

    from falh.config import preset
    from scenarios import runner as runner_module

    with_objects = lambda name: dataclasses.replace(  # noqa: E731
        preset(name), localizer=dataclasses.replace(preset(name).localizer, object_separation_m=0.4))
    monkeypatch.setattr(runner_module, "falh_preset", with_objects)
    spec = dict(TINY, events=[], queries=[dict(TINY["queries"][0], time_limit_s=60.0)])
    result = runner_module.EpisodeRunner(parse_scenario(spec), runner_module.RunnerConfig(candidate_check="object", **WITHOUT_CLOSE_LOOKS)).run()
    (rec,) = result.records
    assert rec["visits"], rec["reason"]
    for visit in rec["visits"]:
        assert len(visit["object_xyz"]) == 3 and visit["status"] in ("confirmed", "not confirmed", "not seen")
    with pytest.raises(ScenarioError, match="candidate_check"):
        runner_module.RunnerConfig(candidate_check="cells")
    with pytest.raises(ScenarioError, match="goal_rank"):
        runner_module.RunnerConfig(goal_rank="best")


def test_detail_crops_give_every_perceived_frame_the_cameras_detail_image(monkeypatch):
    """perception.detail_crops: the runner asks the camera for a detail image (RunnerConfig.
    detail_scale) and hands it, with the frame, to the memory and to fine search."""
    import dataclasses

    from falh.config import preset
    from scenarios import runner as runner_module

    with_detail = lambda name: dataclasses.replace(  # noqa: E731
        preset(name), perception=dataclasses.replace(preset(name).perception, detail_crops="average"))
    monkeypatch.setattr(runner_module, "falh_preset", with_detail)
    seen = []
    plain_rgbd = runner_module._rgbd

    def spy(frame, rgb_detail=None):
        out = plain_rgbd(frame, rgb_detail)
        seen.append((out.shape, out.detail_scale))
        return out

    monkeypatch.setattr(runner_module, "_rgbd", spy)
    spec = dict(TINY, events=[], queries=[dict(TINY["queries"][0], time_limit_s=20.0)])
    (rec,) = runner_module.EpisodeRunner(parse_scenario(spec), runner_module.RunnerConfig(detail_scale=3, **WITHOUT_CLOSE_LOOKS)).run().records
    assert rec["reason"]
    assert len(seen) > 5 and {scale for _, scale in seen} == {3}


def test_oracle_masks_perceive_only_the_registrys_objects_in_this_process(monkeypatch):
    """An oracle ablation (perception naming the oracle backends): the camera renders its
    segmentation, every perceived frame carries the instance image of movable objects only, and
    perception runs in this process even when a child process is asked for."""
    import dataclasses

    from falh.config import preset
    from scenarios import runner as runner_module
    from scenarios.oracle import OracleFrame

    oracle = preset("oracle-masks").perception
    with_oracle = lambda name: dataclasses.replace(preset(name), perception=dataclasses.replace(  # noqa: E731
        preset(name).perception, box_proposer=oracle.box_proposer, box_segmenter=oracle.box_segmenter,
        full_segmenter=oracle.full_segmenter))
    monkeypatch.setattr(runner_module, "falh_preset", with_oracle)
    seen = []
    plain_oracle_frame = runner_module.oracle_frame

    def spy(frame, body_ids, object_bodies):
        out = plain_oracle_frame(frame, body_ids, object_bodies)
        seen.append((set(np.unique(out.instance_ids)) - {-1}, set(object_bodies), set(np.unique(body_ids)) - {-1}))
        return out

    monkeypatch.setattr(runner_module, "oracle_frame", spy)
    spec = dict(TINY, events=[], queries=[dict(TINY["queries"][0], time_limit_s=20.0)])
    runner = runner_module.EpisodeRunner(parse_scenario(spec), runner_module.RunnerConfig(perception_process=True, **WITHOUT_CLOSE_LOOKS))
    (rec,) = runner.run().records
    assert rec["reason"] and isinstance(runner._last_falh_frame[1], OracleFrame)
    assert len(seen) > 5
    assert all(kept <= objects and kept == (in_view & objects) for kept, objects, in_view in seen)
    assert any(in_view - objects for _, objects, in_view in seen), "no furniture or wall was ever in view"
    assert runner.thread.synchronous, "the oracle's memory thread should perceive in this process"


def test_far_candidates_are_looked_at_from_closer():
    """look_within_m: a candidate whose object the memory saw from farther away is looked at from
    look_from_m (or from where the camera sees a low object), facing it; visits say which."""
    from scenarios import runner as runner_module

    spec = dict(TINY, events=[], queries=[dict(TINY["queries"][0], time_limit_s=60.0)])
    config = runner_module.RunnerConfig(look_within_m=0.8, look_from_m=0.6, **WITHOUT_CLOSE_LOOKS)
    (rec,) = runner_module.EpisodeRunner(parse_scenario(spec), config).run().records
    views = [v["view"] for v in rec["visits"] if "view" in v]
    assert "closer" in views, rec["visits"]
    assert all(v == "closer" or v.startswith(("stored (closer: ", "around the object (in line: ")) for v in views)
    with pytest.raises(ScenarioError, match="look_from_m"):
        runner_module.RunnerConfig(look_within_m=1.0, look_from_m=1.5)


def test_an_object_hidden_from_the_stored_side_is_looked_at_from_another_side():
    """A shelf side stands between the stored far camera and the object: no pose on that line
    sees it from look_from_m, so the look comes from the nearest free pose on another side."""
    from types import SimpleNamespace

    from navigation.candidate_goal import line_of_sight
    from navigation.types import Pose2D
    from scenarios.runner import EpisodeRunner, RunnerConfig
    from tests.navigation.synthetic import World

    grid = World.empty(8.0, 4.0).box(3.3, 0.8, 3.4, 3.2).truth_cost_grid()
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.session = SimpleNamespace(nav=SimpleNamespace(cost_grid=lambda: grid), latest_frame=None)
    cand = SimpleNamespace(pose=Pose2D(0.5, 2.0, 0.0), object_xyz=np.array([4.0, 2.0, 0.5]))
    robot = Pose2D(0.6, 0.6, 0.0)

    runner.config = RunnerConfig()
    visit = {}
    pose = runner._reachable_view(cand, robot, visit)
    assert visit["view"].startswith("around the object (in line: no free pose"), visit
    assert 1.3 - 1e-6 <= np.hypot(pose.x - 4.0, pose.y - 2.0) <= 2.5
    assert line_of_sight(grid, pose.xy, (4.0, 2.0), 0.25) and not grid.blocked_at(pose.xy[None])[0]
    assert abs(math.remainder(pose.yaw - math.atan2(2.0 - pose.y, 4.0 - pose.x), 2 * math.pi)) < 1e-9

    runner.config = RunnerConfig(view_from_any_side=False)  # off: back to the stored view
    visit = {}
    assert runner._reachable_view(cand, robot, visit) == cand.pose
    assert visit["view"].startswith("stored (closer: no free pose")


def test_a_stored_view_too_near_a_floor_object_steps_back_and_faces_it():
    """stored_view_sees_object: a stored pose 1.3 m from a floor object (below the image's lower
    edge from a 1.15 m camera pitched 12 degrees down) is replaced by the nearest free pose far
    enough to see it, facing it; a stored pose that is free and far enough is kept as it is."""
    from types import SimpleNamespace

    from navigation.types import Pose2D
    from scenarios.runner import EpisodeRunner, RunnerConfig
    from tests.navigation.synthetic import World

    pitch, half_fov, h = math.radians(12.0), math.radians(21.0), 240
    T = np.eye(4)
    T[:3, 2] = [math.cos(pitch), 0.0, -math.sin(pitch)]
    T[2, 3] = 1.15
    K = np.diag([1.0, (h / 2) / math.tan(half_fov), 1.0])
    grid = World.empty(8.0, 4.0).truth_cost_grid()
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.session = SimpleNamespace(nav=SimpleNamespace(cost_grid=lambda: grid),
                                     latest_frame=SimpleNamespace(T_world_cam_est=T, K=K, depth=np.zeros((h, 320))))
    hammer = np.array([5.0, 2.0, 0.02])
    near = SimpleNamespace(pose=Pose2D(3.7, 2.0, 0.3), object_xyz=hammer)
    robot = Pose2D(1.0, 2.0, 0.0)

    runner.config = RunnerConfig(stored_view_sees_object=True)
    stand_off = runner._view_distance(0.02)  # ~2.1 m
    visit = {}
    pose = runner._reachable_view(near, robot, visit)
    assert visit["view"].startswith("stored, facing the object (1.30 m from the object"), visit
    assert stand_off - 1e-6 <= math.hypot(pose.x - 5.0, pose.y - 2.0) <= stand_off + 0.2
    assert abs(math.remainder(pose.yaw - math.atan2(2.0 - pose.y, 5.0 - pose.x), 2 * math.pi)) < 1e-9

    far = SimpleNamespace(pose=Pose2D(2.6, 2.0, 0.3), object_xyz=hammer)  # 2.4 m: sees it
    visit = {}
    assert runner._reachable_view(far, robot, visit) == far.pose and "view" not in visit

    runner.config = RunnerConfig()  # off: the stored view as it is
    visit = {}
    assert runner._reachable_view(near, robot, visit) == near.pose and "view" not in visit


def test_a_stored_view_beside_a_counter_is_replaced_by_a_view_facing_its_object():
    """unreachable_view_free_m: a stored camera 0.5 m before a counter faces a point 1 m ahead,
    inside the counter, which no free pose sees on the 2-D map; the robot then looks at the
    candidate's object on the counter instead, over the counter's edge. Off: the candidate is
    given up, and the visit says why."""
    from types import SimpleNamespace

    from navigation.candidate_goal import line_of_sight
    from navigation.types import Pose2D
    from scenarios.runner import EpisodeRunner, RunnerConfig
    from tests.navigation.synthetic import World

    grid = World.empty(8.0, 4.0).box(2.5, 1.0, 3.3, 3.0).truth_cost_grid()
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.session = SimpleNamespace(nav=SimpleNamespace(cost_grid=lambda: grid), latest_frame=None)
    mug = np.array([2.8, 2.0, 0.9])  # 0.3 m behind the counter's front edge
    cand = SimpleNamespace(pose=Pose2D(2.0, 2.0, 0.0), object_xyz=mug)
    robot = Pose2D(0.6, 0.6, 0.0)

    runner.config = RunnerConfig()
    visit = {}
    assert runner._reachable_view(cand, robot, visit) is None
    assert visit["view"].startswith("none: no free pose reachable"), visit

    runner.config = RunnerConfig(unreachable_view_free_m=0.7)
    visit = {}
    pose = runner._reachable_view(cand, robot, visit)
    assert visit["view"].startswith("around the object, over its support (none: no free pose"), visit
    assert not grid.blocked_at(pose.xy[None])[0] and pose.x < 2.5
    assert not line_of_sight(grid, pose.xy, mug[:2], 0.25) and line_of_sight(grid, pose.xy, mug[:2], 0.7)
    assert abs(math.remainder(pose.yaw - math.atan2(mug[1] - pose.y, mug[0] - pose.x), 2 * math.pi)) < 1e-9


def test_a_confident_view_ends_the_search_only_when_no_other_object_scores_higher():
    """The visit order goes to a near cell first; a look-alike there must not end the query while
    the memory scores another object higher than that look (other views of the same object, or
    lower scores, do not count)."""
    from types import SimpleNamespace

    from scenarios.runner import EpisodeRunner, RunnerConfig

    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.config = RunnerConfig()
    sure = SimpleNamespace(score=0.46, goal=SimpleNamespace(aabb_center=np.array([1.0, 0.0, 0.5])))
    cand = lambda score, xyz: SimpleNamespace(score=score, object_xyz=None if xyz is None else np.array(xyz))  # noqa: E731
    assert runner._memory_outranks(sure, [cand(0.40, [5.0, 0.0, 0.5]), cand(0.48, [4.0, 2.0, 0.6])])
    assert runner._memory_outranks(sure, [cand(0.48, None)])  # no point known: may be another object
    assert not runner._memory_outranks(sure, [cand(0.55, [1.2, 0.1, 0.5])])  # another view of the same object
    assert not runner._memory_outranks(sure, [cand(0.45, [4.0, 2.0, 0.6])])
    assert not runner._memory_outranks(sure, [])
    runner.config = RunnerConfig(confident_unless_outranked=False)  # the paper: the first confident view ends it
    assert not runner._memory_outranks(sure, [cand(0.48, [4.0, 2.0, 0.6])])


def test_memory_goal_rank_scores_every_possible_goal_from_the_memory(monkeypatch):
    """goal_rank="memory": each possible goal gets the memory's best score for a mask near it
    (recorded for every goal rank)."""
    import dataclasses

    from falh.config import preset
    from scenarios import runner as runner_module

    accept_all = lambda name: dataclasses.replace(  # noqa: E731 - every view with a mask is a possible goal
        preset(name), fine_search=dataclasses.replace(preset(name).fine_search, tau=-1.0, confident_text=1.0))
    monkeypatch.setattr(runner_module, "falh_preset", accept_all)
    spec = dict(TINY, events=[], queries=[dict(TINY["queries"][0], time_limit_s=60.0)])
    config = runner_module.RunnerConfig(goal_rank="memory", **WITHOUT_CLOSE_LOOKS)
    (rec,) = runner_module.EpisodeRunner(parse_scenario(spec), config).run().records
    possible = [v for v in rec["visits"] if "goal_xyz" in v]
    assert possible, rec["reason"]
    # None when no stored mask lies near the goal (a large floor mask's median can be far from
    # its lifted cluster); which goals come up depends on OMPL's process-wide RNG, which earlier
    # episodes in this process have advanced, so only the form is checked here.
    assert all("memory_score" in v and (v["memory_score"] is None or -1.0 <= v["memory_score"] <= 1.0) for v in possible)
    for v in possible:  # how many stored views back the goal, and their mean verdict
        assert (v["memory_views"] == 0) == (v["memory_score"] is None) == (v["memory_mean"] is None)
        assert v["memory_score"] is None or v["memory_mean"] <= v["memory_score"] + 1e-4
    # Each goal names the object it lay on (scoring side), or None for furniture and structure.
    assert all("goal_object" in v and (v["goal_object"] is None or isinstance(v["goal_object"], str)) for v in possible)


def test_fused_goal_rank_adds_the_cells_score_only_where_the_view_found_the_memorys_object():
    """goal_rank="fused": a view whose goal lies on its cell's memory point is ranked by
    (1 - w) fine + w coarse; a view that found something else keeps its fine score."""
    from types import SimpleNamespace

    from scenarios.runner import GOAL_RANKS, EpisodeRunner, RunnerConfig

    assert tuple(EpisodeRunner._GOAL_RANKERS) == GOAL_RANKS
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.config = RunnerConfig(goal_rank="fused", goal_rank_coarse_weight=0.3)
    view = lambda score, goal: SimpleNamespace(score=score, goal=SimpleNamespace(aabb_center=np.array(goal)))  # noqa: E731
    # The hammer's view (fine 0.426) confirms a cell the memory scored 0.60; the scissors' view
    # (0.430) was taken for a cell whose memory point is a metre away.
    hammer = (view(0.426, [1.0, 0.0, 0.5]), {"coarse_score": 0.60, "memory_xyz": [1.1, 0.1, 0.5]})
    scissors = (view(0.430, [3.0, 0.0, 0.5]), {"coarse_score": 0.70, "memory_xyz": [4.0, 0.0, 0.5]})
    unknown = (view(0.420, [5.0, 0.0, 0.5]), {"coarse_score": 0.90})  # no memory point: fine alone
    rank = runner._goal_rank([hammer, scissors, unknown], None)
    assert rank == pytest.approx([0.7 * 0.426 + 0.3 * 0.60, 0.430, 0.420])
    assert int(np.argmax(rank)) == 0 and hammer[1]["rank_score"] == pytest.approx(rank[0], abs=1e-4)
    runner.config = RunnerConfig(goal_rank="fine")  # the paper: the fine scores decide
    assert runner._goal_rank([hammer, scissors, unknown], None) is None
    with pytest.raises(ScenarioError, match="goal_rank_coarse_weight"):
        RunnerConfig(goal_rank="fused", goal_rank_coarse_weight=1.5)


def test_close_duel_takes_the_runner_up_a_close_up_confirms_and_goes_back_when_none_does():
    """close_duel_margin: the chosen goal's close-up lifted nothing on it, so runners-up on other
    objects within the margin are approached in key order; the first confirmed wins. With none
    confirmed, the robot returns to the chosen goal. Off, or for a confident goal: no duel."""
    from types import SimpleNamespace

    from scenarios.runner import EpisodeRunner, RunnerConfig

    def goal(score, xyz, confident=False):
        return SimpleNamespace(score=score, confident=confident, goal=SimpleNamespace(aabb_center=np.array(xyz, dtype=float)))

    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.session = SimpleNamespace(sim_time=0.0)
    approached: list[tuple[float, float]] = []
    confirms: set[tuple[float, float]] = set()

    def close_up(found, visit, encoded, deadline):
        xy = tuple(float(v) for v in found.goal.aabb_center[:2])
        approached.append(xy)
        visit["approach"] = "reached"
        return found, xy in confirms

    runner._close_up = close_up
    runner._approach = lambda xyz, deadline, within_m=None: approached.append(("back", *map(float, xyz[:2]))) or "reached"

    def choose(margin, possible, keys, **cfg):
        approached.clear()
        runner.config = RunnerConfig(close_duel_margin=margin, **{**WITHOUT_END_WITHIN, **cfg})
        return runner._choose_goal(possible, None, 100.0, rank=keys)

    lamp, lamp_again, clock, box, vase = (goal(0.40, [0, 0, 1]), goal(0.39, [0.2, 0, 1]), goal(0.38, [3, 0, 1]),
                                          goal(0.37, [5, 0, 1]), goal(0.30, [7, 0, 1]))
    possible = [(g, {}) for g in (lamp, lamp_again, clock, box, vase)]
    keys = [0.40, 0.395, 0.39, 0.385, 0.30]
    confirms.update({(5.0, 0.0)})  # only the box's close-up lifts it
    assert choose(0.0, possible, keys) is lamp and approached == [(0.0, 0.0)]  # off: the paper's choice
    assert choose(0.02, possible, keys) is box  # the lamp again is the same object: skipped
    assert approached == [(0.0, 0.0), (3.0, 0.0), (5.0, 0.0)]
    assert possible[3][1]["chosen"] and possible[3][1]["duel"] == 2 and possible[0][1]["duels"] == 2
    for _, visit in possible:
        visit.clear()
    assert choose(0.02, possible, keys, close_duel_max=1) is lamp  # the clock does not confirm: back
    assert approached == [(0.0, 0.0), (3.0, 0.0), ("back", 0.0, 0.0)] and possible[0][1]["chosen"]
    assert choose(0.005, possible, keys) is lamp and approached[-1] == (0.0, 0.0)  # nobody near enough
    sure = [(goal(0.40, [0, 0, 1], confident=True), {}), (box, {})]
    assert choose(0.5, sure, [0.40, 0.39]) is sure[0][0] and approached == [(0.0, 0.0)]
    runner.session.sim_time = 80.0  # 20 s left: no time for a duel
    assert choose(0.5, [(g, {}) for g in (lamp, box)], [0.40, 0.39]) is lamp and approached == [(0.0, 0.0)]
    scores = {(3.0, 0.0): 0.25, (5.0, 0.0): 0.28}  # below any bar: the box's close-up scored best

    def scored_close_up(found, visit, encoded, deadline):
        visit["close_score"] = scores.get(tuple(float(v) for v in found.goal.aabb_center[:2]))
        return close_up(found, visit, encoded, deadline)[0], False

    runner._close_up = scored_close_up
    runner.session.sim_time = 0.0
    possible = [(g, {}) for g in (lamp, clock, box)]
    assert choose(0.02, possible, [0.40, 0.39, 0.385]) is box and approached == [(0.0, 0.0), (3.0, 0.0), (5.0, 0.0)]
    assert possible[2][1]["chosen"] and "approach_again" not in possible[2][1]  # it stands there already
    possible = [(g, {}) for g in (lamp, box, clock)]
    assert choose(0.02, possible, [0.40, 0.39, 0.385]) is box  # the clock came last: back to the box
    assert approached[-1] == ("back", 5.0, 0.0) and possible[1][1]["approach_again"] == "reached"
    scores[(0.0, 0.0)] = 0.2  # the lamp's close-up lifted a mask on it: it is kept
    possible = [(g, {}) for g in (lamp, clock, box)]
    assert choose(0.02, possible, [0.40, 0.39, 0.385]) is lamp and approached[-1] == ("back", 0.0, 0.0)
    with pytest.raises(ScenarioError, match="close_duel"):
        RunnerConfig(close_duel_margin=-0.1)


def test_close_ups_stand_where_the_camera_sees_the_goal_and_confirm_only_above_the_bar():
    """close_up_view_max_m: the close-up approach stands at the goal height's view distance
    (capped), a close-up confirms only at close_confirm_* or above, and the goal taken is then
    approached when the robot stands farther than end_within_m from it.
    confident_close_check: a confident goal whose close-up does not confirm it is no longer
    confident, and one that does stays so, refined by the close-up."""
    from types import SimpleNamespace

    from falh.fine_search import FineResult
    from scenarios.runner import EpisodeRunner, RunnerConfig

    def fine(score, xyz, confident=False):
        return FineResult(True, None, score, "prompt-free", None, SimpleNamespace(aabb_center=np.array(xyz, dtype=float)),
                          confident)

    runner = EpisodeRunner.__new__(EpisodeRunner)
    robot = SimpleNamespace(x=0.0, y=0.0)
    runner.session = SimpleNamespace(sim_time=0.0, wait_for_fresh_frame=lambda deadline: "frame",
                                     pose=lambda: SimpleNamespace(x=robot.x, y=robot.y, yaw=0.0))
    runner._falh_frame = lambda frame: frame
    runner._view_distance = lambda z: 2.0 if z < 0.2 else 0.9  # a floor object needs 2 m
    runner._view_distance_above = lambda z: 1.5 if z > 1.3 else 0.0  # and a shelf's top 1.5 m
    approaches: list = []
    final_rings: list = []

    def approach(xyz, deadline, view_distance_m=None, within_m=None, last=False):
        approaches.append((float(xyz[0]), view_distance_m))
        final_rings.append((within_m, last))
        return "reached"

    runner._approach = approach
    close_score = {"score": 0.2}
    runner.fine = SimpleNamespace(verify_near=lambda frame, encoded, xyz, radius: fine(close_score["score"], [xyz[0], 0.1, xyz[2]]))
    text = SimpleNamespace(query=SimpleNamespace(is_text=True))
    image = SimpleNamespace(query=SimpleNamespace(is_text=False))

    runner.config = RunnerConfig()  # off: the rings, any mask above tau confirms
    assert runner._close_up(fine(0.3, [3, 0, 0.05]), {}, text, 100.0)[1] and approaches == [(3.0, None)]
    # with the default end_within_m and squeeze, which close-ups used to refuse
    runner.config = RunnerConfig(close_up_view_max_m=1.8, close_confirm_text=0.3, close_confirm_image=0.7)
    approaches.clear()
    visit: dict = {}
    result, confirmed = runner._close_up(fine(0.3, [3, 0, 0.05]), visit, text, 100.0)
    assert approaches == [(3.0, 1.8)] and not confirmed and visit["close_score"] == 0.2  # capped; below the bar
    assert result.goal.aabb_center[1] == 0.1  # refined by the close-up all the same
    close_score["score"] = 0.5
    assert runner._close_up(fine(0.3, [3, 0, 0.8]), {}, text, 100.0)[1] and approaches[-1] == (3.0, 0.9)
    assert not runner._close_up(fine(0.3, [3, 0, 0.8]), {}, image, 100.0)[1]  # image bar 0.7
    runner._close_up(fine(0.3, [3, 0, 1.4]), {}, text, 100.0)
    assert approaches[-1] == (3.0, 1.5)

    approaches.clear()
    robot.x = 1.5  # 1.5 m from the goal: come within 1.2 m
    visit = {}
    assert runner._end_near(fine(0.3, [3, 0, 0.05]), visit, 100.0) is not None and visit["approach_final"] == "reached"
    assert final_rings[-1] == (None, True)  # after a close-up, the usual rings: end_within_m only triggers
    robot.x = 2.5
    visit = {}
    runner._end_near(fine(0.3, [3, 0, 0.05]), visit, 100.0)
    assert "approach_final" not in visit and approaches == [(3.0, None)]

    sure = fine(0.5, [3, 0, 0.8], confident=True)
    possible = [(fine(0.2, [5, 0, 0.8]), {}), (sure, {})]
    close_score["score"] = 0.2
    assert not runner._confident_confirmed(possible, sure, text, 100.0)
    assert not possible[1][0].confident and possible[1][1]["confident_check"] is False and possible[0][0].score == 0.2
    sure = fine(0.5, [3, 0, 0.8], confident=True)
    possible[1] = (sure, {})
    close_score["score"] = 0.4
    assert runner._confident_confirmed(possible, sure, text, 100.0)
    assert possible[1][0].confident and possible[1][0].goal.aabb_center[1] == 0.1
    with pytest.raises(ScenarioError, match="close_confirm_text"):
        RunnerConfig(close_confirm_text=1.5)
    approaches.clear()
    robot.x = 1.5
    runner.config = dataclasses.replace(runner.config, end_within_m=None)  # no last approach at all
    visit = {}
    runner._end_near(fine(0.3, [3, 0, 0.05]), visit, 100.0)
    assert "approach_final" not in visit and approaches == []
    with pytest.raises(ScenarioError, match="close_up"):
        RunnerConfig(close_up_view_max_m=-1.0)


def test_runner_presets_are_named_configs():
    from scenarios.runner import RunnerConfig, runner_preset

    assert runner_preset("default") == RunnerConfig()
    # the default since session 51: close looks and the squeezed last approach
    assert runner_preset("close-looks-end-within-squeeze") == RunnerConfig()
    before = runner_preset("session-50")
    assert before.close_look_m == 0 and before.end_within_m is None and before.squeeze_approaches == "none"
    # the earlier screens stay changes to session 50's default, as their sessions measured them
    verified = runner_preset("verified-close-ups")
    assert verified.confident_close_check and verified.close_up_view_max_m > 0 and verified.close_duel_margin > 0
    # close-ups came within 1.2 m on the usual rings then (the close_up_then_within_m of sessions 35-52)
    assert verified.end_within_m == 1.2 and verified.squeeze_approaches == "none" and verified.close_look_m == 0
    assert runner_preset("search-again").search_unseen_checks > 0
    assert runner_preset("search-changed").search_unseen_gain > 0
    assert runner_preset("close-looks") == dataclasses.replace(RunnerConfig(), **WITHOUT_END_WITHIN)
    both = runner_preset("close-looks-search-changed")
    assert both.close_look_m > 0 and both.search_unseen_gain > 0
    bounded = runner_preset("close-looks-search-bounded")
    assert bounded.search_unseen_budget_s == 60.0 and both.search_unseen_budget_s is None
    assert dataclasses.replace(bounded, search_unseen_budget_s=None) == both
    assert runner_preset("lifted-looks") == dataclasses.replace(before, lifted_goal_counts_as_look=True)
    assert runner_preset("end-within") == dataclasses.replace(before, end_within_m=1.2)
    assert runner_preset("end-within-squeeze") == dataclasses.replace(before, end_within_m=1.2, squeeze_approaches="last")
    assert runner_preset("unviewable-free") == RunnerConfig(unviewable_candidates_free=4)
    assert runner_preset("slots-and-duels") == RunnerConfig(lifted_goal_counts_as_look=True, unviewable_candidates_free=4,
                                                            close_duel_margin=0.02)
    refuted = runner_preset("refuted-search")
    assert refuted.refuted_candidates_left == 3 and refuted.search_unseen_budget_s == 60.0 and refuted.search_unseen_gain > 0
    assert runner_preset("refuted-objects") == RunnerConfig(refuted_object_separation_m=0.4)
    assert runner_preset("default-search-changed") == RunnerConfig(search_unseen_checks=4, search_unseen_gain=0.15)
    with pytest.raises(ScenarioError, match="unknown runner preset 'fast'"):
        runner_preset("fast")


def test_view_distances_keep_a_low_and_a_high_object_inside_the_image():
    """The camera 1.15 m high, pitched 12 degrees down, 21 degrees half field of view, 5 degree
    margin: a floor object needs ~2.1 m, a bottle on a 1.36 m shelf ~3 m, a 0.9 m one none."""
    from types import SimpleNamespace

    from scenarios.runner import EpisodeRunner, RunnerConfig

    pitch, half_fov, h = math.radians(12.0), math.radians(21.0), 240
    T = np.eye(4)
    T[:3, 2] = [math.cos(pitch), 0.0, -math.sin(pitch)]
    T[2, 3] = 1.15
    K = np.diag([1.0, (h / 2) / math.tan(half_fov), 1.0])
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.config = RunnerConfig()
    runner.session = SimpleNamespace(latest_frame=SimpleNamespace(T_world_cam_est=T, K=K, depth=np.zeros((h, 320))))
    assert runner._view_distance(0.05) == pytest.approx(1.10 / math.tan(math.radians(28.0)))
    assert runner._view_distance_above(1.36) == pytest.approx(0.21 / math.tan(math.radians(4.0)))
    assert runner._view_distance_above(0.9) == 0.0
    T[:3, 2] = [math.cos(0.5), 0.0, -math.sin(0.5)]  # pitched 29 degrees down: nothing above is seen
    assert runner._view_distance_above(1.36) == math.inf


def test_scored_visits_name_the_object_under_each_goal():
    from types import SimpleNamespace

    from scenarios.metrics import QueryTruth
    from scenarios.runner import EpisodeRunner

    mug = SimpleNamespace(id="mug_01", aabb=((1.0, 0.0, 0.7), (1.1, 0.1, 0.8)))
    book = SimpleNamespace(id="book_02", aabb=((3.0, 0.0, 0.7), (3.2, 0.2, 0.75)))
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.apt = SimpleNamespace(registry=[mug, book])
    truth = QueryTruth(target_aabbs=[mug.aabb], start_xy=(0, 0), shortest_path_m=1.0, relocated=False)
    visits = runner._score_visits([{"goal_xyz": [3.1, 0.1, 0.8]}, {"goal_xyz": [1.05, 0.05, 0.75]},
                                   {"goal_xyz": [6.0, 0.0, 0.4]}], truth)
    assert [v["goal_object"] for v in visits] == ["book_02", "mug_01", None]
    assert visits[1]["goal_error_m"] == 0.0 and visits[0]["goal_error_m"] == pytest.approx(2.0, abs=1e-3)


def test_falh_preset_override_replaces_each_scenarios_own(tmp_path, monkeypatch):
    """`eval --falh-preset NAME`: one ablation over a whole suite; an unknown name fails up front."""
    from types import SimpleNamespace

    import yaml

    import scenarios.evaluate as ev
    from falh.errors import FalhError

    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    with pytest.raises(FalhError, match="valid presets: .*retain"):
        evaluate([path], tmp_path / "out", falh_preset="no-such-preset")
    assert not (tmp_path / "out").exists()
    seen = []

    class Capture:
        def __init__(self, scenario, *args, **kwargs):
            seen.append(scenario.falh_preset)

        def run(self):
            return SimpleNamespace(records=[], exploration={}, wall_s=0.0)

    monkeypatch.setattr(ev, "EpisodeRunner", Capture)
    ev._run_one(str(path), ev.RunnerConfig(), None, falh_preset="retain")
    ev._run_one(str(path), ev.RunnerConfig(), None)
    assert seen == ["retain", "test-doubles"]


def test_no_confident_match_searches_the_places_unseen_during_the_query():
    """Nothing green was seen on the exploration's two waypoints (the lemon and the spray bottle
    stand in the kitchen): the memory's candidates score nothing, so the robot explores again,
    beyond the first map, and checks the fresh views that score above tau."""
    from scenarios.runner import EpisodeRunner, RunnerConfig

    spec = dict(TINY, events=[], queries=[{"text": "green", "target": {"category": "lemon"}, "time_limit_s": 200.0}])
    # Looks from the stored poses (look_within_m 0): the closer look's poses on this tiny map are
    # not what this test is about, and may leave a first candidate unreached. No close looks:
    # they would see the kitchen before the query, and leave nothing unseen to search.
    config = RunnerConfig(max_candidates_visited=2, search_unseen_checks=4, look_within_m=0.0, close_look_m=0.0)
    (rec,) = EpisodeRunner(parse_scenario(spec), config).run().records
    first, searched = rec["visits"][:2], rec["visits"][2:]
    assert all("search" not in v and v["fine_score"] == pytest.approx(0.0, abs=0.01) for v in first), rec["visits"]
    assert searched and all(v["search"] == "unseen" for v in searched), rec["reason"]
    assert searched[0]["coarse_score"] > 0.15 and searched[0]["status"] == "looked"  # above tau, the bar with no possible goal
    assert rec["goal_error_m"] is not None, rec["reason"]
    assert rec["searched_again_s"] > 0


def test_a_refuted_best_place_starts_the_search_again_after_refuted_candidates_left(monkeypatch):
    """Once a look refutes the memory's best place, at most refuted_candidates_left more
    candidates are checked (here none) before the search of the places unseen during the query;
    the refutation rule itself is the test above, forced here on the first look."""
    from scenarios.runner import EpisodeRunner, RunnerConfig

    monkeypatch.setattr(EpisodeRunner, "_refutes", lambda self, visit, cand, best: True)
    spec = dict(TINY, events=[], queries=[{"text": "green", "target": {"category": "lemon"}, "time_limit_s": 200.0}])
    config = RunnerConfig(search_unseen_checks=4, look_within_m=0.0, close_look_m=0.0, refuted_candidates_left=0)
    (rec,) = EpisodeRunner(parse_scenario(spec), config).run().records
    first, searched = rec["visits"][:1], rec["visits"][1:]
    assert first[0].get("refuted") and "search" not in first[0], rec["visits"]
    assert searched and all(v["search"] == "unseen" for v in searched), rec["visits"]
    assert rec["goal_error_m"] is not None, rec["reason"]


def test_a_refuted_best_place_turns_the_candidates_into_objects(monkeypatch):
    """refuted_object_separation_m: after the look that refutes the memory's best place, the
    plans rank objects (one cell each, none near an object already looked at), before it cells."""
    from falh.localize import CoarseLocalizer
    from scenarios.runner import EpisodeRunner, RunnerConfig

    separations = []
    plan = CoarseLocalizer.plan

    def spying(self, *args, **kwargs):
        separations.append(self.config.object_separation_m)
        return plan(self, *args, **kwargs)

    monkeypatch.setattr(CoarseLocalizer, "plan", spying)
    monkeypatch.setattr(EpisodeRunner, "_refutes", lambda self, visit, cand, best: True)
    spec = dict(TINY, events=[], queries=[{"text": "green", "target": {"category": "lemon"}, "time_limit_s": 200.0}])
    config = RunnerConfig(max_candidates_visited=3, look_within_m=0.0, close_look_m=0.0, refuted_object_separation_m=0.4)
    (rec,) = EpisodeRunner(parse_scenario(spec), config).run().records
    visits = rec["visits"]
    assert visits[0].get("refuted") and not any(v.get("refuted") for v in visits[1:]), visits
    assert separations[0] == 0.0 and separations[1:] and set(separations[1:]) == {0.4}, separations
    points = [np.array(v["memory_xyz"]) for v in visits if "memory_xyz" in v]
    assert len(points) == len(visits) >= 2, visits
    assert all(np.linalg.norm(points[j] - points[i]) > 0.4 for i in range(len(points)) for j in range(i + 1, len(points)))
    with pytest.raises(ScenarioError, match="refuted_object_separation_m"):
        RunnerConfig(refuted_object_separation_m=0.0)


def test_searching_again_stops_at_its_budget():
    """search_unseen_budget_s bounds the search again: with a budget shorter than the period at
    which it asks the memory, it checks nothing and ends after its budget, not at the search end."""
    from scenarios.runner import EpisodeRunner, RunnerConfig

    spec = dict(TINY, events=[], queries=[{"text": "green", "target": {"category": "lemon"}, "time_limit_s": 200.0}])
    config = RunnerConfig(max_candidates_visited=2, search_unseen_checks=4, look_within_m=0.0, close_look_m=0.0,
                          search_unseen_budget_s=1.0)
    (rec,) = EpisodeRunner(parse_scenario(spec), config).run().records
    assert [v for v in rec["visits"] if "search" in v] == [], rec["visits"]
    assert 1.0 <= rec["searched_again_s"] < 1.5, rec
    assert "searched again for its budget, 1 s (0 checks)" in rec["reason"], rec["reason"]
    with pytest.raises(ScenarioError, match="search_unseen_budget_s"):
        RunnerConfig(search_unseen_budget_s=0.0)


def test_searching_again_with_a_gain_checks_only_places_whose_score_rose_during_the_query():
    """search_unseen_gain: a look-alike seen again scores as it did when the query began and is
    passed by; a place where the memory held a weak mask (a book now stands on that table) or
    nothing at all is checked."""
    from types import SimpleNamespace

    from falh.config import MemoryConfig
    from falh.geometry import Pose2D as FalhPose2D, camera_pose_from_ground
    from falh.memory import Memory
    from scenarios.runner import EpisodeRunner, RunnerConfig

    dim = 8

    def feature(score):  # a unit vector whose cosine with the query (axis 0) is `score`
        f = np.zeros(dim, dtype=np.float32)
        f[0], f[1] = score, math.sqrt(1.0 - score * score)
        return f[None]

    memory = Memory(MemoryConfig(cell_size_m=0.5, yaw_bins=8), dim)
    cam = lambda x, y: camera_pose_from_ground(FalhPose2D(x, y, 0.0), height=1.0)
    look_alike, table = np.array([[2.0, 0.0, 0.5]]), np.array([[0.0, 3.0, 0.7]])
    memory.insert(feature(0.40), cam(0.1, 0.1), 1.0, points=look_alike)
    memory.insert(feature(0.05), cam(0.1, 2.1), 1.0, points=table)
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.thread = SimpleNamespace(snapshot=memory.snapshot)
    runner.localizer = SimpleNamespace(config=SimpleNamespace(look_radius_m=0.5))
    runner._query_start_memory = memory.snapshot()
    encoded = SimpleNamespace(vector=np.eye(dim, dtype=np.float32)[0])
    memory.insert(feature(0.45), cam(1.1, 0.1), 5.0, points=look_alike + [0.1, 0.0, 0.0])  # seen again, from nearer
    memory.insert(feature(0.35), cam(0.1, 4.1), 5.0, points=table + [0.2, 0.0, 0.0])  # the book on the table

    runner.config = RunnerConfig(search_unseen_checks=4)  # any fresh cell above the bar: the look-alike first
    assert runner._fresh_candidate(encoded, 2.0, 0.2, set(), []).score == pytest.approx(0.45, abs=1e-3)
    runner.config = RunnerConfig(search_unseen_checks=4, search_unseen_gain=0.15)
    found = runner._fresh_candidate(encoded, 2.0, 0.2, set(), [])
    assert found.score == pytest.approx(0.35, abs=1e-3) and found.object_xyz[1] == pytest.approx(3.0)
    runner.config = RunnerConfig(search_unseen_checks=4, search_unseen_gain=0.5)
    assert runner._fresh_candidate(encoded, 2.0, 0.2, set(), []) is None
    memory.insert(feature(0.30), cam(3.1, 3.1), 6.0, points=np.array([[4.0, 4.0, 0.3]]))  # where the memory held nothing
    assert runner._fresh_candidate(encoded, 2.0, 0.2, set(), []).object_xyz[0] == pytest.approx(4.0)
    with pytest.raises(ScenarioError, match="search_unseen_gain"):
        RunnerConfig(search_unseen_gain=-0.1)


def test_a_view_pose_that_became_blocked_on_the_way_is_chosen_again():
    """The map fills in while the robot drives to a candidate's view pose; when that pose loses
    its clearance, the check picks a new pose on the current map instead of giving up the look."""
    from types import SimpleNamespace

    from navigation.types import Pose2D
    from scenarios.runner import EpisodeRunner, RunnerConfig

    drives = []

    def drive_to(goal, deadline):
        drives.append(goal)
        blocked = len(drives) == 1
        session.nav.goal_blocked = blocked
        return ("unreachable", "goal is inside an obstacle") if blocked else ("reached", "")

    session = SimpleNamespace(nav=SimpleNamespace(goal_blocked=False), drive_to=drive_to,
                              pose=lambda: Pose2D(0.5, 0.0, 0.0))
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.session, runner.config, runner._looked_scores = session, RunnerConfig(), []
    poses = iter([Pose2D(1.0, 1.0, 0.0), Pose2D(1.2, 0.8, 0.0)])
    runner._reachable_view = lambda cand, robot, visit: next(poses)
    runner._look_around = lambda encoded, deadline: None
    visit = {}
    cand = SimpleNamespace(object_xyz=None, score=0.3)
    assert runner._check_view(cand, Pose2D(0, 0, 0), None, visit, 10.0, 20.0, [], [], []) == "done"
    assert visit["status"] == "looked" and visit["view_retries"] == 1
    assert drives == [Pose2D(1.0, 1.0, 0.0), Pose2D(1.2, 0.8, 0.0)]

    runner.config = RunnerConfig(view_goal_retries=0)  # off: the first refusal ends the check
    drives.clear()
    poses = iter([Pose2D(1.0, 1.0, 0.0)])
    visit = {}
    runner._check_view(cand, Pose2D(0, 0, 0), None, visit, 10.0, 20.0, [], [], [])
    assert visit["status"].startswith("navigation unreachable") and len(drives) == 1
    with pytest.raises(ScenarioError, match="view_goal_retries"):
        RunnerConfig(view_goal_retries=-1)


def test_candidates_no_reachable_pose_sees_need_not_count_toward_the_visit_limit():
    """A candidate the robot never drove for (no reachable pose sees it) leaves the limit's slot
    to the next one, up to unviewable_candidates_free a query; drives that failed still count."""
    from types import SimpleNamespace

    from navigation.types import Pose2D
    from scenarios.runner import UNVIEWABLE, EpisodeRunner, RunnerConfig

    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.session, runner.config, runner._looked_scores = SimpleNamespace(), RunnerConfig(unviewable_candidates_free=2), []
    runner._reachable_view = lambda cand, robot, visit: None
    visit = {}
    assert runner._check_view(SimpleNamespace(object_xyz=None, score=0.3), Pose2D(0, 0, 0), None, visit, 10.0, 20.0,
                              [], [], []) == "done"
    assert visit["status"] == UNVIEWABLE
    looked, unviewable, stuck = {"status": "looked"}, {"status": UNVIEWABLE}, {"status": "navigation stuck (blocked)"}
    assert runner._counted_visits([looked, unviewable, stuck]) == 2
    assert runner._counted_visits([unviewable] * 3 + [looked]) == 2  # only the first two are free
    runner.config = RunnerConfig()  # the default: every candidate counts
    assert runner._counted_visits([looked, unviewable, stuck]) == 3
    with pytest.raises(ScenarioError, match="unviewable_candidates_free"):
        RunnerConfig(unviewable_candidates_free=-1)


def test_a_look_that_refutes_the_memorys_best_place_hands_the_time_to_the_search_again():
    """Only a look at the memory's best candidate (within 0.02 of the best score at the query's
    start) that scored refuted_drop below it, or lifted nothing, says the target moved."""
    from types import SimpleNamespace

    from scenarios.runner import EpisodeRunner, RunnerConfig

    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.config = RunnerConfig(search_unseen_checks=4, refuted_candidates_left=3, refuted_drop=0.2)
    best = SimpleNamespace(score=0.55)
    assert runner._refutes({"fine_score": 0.30}, best, 0.56)
    assert runner._refutes({"fine_score": None}, best, 0.56)  # lifted nothing
    assert not runner._refutes({"fine_score": 0.40}, best, 0.56)  # seen about as the memory stored it
    assert not runner._refutes({"fine_score": 0.10}, SimpleNamespace(score=0.40), 0.56)  # not the best place
    runner.config = RunnerConfig(search_unseen_checks=4)  # off
    assert not runner._refutes({"fine_score": None}, best, 0.56)
    with pytest.raises(ScenarioError, match="refuted_candidates_left"):
        RunnerConfig(refuted_candidates_left=3)  # no search to hand the time to
    with pytest.raises(ScenarioError, match="refuted_drop"):
        RunnerConfig(refuted_drop=-0.1)


def test_a_goal_lifted_on_another_object_counts_as_a_look_at_it():
    """lifted_goal_counts_as_look: a look from one cell that lifts a goal on another object adds
    that object to the looks max_looks_per_object counts, once; a goal on the memory's own point
    adds nothing more, and off (the default) only the memory point counts."""
    from types import SimpleNamespace

    from falh.config import LocalizerConfig
    from navigation.types import Pose2D
    from scenarios.runner import EpisodeRunner, RunnerConfig

    teddy, book_place = np.array([-1.85, -3.1, 1.22]), np.array([-1.81, -3.25, 0.47])
    lifted = [teddy]
    session = SimpleNamespace(nav=SimpleNamespace(goal_blocked=False), drive_to=lambda goal, deadline: ("reached", ""),
                              pose=lambda: Pose2D(0.0, 0.0, 0.0))
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.session, runner.localizer = session, SimpleNamespace(config=LocalizerConfig())
    runner._reachable_view = lambda cand, robot, visit: Pose2D(1.0, 1.0, 0.0)
    runner._look_around = lambda encoded, deadline: SimpleNamespace(
        accepted=True, score=0.32, goal=SimpleNamespace(aabb_center=lifted[0]))

    def looks(config, memory_point):
        runner.config, runner._looked_scores = config, []
        looked, checked, possible = [], [], []
        cand = SimpleNamespace(object_xyz=memory_point, score=0.52)
        assert runner._check_view(cand, Pose2D(0, 0, 0), None, {}, 10.0, 20.0, looked, checked, possible) == "done"
        assert len(runner._looked_scores) == len(looked) and len(possible) == 1
        return looked

    on = RunnerConfig(lifted_goal_counts_as_look=True)
    assert [p.tolist() for p in looks(on, book_place)] == [book_place.tolist(), teddy.tolist()]
    assert [p.tolist() for p in looks(RunnerConfig(), book_place)] == [book_place.tolist()]
    assert [p.tolist() for p in looks(on, teddy + 0.1)] == [(teddy + 0.1).tolist()]  # the memory's own object
    assert [p.tolist() for p in looks(on, None)] == [teddy.tolist()]  # a cell with no memory point


def test_a_query_that_ends_too_far_from_its_goal_approaches_it_again_on_narrow_rings(monkeypatch):
    """end_within_m: a robot left 1.9 m from the chosen goal approaches it again, on rings no
    wider than end_within_m (the nearer rings first, none beyond it); one already within it, or
    the option off, stays."""
    from types import SimpleNamespace

    import scenarios.runner as runner_module
    from navigation.types import Pose2D
    from scenarios.runner import EpisodeRunner, RunnerConfig

    rings = []

    def ring(grid, target, robot, look_at_xy, config):
        rings.append((config.min_view_distance_m, config.max_radius_m))
        return SimpleNamespace(pose=Pose2D(target.x - 0.5 * (config.min_view_distance_m + config.max_radius_m), target.y, 0.0),
                               reason="")

    monkeypatch.setattr(runner_module, "candidate_goal", ring)
    at = [Pose2D(0.0, 0.0, 0.0)]

    def drive_to(goal, deadline, squeeze=False):
        at[0] = goal
        return "reached", ""

    session = SimpleNamespace(nav=SimpleNamespace(squeeze_inflation_m=None, cost_grid=lambda squeeze: None),
                              pose=lambda: at[0], drive_to=drive_to, turn_to=lambda yaw, deadline: None)
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.session = session
    goal = SimpleNamespace(goal=SimpleNamespace(aabb_center=np.array([1.9, 0.0, 0.5])))

    for config, start, moved in ((RunnerConfig(end_within_m=1.2), 0.0, True), (RunnerConfig(end_within_m=1.2), 0.9, False),
                                 (RunnerConfig(**WITHOUT_END_WITHIN), 0.0, False)):
        runner.config, at[0], visit = config, Pose2D(start, 0.0, 0.0), {}
        rings.clear()
        assert runner._end_near(goal, visit, 100.0) is goal
        assert ("approach_final" in visit) == moved
        if moved:
            assert visit["approach_final"] == "reached" and rings == [(0.45, 1.2)]
            assert math.hypot(1.9 - at[0].x, at[0].y) <= 1.2
    with pytest.raises(ScenarioError, match="end_within_m"):
        RunnerConfig(end_within_m=0.8)  # _approach only turns to face a goal within 0.9 m


def test_only_the_last_approach_squeezes_with_end_within_squeeze(monkeypatch):
    """squeeze_approaches "last": the navigator gets a squeeze inflation, and only the approach
    that ends a query uses it, after its narrow rings and the plain nearest pose left the robot
    too far; every other approach stays on the plain map."""
    from types import SimpleNamespace

    from robot_sim.robot.rig import rig_preset
    from navigation.types import Pose2D
    from scenarios import runner as runner_module
    from scenarios.runner import EpisodeRunner, RunnerConfig

    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.config = RunnerConfig(end_within_m=1.0, squeeze_approaches="last", squeeze_margin_m=0.03)
    nav_config = runner._navigator_config(rig_preset("default"))
    assert nav_config.squeeze_margin_m == 0.03 and nav_config.auto_squeeze is False
    drives = []  # squeeze flags
    at = [Pose2D(0.0, 0.0, 0.0)]

    def drive_to(goal, deadline, squeeze=False):
        drives.append(squeeze)
        at[0] = goal
        return "reached", ""

    session = SimpleNamespace(nav=SimpleNamespace(goal_blocked=False, squeeze_inflation_m=0.245,
                                                  cost_grid=lambda squeeze=False: squeeze),
                              drive_to=drive_to, pose=lambda: at[0], turn_to=lambda yaw, deadline: True)
    runner.session = session
    monkeypatch.setattr(runner_module, "candidate_goal", lambda *a, **k: SimpleNamespace(pose=None, reason="none"))
    # the plain map's nearest free pose is 1.1 m from the goal (beyond end_within_m, within
    # squeeze_beyond_m), the squeeze grid's 0.95 m
    monkeypatch.setattr(runner_module, "nearest_reachable_pose",
                        lambda grid, robot, xy, near: Pose2D(xy[0] - (0.95 if grid else 1.1), xy[1], 0.0))
    goal = SimpleNamespace(goal=SimpleNamespace(aabb_center=np.array([3.0, 0.0, 0.5])))
    visit = {}
    runner._end_near(goal, visit, 100.0)
    assert visit["approach_final"] == "squeezed: reached the nearest free pose" and drives == [False, True]
    drives.clear()
    at[0] = Pose2D(0.0, 0.0, 0.0)
    assert runner._approach((3.0, 0.0, 0.5), 100.0) == "reached the nearest free pose" and drives == [False]
    drives.clear()
    runner.config, at[0], visit = RunnerConfig(end_within_m=1.0, squeeze_approaches="none"), Pose2D(0.0, 0.0, 0.0), {}
    runner._end_near(goal, visit, 100.0)
    assert visit["approach_final"] == "reached the nearest free pose" and drives == [False]
    drives.clear()  # a narrow ring pose inside end_within_m: no squeeze pass
    monkeypatch.setattr(runner_module, "candidate_goal", lambda *a, **k: SimpleNamespace(pose=Pose2D(2.2, 0.0, 0.0), reason=""))
    runner.config, at[0], visit = RunnerConfig(end_within_m=1.0), Pose2D(0.0, 0.0, 0.0), {}
    runner._end_near(goal, visit, 100.0)
    assert visit["approach_final"] == "reached" and drives == [False]
    # no last approach, so nothing squeezes: the navigator keeps its own defaults
    runner.config = RunnerConfig(end_within_m=None)
    without_last = runner._navigator_config(rig_preset("default"))
    runner.config = RunnerConfig(squeeze_approaches="none")
    assert without_last == runner._navigator_config(rig_preset("default")) and without_last.squeeze_margin_m is None
    with pytest.raises(ScenarioError, match="squeeze_approaches"):
        RunnerConfig(squeeze_approaches="first")
    with pytest.raises(ScenarioError, match="squeeze_margin_m"):
        RunnerConfig(squeeze_margin_m=float("nan"))


def test_an_approach_squeezes_only_when_the_safety_margin_keeps_the_robot_away(monkeypatch):
    """squeeze_approaches "all": the navigator squeezes only when asked, and an approach that the
    plain inflation leaves unfinished runs again on the squeeze grid; the nearest free pose is
    chosen again when the map blocks it on the way."""
    from types import SimpleNamespace

    from robot_sim.robot.rig import rig_preset
    from navigation.types import Pose2D
    from scenarios import runner as runner_module
    from scenarios.runner import EpisodeRunner, RunnerConfig

    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.config = RunnerConfig(squeeze_approaches="all")  # with the default end_within_m, which it used to refuse
    nav_config = runner._navigator_config(rig_preset("default"))
    assert nav_config.squeeze_margin_m == 0.02 and nav_config.auto_squeeze is False
    runner.config = RunnerConfig(squeeze_approaches="none")
    assert runner._navigator_config(rig_preset("default")).squeeze_margin_m is None

    drives = []  # (goal, squeeze)

    def drive_to(goal, deadline, squeeze=False):
        drives.append((goal, squeeze))
        blocked = not squeeze or len([d for d in drives if d[1]]) == 1  # plain: blocked; squeeze: once
        session.nav.goal_blocked = blocked
        return ("unreachable", "goal is inside an obstacle") if blocked else ("reached", "")

    robot = Pose2D(0.0, 0.0, 0.0)
    session = SimpleNamespace(nav=SimpleNamespace(goal_blocked=False, squeeze_inflation_m=0.245,
                                                  cost_grid=lambda squeeze=False: squeeze),
                              drive_to=drive_to, pose=lambda: robot, turn_to=lambda yaw, deadline: True)
    runner.session, runner.config = session, RunnerConfig(squeeze_approaches="all", approach_nearest_retries=2)
    nearest = iter(Pose2D(1.0 + 0.1 * k, 0.0, 0.0) for k in range(20))
    monkeypatch.setattr(runner_module, "candidate_goal", lambda *a, **k: SimpleNamespace(pose=None, reason="none"))
    monkeypatch.setattr(runner_module, "nearest_reachable_pose", lambda grid, *a: next(nearest))
    assert runner._approach((2.0, 0.0, 0.5), 100.0) == "squeezed: reached the nearest free pose"
    assert [squeeze for _, squeeze in drives] == [False] * 3 + [True, True]
    assert len({goal for goal, _ in drives}) == len(drives)  # a new pose each time
    drives.clear()
    runner.config = RunnerConfig(squeeze_approaches="all")  # no retries: one drive a pass
    assert runner._approach((2.0, 0.0, 0.5), 100.0).startswith("squeezed: unreachable")
    assert [squeeze for _, squeeze in drives] == [False, True]
    with pytest.raises(ScenarioError, match="squeeze_margin_m"):
        RunnerConfig(squeeze_margin_m=-0.1)
    with pytest.raises(ScenarioError, match="approach_nearest_retries"):
        RunnerConfig(approach_nearest_retries=-1)


def test_close_looks_target_the_object_like_places_seen_only_from_afar():
    """A place counts once (masks near a better one join it), by its nearest view; masks with a
    low object prior (walls, furniture faces) are never a reason to drive."""
    from types import SimpleNamespace

    from scenarios.runner import EpisodeRunner, RunnerConfig

    def entry(camera_xy, masks):  # masks: (point, object prior)
        T = np.eye(4)
        T[:2, 3] = camera_xy
        feats = np.zeros((len(masks), 4), np.float16)
        feats[:, 0] = [prior for _, prior in masks]
        return SimpleNamespace(points=np.array([p for p, _ in masks], np.float32), features=feats, T_world_cam=T)

    mug, book, wall = [3.0, 0.0, 0.8], [0.0, 3.0, 0.8], [3.0, 3.0, 1.0]
    entries = [entry([0.0, 0.0], [(mug, 0.9), (book, 0.8), (wall, 0.3)]),  # all seen from ~3 m
               entry([0.0, 2.0], [([0.1, 3.1, 0.8], 0.7)]),  # the book again, from 1.1 m
               entry([6.0, 0.0], [([3.2, 0.1, 0.8], 0.6)])]  # the mug again, from 2.8 m
    runner = EpisodeRunner.__new__(EpisodeRunner)
    runner.config = RunnerConfig(close_look_m=1.2)
    runner.thread = SimpleNamespace(snapshot=lambda: SimpleNamespace(entries=entries))
    places = runner._far_seen_places()
    assert len(places) == 1 and np.allclose(places[0], mug)  # the book has a near view; the wall is no object
    runner.config = RunnerConfig(close_look_m=1.2, close_look_min_prior=0.2)
    assert len(runner._far_seen_places()) == 2  # now the wall is one too
    with pytest.raises(ScenarioError, match="close_look_m"):
        RunnerConfig(close_look_m=2.0, close_look_beyond_m=1.8)
    with pytest.raises(ScenarioError, match="close_look_within_m"):
        RunnerConfig(close_look_m=1.2, close_look_within_m=1.0)


def test_close_looks_after_exploration_store_near_views():
    """With close looks on, the robot drives up to places its exploration saw from afar and the
    memory gets their near views before the first query; the looks pick their own poses, so
    candidates looked at from their stored poses (look_within_m 0) do not stop them."""
    from scenarios.runner import EpisodeRunner, RunnerConfig

    spec = dict(TINY, events=[], explore=dict(TINY["explore"], time_limit_s=90.0),
                queries=[dict(TINY["queries"][0], time_limit_s=20.0)])
    result = EpisodeRunner(parse_scenario(spec), RunnerConfig(close_look_m=1.2, close_look_budget_s=40.0, look_within_m=0.0)).run()
    looks = result.exploration["close_looks"]
    assert looks["looks"] >= 1, looks
    assert looks["sim_time_s"] <= 40.0 + 1.0
