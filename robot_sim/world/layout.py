"""Seeded apartment layouts: rooms, doorways, walls, furniture footprints and support surfaces.

Pure geometry (no PyBullet), so a layout can be generated, checked and drawn without a physics
client. The apartment is centred on the world origin, so half of it has negative coordinates
(which catches cell-index code that truncates instead of flooring).

Every furniture placement is checked on a 5 cm raster grown by the robot radius: all doorways
must stay connected and almost all free floor must stay in one reachable piece, so the robot can
always get everywhere it is asked to search.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from robot_sim.errors import SimError
from robot_sim.world.furniture import FURNITURE, ROOM_FURNITURE, FurnitureKind

WALL_THICKNESS = 0.06  # each room builds its own walls, so a shared wall is 0.12 m
WALL_HEIGHT = 2.5
DOOR_WIDTH = 0.9  # robot is 0.45 m wide: a 0.9 m doorway leaves 0.2 m each side
DOOR_KEEP_OUT_DEPTH = 1.0  # no furniture this far in front of a doorway
ROBOT_RADIUS = 0.25  # used only to keep layouts navigable
RASTER_RESOLUTION = 0.05
MIN_REACHABLE_FRACTION = 0.97


@dataclass(frozen=True)
class Rect:
    xmin: float
    ymin: float
    xmax: float
    ymax: float

    @property
    def width(self) -> float:
        return self.xmax - self.xmin

    @property
    def height(self) -> float:
        return self.ymax - self.ymin

    @property
    def area(self) -> float:
        return self.width * self.height

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.xmin + self.xmax) / 2, (self.ymin + self.ymax) / 2)

    def shrink(self, m: float) -> "Rect":
        return Rect(self.xmin + m, self.ymin + m, self.xmax - m, self.ymax - m)

    def expand(self, m: float) -> "Rect":
        return self.shrink(-m)

    def overlaps(self, other: "Rect") -> bool:
        return self.xmin < other.xmax and other.xmin < self.xmax and self.ymin < other.ymax and other.ymin < self.ymax

    def contains_rect(self, other: "Rect") -> bool:
        return self.xmin <= other.xmin and self.ymin <= other.ymin and other.xmax <= self.xmax and other.ymax <= self.ymax

    def contains(self, x: float, y: float) -> bool:
        return self.xmin <= x <= self.xmax and self.ymin <= y <= self.ymax

    def translate(self, dx: float, dy: float) -> "Rect":
        return Rect(self.xmin + dx, self.ymin + dy, self.xmax + dx, self.ymax + dy)

    def as_list(self) -> list[float]:
        return [round(v, 4) for v in (self.xmin, self.ymin, self.xmax, self.ymax)]


@dataclass(frozen=True)
class Room:
    name: str
    kind: str
    outer: Rect  # wall centre-lines region; walls are built inside it

    @property
    def interior(self) -> Rect:
        return self.outer.shrink(WALL_THICKNESS)

    # Convenience accessors used across the project (interior rectangle, metres).
    @property
    def xmin(self) -> float:
        return self.interior.xmin

    @property
    def ymin(self) -> float:
        return self.interior.ymin

    @property
    def xmax(self) -> float:
        return self.interior.xmax

    @property
    def ymax(self) -> float:
        return self.interior.ymax

    @property
    def area(self) -> float:
        return self.interior.area


@dataclass(frozen=True)
class Door:
    rooms: tuple[str, str]
    along: str  # "x": the wall runs along x (door spans x); "y": the wall runs along y
    line: float  # the wall line's other coordinate
    lo: float
    hi: float

    @property
    def centre(self) -> tuple[float, float]:
        mid = (self.lo + self.hi) / 2
        return (mid, self.line) if self.along == "x" else (self.line, mid)

    def keep_out(self) -> Rect:
        """Floor in front of and behind the doorway that furniture and floor objects must leave free."""
        d, m = DOOR_KEEP_OUT_DEPTH, 0.15
        if self.along == "x":
            return Rect(self.lo - m, self.line - d, self.hi + m, self.line + d)
        return Rect(self.line - d, self.lo - m, self.line + d, self.hi + m)


@dataclass(frozen=True)
class WallBox:
    room: str
    rect: Rect


@dataclass(frozen=True)
class PlacedFurniture:
    id: str
    kind: str
    room: str
    x: float
    y: float
    yaw: float  # multiple of pi/2
    footprint: Rect

    @property
    def spec(self) -> FurnitureKind:
        return FURNITURE[self.kind]


@dataclass(frozen=True)
class Support:
    """A horizontal surface where small objects may rest."""

    id: str
    room: str
    furniture_id: str | None  # None for the floor
    z: float
    rect: Rect
    clear_height: float

    @property
    def is_floor(self) -> bool:
        return self.furniture_id is None


@dataclass
class Layout:
    template: str
    seed: int
    rooms: list[Room]
    doors: list[Door]
    walls: list[WallBox] = field(default_factory=list)
    furniture: list[PlacedFurniture] = field(default_factory=list)
    supports: list[Support] = field(default_factory=list)
    raster: "NavRaster | None" = None  # what blocks the robot base (walls + furniture), for floor placement

    @property
    def bounds(self) -> Rect:
        return Rect(min(r.outer.xmin for r in self.rooms), min(r.outer.ymin for r in self.rooms),
                    max(r.outer.xmax for r in self.rooms), max(r.outer.ymax for r in self.rooms))

    @property
    def area_m2(self) -> float:
        return sum(r.outer.area for r in self.rooms)

    def room(self, name: str) -> Room:
        for r in self.rooms:
            if r.name == name:
                return r
        raise SimError(f"no room named {name!r}; rooms: {[r.name for r in self.rooms]}")

    def room_at(self, x: float, y: float) -> Room | None:
        for r in self.rooms:
            if r.outer.contains(x, y):
                return r
        return None

    def support(self, support_id: str) -> Support:
        for s in self.supports:
            if s.id == support_id:
                return s
        raise SimError(f"no support surface {support_id!r}")


# --------------------------------------------------------------------------------------------
# Templates: each returns rooms (outer rectangles, apartment corner at the origin) and door pairs.

def _studio(rng: np.random.Generator) -> tuple[list[Room], list[tuple[str, str]]]:
    w, h = rng.uniform(6.2, 8.0), rng.uniform(5.0, 6.2)
    strip = rng.uniform(2.5, 2.9)
    split = rng.uniform(0.42, 0.5) * h
    rooms = [Room("main room", "studio", Rect(0, 0, w - strip, h)),
             Room("kitchen", "kitchen", Rect(w - strip, split, w, h)),
             Room("bathroom", "bathroom", Rect(w - strip, 0, w, split))]
    return rooms, [("main room", "kitchen"), ("main room", "bathroom")]


def _two_room(rng: np.random.Generator) -> tuple[list[Room], list[tuple[str, str]]]:
    w, h = rng.uniform(8.5, 10.5), rng.uniform(6.2, 7.4)
    a = rng.uniform(0.5, 0.58) * w
    c = rng.uniform(0.45, 0.55) * h
    rooms = [Room("living room", "living", Rect(0, 0, a, h)),
             Room("bedroom", "bedroom", Rect(a, c, w, h)),
             Room("kitchen", "kitchen", Rect(a, 0, w, c))]
    return rooms, [("living room", "bedroom"), ("living room", "kitchen")]


def _corridor(rng: np.random.Generator) -> tuple[list[Room], list[tuple[str, str]]]:
    w = rng.uniform(9.5, 12.5)
    h = min(rng.uniform(7.4, 9.4), 118.0 / w)
    cw = rng.uniform(1.35, 1.6)
    y0 = rng.uniform(0.42, 0.5) * h - cw / 2
    xb = rng.uniform(0.42, 0.58) * w
    xt = rng.uniform(0.45, 0.62) * w
    rooms = [Room("corridor", "corridor", Rect(0, y0, w, y0 + cw)),
             Room("bedroom", "bedroom", Rect(0, 0, xb, y0)),
             Room("kitchen", "kitchen", Rect(xb, 0, w, y0)),
             Room("living room", "living", Rect(0, y0 + cw, xt, h)),
             Room("office", "office", Rect(xt, y0 + cw, w, h))]
    return rooms, [("corridor", r.name) for r in rooms[1:]]


TEMPLATES = {"studio": _studio, "two_room": _two_room, "corridor": _corridor}


# --------------------------------------------------------------------------------------------

def _shared_boundary(a: Rect, b: Rect) -> tuple[str, float, float, float] | None:
    """The segment two touching rectangles share: (along, line, lo, hi), or None."""
    eps = 1e-6
    if abs(a.xmax - b.xmin) < eps or abs(b.xmax - a.xmin) < eps:
        line = a.xmax if abs(a.xmax - b.xmin) < eps else a.xmin
        lo, hi = max(a.ymin, b.ymin), min(a.ymax, b.ymax)
        return ("y", line, lo, hi) if hi - lo > eps else None
    if abs(a.ymax - b.ymin) < eps or abs(b.ymax - a.ymin) < eps:
        line = a.ymax if abs(a.ymax - b.ymin) < eps else a.ymin
        lo, hi = max(a.xmin, b.xmin), min(a.xmax, b.xmax)
        return ("x", line, lo, hi) if hi - lo > eps else None
    return None


def _place_doors(rooms: list[Room], pairs: list[tuple[str, str]], rng: np.random.Generator) -> list[Door]:
    by_name = {r.name: r for r in rooms}
    doors = []
    for a, b in pairs:
        shared = _shared_boundary(by_name[a].outer, by_name[b].outer)
        if shared is None:
            raise SimError(f"template error: rooms {a!r} and {b!r} do not touch")
        along, line, lo, hi = shared
        margin = WALL_THICKNESS + 0.35
        if hi - lo < DOOR_WIDTH + 2 * margin:
            raise SimError(f"template error: wall between {a!r} and {b!r} is too short for a door")
        c = rng.uniform(lo + margin + DOOR_WIDTH / 2, hi - margin - DOOR_WIDTH / 2)
        doors.append(Door((a, b), along, line, c - DOOR_WIDTH / 2, c + DOOR_WIDTH / 2))
    return doors


def _subtract(lo: float, hi: float, cuts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    pieces = [(lo, hi)]
    for c_lo, c_hi in cuts:
        nxt = []
        for p_lo, p_hi in pieces:
            if c_hi <= p_lo or c_lo >= p_hi:
                nxt.append((p_lo, p_hi))
                continue
            if c_lo > p_lo:
                nxt.append((p_lo, c_lo))
            if c_hi < p_hi:
                nxt.append((c_hi, p_hi))
        pieces = nxt
    return [(a, b) for a, b in pieces if b - a > 1e-4]


def _build_walls(rooms: list[Room], doors: list[Door]) -> list[WallBox]:
    t = WALL_THICKNESS
    walls = []
    for r in rooms:
        o = r.outer
        sides = [("x", o.ymin, o.xmin, o.xmax, lambda a, b, o=o: Rect(a, o.ymin, b, o.ymin + t)),
                 ("x", o.ymax, o.xmin, o.xmax, lambda a, b, o=o: Rect(a, o.ymax - t, b, o.ymax)),
                 ("y", o.xmin, o.ymin + t, o.ymax - t, lambda a, b, o=o: Rect(o.xmin, a, o.xmin + t, b)),
                 ("y", o.xmax, o.ymin + t, o.ymax - t, lambda a, b, o=o: Rect(o.xmax - t, a, o.xmax, b))]
        for along, line, lo, hi, make in sides:
            cuts = [(d.lo, d.hi) for d in doors if r.name in d.rooms and d.along == along and abs(d.line - line) < 1e-6]
            walls.extend(WallBox(r.name, make(a, b)) for a, b in _subtract(lo, hi, cuts))
    return walls


def _disk_structure(radius: float, resolution: float) -> np.ndarray:
    r = int(math.ceil(radius / resolution))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return (xx ** 2 + yy ** 2) * resolution ** 2 <= radius ** 2


class NavRaster:
    """5 cm raster of what blocks the robot base, for keeping layouts navigable."""

    def __init__(self, bounds: Rect, resolution: float = RASTER_RESOLUTION):
        self.res = resolution
        self.x0, self.y0 = bounds.xmin, bounds.ymin
        self.nx = int(math.ceil(bounds.width / resolution))
        self.ny = int(math.ceil(bounds.height / resolution))
        self.blocked = np.zeros((self.ny, self.nx), dtype=bool)
        self._disk = _disk_structure(ROBOT_RADIUS, resolution)

    def _slices(self, rect: Rect) -> tuple[slice, slice]:
        ix0 = max(0, int(math.floor((rect.xmin - self.x0) / self.res)))
        ix1 = min(self.nx, int(math.ceil((rect.xmax - self.x0) / self.res)))
        iy0 = max(0, int(math.floor((rect.ymin - self.y0) / self.res)))
        iy1 = min(self.ny, int(math.ceil((rect.ymax - self.y0) / self.res)))
        return slice(iy0, max(iy0, iy1)), slice(ix0, max(ix0, ix1))

    def mark(self, rect: Rect) -> None:
        self.blocked[self._slices(rect)] = True

    def copy(self) -> "NavRaster":
        other = object.__new__(NavRaster)
        other.__dict__.update(self.__dict__)
        other.blocked = self.blocked.copy()
        return other

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return int((y - self.y0) / self.res), int((x - self.x0) / self.res)

    def free_for_robot(self, clearance_m: float = ROBOT_RADIUS) -> np.ndarray:
        disk = self._disk if clearance_m == ROBOT_RADIUS else _disk_structure(clearance_m, self.res)
        return ~ndimage.binary_dilation(self.blocked, structure=disk)

    def navigable(self, targets: list[tuple[float, float]]) -> bool:
        """All targets in one component that holds nearly all of the robot's free floor."""
        free = self.free_for_robot()
        labels, n = ndimage.label(free)
        if n == 0:
            return False
        ids = set()
        for x, y in targets:
            iy, ix = self.cell(x, y)
            if not (0 <= iy < self.ny and 0 <= ix < self.nx) or labels[iy, ix] == 0:
                return False
            ids.add(labels[iy, ix])
        if len(ids) != 1:
            return False
        main = ids.pop()
        return np.count_nonzero(labels == main) >= MIN_REACHABLE_FRACTION * np.count_nonzero(free)


def splits_free_floor(free_before: np.ndarray, free_after: np.ndarray, min_piece_cells: int) -> bool:
    """Whether a new obstacle cut some piece of free floor in two (pieces under min_piece_cells aside).

    Relative to the floor before, so rooms that a wide clearance already separates at their doors
    do not count against a placement.
    """
    before, _ = ndimage.label(free_before)
    after, n = ndimage.label(free_after)
    if n < 2:
        return False
    sizes = np.bincount(after.ravel(), minlength=n + 1)
    owner = ndimage.labeled_comprehension(before, after, np.arange(1, n + 1), lambda v: v[0], int, 0)
    big = sizes[1:] >= min_piece_cells
    owners = owner[big]
    return len(owners) != len(set(owners.tolist()))


def _rotated_footprint(kind: FurnitureKind, x: float, y: float, yaw: float) -> Rect:
    quarter = int(round(yaw / (math.pi / 2))) % 2
    hw, hd = (kind.width / 2, kind.depth / 2) if quarter == 0 else (kind.depth / 2, kind.width / 2)
    return Rect(x - hw, y - hd, x + hw, y + hd)


def local_to_world(x: float, y: float, yaw: float, lx: float, ly: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return x + c * lx - s * ly, y + s * lx + c * ly


def _surface_rect(f: PlacedFurniture, s) -> Rect:
    corners = [local_to_world(f.x, f.y, f.yaw, lx, ly) for lx in (s.xmin, s.xmax) for ly in (s.ymin, s.ymax)]
    xs, ys = zip(*corners)
    return Rect(min(xs), min(ys), max(xs), max(ys))


def door_probe_points(doors: list[Door]) -> list[tuple[float, float]]:
    """Points just either side of every doorway: all must stay mutually reachable."""
    pts = []
    for d in doors:
        cx, cy = d.centre
        off = 0.45
        pts += [(cx, cy - off), (cx, cy + off)] if d.along == "x" else [(cx - off, cy), (cx + off, cy)]
    return pts


def _wall_pose(room: Room, kind: FurnitureKind, rng: np.random.Generator) -> tuple[float, float, float]:
    inner = room.interior
    side = int(rng.integers(4))
    gap = 0.02
    if side in (0, 1):  # south / north wall: piece spans x
        yaw = 0.0 if side == 0 else math.pi
        lo, hi = inner.xmin + kind.width / 2 + gap, inner.xmax - kind.width / 2 - gap
        if hi < lo:
            raise _NoRoom
        x = rng.uniform(lo, hi)
        y = inner.ymin + kind.depth / 2 + gap if side == 0 else inner.ymax - kind.depth / 2 - gap
    else:  # west / east wall: piece spans y
        yaw = -math.pi / 2 if side == 2 else math.pi / 2
        lo, hi = inner.ymin + kind.width / 2 + gap, inner.ymax - kind.width / 2 - gap
        if hi < lo:
            raise _NoRoom
        y = rng.uniform(lo, hi)
        x = inner.xmin + kind.depth / 2 + gap if side == 2 else inner.xmax - kind.depth / 2 - gap
    return x, y, yaw


def _centre_pose(room: Room, kind: FurnitureKind, rng: np.random.Generator) -> tuple[float, float, float]:
    inner = room.interior.shrink(0.7)
    yaw = float(rng.choice([0.0, math.pi / 2]))
    fp = _rotated_footprint(kind, 0, 0, yaw)
    lo_x, hi_x = inner.xmin - fp.xmin, inner.xmax - fp.xmax
    lo_y, hi_y = inner.ymin - fp.ymin, inner.ymax - fp.ymax
    if hi_x < lo_x or hi_y < lo_y:
        raise _NoRoom
    return rng.uniform(lo_x, hi_x), rng.uniform(lo_y, hi_y), yaw


def _chair_pose(table: PlacedFurniture, rng: np.random.Generator) -> tuple[float, float, float]:
    """A chair pulled up to a table: in front of a desk, or at a long side of a dining table."""
    spec = table.spec
    ly = spec.depth / 2 + 0.15
    if table.kind == "dining table" and rng.random() < 0.5:
        ly = -ly
    lx = rng.uniform(-spec.width / 4, spec.width / 4)
    x, y = local_to_world(table.x, table.y, table.yaw, lx, ly)
    yaw = table.yaw + (math.pi if ly > 0 else 0.0)  # the chair's front faces the table
    return x, y, math.atan2(math.sin(yaw), math.cos(yaw))


class _NoRoom(Exception):
    """This piece does not fit the sampled wall or region; try another pose."""


def generate_layout(template: str, seed: int, furnish: bool = True) -> Layout:
    if template not in TEMPLATES:
        raise SimError(f"unknown template {template!r}; valid: {sorted(TEMPLATES)}")
    rng = np.random.default_rng([seed, 1])
    rooms, pairs = TEMPLATES[template](rng)
    # Centre on the origin so half of every apartment has negative coordinates.
    ox = max(r.outer.xmax for r in rooms) / 2
    oy = max(r.outer.ymax for r in rooms) / 2
    rooms = [Room(r.name, r.kind, r.outer.translate(-ox, -oy)) for r in rooms]
    doors = _place_doors(rooms, pairs, rng)
    layout = Layout(template, seed, rooms, doors, _build_walls(rooms, doors))
    raster = NavRaster(layout.bounds)
    for wall in layout.walls:
        raster.mark(wall.rect)
    if furnish:
        _furnish(layout, raster, rng)
    layout.supports.extend(Support(f"{r.name}/floor", r.name, None, 0.0, r.interior.shrink(0.05), 2.0) for r in rooms)
    layout.raster = raster
    return layout


def _furnish(layout: Layout, raster: NavRaster, rng: np.random.Generator) -> None:
    keep_outs = [d.keep_out() for d in layout.doors]
    targets = door_probe_points(layout.doors)
    counts: dict[str, int] = {}
    for room in layout.rooms:
        last_table: PlacedFurniture | None = None
        for kind_name in ROOM_FURNITURE[room.kind]:
            kind = FURNITURE[kind_name]
            for _attempt in range(25):
                try:
                    if kind_name == "chair" and last_table is not None:
                        x, y, yaw = _chair_pose(last_table, rng)
                    elif kind.placement == "centre":
                        x, y, yaw = _centre_pose(room, kind, rng)
                    else:
                        x, y, yaw = _wall_pose(room, kind, rng)
                except _NoRoom:
                    continue
                fp = _rotated_footprint(kind, x, y, yaw)
                if not room.interior.contains_rect(fp):
                    continue
                pad = 0.0 if kind_name == "chair" else 0.08
                attached_to = last_table if kind_name == "chair" else None
                if any(fp.expand(pad).overlaps(f.footprint) for f in layout.furniture
                       if f.room == room.name and f is not attached_to):
                    continue
                if any(fp.overlaps(k) for k in keep_outs):
                    continue
                trial = raster.copy()
                trial.mark(fp)
                if not trial.navigable(targets):
                    continue
                counts[kind_name] = counts.get(kind_name, 0) + 1
                placed = PlacedFurniture(f"{kind_name.replace(' ', '_')}_{counts[kind_name]}", kind_name, room.name,
                                         float(x), float(y), float(yaw), fp)
                layout.furniture.append(placed)
                raster.blocked = trial.blocked
                if kind_name in ("desk", "dining table"):
                    last_table = placed
                for s in kind.surfaces:
                    layout.supports.append(Support(f"{placed.id}/{s.name}", room.name, placed.id, s.z,
                                                   _surface_rect(placed, s), s.clear_height))
                break
