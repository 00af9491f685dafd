"""The closed-loop episode: explore, then for each query coarse-to-fine search in the paper's order.

Per query: coarse localization over the memory -> candidates in equation (4) order -> drive to a
reachable pose that sees each candidate's cell -> short look-around sweep with fine search ->
accepted mask lifted to a 3D goal -> approach and stop. The memory thread keeps ingesting
keyframes during exploration and all navigation, and the visit plan is refreshed after every
candidate. The robot knows only its estimated pose and its own sensors; ground truth (registry,
true pose, free-space grid) is read by the scoring code alone.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import select
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from falh.config import preset as falh_preset
from falh.fine_search import FineResult, FineSearch
from falh.frames import RGBDFrame
from falh.geometry import Pose2D as FalhPose2D
from falh.localize import Candidate, CoarseLocalizer, Query, passed_over
from falh.memory import Memory
from falh.memory_thread import MemoryThread
from falh.perception import TEXT_ENCODERS, PerceptionPipeline
from falh.perception.process import PerceptionProcess
from navigation.candidate_goal import CandidateGoalConfig, candidate_goal, closer_camera_pose, nearest_reachable_pose
from navigation.errors import NavigationError
from navigation.exploration import EXPLORERS, CameraCoverageConfig, CameraCoverageExplorer, ExplorationSession
from navigation.types import Pose2D
from robot_sim.errors import SimError
from robot_sim.robot.rig import Rig, rig_preset
from robot_sim.world import ApartmentConfig, build_apartment
from scenarios.errors import ScenarioError
from scenarios.metrics import MeasureSet, QueryOutcome, QueryTruth, geodesic_to_targets, memory_rank_of_target, point_to_aabb
from scenarios.oracle import oracle_frame, uses_oracle
from scenarios.orphans import exit_with_parent
from scenarios.reference_images import render_reference
from scenarios.session import KeyframePolicy, RobotSession, navigator_config_for
from scenarios.spec import EventSpec, QuerySpec, Scenario, uncounted_categories


CANDIDATE_CHECKS = ("view", "object")
SQUEEZE_SCOPES = ("none", "last", "all")  # RunnerConfig.squeeze_approaches
GOAL_RANKS = ("fine", "memory", "fused")  # EpisodeRunner._GOAL_RANKERS maps each to its method
UNVIEWABLE = "no reachable pose sees the candidate"  # a visit status: the robot never drove for the candidate


@dataclass(frozen=True)
class RunnerConfig:
    control_period_s: float = 0.05  # 20 Hz control, as the follower was tuned
    # Deterministic: the memory thread processes every keyframe in order inside submit() and the
    # planner stops by iteration counts, so the same scenario gives the same per-query results on
    # any machine load and worker count.
    deterministic: bool = True
    # Perceive keyframes in a child process: the simulator holds the GIL while it renders and
    # steps physics, so only a process puts the memory's perception on a second core. Results are
    # identical to in-process perception (the memory thread then runs ordered: every read waits
    # for the keyframes submitted before it). `falh-sim demo`: 620 -> 537 s wall, same results.
    perception_process: bool = True
    keyframes: KeyframePolicy = field(default_factory=KeyframePolicy)
    # The camera's colour detail image (D435iConfig.detail_scale) when the FALH preset's
    # perception.detail_crops asks for one and the robot preset has none.
    detail_scale: int = 2
    explorer: str = "camera"  # LiDAR frontiers, then free patches the camera has not seen
    look_around_deg: tuple[float, ...] = (0.0, -35.0, 35.0)  # the local sweep at each candidate
    # A candidate whose object point lies farther than look_within_m from the camera that stored
    # it is looked at from look_from_m (or farther, for the camera to see a low object), facing
    # it. 0 = off: look from the stored pose (the paper). Why: in sessions 12-13, looks at the
    # target from its stored view gave an on-target goal 111 times in 121 from under 3 m, 32 in
    # 53 from farther.
    look_within_m: float = 2.5
    look_from_m: float = 1.5
    # When no pose on the stored camera's line sees the object from look_from_m, look from the
    # nearest free pose on any side of it (within look_within_m) before falling back to the
    # stored far view.
    view_from_any_side: bool = True
    # A stored view that had to move (its pose is no longer free) or that stands nearer the
    # object than the camera sees at the object's height is replaced by the nearest pose that
    # faces the object from far enough. Off: the stored view, moved to face a point 1 m along its
    # heading. It fixed static/305 "mallet" with that query alone, but on tuning with independent
    # queries 26 -> 25 of 50 (+0 -1: the stored heading had shown the target beside the cell's
    # best mask), and static 42 -> 40 (path noise; docs/scenarios.md, session 43).
    stored_view_sees_object: bool = False
    # A candidate whose stored view no free pose can stand in for (candidate_goal looks at the
    # point 1 m along the stored heading; beside a counter or a shelf that point can lie inside
    # the furniture, where the 2-D map's line of sight from every pose crosses it) is looked at
    # facing its object instead: from the nearest free pose to the stored one, else from any side
    # within look_within_m, else from any side with occupied cells this near the object ignored
    # (its support, as approaches ignore 0.7 m). None: the candidate is given up ("no reachable
    # pose sees the candidate"), as e3fa5d4's static run gave up 9 views of its targets. Off: on
    # static with independent queries, 43 -> 42 of 50 (+0 -1; docs/scenarios.md, session 44).
    unreachable_view_free_m: float | None = None
    approach_distance_m: float = 0.75  # already this close: just turn to face the goal
    # An approach that ends farther than this from the goal (success asks for 1.5 m to the
    # object's box) is retried on the navigator's squeeze inflation.
    squeeze_beyond_m: float = 1.2
    # Which object approaches retry on a squeeze inflation (the robot radius plus squeeze_margin_m;
    # exploration and view poses keep the map's safety margin): "none"; "last", the query's last
    # approach only (end_within_m's, or the one after a close-up), the default since session 51
    # (see end_within_m); "all", every approach to an object. Why not "all": the tuning suite lost
    # three found objects (two of them confident matches) when no pose within 1.5 m was free on
    # the plain inflation; with "all", margin 0.02 and approach_nearest_retries 2 it went 33 -> 30
    # of 50 (+0 -3; one of the three came within 3 mm of 1.5 m, another 2.1 m). On tuning-b it
    # fixed both of its stopped-too-far queries and lost four downstream (+3 -4; docs/scenarios.md,
    # sessions 31 and 33). One margin and one scope, so that no combination contradicts another.
    squeeze_approaches: str = "last"
    # The squeeze inflation's margin over the robot radius. Why squeeze the last approach: behind a
    # table or a bed the map's safety margin kept the nearest free pose 1.52-1.66 m from found
    # targets (tuning-b 408 q7, 410 q0 and q8 with end_within_m 1.2).
    squeeze_margin_m: float = 0.02
    # The nearest free pose an approach falls back to is chosen again on the current map this
    # many times when the map blocks it on the way (tuning/401 q1: "clearance 0.27 m is less than
    # the 0.28 m the robot needs"). 0 = off: measured only together with the squeeze above.
    approach_nearest_retries: int = 0
    # Approach poses: rings around the goal, nearest first, never closer than 0.45 m; the
    # object's own support (a desk, a sofa: up to ~0.7 m deep) does not block the view.
    approach: CandidateGoalConfig = field(default_factory=lambda: CandidateGoalConfig(max_radius_m=1.4))
    # (min distance, radius around the goal where occupied cells do not block the view), tried
    # in turn when no pose is found or the planner refuses one (the map's clearance test is
    # stricter than the ring search's): near poses with a view first; last, any reachable pose
    # within the success radius, since in a cramped studio furniture often hides the object's
    # support from every free pose.
    approach_attempts: tuple[tuple[float, float], ...] = ((0.45, 0.7), (0.75, 0.7), (1.0, 0.7), (0.45, 1.4))
    # A view pose whose own cell became blocked while the robot drove there (the map fills in as
    # it goes: static/301 lost a look at its target to "clearance 0.27 m is less than the 0.28 m
    # the robot needs") is chosen again on the current map, up to this many times.
    view_goal_retries: int = 2
    log_period_s: float = 0.5  # Rerun stream rate (sim time)
    # After exploration, look from close_look_m (or farther, for a low object) at each object-like
    # place the memory holds (a stored mask whose object prior is at least close_look_min_prior)
    # that no stored view saw from nearer than close_look_beyond_m, nearest first, within the
    # exploration's time limit and close_look_budget_s. 0 = off. Why: exploration looks at floor
    # patches from ~2 m; small objects seen only from there score low, and a look from ~1.2 m
    # names them (tuning flats, session 27: a mug at memory rank 43 scored 0.45 from 1.3 m, above
    # every stored mask). Off: the object prior does not tell objects from clutter (every stored
    # mask scored 0.8 or more), so a flat holds ~100 such places (~50 at 0.8 m grouping), the tour
    # goes to the nearest, and with 0.8 m and 250 s the tuning suite stayed at 30/50
    # (docs/scenarios.md, session 27). With independent queries (preset close-looks, session 39):
    # +7 -3 on tuning, static targets ranked first at query start 13 -> 17 of 24. With the search
    # below (preset close-looks-search-changed, session 40): static 0.84 -> 0.88, dynamic 0.74 ->
    # 0.78, but `falh-sim demo` took 783 s against its 600 s budget; with close looks alone, 545 s.
    # Close looks alone (preset close-looks, session 41): static 0.84 -> 0.84, dynamic 0.74 ->
    # 0.76, the target ranked first at query start more often, SPL lower (docs/scenarios.md).
    # With object trims and the squeezed last approach (end_within_m), the default since session
    # 51: tuning-b 37 -> 41 of 50 (+7 -3); the reported suites in docs/scenarios.md, session 51.
    close_look_m: float = 1.2
    close_look_within_m: float = 2.5  # free poses this near the place are tried (look_within_m's role)
    close_look_beyond_m: float = 1.8
    close_look_min_prior: float = 0.5
    close_look_cluster_m: float = 0.8  # stored masks this near a better one are the same place
    close_look_budget_s: float = 250.0
    max_candidates_visited: int = 8
    # Candidates that no reachable pose sees (the robot never drove for them) do not count toward
    # max_candidates_visited, up to this many a query. 0 = every candidate counts. Why: a fifth of
    # the failures ended "at 8 candidates" with one to three of the eight never looked at
    # (dynamic/205 q0: three of eight), the target ranked just behind them. Off: on tuning-b with
    # 4 (preset unviewable-free), 42 -> 42 of 50 (+2 -2); none of the four ninth looks landed on a
    # target (session 54, docs/scenarios.md).
    unviewable_candidates_free: int = 0
    # The memory's best candidate when the query began was looked at, and its look scored at
    # least refuted_drop below the memory's score (or lifted nothing): the place no longer shows
    # what the memory stored, so the target has likely moved. Then at most this many more
    # candidates are checked before the search of places unseen during the query (needs
    # search_unseen_checks > 0) takes the time left. None = off. Why: over the session 52-53
    # records the first two looks refuted the memory's best candidate in 31 of 101 relocated-
    # target queries and 8 of 99 static ones; the relocated failures among them spent their
    # remaining candidates on look-alikes (dynamic/203 q0: seven). Off: with 3 and the search
    # bounded to 60 s (preset refuted-search), tuning-b 42 -> 42 of 50 (+2 -2), queries 22 %
    # longer; the cut lost a target the memory stored during the query (session 54).
    refuted_candidates_left: int | None = None
    refuted_drop: float = 0.2
    # Once a look refutes the memory's best place (as above), the candidates for the rest of the
    # query are objects, not cells: cells whose best masks lie within this distance of each other
    # (or of an object already looked at) collapse into one (localizer.object_separation_m).
    # None = off, the paper's cells throughout. Why: object candidates alone (FALH preset
    # object-candidates) looked at 2.36 distinct objects a query against 1.84 and gained relocated
    # targets (+3 -1 on tuning-b), but lost static ones (+0 -3) whose cells were confident views
    # of one object; a refuted best place is where the target has likely moved. Off: with 0.4
    # (preset refuted-objects), tuning-b 42 -> 40 of 50 (+1 -3); on the 13 queries a look
    # refuted, all relocated targets, +1 -1 (session 57, docs/scenarios.md).
    refuted_object_separation_m: float | None = None
    # A look whose accepted goal lies on another object than the candidate's memory point counts
    # as a look at that object too (max_looks_per_object). Off: a look counts only for the
    # memory point. Why: in e3fa5d4's dynamic run, 8 queries spent 12 of their visits on an
    # object fine search had already lifted twice from other cells (dynamic/201 q8 "textbook": four
    # looks lifted the same teddy bear), and the target's place went unvisited. The search again
    # (search_unseen_checks) then also skips fresh cells near such a goal, as near any look. Preset lifted-looks:
    # tuning-b 33 -> 35 of 50 (+2 -0), tuning 33 -> 33 (+0 -0; session 46, docs/scenarios.md).
    lifted_goal_counts_as_look: bool = False
    # When the memory's candidates give no confident match, explore again for up to this many
    # more checks: the places not seen during the query first (a moved object's new place is
    # where the memory's views are old), checking any cell that a fresh view scores above tau.
    # 0 = off (the paper: the best of the candidates, or nothing). Off because fresh views above
    # tau are mostly distractors: 54 checks in 18 queries looked at the target once, and query
    # time nearly doubled (session 13, docs/scenarios.md). With search_unseen_gain 0.15 (preset
    # search-changed), 5 of 9 checks were on the target, +3 -0 on tuning with independent queries,
    # queries 31 % longer (session 39). With close looks, on the reported suites, see close_look_m:
    # a search that checks nothing explores on until the search ends, which overran the demo.
    # With the gain on today's default (preset default-search-changed, session 57): tuning-b
    # 42 -> 46 of 50, relocated targets +5 -0, 5 of 8 checks on the target, queries 51 % longer;
    # dynamic 0.72 -> 0.82 (relocated 0.60 -> 0.80, +5 -0). Static suite and demo time unmeasured.
    search_unseen_checks: int = 0
    # A fresh cell is checked only when its best mask scores at least this much above the best
    # mask the memory held within localizer.look_radius_m of it when the query began: the
    # memory's answer there changed (an object moved in, or one seen only from afar is now seen
    # from nearer), where a look-alike seen again scores as it did. None = any fresh cell above
    # tau (sessions 8 and 13: those were mostly distractors).
    search_unseen_gain: float | None = None
    # A confident view ends the search only when no remaining candidate on another object has a
    # higher coarse score: the visit order (equation 4) goes to a near cell first, and a
    # look-alike there (tuning/401 q0: a potted plant at 0.46 for "lemon", whose best cell scored
    # 0.48) ended the query before the memory's best answer was looked at. Tuning suite: 24 -> 27
    # of 50 (docs/scenarios.md).
    confident_unless_outranked: bool = True
    search_unseen_period_s: float = 2.0  # how often (sim s) the search asks the memory
    # Sim seconds the search may explore (a check begun by then is finished); None = until the
    # query's search ends. Why: a search that finds nothing to check explores until the search
    # ends, which overran the demo (session 40: 203, 219 and 184 s of 240 s limits). With close
    # looks and the gain, 60 s (preset close-looks-search-bounded, session 42): static 0.84 ->
    # 0.82, dynamic 0.74 -> 0.72; the lost queries show path noise, not the bound at work
    # (docs/scenarios.md).
    search_unseen_budget_s: float | None = None
    # The whole flat is one unseen patch at first, and its nearest cell is often behind a wall:
    # try up to 8 of its cells, 1 m apart, for one that a free pose sees.
    search_unseen_camera: CameraCoverageConfig = field(default_factory=lambda: CameraCoverageConfig(targets_per_patch=8))
    # Sim seconds kept back from the query's limit to approach and re-check the possible goals.
    final_approach_reserve_s: float = 45.0
    same_goal_m: float = 0.5  # a close-up mask this near the chosen goal is the same object
    # How a candidate is checked. "view" (the paper): drive to a pose that sees the candidate's
    # cell, look around, keep views above tau as possible goals, take the best fine score.
    # "object" (needs localizer.object_separation_m > 0, so candidates carry their object's
    # point): approach the object, confirm it from close by, rank confirmed objects by memory.
    candidate_check: str = "view"
    # How the view check picks among its possible goals: "fine", the best fine-search score;
    # "memory", the best score any stored view gives a mask near the goal (the memory's max over
    # many views ranked the static suite's objects right for 35/50 queries after exploration); or
    # "fused", (1 - w) fine + w coarse with w = goal_rank_coarse_weight, where coarse is the score
    # of the cell the view was taken for, counted only when the goal lies within same_goal_m of
    # that cell's memory point (the view then confirms what the memory stored; else fine alone).
    # One view's fine score is noisy; the cell's score is the best over the views stored there.
    # w = 0.5: on the tuning suite's records it won one query and lost one, so it is neutral
    # there; the reported suites were measured with it (docs/scenarios.md, session 26).
    goal_rank: str = "fused"
    goal_rank_coarse_weight: float = 0.5
    # Checking a candidate object from close by: a mask whose world point lies this near the
    # memory's point for it is that object; and it is confirmed when it scores at most
    # verify_margin below the memory's score (90 % of true matches in the session-4 suites
    # scored within 0.12 of their coarse score from the candidate's view).
    verify_radius_m: float = 0.4
    verify_margin: float = 0.12
    verify_sweep_deg: tuple[float, ...] = (0.0, -25.0, 25.0)
    view_margin_deg: float = 5.0  # the object stands this far above the image's lower edge
    # A close-up that does not confirm the chosen goal (no mask above tau within same_goal_m, or
    # one below close_confirm_*) is evidence against it. Then the next possible goals on other
    # objects whose key lies within close_duel_margin of the chosen one's are approached in turn,
    # best first, at most close_duel_max of them and only while close_duel_min_time_s of the
    # query are left. The first that a close-up confirms becomes the goal. When none does and
    # the chosen goal's close-up lifted nothing, the runner-up whose close-up scored best; else
    # the robot goes back to the chosen one. Confident goals are never duelled. 0 = off. Why:
    # over the stored records (sessions 26-33) the chosen goal's close-up was accepted for 60 %
    # of the goals on the target and 38 % of those off it; on the tuning suites' records, of the
    # goals passed over for one whose close-up failed, 12 of 33 lay within 0.02 of the chosen
    # key, against 2 of 34 distractors behind a right choice. tuning-b, session 34: +2 -0
    # (docs/scenarios.md).
    close_duel_margin: float = 0.0
    close_duel_max: int = 2
    close_duel_min_time_s: float = 30.0
    # Close-ups from where the camera sees the object. The camera stands 1.15 m high, pitched 12
    # degrees down, so from the approach rings (0.45 m and out) a low object lies below the image
    # and a high one above it: over the stored records (sessions 26-34) the chosen goal's close-up
    # lifted a mask on it for 1 of 90 goals below 0.2 m, for half of those at 0.2-0.6 m, for 95 %
    # of the on-target goals at 0.6-1.0 m and for 13 % of those above 1.0 m. > 0: a close-up stands
    # where the goal's height lies inside the image (_view_distance, _view_distance_above), at most
    # this far, and the goal taken is then approached on the usual rings when the robot stands
    # farther than end_within_m from it. 0 = off: close-ups from the rings.
    close_up_view_max_m: float = 0.0
    # The robot ends a query standing farther than this from the chosen goal (2-D, its estimated
    # pose to the goal's centre): approach it again on rings no wider than this, else stop at the
    # nearest free pose. Why: the approach's third ring (1.0 m out, up to 2.0 m) and a goal centre
    # off the object's near side left robots 1.57-1.89 m from targets found right (success asks
    # for 1.5 m): 4 of tuning-b's 17 failures at 154f7eb. None = off (after a close-up with
    # close_up_view_max_m, the usual rings serve, not narrowed ones). With 1.2 (preset end-within),
    # tuning-b 33 -> 35 of 50 (+2 -0); with the squeeze below as well, 37 (+5 -1, two flats run),
    # and tuning's first two flats 15 -> 13 of 20 (+1 -3; session 46). With independent queries
    # (session 47) the squeeze preset went +0 -0 on tuning and on dynamic (docs/scenarios.md).
    # With close looks and the squeeze, the default since session 51 (see close_look_m).
    # That last approach, when the plain map leaves the robot farther than end_within_m (no narrow
    # ring pose and a farther nearest free pose, or a drive that stopped short), runs again on the
    # squeeze inflation with squeeze_approaches "last" or "all".
    end_within_m: float | None = 1.2
    # A close-up confirms its goal only at this score or above (0: any mask above tau). Where the
    # close-up saw the object (goals at 0.6-1.0 m), text close-up scores ran median 0.49 (10th
    # percentile 0.25) on the target and 0.17 (90th percentile 0.31) off it; image ones 0.82 (0.53)
    # on it and 0.62 off it.
    close_confirm_text: float = 0.0
    close_confirm_image: float = 0.0
    # A confident view ends the search only when its close-up confirms it; one that is not
    # confirmed stays a possible goal, no longer confident, and the candidates are checked on.
    # Why: every confident stop on a distractor in the dynamic suite's records had a close-up
    # that lifted nothing on it or scored 0.17.
    confident_close_check: bool = False
    # Every query starts from the state the exploration (and the events after it) left: the same
    # robot pose, map and memory, with the events scheduled before this query (earlier queries'
    # during-query events included) applied first. Each query runs in a forked copy of the
    # episode, so exploration runs once. Why: in the sequential protocol (the paper's, and the
    # reported suites') each query starts where the one before ended, and any change of path
    # reshuffles the later queries: a screen's +2 or -3 comes mostly from that (session 34: a
    # fifth of tuning-b's outcomes moved with no change to the code). Independent queries compare
    # each query's own outcome. Needs os.fork (Linux, macOS); no Rerun recording.
    independent_queries: bool = False
    independent_query_wall_limit_s: float = 3600.0  # a forked copy that sends nothing by then is killed

    def __post_init__(self) -> None:
        if self.look_within_m and not 0 < self.look_from_m < self.look_within_m:
            raise ScenarioError(f"runner.look_from_m: need 0 < look_from_m < look_within_m, got {self.look_from_m} "
                                f"and {self.look_within_m}")
        if not self.independent_query_wall_limit_s > 0:
            raise ScenarioError(f"runner.independent_query_wall_limit_s: need > 0, got {self.independent_query_wall_limit_s}")
        if self.search_unseen_gain is not None and not 0.0 <= self.search_unseen_gain <= 2.0:
            raise ScenarioError(f"runner.search_unseen_gain: need None (off) or 0 <= gain <= 2 (cosines), got {self.search_unseen_gain}")
        if self.search_unseen_budget_s is not None and not self.search_unseen_budget_s > 0:
            raise ScenarioError(f"runner.search_unseen_budget_s: need None (until the search ends) or > 0 s, got "
                                f"{self.search_unseen_budget_s}")
        if self.approach_nearest_retries < 0:
            raise ScenarioError(f"runner.approach_nearest_retries: need >= 0, got {self.approach_nearest_retries}")
        if self.refuted_object_separation_m is not None and not (
                math.isfinite(self.refuted_object_separation_m) and self.refuted_object_separation_m > 0):
            raise ScenarioError(f"runner.refuted_object_separation_m: need None (off) or > 0 (metres), "
                                f"got {self.refuted_object_separation_m}")
        if self.refuted_candidates_left is not None and (self.refuted_candidates_left < 0 or self.search_unseen_checks <= 0):
            raise ScenarioError(f"runner.refuted_candidates_left: need None (off), or >= 0 with search_unseen_checks > 0 (the "
                                f"search it hands the time to), got {self.refuted_candidates_left} and {self.search_unseen_checks}")
        if not 0.0 <= self.refuted_drop <= 2.0:
            raise ScenarioError(f"runner.refuted_drop: need 0 <= drop <= 2 (cosines), got {self.refuted_drop}")
        if self.unviewable_candidates_free < 0:
            raise ScenarioError(f"runner.unviewable_candidates_free: need >= 0, got {self.unviewable_candidates_free}")
        if self.view_goal_retries < 0:
            raise ScenarioError(f"runner.view_goal_retries: need >= 0, got {self.view_goal_retries}")
        if self.candidate_check not in CANDIDATE_CHECKS:
            raise ScenarioError(f"runner.candidate_check: {self.candidate_check!r} is not one of {', '.join(CANDIDATE_CHECKS)}")
        if self.goal_rank not in GOAL_RANKS:
            raise ScenarioError(f"runner.goal_rank: {self.goal_rank!r} is not one of {', '.join(GOAL_RANKS)}")
        if self.close_look_m < 0 or (self.close_look_m > 0 and self.close_look_beyond_m <= self.close_look_m):
            raise ScenarioError(f"runner.close_look_m: need 0 (off) or 0 < close_look_m < close_look_beyond_m, got "
                                f"{self.close_look_m} and {self.close_look_beyond_m}")
        if self.close_look_m > 0 and self.close_look_within_m <= self.close_look_m:
            raise ScenarioError(f"runner.close_look_within_m: need more than close_look_m ({self.close_look_m}), got "
                                f"{self.close_look_within_m}")
        if self.squeeze_approaches not in SQUEEZE_SCOPES:
            raise ScenarioError(f"runner.squeeze_approaches: {self.squeeze_approaches!r} is not one of {', '.join(SQUEEZE_SCOPES)}")
        if not (math.isfinite(self.squeeze_margin_m) and self.squeeze_margin_m >= 0):
            raise ScenarioError(f"runner.squeeze_margin_m: need a finite margin >= 0, got {self.squeeze_margin_m}")
        if not 0.0 <= self.goal_rank_coarse_weight <= 1.0:
            raise ScenarioError(f"runner.goal_rank_coarse_weight: need 0 <= w <= 1, got {self.goal_rank_coarse_weight}")
        if self.close_duel_margin < 0 or self.close_duel_max < 0 or self.close_duel_min_time_s < 0:
            raise ScenarioError(f"runner.close_duel_*: need margin, max and min time >= 0, got {self.close_duel_margin}, "
                                f"{self.close_duel_max} and {self.close_duel_min_time_s}")
        already_close = self.approach_distance_m + 0.15  # _approach only turns to face a goal this near
        if self.end_within_m is not None and not (math.isfinite(self.end_within_m) and self.end_within_m > already_close):
            raise ScenarioError(f"runner.end_within_m: need None (off) or more than approach_distance_m + 0.15 "
                                f"({already_close} m), got {self.end_within_m}")
        if not (math.isfinite(self.close_up_view_max_m) and self.close_up_view_max_m >= 0):
            raise ScenarioError(f"runner.close_up_view_max_m: need >= 0 (0 = off), got {self.close_up_view_max_m}")
        for name in ("close_confirm_text", "close_confirm_image"):
            if not -1.0 <= getattr(self, name) <= 1.0:
                raise ScenarioError(f"runner.{name}: must be in [-1, 1] (a cosine), got {getattr(self, name)}")


# Named runner configs for `eval` / `run --runner-preset`: a screen that anyone can repeat
# without editing the defaults. "session-50": the default until session 51, without close looks
# or the squeezed last approach; the screens below are changes to it, so each reproduces the
# setting its session measured. "verified-close-ups": close-ups from where the camera sees the
# goal, confirmed only above a score bar, checked before a confident stop, and duels with the
# runners-up within 0.1 (docs/scenarios.md, session 35). Not the default: over the four suites it
# gained 11 queries and lost 7, with longer queries and a lower SPL (session 36). "search-again"
# (session 13's setting) and "close-looks" (session 27's) were judged on sequential runs, whose
# path noise drowned them; the presets let the independent-queries protocol judge them again.
# "search-changed" searches again for places whose score rose during the query (session 39), and
# "close-looks-search-changed" does both; "close-looks-search-bounded" also stops the search after
# 60 sim s, which kept `falh-sim demo` within its 10 minutes (session 41). "end-within",
# "end-within-squeeze" and "lifted-looks": session 46's screens (docs/scenarios.md).
# "close-looks-end-within-squeeze": close looks (better views of far-seen objects before the
# queries) with the squeezed last approach (stops within the stop radius), session 51's screen
# and the default since. "unviewable-free": the default, with up to 4 candidates that no reachable
# pose sees not counted toward max_candidates_visited (session 54's screen, not kept).
# "refuted-search": the default with the search where the score rose, bounded to 60 s, begun
# after three more candidates once a look refuted the memory's best place (session 54).
# "refuted-objects": the default, with object candidates (0.4 m apart) once a look refuted the
# memory's best place (session 57). "default-search-changed": the default (close looks and the
# squeezed last approach) with the search where the score rose, unbounded (session 57; session
# 40 measured it beside close looks alone, before the squeeze).
# "slots-and-duels": the default with the three options that no tuning-b screen found harmful
# stacked (session 55): lifted goals count as looks and unviewable candidates free their slot (so
# the eight candidates reach further down the memory's list), and a close-up that lifts nothing
# duels the runners-up within 0.02 (the final choice among them).
_SESSION_50 = dict(close_look_m=0.0, close_look_cluster_m=0.5, close_look_budget_s=150.0,
                   end_within_m=None, squeeze_approaches="none")
_CLOSE_LOOKS = dict(close_look_m=1.2, close_look_cluster_m=0.8, close_look_budget_s=250.0)
_SEARCH_CHANGED = dict(search_unseen_checks=4, search_unseen_gain=0.15)
_END_WITHIN_SQUEEZE = dict(end_within_m=1.2, squeeze_approaches="last")


def _session_50_with(**changes) -> RunnerConfig:
    return RunnerConfig(**{**_SESSION_50, **changes})


RUNNER_PRESETS = {
    "default": RunnerConfig,
    "session-50": _session_50_with,
    "verified-close-ups": lambda: _session_50_with(close_up_view_max_m=2.2, end_within_m=1.2, close_confirm_text=0.3, close_confirm_image=0.7,
                                                   confident_close_check=True, close_duel_margin=0.1),
    "search-again": lambda: _session_50_with(search_unseen_checks=4),
    "search-changed": lambda: _session_50_with(**_SEARCH_CHANGED),
    "close-looks": lambda: _session_50_with(**_CLOSE_LOOKS),
    "close-looks-search-changed": lambda: _session_50_with(**_CLOSE_LOOKS, **_SEARCH_CHANGED),
    "close-looks-search-bounded": lambda: _session_50_with(**_CLOSE_LOOKS, **_SEARCH_CHANGED, search_unseen_budget_s=60.0),
    "stored-views-facing": lambda: _session_50_with(stored_view_sees_object=True),
    "unreachable-views-facing": lambda: _session_50_with(unreachable_view_free_m=0.7),
    "lifted-looks": lambda: _session_50_with(lifted_goal_counts_as_look=True),
    "end-within": lambda: _session_50_with(end_within_m=1.2),
    "end-within-squeeze": lambda: _session_50_with(**_END_WITHIN_SQUEEZE),
    "close-looks-end-within-squeeze": lambda: _session_50_with(**_CLOSE_LOOKS, **_END_WITHIN_SQUEEZE),
    "unviewable-free": lambda: RunnerConfig(unviewable_candidates_free=4),
    "slots-and-duels": lambda: RunnerConfig(lifted_goal_counts_as_look=True, unviewable_candidates_free=4, close_duel_margin=0.02),
    "refuted-search": lambda: RunnerConfig(**_SEARCH_CHANGED, search_unseen_budget_s=60.0, refuted_candidates_left=3),
    "refuted-objects": lambda: RunnerConfig(refuted_object_separation_m=0.4),
    "default-search-changed": lambda: RunnerConfig(**_SEARCH_CHANGED),
}


def _boxes_moved(before: list, after: list, tolerance_m: float = 0.05) -> bool:
    """Whether the target boxes differ between two moments (one moved, came or went), beyond the
    few centimetres a settling object shifts."""
    if len(before) != len(after):
        return True
    key = lambda box: tuple(np.round(np.asarray(box[0], dtype=float), 2))
    return any(float(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)).max()) > tolerance_m
               for a, b in zip(sorted(before, key=key), sorted(after, key=key)))


def _unreachable(visit: dict, reason: str) -> str:
    """A visit's view text when no pose stands in for the stored view, after why no nearer view
    was taken when one was tried."""
    return f"none: {reason}" if "view" not in visit else f"{visit['view']}; stored pose: {reason}"


def _torch_single_threaded_after_fork() -> None:
    """In a forked query copy: OpenMP thread pools do not survive fork, and a copy whose parent
    ran torch on two threads hangs at its first parallel op; one thread is safe. The pipelines'
    results do not depend on torch's thread count (the objectness map already sets one thread for
    every frame)."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def runner_preset(name: str) -> RunnerConfig:
    if name not in RUNNER_PRESETS:
        raise ScenarioError(f"unknown runner preset {name!r}; valid: {sorted(RUNNER_PRESETS)}")
    return RUNNER_PRESETS[name]()


@dataclass
class EpisodeResult:
    records: list[dict]
    exploration: dict
    wall_s: float


class _Logger:
    """Thin facade over scenarios.viz.rerun_log that is a no-op without a recording."""

    def __init__(self, rrd: str | Path | None, name: str):
        self.rec = None
        if rrd is not None:
            from scenarios.viz import rerun_log

            self.rl = rerun_log
            self.rec = rerun_log.open_recording(rrd, recording_id=name)
            self.rec.send_blueprint(rerun_log.blueprint())
        self._next = 0.0

    def __bool__(self) -> bool:
        return self.rec is not None

    def due(self, t: float, period: float) -> bool:
        if self.rec is None or t < self._next:
            return False
        self._next = t + period
        return True

    def close(self) -> None:
        if self.rec is not None:
            self.rl.close_recording(self.rec)


class EpisodeRunner:
    def __init__(self, scenario: Scenario, config: RunnerConfig | None = None, rrd: str | Path | None = None,
                 progress: Callable[[str], None] | None = None, episode_id: str | None = None):
        self.scenario = scenario
        self.config = config or RunnerConfig()
        if self.config.independent_queries and rrd is not None:
            raise ScenarioError(f"{scenario.source}: independent queries run in forked copies of the episode and "
                                f"cannot write a Rerun recording; drop the recording or run the queries in sequence")
        if self.config.independent_queries and not hasattr(os, "fork"):
            raise ScenarioError("runner.independent_queries: needs os.fork (Linux, macOS)")
        self.rrd = rrd
        self.progress = progress or (lambda message: None)
        self.episode_id = episode_id or scenario.name
        self._last_falh_frame: tuple | None = None  # (camera frame, its RGBDFrame)
        self._last_submitted = None  # the camera frame last handed to the memory
        self._detail = False  # whether perceived frames carry the camera's detail image (_rig_config)
        self._oracle = False  # whether perception uses the simulator's instance masks (_rig_config; ablations)

    # ---- set-up -----------------------------------------------------------------------------
    def _check_events(self, apt) -> None:
        for i, e in enumerate(self.scenario.events):
            if e.action in ("move", "remove") and e.object not in apt.registry:
                known = ", ".join(sorted(o.id for o in apt.registry)[:12])
                raise ScenarioError(f"{self.scenario.source}: events[{i}].object: no object {e.object!r} in apartment "
                                    f"seed {self.scenario.world.seed} ({self.scenario.world.template}); objects: {known}, ...")
            if e.to_support is not None:
                try:
                    apt.layout.support(e.to_support)
                except SimError as exc:
                    raise ScenarioError(f"{self.scenario.source}: events[{i}].to_support: {exc}") from None
        present = {o.category: o.id for o in apt.registry}
        present.update({e.category: "added by an event" for e in self.scenario.events if e.action == "add"})
        for i, q in enumerate(self.scenario.queries):
            if q.target.object is not None and q.target.object not in apt.registry:
                raise ScenarioError(f"{self.scenario.source}: queries[{i}].target.object: no object {q.target.object!r} "
                                    f"in apartment seed {self.scenario.world.seed}")
            missing = uncounted_categories(q, set(present))
            if missing:
                names = ", ".join(f"{c} ({present[c]})" for c in missing)
                raise ScenarioError(f"{self.scenario.source}: queries[{i}].target.also: the text {q.text!r} also names "
                                    f"{names} in apartment seed {self.scenario.world.seed}; list it in target.also "
                                    f"or give a text that names only {q.target.category}")

    def run(self) -> EpisodeResult:
        s = self.scenario
        wall0 = time.perf_counter()
        apt_cfg = ApartmentConfig(seed=s.world.seed, template=s.world.template, n_objects=s.world.n_objects)
        with build_apartment(apt_cfg) as apt:
            self._check_events(apt)
            rig = Rig(apt, self._rig_config())
            log = _Logger(self.rrd, self.episode_id)
            try:
                return self._run(apt, rig, log, wall0)
            finally:
                rig.set_velocity(0.0, 0.0)
                rig.close()
                log.close()

    def _rig_config(self):
        """The scenario's robot, with a colour detail image when FALH's perception asks for one,
        and the segmentation buffer when it names an oracle backend (an ablation)."""
        s = self.scenario
        rig_cfg = rig_preset(s.robot_preset, seed=s.world.seed)
        perception = falh_preset(s.falh_preset).perception
        self._detail = perception.detail_crops != "off" and rig_cfg.camera_enabled
        if self._detail and rig_cfg.camera.detail_scale == 1:
            rig_cfg = dataclasses.replace(rig_cfg, camera=dataclasses.replace(rig_cfg.camera,
                                                                              detail_scale=self.config.detail_scale))
        self._oracle = uses_oracle(perception) and rig_cfg.camera_enabled
        if self._oracle:
            rig_cfg = dataclasses.replace(rig_cfg, camera=dataclasses.replace(rig_cfg.camera, segmentation=True))
        return rig_cfg

    def _run(self, apt, rig, log: _Logger, wall0: float) -> EpisodeResult:
        cfg = falh_preset(self.scenario.falh_preset)
        # The robot's depth camera sets the noise its segmenters expect (clean renders: 0).
        noise_k = rig.config.camera.depth_noise_k if rig.config.camera_enabled else 0.0
        cfg = dataclasses.replace(cfg, perception=dataclasses.replace(cfg.perception, depth_noise_k=noise_k))
        pipeline = PerceptionPipeline.from_config(cfg.perception)
        text_encoder = TEXT_ENCODERS.create(cfg.perception.text_encoder, cfg.perception)
        memory = Memory(cfg.memory, cfg.perception.feature_dim)
        fine = FineSearch.from_config(cfg, pipeline)
        session = RobotSession(rig, self._navigator_config(rig.config),
                               control_period_s=self.config.control_period_s, keyframes=self.config.keyframes)
        self.apt, self.session, self.fine, self.cfg, self.memory = apt, session, fine, cfg, memory
        self._during: list[EventSpec] = []  # this query's events still to fire
        self._query_t0 = 0.0
        self._query_start_memory = None  # the memory when the current query began (search_unseen_gain)
        self.moved: set[str] = set()  # objects moved / added after exploration
        self.removed: set[str] = set()
        self.log = log
        if log:
            log.rl.log_apartment(log.rec, apt)
            log.rl.log_objects(log.rec, apt.registry)
        with contextlib.ExitStack() as stack:
            # Oracle backends read the simulator's truth, which a spawned perception child cannot
            # register or see: an oracle ablation perceives in this process.
            if self.config.perception_process and not self._oracle:
                perceive = stack.enter_context(PerceptionProcess(cfg.perception))
                thread = MemoryThread(memory, perceive, ordered=self.config.deterministic)
            else:
                thread = MemoryThread.from_pipeline(memory, pipeline, synchronous=self.config.deterministic)
            stack.enter_context(thread)
            self.thread = thread
            self.localizer = CoarseLocalizer(thread, pipeline.image_encoder, text_encoder, cfg.localizer)
            session.on_keyframe = self._submit
            session.on_tick = self._on_tick
            exploration = self._explore()
            if self.config.close_look_m > 0 and self.scenario.explore.mode != "none":
                exploration["close_looks"] = self._close_looks(exploration)
            self._fire(self.scenario.events_at("after_exploration"), "after exploration")
            records = []
            for index, spec in enumerate(self.scenario.queries):
                if self.config.independent_queries:
                    records.append(self._query_in_fork(index, spec))
                else:
                    self._fire(self.scenario.events_at("before_query", index), f"before query {index}")
                    records.append(self._query(index, spec))
                self.progress(f"{self.episode_id} query {index + 1}/{len(self.scenario.queries)}: "
                              f"{'success' if records[-1]['success'] else 'failure'}")
        return EpisodeResult(records, exploration, time.perf_counter() - wall0)

    def _query_in_fork(self, index: int, spec: QuerySpec) -> dict:
        """independent_queries: run query `index` in a forked copy of this process, from the state
        after exploration; the copy first applies every event scheduled before the query (earlier
        queries' during-query events at once). The record comes back as JSON; a failure in the
        copy is raised here with its traceback."""
        self.thread.flush()
        read_fd, write_fd = os.pipe()
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:  # the copy: never returns
            os.close(read_fd)
            status = 1
            try:
                exit_with_parent(parent)
                _torch_single_threaded_after_fork()
                self.thread.restart_after_fork()
                for j in range(index):
                    self._fire(self.scenario.events_at("before_query", j), f"before query {j}")
                    self._fire(self.scenario.events_at("during_query", j), f"during query {j} (independent queries: at once)")
                self._fire(self.scenario.events_at("before_query", index), f"before query {index}")
                payload = {"record": self._query(index, spec)}
                status = 0
            except BaseException as exc:  # noqa: BLE001 - sent to the parent, which raises it
                payload = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(),
                           "scenario_error": isinstance(exc, ScenarioError)}
            try:
                with os.fdopen(write_fd, "w", encoding="utf-8") as out:
                    out.write(json.dumps(payload))
            finally:
                os._exit(status)
        os.close(write_fd)
        where = f"{self.scenario.source}: query {index} (independent)"
        chunks, deadline = [], time.monotonic() + self.config.independent_query_wall_limit_s
        with os.fdopen(read_fd, "rb") as answer:
            while True:
                left = deadline - time.monotonic()
                ready, _, _ = select.select([answer], [], [], max(left, 0.0))
                if not ready:
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    raise RuntimeError(f"{where}: no answer within {self.config.independent_query_wall_limit_s} s "
                                       f"of wall time; the forked copy was killed")
                chunk = os.read(answer.fileno(), 1 << 20)
                if not chunk:
                    break
                chunks.append(chunk)
        text = b"".join(chunks).decode("utf-8")
        _, wait_status = os.waitpid(pid, 0)
        if not text:
            raise RuntimeError(f"{where}: the forked copy exited with status {os.waitstatus_to_exitcode(wait_status)} "
                               f"and sent nothing")
        payload = json.loads(text)
        if "error" in payload:
            if payload["scenario_error"]:
                raise ScenarioError(payload["error"])
            raise RuntimeError(f"{where} failed in its forked copy: {payload['error']}\n{payload['traceback']}")
        return payload["record"]

    # ---- phases ------------------------------------------------------------------------------
    def _explore(self) -> dict:
        spec = self.scenario.explore
        t0 = self.session.sim_time
        if spec.mode == "none":
            return {"mode": "none", "sim_time_s": 0.0}
        nav = self.session.nav
        if spec.mode == "waypoints":
            explorer = EXPLORERS["waypoints"]([Pose2D(x, y) for x, y in spec.waypoints])
            use_yaw = False
        else:
            explorer, use_yaw = EXPLORERS[self.config.explorer](), self.config.explorer == "camera"
        exploration = ExplorationSession(nav, explorer, use_goal_yaw=use_yaw)
        while self.session.sim_time - t0 < spec.time_limit_s:
            pose = self.session.sense()
            cmd = exploration.step(pose, self.session.sim_time)
            if exploration.status != "exploring":
                break
            self.session.tick(cmd.v, cmd.w)
        self.session.stop()
        self.thread.flush()
        stats = self.thread.stats
        result = {"mode": spec.mode, "status": exploration.status, "reason": exploration.reason,
                  "sim_time_s": round(self.session.sim_time - t0, 2), "memory_entries": len(self.thread.snapshot()),
                  "frames_ingested": stats.processed}
        self.progress(f"{self.episode_id}: explored for {result['sim_time_s']:.0f} s, {result['memory_entries']} memory cells")
        self._event_text(f"exploration {exploration.status}: {exploration.reason}")
        return result

    def _submit(self, frame) -> None:
        self._last_submitted = frame
        self.thread.submit(self._falh_frame(frame))

    def _close_looks(self, exploration: dict) -> dict:
        """Look again, from close by, at the places the memory saw only from afar (close_look_m):
        the targets are recomputed after every look, since one look also sees its neighbours."""
        cfg, session = self.config, self.session
        t0 = session.sim_time
        end = min(t0 + cfg.close_look_budget_s, t0 - exploration["sim_time_s"] + self.scenario.explore.time_limit_s)
        tried: list[np.ndarray] = []
        looks = failed = 0
        while session.sim_time < end:
            self.thread.flush()
            pose = session.sense()
            targets = [p for p in self._far_seen_places() if all(np.linalg.norm(p - q) > cfg.close_look_cluster_m for q in tried)]
            if not targets:
                break
            xyz = min(targets, key=lambda p: math.hypot(p[0] - pose.x, p[1] - pose.y))
            tried.append(xyz)
            stand_off = max(cfg.close_look_m, self._view_distance(float(xyz[2])))
            goal = self._pose_facing(session.nav.cost_grid(), xyz, pose, stand_off, cfg.close_look_within_m)
            if goal is None or session.drive_to(goal, end)[0] != "reached":
                failed += 1
                continue
            frame = session.wait_for_fresh_frame(end)
            if frame is None:
                break
            if frame is not self._last_submitted:
                self._submit(frame)
            looks += 1
        session.stop()
        self.thread.flush()
        result = {"looks": looks, "unreached": failed, "sim_time_s": round(session.sim_time - t0, 2),
                  "left": len(self._far_seen_places())}
        self.progress(f"{self.episode_id}: {looks} close looks in {result['sim_time_s']:.0f} s")
        self._event_text(f"close looks: {looks} looks, {failed} places not reached")
        return result

    def _far_seen_places(self) -> list[np.ndarray]:
        """One point per object-like place in the memory (best prior first; masks within
        close_look_cluster_m of a better one join it) whose nearest view stood farther than
        close_look_beyond_m from it."""
        cfg = self.config
        points, priors, ranges = [], [], []
        for e in self.thread.snapshot().entries:
            if not len(e.points):
                continue
            prior = np.linalg.norm(e.features.astype(np.float32), axis=1)
            keep = np.isfinite(e.points).all(axis=1) & (prior >= cfg.close_look_min_prior)
            pts = e.points[keep].astype(np.float64)
            points.append(pts)
            priors.append(prior[keep])
            ranges.append(np.linalg.norm(pts - e.T_world_cam[:3, 3], axis=1))
        if not points:
            return []
        points, priors, ranges = np.concatenate(points), np.concatenate(priors), np.concatenate(ranges)
        seeds: list[np.ndarray] = []
        nearest: list[float] = []
        for i in np.argsort(-priors, kind="stable"):
            d = np.linalg.norm(np.asarray(seeds) - points[i], axis=1) if seeds else np.zeros(0)
            if len(d) and d.min() <= cfg.close_look_cluster_m:
                k = int(np.argmin(d))
                nearest[k] = min(nearest[k], float(ranges[i]))
                continue
            seeds.append(points[i])
            nearest.append(float(ranges[i]))
        return [p for p, r in zip(seeds, nearest) if r > cfg.close_look_beyond_m]

    def _fire(self, events: list[EventSpec], when: str) -> None:
        for e in events:
            self.session.stop()
            try:
                text = self._apply(e, when)
            except SimError as exc:  # the world refused the event: name the file and the event
                index = self.scenario.events.index(e)
                raise ScenarioError(f"{self.scenario.source}: events[{index}] ({e.action} "
                                    f"{e.object or e.category}, {when}): {exc}") from None
            self._event_text(text)
            if self.log:
                self.log.rl.log_objects(self.log.rec, self.apt.registry)

    def _apply(self, e: EventSpec, when: str) -> str:
        if e.action == "move":
            if e.object in self.removed:
                raise ScenarioError(f"{self.scenario.source}: event moves {e.object!r}, which an earlier event removed")
            r = self.apt.move_object(e.object, to_support=e.to_support, seed=e.seed)
            self.moved.add(e.object)
            return f"{when}: moved {e.object} {r.from_support} -> {r.to_support}"
        if e.action == "remove":
            self.apt.remove_object(e.object)
            self.removed.add(e.object)
            return f"{when}: removed {e.object}"
        rec = self.apt.add_object(e.category, variant=e.variant, support=e.support, seed=e.seed)
        self.moved.add(rec.id)
        return f"{when}: added {rec.id} on {rec.support}"

    def _event_text(self, text: str, level: str = "INFO") -> None:
        if self.log:
            self.log.rl.set_time(self.log.rec, self.session.sim_time)
            self.log.rl.log_event(self.log.rec, text, level)

    # ---- one query ---------------------------------------------------------------------------
    def _targets(self, spec: QuerySpec) -> list:
        reg = self.apt.registry
        if spec.target.object is not None:
            return [reg.get(spec.target.object)] if spec.target.object in reg else []
        return [o for name in (spec.target.category, *spec.target.also) for o in reg.by_category(name)]

    def _truth(self, spec: QuerySpec, start_xy) -> QueryTruth:
        targets = self._targets(spec)
        free = self.apt.free_space_grid(0.05, clearance=self.session.nav.config.occupancy.robot_radius_m)
        shortest = geodesic_to_targets(free.free, free.origin_xy, free.resolution, start_xy,
                                       [t.aabb for t in targets], self.scenario.tolerances.robot_to_target_m)
        return QueryTruth([t.aabb for t in targets], start_xy, shortest, any(t.id in self.moved for t in targets))

    def _query(self, index: int, spec: QuerySpec) -> dict:
        session = self.session
        t0 = session.sim_time
        deadline = t0 + spec.time_limit_s
        start_true = tuple(float(v) for v in session.rig.true_pose()[:2, 3])
        measures = MeasureSet.default(self.scenario.tolerances.goal_to_target_m, self.scenario.tolerances.robot_to_target_m)
        truth = self._truth(spec, start_true)
        measures.reset(truth)
        session.on_true_pose = measures.update
        self._during = self.scenario.events_at("during_query", index)
        self._query_t0 = t0
        self._query_depth_frame = session.nav.map.depth_frames
        query = Query(text=spec.text) if spec.text is not None else Query(
            image=render_reference(spec.image.category, spec.image.variant, spec.image.seed))
        encoded = self.localizer.encode(query)
        self.thread.flush()
        self._query_start_memory = self.thread.snapshot()
        rank_at_start = memory_rank_of_target(*self._query_start_memory.mask_scores(encoded.vector), truth.target_aabbs,
                                              near_m=self.scenario.tolerances.goal_to_target_m)
        label = spec.text if spec.text is not None else f"image of a {spec.image.variant or ''} {spec.image.category}".replace("  ", " ")
        self._event_text(f"query {index}: {label}")
        outcome = QueryOutcome()
        visited: set = set()
        checked: list[np.ndarray] = []  # object points already approached (verified or not)
        looked: list[np.ndarray] = []  # each look's object points: the candidate's (and, with lifted_goal_counts_as_look, its goal's)
        self._looked_scores: list[float] = []  # the coarse score of the cell each look was taken from
        visits: list[dict] = []  # what fine search saw at each candidate (for the JSONL trace)
        waits: dict = {}  # per cell, the plans that listed it behind their first stop
        verified: list = []  # (fine result, its visit record, memory score): objects confirmed from close by
        unconfirmed: list = []  # the same for objects seen above tau but not confirmed: a last resort
        possible: list = []  # (accepted fine result, its visit record): view-path goals to choose from
        reason = "no memory entries"
        # Never more than a quarter of a short query's time: the candidates come first.
        search_end = deadline - min(self.config.final_approach_reserve_s, 0.25 * spec.time_limit_s)
        visit_limit = self.config.max_candidates_visited  # lowered once the memory's best place is refuted
        best_at_start: float | None = None  # the memory's best candidate score when the query began
        localizer = self.localizer  # the object localizer once the memory's best place is refuted
        refuted = False
        while session.sim_time < search_end and self._counted_visits(visits) < visit_limit:
            self.thread.flush()
            pose = session.sense()
            plan = localizer.plan(encoded, FalhPose2D(pose.x, pose.y, pose.yaw), visited, checked, looked,
                                  self._looked_scores, waits)
            passed_over(plan, waits)
            self._log_plan(encoded, plan)
            if verified and (not plan.candidates or max(v[2] for v in verified) >= max(c.score for c in plan.candidates)):
                reason = "verified the best remaining object"
                break  # no unchecked object scores higher in the memory than one already confirmed
            sure = max((found for found, _ in possible if found.confident), key=lambda f: f.score, default=None)
            if sure is not None and not self._memory_outranks(sure, plan.candidates) and (
                    not self.config.confident_close_check or self._confident_confirmed(possible, sure, encoded, deadline)):
                break  # a confident view, and no other object the memory scores higher is left
            if not plan.candidates:
                reason = "no candidate left" if visited else "no memory entries"
                break
            cand = plan.candidates[0]
            if best_at_start is None:
                best_at_start = max(c.score for c in plan.candidates)
            visited.add(cand.key)
            visit = {"cell": [int(k) for k in cand.key[:2]], "coarse_score": round(float(cand.score), 4)}
            visits.append(visit)
            if cand.object_xyz is not None:
                visit["memory_xyz"] = [round(float(v), 3) for v in cand.object_xyz]
            if cand.object_xyz is not None and localizer.config.object_separation_m > 0:
                checked.append(cand.object_xyz)
                if self.config.candidate_check == "object":
                    found, confirmed = self._check_object(cand, encoded, visit, search_end)
                    if found is not None:
                        (verified if confirmed else unconfirmed).append((found, visit, cand.score))
                    continue
            if self._check_view(cand, pose, encoded, visit, search_end, deadline, looked, checked, possible) == "timeout":
                reason = visit["status"]
                break
            if visit["status"] != "looked":
                reason = visit["status"]
            elif not refuted and self._refutes(visit, cand, best_at_start):
                refuted = visit["refuted"] = True
                if self.config.refuted_candidates_left is not None:
                    visit_limit = min(visit_limit, self._counted_visits(visits) + self.config.refuted_candidates_left)
                if self.config.refuted_object_separation_m is not None:
                    localizer = self._object_localizer()
                    checked.extend(looked)  # an object looked at already is no object candidate
        else:
            if self._counted_visits(visits) >= visit_limit:
                reason = f"checked {len(visits)} candidates"
            else:
                reason = "time limit"
        searched_again_s = None  # sim seconds the search again took, checks included (None: it did not run)
        if (self.config.search_unseen_checks > 0 and not verified and not unconfirmed
                and not any(found.confident for found, _ in possible) and session.sim_time < search_end):
            search_start = session.sim_time
            reason = self._search_unseen(encoded, search_end, deadline, visited, checked, looked, visits, possible, reason)
            searched_again_s = session.sim_time - search_start
        objects = verified or unconfirmed
        if objects:  # the memory ranks the objects: its many views beat one close-up's score
            final = self._choose_goal([(found, visit) for found, visit, _ in objects], encoded, deadline,
                                      rank=[score for _, _, score in objects])
            kind = "confirmed" if verified else "seen (none confirmed)"
            chosen = f"best of {len(objects)} objects {kind} at {len(visits)} candidates ({reason})"
        else:
            rank = self._goal_rank(possible, self._memory_near_goals(possible, encoded))
            final = self._choose_goal(possible, encoded, deadline, rank=rank)
            chosen = None if final is None else (
                "confident match" if final.confident else
                f"best of {len(possible)} possible goals at {len(visits)} candidates (score {final.score:.3f})")
        if final is not None:
            outcome.goal_xyz = tuple(float(v) for v in final.goal.aabb_center)
            self._log_goal(final, label)
            reason = chosen
        elif visits:
            reason = f"fine search accepted no view at {len(visits)} candidates; last: {reason}"
        session.stop()
        session.on_true_pose = None
        final_true = session.rig.true_pose()[:2, 3]
        outcome.final_xy = (float(final_true[0]), float(final_true[1]))
        final_est = session.pose()
        outcome.final_est_xy = (float(final_est.x), float(final_est.y))
        outcome.stopped = True
        outcome.time_s = session.sim_time - t0
        outcome.candidates_visited = len(visits)
        outcome.memory_bytes = self.thread.memory_bytes
        outcome.perception_fps = self.thread.stats.ingest_hz
        outcome.reason = reason
        # Score against where the target is now (a during-query event may have moved it).
        end_truth = self._truth(spec, start_true)
        moved_during = _boxes_moved(truth.target_aabbs, end_truth.target_aabbs)
        truth.target_aabbs = end_truth.target_aabbs
        truth.relocated = end_truth.relocated or truth.relocated
        scores = measures.finish(outcome)
        self.thread.flush()
        rank_at_end = memory_rank_of_target(*self.thread.snapshot().mask_scores(encoded.vector), truth.target_aabbs,
                                            near_m=self.scenario.tolerances.goal_to_target_m)
        if not truth.target_aabbs:
            reason = "target no longer exists (removed)"
        record = {"episode": self.episode_id, "query_index": index, "query": label, "kind": spec.kind,
                  "target": spec.target.object or spec.target.category,
                  **({"also": list(spec.target.also)} if spec.target.also else {}), "relocated": truth.relocated,
                  **{k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else v) for k, v in scores.items()},
                  "reason": reason, "start_xy": [round(v, 3) for v in start_true],
                  "goal_tolerance_m": self.scenario.tolerances.goal_to_target_m,  # for `falh-sim failures`
                  # Scoring side: the memory's own rank for the target when the query began (None:
                  # no stored mask near it), and the LiDAR odometry's resets so far this episode.
                  "target_memory_rank": rank_at_start[0],
                  "target_memory_score": None if rank_at_start[1] is None else round(rank_at_start[1], 4),
                  # ... and at its end, against where the target is then: did the search store it?
                  "target_memory_rank_end": rank_at_end[0],
                  # The target moved (or went) during the query: the rank at its start was its old place's.
                  "target_moved_during_query": moved_during,
                  "searched_again_s": None if searched_again_s is None else round(searched_again_s, 1),
                  "odometry_recoveries": session.rig.odometry_stats.recoveries,
                  "visits": self._score_visits(visits, truth)}
        if record["shortest_path_m"] is not None and not math.isfinite(record["shortest_path_m"]):
            record["shortest_path_m"] = None
        self._event_text(f"query {index} {'SUCCESS' if record['success'] else 'FAILURE'}: {reason}",
                         "INFO" if record["success"] else "WARN")
        if self.log:
            for key in ("success", "spl", "candidates_visited", "time_s"):
                self.log.rl.log_scalar(self.log.rec, f"query/{key}", record[key] or 0.0)
        return record

    def _refutes(self, visit: dict, cand, best_at_start: float) -> bool:
        """Whether this look says the memory's best place no longer holds what it stored."""
        # within 0.02 of the best score: the memory re-ranks as it ingests, a cosine's third digit
        if (self.config.refuted_candidates_left is None and self.config.refuted_object_separation_m is None
                or cand.score < best_at_start - 0.02):
            return False
        fine = visit.get("fine_score")
        return fine is None or fine < cand.score - self.config.refuted_drop

    def _object_localizer(self) -> CoarseLocalizer:
        """The query's localizer with object candidates (runner.refuted_object_separation_m)."""
        base = self.localizer
        config = dataclasses.replace(base.config, object_separation_m=self.config.refuted_object_separation_m)
        return CoarseLocalizer(base.source, base.image_encoder, base.text_encoder, config, base.distance)

    def _counted_visits(self, visits: list[dict]) -> int:
        """The visits that count toward max_candidates_visited: all but the first
        unviewable_candidates_free that no reachable pose saw."""
        unviewable = sum(1 for v in visits if v.get("status") == UNVIEWABLE)
        return len(visits) - min(unviewable, self.config.unviewable_candidates_free)

    def _navigator_config(self, rig_config):
        """The robot's navigation limits; unless squeeze_approaches is "none", a squeeze inflation
        that only the object approaches (or only the query's last one) ask for."""
        nav_config = navigator_config_for(rig_config, deterministic=self.config.deterministic)
        scope = self.config.squeeze_approaches
        if scope == "none" or (scope == "last" and self.config.end_within_m is None):  # no approach squeezes
            return nav_config
        return dataclasses.replace(nav_config, squeeze_margin_m=self.config.squeeze_margin_m, auto_squeeze=False)

    def _check_view(self, cand, pose: Pose2D, encoded, visit: dict, search_end: float, deadline: float,
                    looked: list, checked: list, possible: list) -> str:
        """The paper's check of one candidate cell: drive to a reachable pose that sees it, look
        around, keep a view above tau as a possible goal. Returns "timeout" when the drive ran out
        of time, else "done"; visit["status"] says what happened."""
        for attempt in range(self.config.view_goal_retries + 1):
            goal = self._reachable_view(cand, self.session.pose() if attempt else pose, visit)
            if goal is None:
                visit["status"] = UNVIEWABLE
                return "done"
            status, why = self.session.drive_to(goal, search_end)
            if status != "unreachable" or not self.session.nav.goal_blocked:
                break
            # The map filled in on the way and the view pose lost its clearance: choose again.
            visit["view_retries"] = attempt + 1
        if status != "reached":
            visit["status"] = f"navigation {status} ({why})"
            return "timeout" if status == "timeout" else "done"
        found = self._look_around(encoded, deadline)
        visit["status"] = "looked"
        if cand.object_xyz is not None:
            looked.append(cand.object_xyz)
            self._looked_scores.append(float(cand.score))
        visit["fine_score"] = None if found is None or not math.isfinite(found.score) else round(found.score, 4)
        if found is not None and found.accepted:
            visit["goal_xyz"] = [round(float(v), 3) for v in found.goal.aabb_center]
            checked.append(found.goal.aabb_center)  # with object candidates: do not come back to it
            possible.append((found, visit))
            if self.config.lifted_goal_counts_as_look and (
                    cand.object_xyz is None
                    or np.linalg.norm(found.goal.aabb_center - cand.object_xyz) > self.localizer.config.look_radius_m):
                looked.append(np.asarray(found.goal.aabb_center, dtype=float))
                self._looked_scores.append(float(cand.score))
        return "done"

    def _search_unseen(self, encoded, search_end: float, deadline: float, visited: set, checked: list,
                       looked: list, visits: list, possible: list, reason: str) -> str:
        """The memory's candidates gave no confident match: the target may have moved (or never
        been stored) where the memory's views are old. Explore again, counting as seen only what
        the camera saw during this query, and whenever a view taken in this search scores above
        tau, check that cell as a candidate; the final choice among all possible goals stays by
        score. (A bar of "above every possible goal so far" checked 3 cells in 30 queries.) Stops
        at a confident match, after search_unseen_checks checks, when search_unseen_budget_s has
        passed, or at search_end. Returns the query's reason."""
        session, cfg = self.session, self.config
        t_start = session.sim_time
        explore_end = search_end if cfg.search_unseen_budget_s is None else min(search_end, t_start + cfg.search_unseen_budget_s)
        tau = self.fine.config.tau if encoded.query.is_text else self.fine.config.tau_image
        explorer = CameraCoverageExplorer(camera=cfg.search_unseen_camera, look_around_before_done=False)
        exploration = ExplorationSession(session.nav, explorer, use_goal_yaw=True, seen_since=self._query_depth_frame)
        checks, next_check = 0, t_start + cfg.search_unseen_period_s
        self._event_text(f"no confident match ({reason}): searching the places not seen during this query")
        while session.sim_time < explore_end:
            cmd = exploration.step(session.sense(), session.sim_time)
            if exploration.status != "exploring":
                return f"{reason}; searched again for {session.sim_time - t_start:.0f} s ({exploration.reason})"
            session.tick(cmd.v, cmd.w)
            if session.sim_time < next_check:
                continue
            next_check = session.sim_time + cfg.search_unseen_period_s
            self.thread.flush()
            pose = session.sense()
            cand = self._fresh_candidate(encoded, t_start, tau, visited, looked)
            if cand is None:
                continue
            session.stop()
            visited.add(cand.key)
            visit = {"cell": [int(k) for k in cand.key[:2]], "coarse_score": round(float(cand.score), 4), "search": "unseen"}
            if cand.object_xyz is not None:
                visit["memory_xyz"] = [round(float(v), 3) for v in cand.object_xyz]
            visits.append(visit)
            checks += 1
            if self._check_view(cand, pose, encoded, visit, search_end, deadline, looked, checked, possible) == "timeout":
                break
            if possible and possible[-1][1] is visit and possible[-1][0].confident:
                return f"confident match while searching again ({checks} checks)"
            if checks >= cfg.search_unseen_checks:
                return f"{reason}; searched again: {checks} checks"
        if session.sim_time < search_end:
            return f"{reason}; searched again for its budget, {cfg.search_unseen_budget_s:.0f} s ({checks} checks)"
        return f"{reason}; searched again until the time limit ({checks} checks)"

    def _fresh_candidate(self, encoded, since: float, bar: float, visited: set, looked: list) -> Candidate | None:
        """The best cell stored at or after `since` that scores above `bar`, unvisited, whose best
        mask is not on an object already looked at (and, with search_unseen_gain, whose best mask
        outscores by that much what the memory held near it when the query began)."""
        snap = self.thread.snapshot()
        scores = snap.scores(encoded.vector)
        fresh = [i for i in np.flatnonzero(scores > bar)
                 if snap.entries[i].stamp >= since and snap.entries[i].key not in visited]
        if not fresh:
            return None
        fresh.sort(key=lambda i: (-scores[i], snap.entries[i].key))
        points = snap.best_points(encoded.vector, fresh)
        radius = self.localizer.config.look_radius_m
        for i in fresh:
            e, point = snap.entries[i], points[i]
            known = bool(np.isfinite(point).all())
            if known and any(np.linalg.norm(point - p) <= radius for p in looked):
                continue
            if self.config.search_unseen_gain is not None and not (
                    known and scores[i] - self._score_at_query_start(encoded, point, radius) >= self.config.search_unseen_gain):
                continue
            return Candidate(e.key, e.pose, e.T_world_cam, float(scores[i]), 0, e.stamp, point.copy() if known else None)
        return None

    def _score_at_query_start(self, encoded, xyz, radius_m: float) -> float:
        """The best similarity among the masks the memory held within radius_m of xyz when the
        query began; -1 (the lowest cosine) where it held none."""
        near = self._query_start_memory.views_near(encoded.vector, xyz, radius_m)
        return max(-1.0, float(near.max())) if len(near) else -1.0

    def _memory_outranks(self, found: FineResult, candidates) -> bool:
        """Whether a remaining candidate on another object (its point farther than same_goal_m
        from the goal) has a coarse score above the confident view's fine score; only with
        confident_unless_outranked, so that a confident view does not end the search before it."""
        if not self.config.confident_unless_outranked:
            return False
        goal = np.asarray(found.goal.aabb_center, dtype=float)
        return any(c.score > found.score for c in candidates
                   if c.object_xyz is None or np.linalg.norm(np.asarray(c.object_xyz, dtype=float) - goal) > self.config.same_goal_m)

    def _goal_rank(self, possible: list, memory: list[float] | None) -> list[float] | None:
        """Keys for the view check's possible goals (None: their fine scores), per `goal_rank`;
        `memory` holds each goal's best stored-view score (from _memory_near_goals)."""
        if not possible:
            return None
        return self._GOAL_RANKERS[self.config.goal_rank](self, possible, memory)

    def _rank_by_fine(self, possible: list, memory) -> None:
        return None

    def _memory_near_goals(self, possible: list, encoded) -> list[float]:
        """Per possible goal, what the stored views say of a mask near it (visit["memory_score"]:
        the best; "memory_views" / "memory_mean": how many views hold one and their mean best),
        recorded for every goal rank so that other choices can be screened on the records.
        Returns the unrounded best per goal (-inf: no view holds a mask near it)."""
        snap = self.thread.snapshot()
        best = []
        for found, visit in possible:
            near = snap.views_near(encoded.vector, found.goal.aabb_center, self.config.verify_radius_m)
            near = near[np.isfinite(near)]
            visit["memory_score"] = round(float(near.max()), 4) if len(near) else None
            visit["memory_views"] = int(len(near))
            visit["memory_mean"] = round(float(near.mean()), 4) if len(near) else None
            best.append(float(near.max()) if len(near) else -np.inf)
        return best

    def _rank_by_memory(self, possible: list, memory: list[float]) -> list[float]:
        return memory

    def _rank_fused(self, possible: list, memory) -> list[float]:
        w = self.config.goal_rank_coarse_weight
        rank = []
        for found, visit in possible:
            memory_xyz = visit.get("memory_xyz")
            on_memory_point = memory_xyz is not None and float(np.linalg.norm(
                np.asarray(memory_xyz, dtype=float) - np.asarray(found.goal.aabb_center, dtype=float))) <= self.config.same_goal_m
            rank.append((1.0 - w) * found.score + w * visit["coarse_score"] if on_memory_point else float(found.score))
            visit["rank_score"] = round(rank[-1], 4)
        return rank

    _GOAL_RANKERS = {"fine": _rank_by_fine, "memory": _rank_by_memory, "fused": _rank_fused}

    def _choose_goal(self, possible: list, encoded, deadline: float, rank: list[float] | None = None):
        """The possible goal ranked best (by `rank`, else by its fine-search score over every
        candidate visited: the first view above tau is often a distractor), approached, then
        re-checked from close by for a goal lifted from a nearer, larger view. Close-up scores
        only refine the goal: on our renders they ran lower for true and false matches alike,
        so they do not re-rank. A close-up that does not confirm the goal can start a duel with
        the runners-up (close_duel_margin). The visit of the goal returned is marked "chosen"."""
        if not possible:
            return None
        keys = rank if rank is not None else [p[0].score for p in possible]
        order = sorted(range(len(possible)), key=lambda i: -keys[i])  # stable: ties keep visit order
        best = order[0]
        found, visit = possible[best]
        result, confirmed = self._close_up(found, visit, encoded, deadline)
        if not confirmed and not found.confident and self.config.close_duel_margin > 0:
            duelled = self._duel(possible, keys, order, encoded, deadline)
            if duelled is not None:
                return self._end_near(*duelled, deadline)
            if visit.get("duels"):  # none confirmed: back to the chosen goal
                visit["approach_again"] = self._approach(found.goal.aabb_center, deadline)
        visit["chosen"] = True
        return self._end_near(result, visit, deadline)

    def _end_near(self, result: FineResult, visit: dict, deadline: float) -> FineResult:
        """With close_up_view_max_m, the close-up may have left the robot at a low object's view
        distance (2 m for one on the floor): come within reach of the goal taken. With
        end_within_m, a ring approach that stopped too far out does the same, on narrower rings."""
        cfg = self.config
        if cfg.end_within_m is not None:
            pose = self.session.pose()
            centre = result.goal.aabb_center
            if math.hypot(float(centre[0]) - pose.x, float(centre[1]) - pose.y) > cfg.end_within_m:
                # After a close-up the usual rings serve; otherwise end_within_m narrows them.
                visit["approach_final"] = self._approach(
                    centre, deadline, within_m=None if cfg.close_up_view_max_m > 0 else cfg.end_within_m, last=True)
        return result

    def _close_up(self, found: FineResult, visit: dict, encoded, deadline: float) -> tuple[FineResult, bool]:
        """Approach one possible goal (to where the camera sees it, with close_up_view_max_m) and
        re-score it from close by: (the goal, refined by the close-up when it lifted one, and
        whether the close-up confirms it: a mask on it above tau and the close_confirm bar)."""
        cfg = self.config
        view_m = None
        if cfg.close_up_view_max_m > 0:
            z = float(found.goal.aabb_center[2])
            view_m = min(max(self._view_distance(z), self._view_distance_above(z)), cfg.close_up_view_max_m)
        visit["approach"] = self._approach(found.goal.aabb_center, deadline, view_m)
        frame = self.session.wait_for_fresh_frame(deadline)
        close = None if frame is None else self.fine.verify_near(self._falh_frame(frame), encoded, found.goal.aabb_center,
                                                                  cfg.same_goal_m)
        visit["close_score"] = round(close.score, 4) if close is not None and close.accepted else None
        if close is None or not close.accepted:
            return found, False
        bar = cfg.close_confirm_text if encoded.query.is_text else cfg.close_confirm_image
        return FineResult(True, None, found.score, close.path, close.mask, close.goal, found.confident), close.score >= bar

    def _confident_confirmed(self, possible: list, sure: FineResult, encoded, deadline: float) -> bool:
        """confident_close_check: look at the confident goal from close by. Confirmed: it stays
        confident (refined by the close-up); not: it stays a possible goal, no longer confident."""
        i = next(k for k, (found, _) in enumerate(possible) if found is sure)
        visit = possible[i][1]
        result, confirmed = self._close_up(sure, visit, encoded, deadline)
        visit["confident_check"] = confirmed
        possible[i] = (result if confirmed else dataclasses.replace(sure, confident=False), visit)
        return confirmed

    def _duel(self, possible: list, keys: list[float], order: list[int], encoded, deadline: float):
        """The runners-up within close_duel_margin of the best key, on other objects, approached
        in turn; the first whose close-up confirms it (marked "chosen") and its visit. When none
        does and the chosen goal's close-up lifted nothing on it, the runner-up whose close-up
        lifted the best mask on its own goal. Else None. (Between two close-ups that both lifted
        a mask below the bar, the scores differ by noise: 0.193 against 0.186 on tuning-b/406.)"""
        cfg = self.config
        best_found, best_visit = possible[order[0]]
        tried = [np.asarray(best_found.goal.aabb_center, dtype=float)]
        best_visit["duels"] = 0
        lifted_nothing = best_visit.get("close_score") is None
        best_score = None
        better, last = None, None  # (result, visit) of the best close-up so far; the last visit tried
        for i in order[1:]:
            if keys[order[0]] - keys[i] > cfg.close_duel_margin or best_visit["duels"] >= cfg.close_duel_max:
                break
            found, visit = possible[i]
            centre = np.asarray(found.goal.aabb_center, dtype=float)
            if any(np.linalg.norm(centre - t) <= cfg.same_goal_m for t in tried):
                continue  # the same object as one already looked at from close by
            if deadline - self.session.sim_time < cfg.close_duel_min_time_s:
                break
            tried.append(centre)
            best_visit["duels"] += 1
            visit["duel"] = best_visit["duels"]
            result, confirmed = self._close_up(found, visit, encoded, deadline)
            last = visit
            if confirmed:
                visit["chosen"] = True
                return result, visit
            score = visit.get("close_score")
            if lifted_nothing and score is not None and (best_score is None or score > best_score):
                best_score, better = score, (result, visit)
        if better is None:
            return None
        result, visit = better
        if visit is not last:  # the robot stands at a later runner-up's close-up: back to this one
            visit["approach_again"] = self._approach(result.goal.aabb_center, deadline)
        visit["chosen"] = True
        return result, visit

    def _check_object(self, cand, encoded, visit: dict, end: float) -> tuple[FineResult | None, bool]:
        """Go and look at the object the memory places at the candidate: approach its point, then
        fine search for a mask there (straight ahead, then a little left and right). The object
        is confirmed when the fresh evidence, the best of that close-up score and the views the
        memory thread stored on the way, comes within verify_margin of the memory's score: an
        object moved away should leave only its support and neighbours, which score lower. One
        close-up alone runs lower than the memory's best of many views (a true laptop: 0.35
        against 0.53). Returns the best close-up above tau (or None) and whether it confirms."""
        t_start = self.session.sim_time
        xyz = cand.object_xyz
        visit["object_xyz"] = [round(float(v), 3) for v in xyz]
        visit["approach"] = self._approach(xyz, end, self._view_distance(float(xyz[2])))
        need = cand.score - self.config.verify_margin
        best = self._sweep(self.config.verify_sweep_deg, end,
                           lambda frame: self.fine.search_near(frame, encoded, xyz, self.config.verify_radius_m),
                           lambda best: best.accepted and best.score >= need)
        if best is not None and not best.accepted:
            best = None
        visit["fine_score"] = None if best is None else round(best.score, 4)
        self.thread.flush()
        snap = self.thread.snapshot()
        views = snap.views_near(encoded.vector, xyz, self.config.verify_radius_m)
        fresh = [v for v, e in zip(views, snap.entries) if e.stamp >= t_start and math.isfinite(v)]
        visit["fresh_score"] = round(max(fresh), 4) if fresh else None
        if best is None:
            visit["status"] = "not seen"
            return None, False
        visit["goal_xyz"] = [round(float(v), 3) for v in best.goal.aabb_center]
        confirmed = max([best.score, *fresh]) >= need
        visit["status"] = "confirmed" if confirmed else "not confirmed"
        return best, confirmed

    def _view_distance(self, z: float) -> float:
        """How far from an object at height z the robot must stand for the camera to see it,
        from the camera's own geometry (height, pitch, vertical field of view) with a margin:
        the camera stands 1.15 m high, pitched 12 degrees down, so a 0.4 m high object leaves the
        image closer than ~1.1 m."""
        near = self.config.approach_attempts[0][0]
        camera = self._camera_angles()
        if camera is None:
            return near
        height, pitch_down, half_fov = camera
        lowest = pitch_down + half_fov - math.radians(self.config.view_margin_deg)
        if lowest <= 0:
            raise ScenarioError(f"camera looks {math.degrees(pitch_down):.0f} degrees down with a "
                                f"{math.degrees(2 * half_fov):.0f} degree field of view: it cannot see below itself")
        return max(near, (height - z) / math.tan(lowest))

    def _camera_angles(self) -> tuple[float, float, float] | None:
        """(height, pitch below the horizon, half vertical field of view) of the camera at the
        latest frame's estimated pose; None before the first frame."""
        frame = self.session.latest_frame
        if frame is None:
            return None
        T = frame.T_world_cam_est
        axis = T[:3, 2]
        return (float(T[2, 3]), math.atan2(-axis[2], math.hypot(axis[0], axis[1])),
                math.atan((frame.depth.shape[0] / 2) / frame.K[1, 1]))

    def _falh_frame(self, frame) -> RGBDFrame:
        """One FALH frame per camera frame: the memory thread and fine search then hand the
        perception pipeline the same object, and it segments and encodes that frame once."""
        last = self._last_falh_frame
        if last is None or last[0] is not frame:
            detail = self.session.rig.detail_image(frame) if self._detail else None
            falh_frame = _rgbd(frame, detail)
            if self._oracle:
                falh_frame = oracle_frame(falh_frame, frame.seg_ground_truth, self.apt.object_body_ids)
            last = self._last_falh_frame = (frame, falh_frame)
        return last[1]

    def _reachable_view(self, cand, robot: Pose2D, visit: dict) -> Pose2D | None:
        """A reachable pose that sees the candidate: its stored camera pose or the nearest free one
        (candidate_goal); with look_within_m, nearer an object the stored view saw from far away
        (visit["view"] says which, and why not nearer)."""
        grid = self.session.nav.cost_grid()
        camera = Pose2D(cand.pose.x, cand.pose.y, cand.pose.yaw)
        xyz = cand.object_xyz
        if xyz is not None and self.config.look_within_m > 0:
            stand_off = max(self.config.look_from_m, self._view_distance(float(xyz[2])))
            closer = closer_camera_pose(camera, xyz[:2], max(self.config.look_within_m, stand_off + 0.5), stand_off)
            if closer is not camera:
                cfg = CandidateGoalConfig(min_view_distance_m=stand_off - 0.2)
                try:
                    goal = candidate_goal(grid, closer, robot, look_at_xy=xyz[:2], config=cfg)
                except NavigationError as exc:
                    goal = None
                    visit["view"] = f"stored (closer: {exc})"
                if goal is not None and goal.pose is not None:
                    visit["view"] = "closer"
                    return goal.pose
                if goal is not None:
                    visit["view"] = f"stored (closer: {goal.reason})"
                    around = self._view_around(grid, xyz, robot, stand_off)
                    if around is not None:
                        visit["view"] = f"around the object (in line: {goal.reason})"
                        return around
        try:
            goal = candidate_goal(grid, camera, robot)
        except NavigationError as exc:
            visit["view"] = _unreachable(visit, str(exc))
            return None
        if goal.pose is None:
            visit["view"] = _unreachable(visit, goal.reason)
            if xyz is not None and self.config.unreachable_view_free_m is not None:
                return self._view_facing_instead(grid, camera, xyz, robot, visit)
            return None
        if xyz is not None and self.config.stored_view_sees_object:
            return self._stored_view_facing(grid, camera, goal, xyz, robot, visit)
        return goal.pose

    def _view_facing_instead(self, grid, camera: Pose2D, xyz, robot: Pose2D, visit: dict) -> Pose2D | None:
        """unreachable_view_free_m: a pose facing the candidate's object when none stands in for its
        stored view; visit["view"] says which was taken, after why the stored view was not."""
        stand_off = self._view_distance(float(xyz[2]))
        cfg = CandidateGoalConfig(min_view_distance_m=max(CandidateGoalConfig.min_view_distance_m, stand_off - 0.2))
        facing = candidate_goal(grid, camera, robot, look_at_xy=xyz[:2], config=cfg)
        if facing.pose is not None:
            visit["view"] = f"near the stored pose, facing the object ({visit['view']})"
            return facing.pose
        around = self._pose_facing(grid, xyz, robot, stand_off, self.config.look_within_m)
        if around is not None:
            visit["view"] = f"around the object ({visit['view']})"
            return around
        around = self._pose_facing(grid, xyz, robot, stand_off, self.config.look_within_m,
                                   target_free_m=self.config.unreachable_view_free_m)
        if around is not None:
            visit["view"] = f"around the object, over its support ({visit['view']})"
        return around

    def _stored_view_facing(self, grid, camera: Pose2D, goal, xyz, robot: Pose2D, visit: dict) -> Pose2D:
        """The stored view, or the nearest pose to it that faces the object from where the camera
        can see it. A stored pose that is no longer free moves to a ring pose facing a point 1 m
        along the stored heading, not the object, and a view may stand too near a low object for
        the camera's lower edge (static/305 "mallet": a hammer on the floor was looked at from
        1.37 m and 1.72 m, below the image and cut by its edge)."""
        stand_off = self._view_distance(float(xyz[2]))
        distance = math.hypot(goal.pose.x - xyz[0], goal.pose.y - xyz[1])
        too_near = distance < stand_off - 0.2
        if not too_near and not goal.moved_m > 0:
            return goal.pose
        cfg = CandidateGoalConfig(min_view_distance_m=max(CandidateGoalConfig.min_view_distance_m, stand_off))
        facing = candidate_goal(grid, camera, robot, look_at_xy=xyz[:2], config=cfg)
        reasons = [f"the stored pose moved {goal.moved_m:.2f} m"] if goal.moved_m > 0 else []
        if too_near:
            reasons.append(f"{distance:.2f} m from the object, which the camera sees from {stand_off:.2f} m")
        why = ", ".join(reasons)
        if "view" in visit:  # why no nearer view was taken
            why = f"{why}; {visit['view']}"
        if facing.pose is None:
            visit["view"] = f"stored (facing the object: {facing.reason}; {why})"
            return goal.pose
        visit["view"] = f"stored, facing the object ({why})"
        return facing.pose

    def _view_around(self, grid, xyz, robot: Pose2D, stand_off: float) -> Pose2D | None:
        """The free pose nearest the object, at least stand_off - 0.2 m from it, on any side with a
        line of sight, facing it: where furniture or walls block the stored camera's line to the
        object, another side often sees it (in session 16's suites, looks from the stored far view
        after a failed closer pose missed a target the memory pointed at 4 times in 9)."""
        if not self.config.view_from_any_side:
            return None
        return self._pose_facing(grid, xyz, robot, stand_off, self.config.look_within_m)

    @staticmethod
    def _pose_facing(grid, xyz, robot: Pose2D, stand_off: float, within_m: float,
                     target_free_m: float = CandidateGoalConfig.target_free_radius_m) -> Pose2D | None:
        """The free pose within within_m of the object nearest it, at least stand_off - 0.2 m
        away, with a line of sight (occupied cells within target_free_m of the object do not
        block it), facing it (None: no such pose)."""
        centre = Pose2D(float(xyz[0]), float(xyz[1]), 0.0)
        cfg = CandidateGoalConfig(min_view_distance_m=stand_off - 0.2, max_radius_m=within_m,
                                  target_free_radius_m=target_free_m)
        return candidate_goal(grid, centre, robot, look_at_xy=xyz[:2], config=cfg).pose

    def _look_around(self, encoded, deadline: float):
        """Fine search at the candidate: straight ahead, then a little left and right."""
        return self._sweep(self.config.look_around_deg, deadline, lambda frame: self.fine.search(frame, encoded),
                           lambda best: best.confident)  # sure enough: the rest cannot change the decision

    def _sweep(self, offsets_deg, deadline: float, look: Callable[[RGBDFrame], FineResult],
               done: Callable[[FineResult], bool]) -> FineResult | None:
        """Turn through offsets from the current heading; at each, `look` at a fresh frame. The
        best result (accepted first, then by score) is kept; `done(best)` ends the sweep early."""
        base_yaw = self.session.pose().yaw
        best = None
        for offset in offsets_deg:
            if offset != 0.0 and not self.session.turn_to(base_yaw + math.radians(offset), deadline):
                break
            frame = self.session.wait_for_fresh_frame(deadline)
            if frame is None:
                break
            result = look(self._falh_frame(frame))
            if self.log:
                self.log.rl.set_time(self.log.rec, self.session.sim_time)
                masks = result.mask[None] if result.mask is not None else None
                self.log.rl.log_camera(self.log.rec, frame.K, frame.T_world_cam_est, frame.rgb, frame.depth, masks)
            if best is None or _better(result, best):
                best = result
            if done(best):
                break
        return best

    def _approach(self, goal_xyz, deadline: float, view_distance_m: float | None = None,
                  within_m: float | None = None, last: bool = False) -> str:
        """Drive to the reachable free pose nearest the goal (at least min_view from it) with a line
        of sight to it, facing it. A ring search around the goal, not around the robot: a sofa
        cushion's straight-line approach pose is usually inside the sofa. When the map's safety
        margin keeps the robot farther than squeeze_beyond_m, the same search runs on the
        navigator's squeeze inflation (the robot radius alone): in a studio the margin closes the
        gaps between furniture that lead to the object. view_distance_m: stand at least this far
        away, so that the camera sees the object (a low object leaves the image from close by).
        within_m: no ring pose farther than this (end_within_m). last: the query's last approach
        (squeeze_approaches "last")."""
        pose = self.session.pose()
        gx, gy = float(goal_xyz[0]), float(goal_xyz[1])
        if view_distance_m is None and math.hypot(gx - pose.x, gy - pose.y) <= self.config.approach_distance_m + 0.15:
            self.session.turn_to(math.atan2(gy - pose.y, gx - pose.x), deadline)
            return "already close"
        scope = self.config.squeeze_approaches
        squeezes = scope == "all" or (scope == "last" and last)
        passes = (False, True) if squeezes and self.session.nav.squeeze_inflation_m is not None else (False,)
        outcome = ""
        for squeeze in passes:
            status, outcome = self._approach_on_grid(gx, gy, deadline, squeeze, view_distance_m, within_m)
            if status == "timeout":
                break
            pose = self.session.pose()
            near_enough = within_m if within_m is not None else max(self.config.squeeze_beyond_m, (view_distance_m or 0.0) + 0.3)
            if status == "reached" and (squeeze == passes[-1] or math.hypot(gx - pose.x, gy - pose.y) <= near_enough):
                return outcome
        # Not reached: the robot stays where it got to, facing the goal.
        pose = self.session.pose()
        self.session.turn_to(math.atan2(gy - pose.y, gx - pose.x), deadline)
        return outcome

    def _view_distance_above(self, z: float) -> float:
        """_view_distance's counterpart for an object above the camera: how far away it leaves the
        image's upper edge (the camera's 12 degree pitch leaves ~9 degrees above its horizon, so a
        bottle on a 1.3 m shelf leaves the image closer than ~2 m). 0 when nothing limits it."""
        camera = self._camera_angles()
        if camera is None:
            return 0.0
        height, pitch_down, half_fov = camera
        highest = half_fov - pitch_down - math.radians(self.config.view_margin_deg)
        rise = z - height
        if rise <= 0:
            return 0.0
        if highest <= 0:
            return math.inf  # the camera never sees above its own height: stand as far as allowed
        return rise / math.tan(highest)

    def _approach_on_grid(self, gx: float, gy: float, deadline: float, squeeze: bool,
                          view_distance_m: float | None = None, within_m: float | None = None) -> tuple[str, str]:
        """One approach: the ring poses in turn, then the nearest reachable pose; (status, text)."""
        prefix = "squeezed: " if squeeze else ""
        status, why = "unreachable", "no approach pose"
        attempts = self.config.approach_attempts
        if view_distance_m is not None:
            attempts = [(max(view_distance_m, d), r) for d, r in attempts]
        if within_m is not None:
            attempts = [(d, r) for d, r in attempts if d < within_m]
        for min_view, free_radius in attempts:
            grid = self.session.nav.cost_grid(squeeze)
            widest = max(self.config.approach.max_radius_m, min_view + 1.0)
            cfg = dataclasses.replace(self.config.approach, min_view_distance_m=min_view, target_free_radius_m=free_radius,
                                      max_radius_m=widest if within_m is None else min(widest, within_m))
            goal = candidate_goal(grid, Pose2D(gx, gy, 0.0), self.session.pose(), look_at_xy=(gx, gy), config=cfg)
            if goal.pose is None:
                why = goal.reason
                continue
            try:
                status, why = self.session.drive_to(goal.pose, deadline, squeeze=squeeze)
            except NavigationError as exc:  # the planner's map refuses this pose: try the next ring
                status, why = "refused", str(exc)
                continue
            if status == "reached":
                return status, prefix + "reached"
            if status == "timeout":
                return status, f"{prefix}{status}: {why}"
        # No ring pose sees the goal (cramped rooms: its furniture hides it from every free
        # pose): stop as near to it as the map allows; success only asks for 1.5 m.
        # The map fills in on the way (tuning/401: "clearance 0.27 m is less than the 0.28 m the
        # robot needs" at the pose chosen), so a pose that became blocked is chosen again.
        for _ in range(self.config.approach_nearest_retries + 1):
            nearest = nearest_reachable_pose(self.session.nav.cost_grid(squeeze), self.session.pose(), (gx, gy),
                                             attempts[0][0])
            if nearest is None:
                break
            try:
                status, why = self.session.drive_to(nearest, deadline, squeeze=squeeze)
            except NavigationError as exc:
                status, why = "refused", str(exc)
                break
            if status == "reached":
                return status, prefix + "reached the nearest free pose"
            if status != "unreachable" or not self.session.nav.goal_blocked:
                break
        return status, f"{prefix}{status}: {why}"

    def _score_visits(self, visits: list[dict], truth: QueryTruth) -> list[dict]:
        """Scoring side: how far each visit's possible goal was from the nearest target AABB, and
        which object it lay on (None: none within 0.25 m, i.e. furniture or structure), so that a
        wrong goal names the distractor."""
        objects = list(self.apt.registry)
        for v in visits:
            for key, error in (("goal_xyz", "goal_error_m"), ("memory_xyz", "memory_error_m")):
                if key in v and truth.target_aabbs:
                    v[error] = round(min(point_to_aabb(v[key], a) for a in truth.target_aabbs), 3)
            if "goal_xyz" in v and objects:
                gap, nearest = min((point_to_aabb(v["goal_xyz"], o.aabb), o.id) for o in objects)
                v["goal_object"] = nearest if gap <= 0.25 else None
        return visits

    # ---- per-tick hooks ---------------------------------------------------------------------
    def _on_tick(self, session: RobotSession) -> None:
        if self._during:
            now = session.sim_time - self._query_t0
            due = [e for e in self._during if now >= e.after_s]
            if due:
                self._during = [e for e in self._during if e not in due]
                self._fire(due, f"{now:.1f} s into the query")
        if self.log.due(session.sim_time, self.config.log_period_s):
            self._log_state(session)

    def _log_state(self, session: RobotSession) -> None:
        rl, rec = self.log.rl, self.log.rec
        rl.set_time(rec, session.sim_time)
        rl.log_pose(rec, rl.ROBOT_TRUE, session.rig.true_pose())
        rl.log_pose(rec, rl.ROBOT_EST, session.rig.estimated_T_world_base())
        rl.log_trajectory(rec, rl.TRAJ_TRUE, np.array(session.trajectory_true), (0, 120, 255))
        rl.log_trajectory(rec, rl.TRAJ_EST, np.array(session.trajectory_est), (255, 140, 0))
        scan = session.rig.latest_scan()
        if scan is not None:
            T = session.rig.estimated_T_world_base() @ scan.T_base_lidar
            ok = np.isfinite(scan.ranges)
            pts = np.column_stack([scan.ranges[ok] * np.cos(scan.angles[ok]), scan.ranges[ok] * np.sin(scan.angles[ok]),
                                   np.zeros(ok.sum()), np.ones(ok.sum())]) @ T.T
            rl.log_scan(rec, pts[:, :2], float(T[2, 3]))
        frame = session.latest_frame
        if frame is not None:
            rl.log_camera(rec, frame.K, frame.T_world_cam_est, frame.rgb, frame.depth)
        grid = session.nav.map.cost_grid()
        from navigation.grid import OCCUPIED

        iy, ix = np.nonzero(grid.state == OCCUPIED)
        rl.log_occupancy_points(rec, grid.cell_to_world(iy, ix))
        rl.log_plan(rec, session.nav.path if len(session.nav.path) else None)
        rl.log_scalar(rec, "memory_cells", len(self.thread.snapshot()))

    def _log_plan(self, encoded, plan) -> None:
        if not self.log:
            return
        rl, rec = self.log.rl, self.log.rec
        rl.set_time(rec, self.session.sim_time)
        snap = self.thread.snapshot()
        if len(snap):
            scores = snap.scores(encoded.vector)
            size = self.cfg.memory.cell_size_m
            xy = np.array([[(e.key[0] + 0.5) * size, (e.key[1] + 0.5) * size] for e in snap.entries])
            finite = np.isfinite(scores)
            rl.log_memory_cells(rec, xy[finite], size, scores[finite])
        xy = np.array([[c.pose.x, c.pose.y] for c in plan.candidates]).reshape(-1, 2)
        rl.log_candidates(rec, xy, np.array([c.score for c in plan.candidates]), list(range(len(plan.candidates))))

    def _log_goal(self, found, label: str) -> None:
        if self.log:
            g = found.goal
            self.log.rl.set_time(self.log.rec, self.session.sim_time)
            self.log.rl.log_goal(self.log.rec, g.points, g.aabb_min, g.aabb_max, f"{label} ({g.score:.2f})")


def _better(a, b) -> bool:
    """Accepted views beat rejected ones; then the higher similarity wins."""
    if a.accepted != b.accepted:
        return a.accepted
    return math.isfinite(a.score) and (not math.isfinite(b.score) or a.score > b.score)


def _rgbd(frame, rgb_detail: np.ndarray | None = None) -> RGBDFrame:
    """robot_sim camera frame -> FALH frame, with the ESTIMATED camera pose (never the true one)."""
    return RGBDFrame(rgb=frame.rgb, depth=frame.depth, K=frame.K, T_world_cam=frame.T_world_cam_est, stamp=frame.stamp,
                     rgb_detail=rgb_detail)
