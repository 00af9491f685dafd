"""The procedural apartments: determinism, sizes, navigability, resting objects, registry truth."""
from __future__ import annotations

import json
import math

import numpy as np
import pybullet as p
import pytest
from scipy import ndimage

from robot_sim.errors import SimError
from robot_sim.world import TEMPLATES, ApartmentConfig, body_aabb, build_apartment
from robot_sim.world.furniture import FURNITURE
from robot_sim.world.layout import DOOR_WIDTH, door_probe_points, generate_layout

SEEDS = [0, 1, 2, 3, 4]


def assert_objects_rest_without_overlap(apt) -> None:
    objects = list(apt.registry)
    for o in objects:
        support = apt.layout.support(o.support)
        (x0, y0, z0), (x1, y1, z1) = o.aabb
        assert support.z - 0.015 <= z0 <= support.z + 0.02, f"{o.id} floats or sinks: bottom {z0:.3f} vs support {support.z}"
        assert support.rect.expand(0.02).contains((x0 + x1) / 2, (y0 + y1) / 2), f"{o.id} is off its support {o.support}"
        for c in p.getContactPoints(bodyA=o.body_id, physicsClientId=apt.client):
            assert c[8] > -0.005, f"{o.id} penetrates body {c[2]} by {-c[8]:.4f} m"
    for i, a in enumerate(objects):
        for b in objects[i + 1:]:
            (ax0, ay0, az0), (ax1, ay1, az1) = a.aabb
            (bx0, by0, bz0), (bx1, by1, bz1) = b.aabb
            overlap = ax0 < bx1 and bx0 < ax1 and ay0 < by1 and by0 < ay1 and az0 < bz1 and bz0 < az1
            assert not overlap, f"{a.id} and {b.id} overlap"


@pytest.mark.parametrize("template", sorted(TEMPLATES))
def test_every_template_builds_valid_apartments(template):
    for seed in SEEDS:
        with build_apartment(ApartmentConfig(seed=seed, template=template)) as apt:
            assert 30 <= apt.area_m2 <= 120
            assert len(apt.registry) >= 25
            assert len({o.room for o in apt.registry}) >= 3
            assert min(r.xmin for r in apt.rooms) < 0 < max(r.xmax for r in apt.rooms)  # centred: negative coords exist
            assert_objects_rest_without_overlap(apt)
            # Every doorway side is reachable from every other for a 0.45 m robot.
            grid = apt.free_space_grid(0.05, clearance=0.25)
            labels, _ = ndimage.label(grid.free)
            ids = {labels[grid.world_to_cell(x, y)] for x, y in door_probe_points(apt.layout.doors)}
            assert len(ids) == 1 and 0 not in ids, f"seed {seed}: doorways not mutually reachable"
            assert grid.is_free(*apt.spawn_pose[:2])


def test_same_seed_same_world_and_different_seed_different_world():
    def objects(seed, template):
        with build_apartment(ApartmentConfig(seed=seed, template=template)) as apt:
            return json.dumps(apt.registry.to_json())

    assert objects(5, "corridor") == objects(5, "corridor")
    assert objects(5, "corridor") != objects(6, "corridor")


def test_layouts_vary_by_seed_and_doors_fit_the_robot():
    areas = set()
    for seed in range(6):
        layout = generate_layout("two_room", seed)
        areas.add(round(layout.area_m2, 1))
        assert all(math.isclose(d.hi - d.lo, DOOR_WIDTH) and DOOR_WIDTH >= 0.8 for d in layout.doors)
    assert len(areas) == 6


def test_furniture_variety_and_sensible_rooms():
    kinds, by_room = set(), {}
    for template in TEMPLATES:
        for seed in SEEDS:
            layout = generate_layout(template, seed)
            for f in layout.furniture:
                kinds.add(f.kind)
                by_room.setdefault(layout.room(f.room).kind, set()).add(f.kind)
    assert len(kinds) >= 10
    assert "bed" in by_room["bedroom"] and "bed" not in by_room["kitchen"]
    assert {"fridge", "kitchen counter"} <= by_room["kitchen"]
    assert {"sofa", "tv stand"} <= by_room["living"]


def test_lidar_height_rays_hit_furniture_legs(two_room_apartment):
    """Collision geometry is real: a ray at LiDAR height through a table's legs region hits the table."""
    apt = two_room_apartment
    legged = [f for f in apt.layout.furniture if f.kind in ("dining table", "desk", "coffee table", "console table")]
    assert legged
    f = legged[0]
    fp = f.footprint
    # Ray along the table's long side, 3 cm inside its footprint edge, where the legs stand.
    inset = 0.03
    if fp.width >= fp.height:
        start, end = [fp.xmin - 0.5, fp.ymin + inset, 0.2], [fp.xmax + 0.5, fp.ymin + inset, 0.2]
    else:
        start, end = [fp.xmin + inset, fp.ymin - 0.5, 0.2], [fp.xmin + inset, fp.ymax + 0.5, 0.2]
    hit = p.rayTest(start, end, physicsClientId=apt.client)[0]
    assert hit[0] != -1, f"a ray at 0.2 m passes through the {f.kind}'s legs"


def test_free_space_grid_marks_furniture_and_objects(two_room_apartment):
    apt = two_room_apartment
    grid = apt.free_space_grid(0.05)
    for f in apt.layout.furniture:
        assert not grid.is_free(*f.footprint.centre)
    floor_objects = [o for o in apt.registry if apt.layout.support(o.support).is_floor]
    for o in floor_objects:
        (x0, y0, _), (x1, y1, _) = o.aabb
        assert not grid.is_free((x0 + x1) / 2, (y0 + y1) / 2)
    xmin, ymin, xmax, ymax = apt.bounds
    assert not grid.is_free(xmin - 1, ymin - 1)
    assert grid.free.mean() > 0.3


def test_bad_configs_are_refused_with_the_field_named():
    with pytest.raises(SimError, match="unknown template 'castle'"):
        build_apartment(ApartmentConfig(seed=1, template="castle"))
    with pytest.raises(SimError, match="seed must be a non-negative integer"):
        build_apartment(ApartmentConfig(seed=-3))
    with pytest.raises(SimError, match="seed must be a non-negative integer"):
        build_apartment(ApartmentConfig(seed=1.5))


def test_body_aabb_covers_all_links(two_room_apartment):
    apt = two_room_apartment
    sofa = [f for f in apt.layout.furniture if f.kind == "sofa"][0]
    body = sorted(apt.static_body_ids)[-len(apt.layout.furniture):][apt.layout.furniture.index(sofa)]
    lo, hi = body_aabb(apt.client, body)
    assert np.allclose([lo[0], lo[1], hi[0], hi[1]], [sofa.footprint.xmin, sofa.footprint.ymin, sofa.footprint.xmax, sofa.footprint.ymax], atol=0.03)
