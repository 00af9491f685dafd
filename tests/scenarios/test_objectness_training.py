"""Training the objectness map on rendered frames, and what the committed map finds."""
from __future__ import annotations

import dataclasses
import json

import numpy as np

from falh.frames import RGBDFrame
from falh.models.config import DEFAULT_OBJECTNESS
from falh.models.objectness import ObjectnessMap
from scenarios import objectness_training
from scenarios.encoder_data import VALIDATION_SEEDS
from scenarios.objectness_data import LABEL_IGNORE, LABEL_OBJECT, ObjectnessDataConfig, frames_from_apartment
from scenarios.objectness_training import ObjectnessTrainConfig, run_objectness_training, validate

TINY = ObjectnessTrainConfig(n_train_apartments=1, n_val_apartments=1, epochs=1, crop=(64, 96),
                             data=ObjectnessDataConfig(views_per_apartment=2))


def test_a_tiny_run_writes_loadable_weights_and_reuses_its_rendered_frames(tmp_path, monkeypatch):
    out = tmp_path / "objectness.npz"
    report = run_objectness_training(TINY, tmp_path / "cache", out, log=lambda msg: None)
    assert report["train_frames"] == 2 and report["val_frames"] == 2
    assert 0.0 <= report["all_objects_found"] <= 1.0 and 0.0 <= report["all_structure_as_object"] <= 1.0
    assert len(list((tmp_path / "cache").glob("objectness-frames-*.npz"))) == 2
    ObjectnessMap(out)  # the written file fits the network

    def no_rendering(*args, **kwargs):
        raise AssertionError("the second run should read the frame cache")

    monkeypatch.setattr(objectness_training, "frames_from_apartment", no_rendering)
    again = run_objectness_training(TINY, tmp_path / "cache", tmp_path / "again.npz", log=lambda msg: None)
    assert again["all_object_iou"] == report["all_object_iou"]  # same seed, same data: the same network


def test_the_committed_map_finds_most_objects_of_a_validation_apartment_and_little_structure():
    frames = frames_from_apartment(VALIDATION_SEEDS[0], dataclasses.replace(ObjectnessDataConfig(), views_per_apartment=4))
    objectness = ObjectnessMap(DEFAULT_OBJECTNESS)
    prob = np.stack([objectness(RGBDFrame(rgb, depth, K, T, 0.0))
                     for rgb, depth, K, T in zip(frames.rgb, frames.depth, frames.K, frames.T_world_cam)])
    labels = np.stack(frames.label)
    assert (labels == LABEL_OBJECT).any() and set(np.unique(labels)) <= {0, LABEL_OBJECT, LABEL_IGNORE}
    # validate() counts objects at the network's half resolution, as training does.
    scores = validate(prob[:, ::2, ::2], labels[:, ::2, ::2], np.array(frames.noisy), ObjectnessTrainConfig())
    assert scores["all_objects_found"] >= 0.5
    assert scores["all_structure_as_object"] <= 0.02


def test_the_command_renders_the_number_of_views_it_is_asked_for(tmp_path, capsys):
    from scenarios import cli

    argv = ["train-objectness", "--train-apartments", "1", "--val-apartments", "1", "--epochs", "1", "--views", "3",
            "--cache-dir", str(tmp_path / "cache"), "--out", str(tmp_path / "map.npz"), "--json"]
    assert cli.main(argv) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["train_frames"] == 3 and report["val_frames"] == 3
    ObjectnessMap(tmp_path / "map.npz")
