"""The default models on real renders of a held-out apartment: colour words matter, the detector's
confidence is calibrated into [0, 1], the oracle segmenter reproduces the instance image."""
from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("torch", reason="torch not installed (pip install torch==2.13.0)")
os.environ["HF_HUB_OFFLINE"] = "1"

from falh.config import EMBEDDED_PERCEPTION  # noqa: E402
from falh.perception import DETECTORS, FULL_SEGMENTERS, IMAGE_ENCODERS, TEXT_ENCODERS  # noqa: E402
from robot_sim.world import ApartmentConfig, build_apartment  # noqa: E402
from scenarios.encoder_data import BENCH_SEEDS, instance_boxes  # noqa: E402
from falh.config import preset  # noqa: E402
from falh.errors import FalhError  # noqa: E402
from falh.perception import PerceptionPipeline  # noqa: E402
from scenarios.oracle import ORACLE_NAME, oracle_frame  # noqa: E402
from scenarios.sim_views import ViewConfig, camera_pose, render_view  # noqa: E402


@pytest.fixture(scope="module")
def mug_views():
    """A red and a blue mug added to a benchmark apartment, each viewed from 0.9 m."""
    cfg = ViewConfig()
    with build_apartment(ApartmentConfig(seed=BENCH_SEEDS[1], template="two_room", n_objects=6)) as apt:
        views = {}
        for colour in ("red", "blue"):
            rec = apt.add_object("mug", colour, seed=7)
            x, y, z = rec.position
            grid = apt.free_space_grid(0.05, clearance=0.3)
            iy, ix = np.nonzero(grid.free)
            xs = grid.origin_xy[0] + (ix + 0.5) * grid.resolution
            ys = grid.origin_xy[1] + (iy + 0.5) * grid.resolution
            k = int(np.argmin(np.abs(np.hypot(xs - x, ys - y) - 0.9)))
            yaw = np.arctan2(y - ys[k], x - xs[k])
            pitch = np.degrees(np.arctan2(cfg.camera_height_m - z, np.hypot(x - xs[k], y - ys[k])))
            view = render_view(apt.client, camera_pose(xs[k], ys[k], yaw, cfg, pitch), cfg)
            views[colour] = (view, rec.body_id, apt.object_body_ids)
        yield views


def test_colour_words_matter(mug_views):
    image = IMAGE_ENCODERS.create("effnet-lite0-minilm", EMBEDDED_PERCEPTION)
    text = TEXT_ENCODERS.create("minilm-l6", EMBEDDED_PERCEPTION)
    t = text.encode_texts(["a red mug", "a blue mug"])
    for colour, (view, body, _) in mug_views.items():
        count, (x0, y0, x1, y1) = instance_boxes(view.body_ids)[body]
        assert count > 100, f"the {colour} mug is not in view"
        f = image.encode_images([view.rgb[y0:y1, x0:x1]])[0]
        red, blue = t @ f
        assert (red > blue) == (colour == "red"), f"{colour} mug: red {red:.3f} blue {blue:.3f}"


def test_detector_confidence_is_calibrated(mug_views):
    detector = DETECTORS.create("encoder-scored", EMBEDDED_PERCEPTION)
    view, body, _ = mug_views["red"]
    boxes = detector.detect(view.frame(), "a red mug")
    assert len(boxes) > 0 and np.all((boxes.scores >= 0) & (boxes.scores <= 1))
    best = boxes.boxes[int(np.argmax(boxes.scores))]
    ys, xs = np.nonzero(view.body_ids == body)
    cx, cy = xs.mean(), ys.mean()
    assert best[0] <= cx <= best[2] and best[1] <= cy <= best[3], "the most confident box is not on the red mug"


def test_oracle_segmenter_returns_instance_masks(mug_views):
    oracle = FULL_SEGMENTERS.create(ORACLE_NAME, EMBEDDED_PERCEPTION)
    view, body, objects = mug_views["blue"]
    masks = oracle.segment(oracle_frame(view.frame(), view.body_ids, objects)).masks
    assert any(np.array_equal(m, view.body_ids == body) for m in masks)
    with pytest.raises(FalhError, match="no instance image"):
        oracle.segment(view.frame())  # a plain frame: never a silent empty result


def test_oracle_masks_preset_perceives_exactly_the_objects_in_view(mug_views):
    """Both pathways (boxes refined by the box segmenter, full-image masks) give the instance
    masks of movable objects only: furniture, walls and floor get none."""
    view, body, objects = mug_views["red"]
    frame = oracle_frame(view.frame(), view.body_ids, objects)
    cfg = preset("oracle-masks").perception
    result = PerceptionPipeline.from_config(cfg)(frame)
    in_view = [b for b in np.unique(view.body_ids) if b in objects and (view.body_ids == b).sum() >= cfg.min_mask_area_px]
    assert len(result.masks) == len(in_view) >= 1 and len(result.features) == len(in_view)
    for b in in_view:
        truth = view.body_ids == b
        assert any((m & truth).sum() >= 0.95 * truth.sum() and (m & ~truth).sum() <= 0.1 * truth.sum()
                   for m in result.masks), f"body {b} has no mask of its own"


def test_only_the_named_oracle_preset_uses_ground_truth_masks():
    from falh.config import PRESETS
    from scenarios.oracle import uses_oracle

    assert [name for name, cfg in PRESETS.items() if uses_oracle(cfg.perception)] == ["oracle-masks"]
