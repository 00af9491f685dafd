"""Frames for training and validating the learned objectness map (falh/models/objectness.py).

Training apartments only (scenarios.encoder_data's seed split): the robot's camera height and
pitch, random lighting, recoloured objects and procedural stand-ins, and half the views through
the robot's D435i model, so the map works on what the closed loop sees. The label is the
simulator's instance image reduced to "a movable object" (any registry object) against
"structure or furniture"; held-out meshes are ignored in the loss, so the benchmark's
novel-mesh figures stay a test of unseen shapes. Ground truth is used for training only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from falh.frames import RGBDFrame
from falh.perception.pipeline import median_filtered_depth
from robot_sim.robot.camera import D435iCamera, D435iConfig
from robot_sim.world import ApartmentConfig, build_apartment
from scenarios.encoder_data import NOVEL_MESH_VARIANTS, add_procedural_objects, recolour_objects, views_of
from scenarios.sim_views import ViewConfig, template_for_seed

LABEL_STRUCTURE, LABEL_OBJECT, LABEL_IGNORE = 0, 1, 255


@dataclass(frozen=True)
class ObjectnessDataConfig:
    views_per_apartment: int = 12
    targeted_fraction: float = 0.75
    sensor_fraction: float = 0.5  # views passed through the robot's D435i model
    recolour_prob: float = 0.3
    procedural_objects: int = 6
    depth_median_px: int = 5  # the pipeline's own filter (PerceptionConfig.depth_median_px)


@dataclass
class ObjectnessFrames:
    rgb: list[np.ndarray]  # (H, W, 3) uint8
    depth: list[np.ndarray]  # (H, W) float32, median-filtered as the pipeline does, NaN = none
    K: list[np.ndarray]
    T_world_cam: list[np.ndarray]
    label: list[np.ndarray]  # (H, W) uint8: LABEL_*
    noisy: list[bool]
    seed: list[int]

    @classmethod
    def empty(cls) -> "ObjectnessFrames":
        return cls([], [], [], [], [], [], [])


def frames_from_apartment(seed: int, config: ObjectnessDataConfig = ObjectnessDataConfig()) -> ObjectnessFrames:
    rng = np.random.default_rng([seed, 91])
    out = ObjectnessFrames.empty()
    with build_apartment(ApartmentConfig(seed=seed, template=template_for_seed(seed))) as apt:
        recolour_objects(apt, config.recolour_prob, rng)
        add_procedural_objects(apt, config.procedural_objects, rng)
        objects = {o.body_id for o in apt.registry if (o.category, o.variant) not in NOVEL_MESH_VARIANTS}
        held_out = {o.body_id for o in apt.registry if (o.category, o.variant) in NOVEL_MESH_VARIANTS}
        sensor = D435iCamera(apt.client, D435iConfig(), np.random.default_rng([seed, 92]))
        for view in views_of(apt, rng, config.views_per_apartment, config.targeted_fraction, ViewConfig(), random_pitch=False):
            rgb, depth = view.rgb, view.depth
            noisy = bool(rng.random() < config.sensor_fraction)
            if noisy:
                rgb, depth = sensor.apply_sensor_model(rgb, depth)
            frame = median_filtered_depth(RGBDFrame(rgb, depth, view.K, view.T_world_cam, 0.0), config.depth_median_px)
            label = np.full(view.body_ids.shape, LABEL_STRUCTURE, np.uint8)
            label[np.isin(view.body_ids, list(objects))] = LABEL_OBJECT
            label[np.isin(view.body_ids, list(held_out))] = LABEL_IGNORE
            out.rgb.append(np.ascontiguousarray(frame.rgb))
            out.depth.append(frame.depth.astype(np.float32))
            out.K.append(view.K)
            out.T_world_cam.append(view.T_world_cam)
            out.label.append(label)
            out.noisy.append(noisy)
            out.seed.append(seed)
    return out
