"""Furniture kinds built from primitives, with collision geometry the robot and the LiDAR really hit.

Local frame of a piece: footprint centred on the origin, width along x, depth along y, the back at
y = -depth/2 (placed against a wall) and the front facing +y; z up from the floor. Legs are real
boxes so a LiDAR at knee height sees them. Surfaces list where small objects may rest.
"""
from __future__ import annotations

from dataclasses import dataclass

from robot_sim.world.assets import Part


@dataclass(frozen=True)
class SurfaceSpec:
    """A horizontal support in the piece's local frame; clear_height bounds what fits on it."""

    name: str
    xmin: float
    ymin: float
    xmax: float
    ymax: float
    z: float
    clear_height: float = 1.0


@dataclass(frozen=True)
class FurnitureKind:
    name: str
    width: float
    depth: float
    height: float
    placement: str  # "wall" (back to a wall) or "centre"
    parts: tuple[Part, ...]
    surfaces: tuple[SurfaceSpec, ...] = ()


def _b(cx, cy, cz, hx, hy, hz, colour) -> Part:
    return Part("box", (hx, hy, hz), (cx, cy, cz), colour)


def _legged_top(w, d, h, top_colour, leg_colour, leg=0.05, top=0.04) -> tuple[Part, ...]:
    lx, ly, lh = w / 2 - leg, d / 2 - leg, (h - top) / 2
    legs = tuple(_b(sx * lx, sy * ly, lh, leg / 2, leg / 2, lh, leg_colour) for sx in (-1, 1) for sy in (-1, 1))
    return (_b(0, 0, h - top / 2, w / 2, d / 2, top / 2, top_colour),) + legs


def _top_surface(w, d, h, inset=0.05, clear=0.6) -> tuple[SurfaceSpec, ...]:
    return (SurfaceSpec("top", -w / 2 + inset, -d / 2 + inset, w / 2 - inset, d / 2 - inset, h, clear),)


def _bed() -> FurnitureKind:
    w, d, h = 1.6, 2.0, 0.5
    parts = (_b(0, 0, 0.2, w / 2, d / 2, 0.2, "brown"), _b(0, 0.05, 0.45, w / 2 - 0.02, d / 2 - 0.07, 0.05, "white"),
             _b(0, -d / 2 + 0.04, 0.5, w / 2, 0.04, 0.5, "brown"), _b(0, -d / 2 + 0.3, 0.55, w / 2 - 0.1, 0.18, 0.06, "white"))
    return FurnitureKind("bed", w, d, 1.0, "wall", parts, (SurfaceSpec("mattress", -0.65, 0.0, 0.65, 0.85, h, 1.0),))


def _nightstand() -> FurnitureKind:
    w, d, h = 0.45, 0.4, 0.55
    return FurnitureKind("nightstand", w, d, h, "wall", (_b(0, 0, h / 2, w / 2, d / 2, h / 2, "brown"),), _top_surface(w, d, h, 0.04))


def _wardrobe() -> FurnitureKind:
    w, d, h = 1.0, 0.6, 2.0
    return FurnitureKind("wardrobe", w, d, h, "wall", (_b(0, 0, h / 2, w / 2, d / 2, h / 2, "white"), _b(0, d / 2, 1.0, 0.005, 0.005, 0.8, "grey")))


def _desk() -> FurnitureKind:
    w, d, h = 1.2, 0.6, 0.75
    return FurnitureKind("desk", w, d, h, "wall", _legged_top(w, d, h, "white", "grey"), _top_surface(w, d, h))


def _chair() -> FurnitureKind:
    w, d = 0.45, 0.45
    parts = _legged_top(w, d, 0.46, "brown", "brown", leg=0.04, top=0.04) + (_b(0, -d / 2 + 0.02, 0.7, w / 2, 0.02, 0.22, "brown"),)
    return FurnitureKind("chair", w, d, 0.92, "wall", parts)


def _sofa() -> FurnitureKind:
    w, d, h = 2.0, 0.9, 0.85
    parts = (_b(0, 0.05, 0.21, w / 2 - 0.15, d / 2 - 0.05, 0.21, "grey"), _b(0, -d / 2 + 0.1, h / 2, w / 2, 0.1, h / 2, "grey"),
             _b(-w / 2 + 0.075, 0, 0.31, 0.075, d / 2, 0.31, "grey"), _b(w / 2 - 0.075, 0, 0.31, 0.075, d / 2, 0.31, "grey"))
    return FurnitureKind("sofa", w, d, h, "wall", parts, (SurfaceSpec("seat", -w / 2 + 0.2, -0.2, w / 2 - 0.2, d / 2 - 0.05, 0.42, 0.6),))


def _coffee_table() -> FurnitureKind:
    w, d, h = 1.0, 0.55, 0.42
    return FurnitureKind("coffee table", w, d, h, "centre", _legged_top(w, d, h, "brown", "brown"), _top_surface(w, d, h))


def _tv_stand() -> FurnitureKind:
    w, d, h = 1.4, 0.45, 0.5
    parts = (_b(0, 0, h / 2, w / 2, d / 2, h / 2, "black"), _b(0, -0.1, h + 0.36, 0.55, 0.03, 0.33, "black"),
             _b(0, -0.1, h + 0.015, 0.15, 0.08, 0.015, "grey"))
    return FurnitureKind("tv stand", w, d, 1.2, "wall", parts, (SurfaceSpec("top", -w / 2 + 0.05, 0.0, w / 2 - 0.05, d / 2 - 0.03, h, 0.6),))


def _bookshelf() -> FurnitureKind:
    w, d, h, t = 0.9, 0.35, 1.8, 0.02
    shelves = (0.05, 0.45, 0.85, 1.25)
    parts = [_b(-w / 2 + t / 2, 0, h / 2, t / 2, d / 2, h / 2, "brown"), _b(w / 2 - t / 2, 0, h / 2, t / 2, d / 2, h / 2, "brown"),
             _b(0, -d / 2 + t / 2, h / 2, w / 2, t / 2, h / 2, "brown"), _b(0, 0, h - t / 2, w / 2, d / 2, t / 2, "brown")]
    board = 0.04  # thin boards let small flat objects sink through in PyBullet's contact solver
    parts += [_b(0, 0, z - board / 2, w / 2 - t, d / 2, board / 2, "brown") for z in shelves[1:]]
    parts.insert(0, _b(0, 0, shelves[0] / 2, w / 2, d / 2, shelves[0] / 2, "brown"))
    surfaces = tuple(SurfaceSpec(f"shelf{i}", -w / 2 + 0.05, -d / 2 + 0.05, w / 2 - 0.05, d / 2 - 0.04, z, 0.36)
                     for i, z in enumerate(shelves))
    return FurnitureKind("bookshelf", w, d, h, "wall", tuple(parts), surfaces)


def _kitchen_counter() -> FurnitureKind:
    w, d, h = 1.6, 0.6, 0.9
    parts = (_b(0, -0.02, 0.43, w / 2, d / 2 - 0.02, 0.43, "white"), _b(0, 0, h - 0.02, w / 2, d / 2, 0.02, "grey"))
    return FurnitureKind("kitchen counter", w, d, h, "wall", parts, _top_surface(w, d, h))


def _fridge() -> FurnitureKind:
    w, d, h = 0.7, 0.7, 1.8
    return FurnitureKind("fridge", w, d, h, "wall", (_b(0, 0, h / 2, w / 2, d / 2, h / 2, "silver"), _b(0.25, d / 2, 1.1, 0.015, 0.015, 0.25, "grey")))


def _dining_table() -> FurnitureKind:
    w, d, h = 1.4, 0.8, 0.75
    return FurnitureKind("dining table", w, d, h, "centre", _legged_top(w, d, h, "brown", "black"), _top_surface(w, d, h))


def _sink_cabinet() -> FurnitureKind:
    w, d, h = 0.8, 0.5, 0.85
    parts = (_b(0, 0, h / 2, w / 2, d / 2, h / 2, "white"), _b(0, 0.02, h + 0.002, 0.25, 0.15, 0.002, "silver"))
    return FurnitureKind("sink cabinet", w, d, h, "wall", parts, (SurfaceSpec("top", -w / 2 + 0.04, -d / 2 + 0.04, -0.27, d / 2 - 0.04, h, 0.5),
                                                                  SurfaceSpec("top-right", 0.27, -d / 2 + 0.04, w / 2 - 0.04, d / 2 - 0.04, h, 0.5)))


def _bathtub() -> FurnitureKind:
    w, d, h = 1.6, 0.75, 0.55
    return FurnitureKind("bathtub", w, d, h, "wall", (_b(0, 0, h / 2, w / 2, d / 2, h / 2, "white"),
                                                       _b(0, 0, h + 0.001, w / 2 - 0.08, d / 2 - 0.08, 0.001, "blue")))


def _shoe_rack() -> FurnitureKind:
    w, d, h = 0.8, 0.32, 0.45
    return FurnitureKind("shoe rack", w, d, h, "wall", (_b(0, 0, h / 2, w / 2, d / 2, h / 2, "brown"),), _top_surface(w, d, h, 0.03))


def _console_table() -> FurnitureKind:
    w, d, h = 1.0, 0.35, 0.8
    return FurnitureKind("console table", w, d, h, "wall", _legged_top(w, d, h, "brown", "black", leg=0.04), _top_surface(w, d, h, 0.03))


FURNITURE: dict[str, FurnitureKind] = {k.name: k for k in (
    _bed(), _nightstand(), _wardrobe(), _desk(), _chair(), _sofa(), _coffee_table(), _tv_stand(), _bookshelf(),
    _kitchen_counter(), _fridge(), _dining_table(), _sink_cabinet(), _bathtub(), _shoe_rack(), _console_table())}

# What each room kind gets, in placement order (earlier = more important, kept if space runs out).
ROOM_FURNITURE: dict[str, tuple[str, ...]] = {
    "living": ("sofa", "tv stand", "coffee table", "bookshelf", "console table"),
    "bedroom": ("bed", "nightstand", "wardrobe", "desk", "chair"),
    "kitchen": ("kitchen counter", "fridge", "kitchen counter", "dining table", "chair", "chair"),
    "bathroom": ("sink cabinet", "bathtub"),
    "office": ("desk", "chair", "bookshelf", "bookshelf"),
    "corridor": ("shoe rack", "console table"),
    "studio": ("bed", "sofa", "tv stand", "coffee table", "desk", "chair", "bookshelf", "nightstand"),
}

# Room kinds whose object preferences a room kind borrows (a studio is living room + bedroom + office).
ROOM_OBJECT_KINDS: dict[str, tuple[str, ...]] = {"studio": ("living", "bedroom", "office")}
