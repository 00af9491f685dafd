"""Relocation API: moved, removed and added objects keep the registry true and rest stably."""
from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from robot_sim.errors import SimError
from robot_sim.world import ApartmentConfig, build_apartment
from tests.world.test_apartment import assert_objects_rest_without_overlap


@pytest.fixture()
def apt():
    a = build_apartment(ApartmentConfig(seed=4, template="studio"))
    yield a
    a.close()


def test_relocate_moves_objects_to_other_supports(apt):
    before = {o.id: (o.support, o.position) for o in apt.registry}
    moves = apt.relocate_random(5, seed=1)
    assert len({m.id for m in moves}) == 5
    for m in moves:
        rec = apt.registry.get(m.id)
        assert m.from_support == before[m.id][0] != m.to_support == rec.support
        assert m.to_position == pytest.approx(rec.position, abs=2e-3)  # later settling may nudge it slightly
        pos, _ = p.getBasePositionAndOrientation(rec.body_id, physicsClientId=apt.client)
        assert pos == pytest.approx(rec.position, abs=1e-6)
    assert_objects_rest_without_overlap(apt)


def test_relocation_is_deterministic():
    def run():
        with build_apartment(ApartmentConfig(seed=4, template="studio")) as a:
            return [m.to_json() for m in a.relocate_random(3, seed=9)]

    assert run() == run()


def test_move_to_named_support_and_refusals(apt):
    floor_obj = next(o for o in apt.registry if apt.layout.support(o.support).is_floor and
                     apt.layout.support(o.support).room != "kitchen" and o.category in ("cushion", "teddy bear", "soccer ball",
                                                                                         "backpack", "shoe", "laundry basket",
                                                                                         "potted plant", "spray bottle",
                                                                                         "power drill", "hammer", "toy airplane",
                                                                                         "tennis ball"))
    move = apt.move_object(floor_obj.id, to_support="kitchen/floor")
    assert apt.registry.get(floor_obj.id).room == "kitchen" and move.to_room == "kitchen"
    surface_only = next(o for o in apt.registry if o.category in ("mug", "book", "bowl", "laptop", "vase", "banana", "apple"))
    snapshot = {o.id: o.position for o in apt.registry}
    with pytest.raises(SimError, match="cannot host"):
        apt.move_object(surface_only.id, to_support="kitchen/floor")
    with pytest.raises(SimError, match="unknown object id"):
        apt.move_object("no_such_thing_01")
    with pytest.raises(SimError, match="no support surface"):
        apt.move_object(surface_only.id, to_support="attic/floor")
    after = {o.id: o.position for o in apt.registry}
    assert after.keys() == snapshot.keys()
    assert all(abs(after[k][i] - snapshot[k][i]) < 0.01 for k in after for i in range(3))


def test_remove_and_add(apt):
    victim = sorted(o.id for o in apt.registry)[0]
    body = apt.registry.get(victim).body_id
    apt.remove_object(victim)
    assert victim not in apt.registry
    assert body not in apt.object_body_ids
    added = apt.add_object("mug", variant="red", seed=3)
    assert added.category == "mug" and added.colour == "red" and added.id in apt.registry
    assert_objects_rest_without_overlap(apt)
    with pytest.raises(SimError, match="unknown object category"):
        apt.add_object("unicorn")


def _big_pieces(free, min_cells=100) -> int:
    from scipy import ndimage

    labels, n = ndimage.label(free)
    return int((np.bincount(labels.ravel())[1:] >= min_cells).sum()) if n else 0


@pytest.mark.parametrize("clearance,cuts", [(0.25, True), (0.40, False)])
def test_a_move_does_not_cut_the_floor_at_the_relocation_clearance(clearance, cuts):
    """tuning/403's soccer ball once landed in the corridor, leaving a 0.7 m gap that the robot's map closed."""
    with build_apartment(ApartmentConfig(seed=403, template="corridor", relocation_clearance_m=clearance)) as a:
        for oid, seed in (("tennis_ball_02", 928), ("remote_control_01", 134), ("mug_01", 115)):
            a.move_object(oid, seed=seed)  # the scenario's earlier moves, which the later one depends on
        before = _big_pieces(a.free_space_grid(0.05, clearance=0.40).free)
        move = a.move_object("soccer_ball_01", seed=507)
        after = _big_pieces(a.free_space_grid(0.05, clearance=0.40).free)
        assert move.to_support == "corridor/floor"
        assert (after > before) == cuts, (before, after, move.to_position)


def test_splits_free_floor_ignores_pockets_and_pieces_apart_before():
    from robot_sim.world.layout import splits_free_floor

    free = np.ones((20, 40), dtype=bool)
    free[:, 19:21] = False  # two rooms, already apart
    cut = free.copy()
    cut[:, 8] = False  # the left room cut in two
    pocket = free.copy()
    pocket[2, :3] = False
    pocket[:2, 2] = False  # a 2x2 pocket in a corner
    assert splits_free_floor(free, cut, min_piece_cells=10)
    assert not splits_free_floor(free, pocket, min_piece_cells=10)
    assert not splits_free_floor(free, free, min_piece_cells=10)
