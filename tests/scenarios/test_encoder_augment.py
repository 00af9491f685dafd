"""The training-only augmented pass: procedural stand-ins and recolouring live in that pass's own
simulation and never change what a seed's apartment contains."""
from __future__ import annotations

import numpy as np

from robot_sim.world import ApartmentConfig, build_apartment
from robot_sim.world.assets import COLOURS
from scenarios.encoder_data import (PROCEDURAL_CATEGORIES, TRAIN_SEEDS, AugmentConfig, CropDataConfig, CropSet,
                                    crops_from_apartment, procedural_variant)
from scenarios.sim_views import template_for_seed


def _registry(seed: int) -> list[tuple]:
    with build_apartment(ApartmentConfig(seed=seed, template=template_for_seed(seed))) as apt:
        return sorted((o.id, o.category, o.variant, o.colour, tuple(np.round(o.position, 4))) for o in apt.registry)


def test_procedural_variants_are_valid_and_varied():
    rng = np.random.default_rng(0)
    for name in PROCEDURAL_CATEGORIES:
        variants = [procedural_variant(name, rng) for _ in range(5)]
        assert all(v.parts and v.colour in COLOURS and v.name == "procedural" for v in variants)
        assert len({v.parts[0].size for v in variants}) > 1  # proportions vary


def test_augmented_pass_labels_and_leaves_the_world_alone():
    seed = TRAIN_SEEDS[0]
    before = _registry(seed)
    crops = CropSet.empty()
    crops_from_apartment(seed, CropDataConfig(views_per_apartment=4), crops, training=True,
                         augment_cfg=AugmentConfig(views_per_apartment=6, procedural_objects=6, recolour_prob=1.0))
    assert len(crops) > 0 and all(c.size for c in crops.crops)
    assert all(k is None or k in COLOURS for k in crops.colour)
    assert _registry(seed) == before
