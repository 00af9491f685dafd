"""Build a seeded apartment in PyBullet and keep its ground-truth registry true.

The layout (rooms, doors, furniture, supports) is pure geometry from `layout.py`; this module makes
bodies of it, scatters small household objects over furniture tops and floors, lets physics settle
them, and offers the relocation API (move, remove, add) that dynamic scenarios use.
"""
from __future__ import annotations

import functools
import math
import time
from pathlib import Path
from dataclasses import dataclass

import numpy as np
import pybullet as p
import trimesh
from scipy import ndimage

from robot_sim.errors import SimError
from robot_sim.world import assets
from robot_sim.world.assets import COLOURS, AssetCategory, Variant
from robot_sim.world.bodies import create_box, create_boxes, create_compound, create_mesh_body, quat_from_euler
from robot_sim.world.furniture import ROOM_OBJECT_KINDS
from robot_sim.world.layout import (TEMPLATES, WALL_HEIGHT, Layout, Rect, Room, Support, door_probe_points, generate_layout,
                                    splits_free_floor)
from robot_sim.world.registry import ObjectRecord, ObjectRegistry

# Objects taller than this or lower than the floor margin block the robot base (mast ~1.3 m).
ROBOT_BLOCKING_Z = (0.01, 1.4)
OBJECT_GAP = 0.03  # free margin between object footprints on one support

FLOOR_COLOURS = {"living": "brown", "bedroom": "brown", "kitchen": "grey", "bathroom": "white",
                 "office": "grey", "corridor": "brown", "studio": "brown"}
WALL_PALETTE = [(0.93, 0.90, 0.82), (0.80, 0.88, 0.93), (0.88, 0.93, 0.82), (0.95, 0.85, 0.80),
                (0.90, 0.86, 0.95), (0.96, 0.94, 0.75), (0.85, 0.85, 0.85)]


@dataclass(frozen=True)
class ApartmentConfig:
    """Everything that decides an apartment; the same config gives the same apartment."""

    seed: int = 0
    template: str = "two_room"
    # The issue asks for >= 25 objects over >= 3 rooms; 32 is dense enough for search to matter
    # and still builds in well under 3 s.
    n_objects: int = 32
    min_object_rooms: int = 3
    time_step: float = 1.0 / 240.0  # PyBullet's default; the robot rig steps at this rate too
    settle_s: float = 0.6  # long enough for dropped objects to come to rest (checked, not assumed)
    # An object moved or added after the build must not cut any piece of free floor in two at the
    # clearance the robot's navigation map needs: its 0.28 m radius plus scan noise and 5 cm cells.
    # The build's own check uses the bare 0.25 m body; a relocated soccer ball that passed it left
    # a 0.7 m corridor gap the map closed, stranding the robot (tuning/403).
    relocation_clearance_m: float = 0.40
    relocation_min_piece_m2: float = 0.25  # smaller pockets split off do not count

    def validate(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise SimError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.template not in TEMPLATES:
            raise SimError(f"unknown template {self.template!r}; valid: {sorted(TEMPLATES)}")
        if self.n_objects < 0:
            raise SimError(f"n_objects must be >= 0, got {self.n_objects}")
        if not self.relocation_clearance_m > 0 or not self.relocation_min_piece_m2 >= 0:
            raise SimError("relocation_clearance_m must be > 0 and relocation_min_piece_m2 >= 0, got "
                           f"{self.relocation_clearance_m!r}, {self.relocation_min_piece_m2!r}")


@dataclass(frozen=True)
class FreeSpaceGrid:
    """Ground-truth 2D free space for the robot base; for route generation and scoring only."""

    free: np.ndarray  # bool [ny, nx]
    origin_xy: tuple[float, float]
    resolution: float

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        return (int(math.floor((y - self.origin_xy[1]) / self.resolution)),
                int(math.floor((x - self.origin_xy[0]) / self.resolution)))

    def cell_centre(self, iy: int, ix: int) -> tuple[float, float]:
        return (self.origin_xy[0] + (ix + 0.5) * self.resolution, self.origin_xy[1] + (iy + 0.5) * self.resolution)

    def is_free(self, x: float, y: float) -> bool:
        iy, ix = self.world_to_cell(x, y)
        return 0 <= iy < self.free.shape[0] and 0 <= ix < self.free.shape[1] and bool(self.free[iy, ix])


@dataclass(frozen=True)
class Relocation:
    id: str
    from_support: str
    to_support: str
    from_position: tuple[float, float, float]
    to_position: tuple[float, float, float]
    from_room: str
    to_room: str

    def to_json(self) -> dict:
        return {"id": self.id,
                "from": {"support": self.from_support, "room": self.from_room, "position": [round(v, 4) for v in self.from_position]},
                "to": {"support": self.to_support, "room": self.to_room, "position": [round(v, 4) for v in self.to_position]}}


@functools.lru_cache(maxsize=None)
def mesh_vertices(path: Path) -> np.ndarray:
    return np.asarray(trimesh.load(str(path), force="mesh", process=False).vertices, dtype=float)


def body_aabb(client: int, body: int) -> tuple[np.ndarray, np.ndarray]:
    """AABB over the base and every link (getAABB alone gives one link)."""
    lo, hi = (np.array(v) for v in p.getAABB(body, -1, physicsClientId=client))
    for link in range(p.getNumJoints(body, physicsClientId=client)):
        a, b = p.getAABB(body, link, physicsClientId=client)
        lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    return lo, hi


@dataclass
class _Placed:
    body: int
    category: AssetCategory
    variant: Variant
    support: Support
    footprint: Rect


class Apartment:
    """A built apartment: PyBullet bodies, the layout they came from and the object registry."""

    def __init__(self, config: ApartmentConfig, layout: Layout, client: int, owns_client: bool):
        self.config = config
        self.layout = layout
        self.client = client
        self._owns_client = owns_client
        self.registry = ObjectRegistry()
        self._placed: dict[str, _Placed] = {}
        self._static: set[int] = set()
        self._id_counts: dict[str, int] = {}
        self._mesh_euler: dict[int, tuple[float, float, float]] = {}  # body -> mesh's upright rotation
        self._mesh_vertices: dict[int, np.ndarray] = {}  # body -> scaled mesh vertices, for exact AABBs
        self.physics_steps = 0
        self.build_s = 0.0

    # ---- read-only views -------------------------------------------------------------------
    @property
    def rooms(self) -> list[Room]:
        return self.layout.rooms

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        b = self.layout.bounds
        return (b.xmin, b.ymin, b.xmax, b.ymax)

    @property
    def area_m2(self) -> float:
        return self.layout.area_m2

    @property
    def time_step(self) -> float:
        return self.config.time_step

    @property
    def static_body_ids(self) -> frozenset[int]:
        return frozenset(self._static)

    @property
    def object_body_ids(self) -> frozenset[int]:
        return frozenset(pl.body for pl in self._placed.values())

    @property
    def supports(self) -> list[Support]:
        return self.layout.supports

    def close(self) -> None:
        if self._owns_client and p.isConnected(self.client):
            p.disconnect(self.client)

    def __enter__(self) -> "Apartment":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def step_physics(self, n: int = 1) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
        self.physics_steps += n

    # ---- building ----------------------------------------------------------------------------
    def _build_static(self, rng: np.random.Generator) -> None:
        c = self.client
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        ground = p.createMultiBody(0, plane, -1, [0, 0, 0], physicsClientId=c)
        # TinyRenderer draws collision-only planes anyway: hide it (speckles through floors, +25 % render time).
        p.changeVisualShape(ground, -1, rgbaColor=[1, 1, 1, 0], physicsClientId=c)
        self._static.add(ground)
        wall_colours = rng.permutation(len(WALL_PALETTE))
        for i, room in enumerate(self.rooms):
            o = room.outer
            base = np.array(COLOURS[FLOOR_COLOURS[room.kind]][:3])
            floor_rgb = np.clip(base * rng.uniform(0.85, 1.15) + rng.uniform(-0.05, 0.05, 3), 0, 1)
            half = [o.width / 2, o.height / 2, 0.001]
            self._static.add(create_box(c, half, [*o.centre, -0.001], (*floor_rgb, 1.0), collision=False))
            self._static.add(create_box(c, half, [*o.centre, WALL_HEIGHT + 0.001], (0.97, 0.97, 0.97, 1.0), collision=False))
            boxes = [([w.rect.width / 2, w.rect.height / 2, WALL_HEIGHT / 2], [*w.rect.centre, WALL_HEIGHT / 2])
                     for w in self.layout.walls if w.room == room.name]
            wall_rgb = WALL_PALETTE[int(wall_colours[i % len(WALL_PALETTE)])]
            self._static.add(create_boxes(c, boxes, (*wall_rgb, 1.0)))
        for f in self.layout.furniture:
            body = create_compound(c, f.spec.parts, [f.x, f.y, 0.0], quat_from_euler(0, 0, f.yaw), mass=0.0)
            self._static.add(body)

    def _new_id(self, category: str) -> str:
        stem = category.replace(" ", "_")
        while True:
            self._id_counts[stem] = self._id_counts.get(stem, 0) + 1
            candidate = f"{stem}_{self._id_counts[stem]:02d}"
            if candidate not in self.registry:
                return candidate

    def _create_body(self, variant: Variant, mass: float, orientation) -> int:
        far = [0.0, 0.0, -20.0 - 2.0 * len(self._placed)]  # out of everything's way until placed
        if variant.mesh is not None:
            body = create_mesh_body(self.client, variant, far, orientation, mass)
            self._mesh_vertices[body] = mesh_vertices(variant.mesh) * variant.mesh_scale
        else:
            body = create_compound(self.client, variant.parts, far, orientation, mass=mass)
        # Rolling and spinning friction plus a little damping: without them balls roll forever and
        # thin convex hulls (spatula, spray bottle) keep rocking on flat tops.
        for link in range(-1, p.getNumJoints(body, physicsClientId=self.client)):
            p.changeDynamics(body, link, rollingFriction=0.002, spinningFriction=0.002, linearDamping=0.1,
                             angularDamping=0.3, physicsClientId=self.client)
        return body

    def object_aabb(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact AABB of an object. Bullet's own AABB of a rotated convex hull is loose (it rotates the
        hull's local box), which would make a tilted banana look as if it sank into the table."""
        verts = self._mesh_vertices.get(body)
        if verts is None:
            return body_aabb(self.client, body)
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        world = verts @ rot.T + np.array(pos)
        return world.min(axis=0), world.max(axis=0)

    def _floor_targets(self) -> list[tuple[float, float]]:
        return door_probe_points(self.layout.doors)

    def _footprints_on(self, support_id: str, exclude: str | None = None) -> list[Rect]:
        return [pl.footprint for oid, pl in self._placed.items() if pl.support.id == support_id and oid != exclude]

    def _try_place(self, body: int, category: AssetCategory, support: Support, rng: np.random.Generator,
                   exclude: str | None = None, tries: int = 40, keep_floor_whole: bool = False) -> Rect | None:
        """Put `body` at a free spot of `support`, resting just above it; None if nothing fits.

        keep_floor_whole (moves and additions after the build): also refuse a floor spot that cuts
        the free floor at `relocation_clearance_m`.
        """
        c = self.client
        keep_outs = [d.keep_out() for d in self.layout.doors]
        others = self._footprints_on(support.id, exclude)
        wide_free_before = None
        if keep_floor_whole and support.is_floor:
            base = self.layout.raster.copy()
            for oid, pl in self._placed.items():
                if pl.support.is_floor and oid != exclude:
                    base.mark(pl.footprint)
            wide_free_before = base.free_for_robot(self.config.relocation_clearance_m)
            min_piece = int(self.config.relocation_min_piece_m2 / base.res ** 2)
        for _ in range(tries):
            yaw = rng.uniform(-math.pi, math.pi)
            orn = self._orientation(body, yaw)
            probe = [0.0, 0.0, -50.0]
            p.resetBasePositionAndOrientation(body, probe, orn, physicsClientId=c)
            lo, hi = self.object_aabb(body)
            size = hi - lo
            if size[2] > support.clear_height:
                return None
            area = support.rect
            if area.width < size[0] or area.height < size[1]:
                return None
            cx = rng.uniform(area.xmin + size[0] / 2, area.xmax - size[0] / 2)
            cy = rng.uniform(area.ymin + size[1] / 2, area.ymax - size[1] / 2)
            fp = Rect(cx - size[0] / 2, cy - size[1] / 2, cx + size[0] / 2, cy + size[1] / 2)
            if any(fp.expand(OBJECT_GAP).overlaps(o) for o in others):
                continue
            if support.is_floor:
                if any(fp.overlaps(k) for k in keep_outs):
                    continue
                if any(fp.expand(OBJECT_GAP).overlaps(f.footprint) for f in self.layout.furniture):
                    continue
                trial = self.layout.raster.copy()
                trial.mark(fp)
                for pl in self._placed.values():
                    if pl.support.is_floor:
                        trial.mark(pl.footprint)
                if not trial.navigable(self._floor_targets()):
                    continue
                if wide_free_before is not None:
                    wide = base.copy()
                    wide.mark(fp)
                    if splits_free_floor(wide_free_before, wide.free_for_robot(self.config.relocation_clearance_m), min_piece):
                        continue
            centre_offset = (lo + hi) / 2 - np.array(probe)
            pos = [cx - centre_offset[0], cy - centre_offset[1], support.z - (lo[2] - probe[2]) + 0.002]
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=c)
            p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
            # A sleeping body that is teleported stays asleep (hovering) unless woken.
            p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=c)
            return fp
        return None

    def _orientation(self, body: int, yaw: float):
        extra = self._mesh_euler.get(body, (0.0, 0.0, 0.0))
        _, q = p.multiplyTransforms([0, 0, 0], quat_from_euler(0, 0, yaw), [0, 0, 0], quat_from_euler(*extra))
        return q

    def _record(self, object_id: str) -> ObjectRecord:
        pl = self._placed[object_id]
        pos, orn = p.getBasePositionAndOrientation(pl.body, physicsClientId=self.client)
        lo, hi = self.object_aabb(pl.body)
        return ObjectRecord(object_id, pl.body, pl.category.name, pl.variant.name, pl.variant.colour, pl.support.room,
                            pl.support.id, tuple(pos), tuple(orn), (tuple(lo), tuple(hi)))

    def _resting_ok(self, object_id: str) -> bool:
        """Settled on its support: bottom at the surface, inside its footprint, not sinking into anything."""
        pl = self._placed[object_id]
        lo, hi = self.object_aabb(pl.body)
        if not (pl.support.z - 0.01 <= lo[2] <= pl.support.z + 0.02):
            return False
        cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
        if not pl.support.rect.expand(0.02).contains(cx, cy):
            return False
        for contact in p.getContactPoints(bodyA=pl.body, physicsClientId=self.client):
            if contact[8] < -0.005:
                return False
        lin, ang = p.getBaseVelocity(pl.body, physicsClientId=self.client)
        return float(np.linalg.norm(lin)) < 0.05 and float(np.linalg.norm(ang)) < 0.5

    def _settle(self) -> None:
        self.step_physics(int(round(self.config.settle_s / self.config.time_step)))

    def _compatible_supports(self, category: AssetCategory, room: str | None, exclude: str | None = None) -> list[Support]:
        out = []
        for s in self.layout.supports:
            if (room is not None and s.room != room) or s.id == exclude:
                continue
            if category.placement == "surface" and s.is_floor:
                continue
            if category.placement == "floor" and not s.is_floor:
                continue
            out.append(s)
        return out

    def _spawn(self, category: AssetCategory, variant: Variant, supports: list[Support], rng: np.random.Generator,
               object_id: str | None = None, keep_floor_whole: bool = False) -> str | None:
        body = self._create_body(variant, category.mass, quat_from_euler(*variant.mesh_euler))
        self._mesh_euler[body] = variant.mesh_euler
        order = rng.permutation(len(supports))
        for k in order:
            support = supports[int(k)]
            fp = self._try_place(body, category, support, rng, keep_floor_whole=keep_floor_whole)
            if fp is not None:
                oid = object_id or self._new_id(category.name)
                self._placed[oid] = _Placed(body, category, variant, support, fp)
                return oid
        p.removeBody(body, physicsClientId=self.client)
        return None

    def _populate(self, rng: np.random.Generator) -> None:
        rooms = [r for r in self.rooms if r.kind != "corridor"] or list(self.rooms)
        weights = np.array([r.area for r in rooms])
        must_have = [rooms[int(k)] for k in rng.permutation(len(rooms))[: self.config.min_object_rooms]]
        used: set[str] = set()
        attempts = 0
        # Spawn, settle, repair; objects that would not rest are replaced by new ones next round.
        for _round in range(3):
            while len(self._placed) < self.config.n_objects and attempts < self.config.n_objects * 8:
                attempts += 1
                # Rooms that must hold objects are served first, until each has one.
                empty = [r for r in must_have if not any(pl.support.room == r.name for pl in self._placed.values())]
                room = empty[0] if empty and attempts < 60 else rooms[int(rng.choice(len(rooms), p=weights / weights.sum()))]
                kinds = ROOM_OBJECT_KINDS.get(room.kind, (room.kind,))
                fitting = [c for c in assets.CATEGORIES if any(k in c.rooms for k in kinds)]
                fresh = [c for c in fitting if c.name not in used] or fitting
                category = fresh[int(rng.integers(len(fresh)))]
                variant = category.variants[int(rng.integers(len(category.variants)))]
                supports = self._compatible_supports(category, room.name)
                if not supports:
                    continue
                if self._spawn(category, variant, supports, rng) is not None:
                    used.add(category.name)
            self._settle_and_repair(rng)
            if len(self._placed) >= self.config.n_objects:
                break
        for oid in sorted(self._placed):
            self.registry.add(self._record(oid))
        object_rooms = {o.room for o in self.registry}
        if len(self.registry) < min(self.config.n_objects, 25) or len(object_rooms) < min(self.config.min_object_rooms, len(rooms)):
            raise SimError(f"apartment seed {self.config.seed} ({self.config.template}): only {len(self.registry)} objects "
                           f"in {len(object_rooms)} rooms could be placed")

    def _settle_and_repair(self, rng: np.random.Generator) -> None:
        """Let physics settle everything; re-place what did not come to rest, drop what still fails."""
        for _round in range(3):
            self._settle()
            bad = [oid for oid in self._placed if not self._resting_ok(oid)]
            if not bad:
                return
            for oid in bad:
                pl = self._placed.pop(oid)
                fp = self._try_place(pl.body, pl.category, pl.support, rng)
                if fp is None:
                    p.removeBody(pl.body, physicsClientId=self.client)
                else:
                    self._placed[oid] = _Placed(pl.body, pl.category, pl.variant, pl.support, fp)
        self._settle()
        for oid in [oid for oid in self._placed if not self._resting_ok(oid)]:
            p.removeBody(self._placed.pop(oid).body, physicsClientId=self.client)

    # ---- relocation API ------------------------------------------------------------------------
    def _refresh_all(self) -> None:
        for oid in self._placed:
            self.registry.objects[oid] = self._record(oid)

    def move_object(self, object_id: str, to_support: str | None = None, seed: int | None = None) -> Relocation:
        """Move an object to another support (given, or chosen by seed); the registry stays true."""
        if object_id not in self._placed:
            raise SimError(f"unknown object id {object_id!r}")
        rng = np.random.default_rng([self.config.seed, 7, 0 if seed is None else seed])
        pl = self._placed[object_id]
        old_pos, old_orn = p.getBasePositionAndOrientation(pl.body, physicsClientId=self.client)
        if to_support is not None:
            target = self.layout.support(to_support)
            if target.id == pl.support.id:
                raise SimError(f"object {object_id!r} is already on {to_support!r}")
            if pl.category.placement == "surface" and target.is_floor:
                raise SimError(f"support {to_support!r} cannot host {object_id!r}: a {pl.category.name} belongs on furniture")
            if pl.category.placement == "floor" and not target.is_floor:
                raise SimError(f"support {to_support!r} cannot host {object_id!r}: a {pl.category.name} belongs on the floor")
            candidates = [target]
        else:
            candidates = [s for s in self._compatible_supports(pl.category, None, exclude=pl.support.id)
                          if s.furniture_id is None or s.furniture_id != pl.support.furniture_id]
            shuffled = [candidates[int(k)] for k in rng.permutation(len(candidates))]
            # Mostly where such things belong (people put mugs back in kitchens), sometimes anywhere.
            plausible = {r.name for r in self.rooms if any(k in pl.category.rooms for k in ROOM_OBJECT_KINDS.get(r.kind, (r.kind,)))}
            if rng.random() < 0.7:
                shuffled.sort(key=lambda s: s.room not in plausible)
            candidates = shuffled
        for support in candidates:
            fp = self._try_place(pl.body, pl.category, support, rng, exclude=object_id, keep_floor_whole=True)
            if fp is None:
                continue
            self._placed[object_id] = _Placed(pl.body, pl.category, pl.variant, support, fp)
            self._settle()
            if self._resting_ok(object_id):
                self._refresh_all()
                new = self.registry.get(object_id)
                return Relocation(object_id, pl.support.id, support.id, tuple(old_pos), new.position, pl.support.room, support.room)
            self._placed[object_id] = pl
        p.resetBasePositionAndOrientation(pl.body, old_pos, old_orn, physicsClientId=self.client)
        p.resetBaseVelocity(pl.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        p.changeDynamics(pl.body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=self.client)
        self._placed[object_id] = pl
        self._settle()
        self._refresh_all()
        where = to_support if to_support is not None else "any other support"
        raise SimError(f"support {where!r} cannot host {object_id!r} ({pl.category.name}): no free, stable spot")

    def remove_object(self, object_id: str) -> ObjectRecord:
        if object_id not in self._placed:
            raise SimError(f"unknown object id {object_id!r}")
        pl = self._placed.pop(object_id)
        p.removeBody(pl.body, physicsClientId=self.client)
        record = self.registry.remove(object_id)
        self._settle()
        self._refresh_all()
        return record

    def add_object(self, category: str, variant: str | None = None, support: str | None = None,
                   seed: int | None = None) -> ObjectRecord:
        cat = assets.category(category)
        rng = np.random.default_rng([self.config.seed, 11, 0 if seed is None else seed])
        var = cat.variant(variant) if variant is not None else cat.variants[int(rng.integers(len(cat.variants)))]
        supports = [self.layout.support(support)] if support is not None else self._compatible_supports(cat, None)
        oid = self._spawn(cat, var, supports, rng, keep_floor_whole=True)
        if oid is None:
            raise SimError(f"support {support or 'any'!r} cannot host a new {cat.name}: no free spot")
        self._settle()
        if not self._resting_ok(oid):
            p.removeBody(self._placed.pop(oid).body, physicsClientId=self.client)
            raise SimError(f"a new {cat.name} would not rest stably on {self._placed.get(oid, None) or support!r}")
        self.registry.add(self._record(oid))
        self._refresh_all()
        return self.registry.get(oid)

    def relocate_random(self, n: int, seed: int = 0) -> list[Relocation]:
        """Move n distinct objects (chosen by seed) to other supports."""
        if n < 0:
            raise SimError(f"--relocate must be >= 0, got {n}")
        if n > len(self.registry):
            raise SimError(f"cannot relocate {n} objects: the apartment has {len(self.registry)}")
        rng = np.random.default_rng([self.config.seed, 5, seed])
        moves: list[Relocation] = []
        for oid in [sorted(self._placed)[int(k)] for k in rng.permutation(len(self._placed))]:
            if len(moves) == n:
                break
            try:
                moves.append(self.move_object(oid, seed=int(rng.integers(1 << 30))))
            except SimError:
                continue  # this object has nowhere else to go; the next one in seeded order moves instead
        if len(moves) < n:
            raise SimError(f"only {len(moves)} of {n} objects could be relocated")
        return moves

    # ---- ground-truth geometry -------------------------------------------------------------
    def free_space_grid(self, resolution: float = 0.05, clearance: float = 0.0) -> FreeSpaceGrid:
        b = self.layout.bounds
        nx, ny = int(math.ceil(b.width / resolution)), int(math.ceil(b.height / resolution))
        blocked = np.zeros((ny, nx), dtype=bool)

        def mark(r: Rect) -> None:
            ix0 = max(0, int(math.floor((r.xmin - b.xmin) / resolution)))
            ix1 = min(nx, int(math.ceil((r.xmax - b.xmin) / resolution)))
            iy0 = max(0, int(math.floor((r.ymin - b.ymin) / resolution)))
            iy1 = min(ny, int(math.ceil((r.ymax - b.ymin) / resolution)))
            blocked[iy0:iy1, ix0:ix1] = True

        for w in self.layout.walls:
            mark(w.rect)
        for f in self.layout.furniture:
            mark(f.footprint)
        for o in self.registry:
            (x0, y0, z0), (x1, y1, z1) = o.aabb
            if z1 >= ROBOT_BLOCKING_Z[0] and z0 <= ROBOT_BLOCKING_Z[1]:
                mark(Rect(x0, y0, x1, y1))
        if clearance > 0:
            r = int(math.ceil(clearance / resolution))
            yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
            blocked = ndimage.binary_dilation(blocked, structure=(xx ** 2 + yy ** 2) * resolution ** 2 <= clearance ** 2)
        return FreeSpaceGrid(~blocked, (b.xmin, b.ymin), resolution)

    @property
    def spawn_pose(self) -> tuple[float, float, float]:
        """A free pose with >= 0.45 m clearance, nearest the centre of the largest room."""
        grid = self.free_space_grid(0.05, clearance=0.45)
        room = max(self.rooms, key=lambda r: r.area)
        iy, ix = np.nonzero(grid.free)
        if len(iy) == 0:
            raise SimError("no free spawn pose in the apartment")
        xs = grid.origin_xy[0] + (ix + 0.5) * grid.resolution
        ys = grid.origin_xy[1] + (iy + 0.5) * grid.resolution
        cx, cy = room.interior.centre
        k = int(np.argmin((xs - cx) ** 2 + (ys - cy) ** 2))
        return (float(xs[k]), float(ys[k]), 0.0)

    def sample_free_pose(self, rng: np.random.Generator, clearance: float = 0.35) -> tuple[float, float, float]:
        grid = self.free_space_grid(0.05, clearance=clearance)
        iy, ix = np.nonzero(grid.free)
        if len(iy) == 0:
            raise SimError(f"no free pose with clearance {clearance} m")
        k = int(rng.integers(len(iy)))
        x, y = grid.cell_centre(int(iy[k]), int(ix[k]))
        return (x, y, float(rng.uniform(-math.pi, math.pi)))

    def room_of(self, x: float, y: float) -> str | None:
        room = self.layout.room_at(x, y)
        return room.name if room else None

    # ---- reporting -----------------------------------------------------------------------
    def summary(self) -> dict:
        return {
            "seed": int(self.config.seed),
            "template": self.config.template,
            "area_m2": round(self.area_m2, 2),
            "bounds": [round(v, 3) for v in self.bounds],
            "rooms": [{"name": r.name, "kind": r.kind, "area_m2": round(r.area, 2), "rect": r.interior.as_list()} for r in self.rooms],
            "doors": [{"rooms": list(d.rooms), "centre": [round(v, 3) for v in d.centre], "width": round(d.hi - d.lo, 3)} for d in self.layout.doors],
            "supports": [{"id": s.id, "room": s.room, "z": round(s.z, 3)} for s in self.layout.supports],
            "furniture": [{"id": f.id, "kind": f.kind, "room": f.room, "footprint": f.footprint.as_list()} for f in self.layout.furniture],
            "objects": self.registry.to_json(),
        }


def build_apartment(config: ApartmentConfig, client_id: int | None = None) -> Apartment:
    """Build the apartment `config` describes; connects its own DIRECT client unless one is given."""
    config.validate()
    t0 = time.perf_counter()
    layout = generate_layout(config.template, int(config.seed))
    owns = client_id is None
    client = p.connect(p.DIRECT) if owns else client_id
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=client)
        p.setTimeStep(config.time_step, physicsClientId=client)
        apt = Apartment(config, layout, client, owns)
        rng = np.random.default_rng([int(config.seed), 2])
        apt._build_static(rng)
        apt._populate(rng)
    except BaseException:
        if owns:
            p.disconnect(client)
        raise
    apt.build_s = time.perf_counter() - t0
    return apt


__all__ = ["Apartment", "ApartmentConfig", "FreeSpaceGrid", "Relocation", "build_apartment", "body_aabb"]
