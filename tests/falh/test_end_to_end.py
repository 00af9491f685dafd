"""Frames -> memory thread -> coarse plan -> fine search at the chosen view -> 3D goal, with the
test doubles: the whole FALH flow through its public API."""
from dataclasses import replace
import math

import pytest

from falh.config import TEST_DOUBLES_PERCEPTION, FalhConfig, FineSearchConfig, LiftConfig
from falh.fine_search import FineSearch
from falh.geometry import Pose2D
from falh.localize import CoarseLocalizer
from falh.memory import Memory
from falh.memory_thread import MemoryThread
from falh.perception import IMAGE_ENCODERS, TEXT_ENCODERS, PerceptionPipeline
from tests.falh.scene import view


def test_text_query_finds_the_object_seen_during_exploration():
    cfg = FalhConfig(perception=replace(TEST_DOUBLES_PERCEPTION, feature_dim=32),
                     fine_search=FineSearchConfig(lift=LiftConfig(cluster_radius_m=0.1)))
    pipeline = PerceptionPipeline.from_config(cfg.perception)
    views = {
        "kitchen": view([("red", 10, 20, 30, 40, 2.0)], pose=Pose2D(-3.2, 1.1, 0.0), stamp=1.0),
        "hall": view([("green", 30, 20, 50, 40, 2.5)], pose=Pose2D(0.4, -2.3, math.pi / 2), stamp=2.0),
        "study": view([("blue", 50, 15, 70, 35, 3.0)], pose=Pose2D(4.1, 3.0, math.pi), stamp=3.0),
    }
    memory = Memory(cfg.memory, 32)
    with MemoryThread.from_pipeline(memory, pipeline, queue_size=8) as thread:
        for frame in views.values():
            thread.submit(frame)
        thread.flush()
        localizer = CoarseLocalizer(thread, pipeline.image_encoder,
                                    TEXT_ENCODERS.create(cfg.perception.text_encoder, cfg.perception), cfg.localizer)
        plan = localizer.plan("the blue box", robot_pose=Pose2D(0.0, 0.0, 0.0))
    assert plan.method == "exact" and len(plan.candidates) == 3
    best = max(plan.candidates, key=lambda c: c.score)
    assert (best.pose.x, best.pose.y) == pytest.approx((4.1, 3.0))
    # the robot arrives at the best candidate and looks again
    result = FineSearch.from_config(cfg, pipeline).search(views["study"], "the blue box")
    assert result.accepted
    # blue at 3 m straight ahead of a camera at (4.1, 3.0) facing -x, 1 m high
    assert result.goal.aabb_center[0] == pytest.approx(4.1 - 3.0)
    assert result.goal.centroid[2] == pytest.approx(1.0 + 3.0 * (29.5 - 24.5) / 60, abs=1e-6)
    assert FineSearch.from_config(cfg, pipeline).search(views["kitchen"], "the blue box").reason == "below tau"
    assert IMAGE_ENCODERS.names()  # registries are populated by importing falh.perception
