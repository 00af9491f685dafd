"""Labelled crops rendered from seeded apartments, for training and validating the image head.

Seeds are split once, here: training seeds, validation seeds and benchmark seeds never overlap.
Some meshes are held out of training entirely (NOVEL_MESH_VARIANTS) so that the benchmark's
novel_mesh_top1 measures generalisation to unseen shapes of known categories. Labels come from
the simulator's instance image: ground truth used for training and scoring only.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np
import pybullet as pb

from robot_sim.errors import SimError
from robot_sim.world import ApartmentConfig, build_apartment
from robot_sim.world import assets
from robot_sim.world.apartment import Apartment
from robot_sim.world.assets import COLOURS, PROCEDURAL_LICENCE, Part, Variant
from scenarios.encoder_texts import BACKGROUND
from scenarios.sim_views import NO_BODY, Lighting, SimView, ViewConfig, camera_pose, furniture_bodies, render_view, sample_pose, template_for_seed

TRAIN_SEEDS = tuple(range(100, 164))
VALIDATION_SEEDS = tuple(range(900, 906))
BENCH_SEEDS = tuple(range(0, 40))
# Benchmark seeds that settings were chosen on (sessions 3-24), so never part of a reported figure.
TUNING_BENCH_SEEDS = tuple(range(4, 20))
# The reported retrieval figures: seeds 0-3 (the only reported block until session 25) and 20-35,
# never used to choose anything. Four flats gave ~130 text and ~90 image queries, a standard
# error of 3-5 points: too coarse to tell a 0.87 from a 0.90.
REPORTED_BENCH_SEEDS = (0, 1, 2, 3) + tuple(range(20, 36))
assert not (set(TRAIN_SEEDS) & set(VALIDATION_SEEDS)) and not (set(TRAIN_SEEDS) | set(VALIDATION_SEEDS)) & set(BENCH_SEEDS)
assert set(REPORTED_BENCH_SEEDS) <= set(BENCH_SEEDS) and not set(REPORTED_BENCH_SEEDS) & set(TUNING_BENCH_SEEDS)

# (category, variant): one mesh of every category that has two distinct meshes.
NOVEL_MESH_VARIANTS = frozenset({("mug", "pybullet-white"), ("bottle", "yellow"), ("spray bottle", "white"),
                                 ("can", "blue"), ("cereal box", "white")})

SPLIT_TRAIN, SPLIT_SEEN, SPLIT_NOVEL = 0, 1, 2


@dataclass(frozen=True)
class CropDataConfig:
    views_per_apartment: int = 30
    targeted_fraction: float = 0.6  # views aimed at an object: closer, bigger crops, like fine search
    min_object_px: int = 30
    min_furniture_px: int = 400
    furniture_per_view: int = 2
    background_per_view: int = 3
    # Two differently jittered and augmented crops per object and view: rendering a view costs
    # ~30x more than one more crop's backbone pass.
    max_crops_per_object_view: int = 2
    # The share of crops cut from the view's colour detail image (the same box at detail_scale x
    # the pixels), as the pipeline's perception.detail_crops cuts them; 0 = plain crops only.
    # A share, not every crop: "average" encodes both crops of each mask, so the head sees both.
    detail_fraction: float = 0.0
    detail_scale: int = 2

    def __post_init__(self) -> None:
        if not 0.0 <= self.detail_fraction <= 1.0:
            raise ValueError(f"CropDataConfig.detail_fraction must be in [0, 1], got {self.detail_fraction}")
        if self.detail_scale < 2:
            raise ValueError(f"CropDataConfig.detail_scale must be >= 2, got {self.detail_scale}")

    @property
    def render_scale(self) -> int:
        """The detail scale views are rendered with (1: none)."""
        return self.detail_scale if self.detail_fraction > 0 else 1


@dataclass(frozen=True)
class AugmentConfig:
    """A second, training-only pass over training apartments (its own views and rng), in which
    trained objects are recoloured and procedural shapes of the categories whose second mesh is
    held out are added. The world code is untouched: a seed's apartment and registry stay what
    the tests and the closed loop see; the changes live only in this pass's own simulation."""
    views_per_apartment: int = 20
    targeted_fraction: float = 0.8
    recolour_prob: float = 0.5  # per object: a random library colour (the label follows)
    procedural_objects: int = 10  # cylinders / boxes of held-out-mesh categories per apartment


@dataclass
class CropSet:
    crops: list[np.ndarray]
    category: list[str]
    colour: list[str | None]
    variant: list[str]
    split: list[int]
    seed: list[int]

    @staticmethod
    def empty() -> "CropSet":
        return CropSet([], [], [], [], [], [])

    def add(self, crop: np.ndarray, category: str, colour: str | None, variant: str, split: int, seed: int) -> None:
        self.crops.append(crop)
        self.category.append(category)
        self.colour.append(colour)
        self.variant.append(variant)
        self.split.append(split)
        self.seed.append(seed)

    def __len__(self) -> int:
        return len(self.crops)


def cut(view: SimView, box: tuple[int, int, int, int], rng: np.random.Generator, detail_fraction: float) -> np.ndarray:
    """The box's pixels, from the view's detail image with probability detail_fraction (rng is
    the pass's own choice stream, so its views and boxes are those of the plain pass)."""
    x0, y0, x1, y1 = box
    if view.rgb_detail is not None and detail_fraction > 0 and rng.random() < detail_fraction:
        s = view.detail_scale
        return np.ascontiguousarray(view.rgb_detail[s * y0:s * y1, s * x0:s * x1])
    return np.ascontiguousarray(view.rgb[y0:y1, x0:x1])


def jittered_box(bbox: tuple[int, int, int, int], shape: tuple[int, int], rng: np.random.Generator) -> tuple[int, int, int, int]:
    """A box around the instance as an imperfect mask would give it: sides moved by -10..+25 %."""
    x0, y0, x1, y1 = bbox
    w, h = x1 - x0, y1 - y0
    d = rng.uniform(-0.1, 0.25, 4) * np.array([w, h, w, h])
    nx0, ny0 = int(math.floor(x0 - d[0])), int(math.floor(y0 - d[1]))
    nx1, ny1 = int(math.ceil(x1 + d[2])), int(math.ceil(y1 + d[3]))
    nx0, ny0 = max(0, nx0), max(0, ny0)
    nx1, ny1 = min(shape[1], max(nx1, nx0 + 2)), min(shape[0], max(ny1, ny0 + 2))
    return nx0, ny0, nx1, ny1


def augment(crop: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Photometric and resolution changes the renderer's lighting does not cover."""
    out = crop.astype(np.float32)
    out = out * rng.uniform(0.75, 1.25) + rng.uniform(-20, 20)
    out += rng.normal(0.0, rng.uniform(0.0, 6.0), out.shape)
    out = np.clip(out, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:
        out = out[:, ::-1]
    h, w = out.shape[:2]
    if rng.random() < 0.3 and min(h, w) >= 8:
        f = rng.uniform(0.4, 0.8)
        small = cv2.resize(out, (max(2, int(w * f)), max(2, int(h * f))), interpolation=cv2.INTER_AREA)
        out = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.ascontiguousarray(out)


def instance_boxes(body_ids: np.ndarray) -> dict[int, tuple[int, tuple[int, int, int, int]]]:
    """body id -> (pixel count, [x0, y0, x1, y1)) for every body in the instance image."""
    out = {}
    flat = body_ids.ravel()
    ids, counts = np.unique(flat[flat != NO_BODY], return_counts=True)
    for body, count in zip(ids.tolist(), counts.tolist()):
        ys, xs = np.nonzero(body_ids == body)
        out[body] = (count, (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1))
    return out


def _background_box(view: SimView, structure: np.ndarray, rng: np.random.Generator) -> tuple[int, int, int, int] | None:
    h, w = structure.shape
    for _ in range(10):
        bw, bh = int(rng.integers(16, 140)), int(rng.integers(16, 100))
        x0, y0 = int(rng.integers(0, w - bw)), int(rng.integers(0, h - bh))
        if structure[y0:y0 + bh, x0:x0 + bw].mean() >= 0.85:
            return x0, y0, x0 + bw, y0 + bh
    return None


def views_of(apt: Apartment, rng: np.random.Generator, n_views: int, targeted_fraction: float, view_cfg: ViewConfig,
             random_pitch: bool = True, detail_scale: int = 1):
    grid = apt.free_space_grid(0.05, clearance=0.35)
    targets = [np.array(o.position) for o in apt.registry]
    for i in range(n_views):
        targeted = rng.random() < targeted_fraction
        x, y, yaw = sample_pose(apt, rng, grid, targets if targeted else None)
        pitch = float(rng.uniform(5.0, 35.0)) if (targeted and random_pitch) else None
        yield render_view(apt.client, camera_pose(x, y, yaw, view_cfg, pitch), view_cfg, Lighting.random(rng), detail_scale)


def _p(shape: str, size: tuple, z: float, colour: str, x: float = 0.0, y: float = 0.0, euler=(0.0, 0.0, 0.0)) -> Part:
    return Part(shape, tuple(float(v) for v in size), (float(x), float(y), float(z)), colour, euler)


def procedural_variant(category: str, rng: np.random.Generator) -> Variant:
    """A random primitive-built stand-in for a category whose held-out mesh training never sees:
    varied proportions and colours, so the head learns the category's shape class and colour
    words rather than the one trained mesh's look. Training-only; never in the asset library."""
    names = list(COLOURS)
    colour = names[int(rng.integers(len(names)))]
    other = names[int(rng.integers(len(names)))]
    u = rng.uniform
    if category == "can":
        r, h = u(0.03, 0.055), u(0.07, 0.17)
        parts = [_p("cylinder", (r, h), h / 2, colour)]
        if rng.random() < 0.6:
            parts.append(_p("cylinder", (r * 1.01, 0.006), h - 0.003, "silver" if rng.random() < 0.7 else other))
        if rng.random() < 0.5:
            parts.append(_p("cylinder", (r * 1.005, h * u(0.3, 0.6)), h / 2, other))
    elif category == "bottle":
        h = u(0.14, 0.26)
        body_h = h * u(0.6, 0.75)
        if rng.random() < 0.6:
            r = u(0.025, 0.045)
            parts = [_p("cylinder", (r, body_h), body_h / 2, colour)]
        else:
            hx, hy = u(0.02, 0.045), u(0.015, 0.03)
            r = min(hx, hy)
            parts = [_p("box", (hx, hy, body_h / 2), body_h / 2, colour)]
        neck_h = h - body_h
        parts.append(_p("cylinder", (r * u(0.35, 0.6), neck_h), body_h + neck_h / 2, colour if rng.random() < 0.6 else other))
        parts.append(_p("cylinder", (r * u(0.4, 0.65), 0.02), h + 0.01, other))
    elif category == "spray bottle":
        h = u(0.18, 0.28)
        body_h = h * u(0.6, 0.75)
        hx, hy = u(0.03, 0.055), u(0.02, 0.035)
        parts = [_p("box", (hx, hy, body_h / 2), body_h / 2, colour) if rng.random() < 0.6
                 else _p("cylinder", (u(0.03, 0.045), body_h), body_h / 2, colour)]
        head = other if rng.random() < 0.7 else colour
        neck_h = h - body_h
        parts.append(_p("cylinder", (0.012, neck_h), body_h + neck_h / 2, head))
        parts.append(_p("box", (u(0.025, 0.04), 0.012, 0.015), h, head, x=u(0.005, 0.02)))
        parts.append(_p("box", (0.006, 0.008, u(0.02, 0.035)), h - 0.03, head, x=u(0.015, 0.03)))
    elif category == "mug":
        r, h = u(0.033, 0.05), u(0.07, 0.11)
        parts = [_p("cylinder", (r, h), h / 2, colour),
                 _p("cylinder", (r * 0.85, 0.003), h + 0.0005, "black" if rng.random() < 0.5 else "brown"),
                 _p("box", (0.006, 0.006, h * 0.32), h * 0.5, colour, x=r + 0.018),
                 _p("box", (0.012, 0.006, 0.005), h * 0.82, colour, x=r + 0.008),
                 _p("box", (0.012, 0.006, 0.005), h * 0.18, colour, x=r + 0.008)]
    elif category == "cereal box":
        hx, hy, hz = u(0.015, 0.04), u(0.05, 0.1), u(0.06, 0.15)
        parts = [_p("box", (hx, hy, hz), hz, colour)]
        if rng.random() < 0.7:
            parts.append(_p("box", (hx * 1.02, hy * u(0.5, 0.8), hz * u(0.3, 0.6)), hz * u(0.8, 1.2), other))
    else:
        raise ValueError(f"no procedural stand-in for {category!r}")
    return Variant(name="procedural", colour=colour, licence=PROCEDURAL_LICENCE, parts=tuple(parts))


PROCEDURAL_CATEGORIES = tuple(sorted({c for c, _ in NOVEL_MESH_VARIANTS}))


def add_procedural_objects(apt: Apartment, n: int, rng: np.random.Generator) -> None:
    """Put n procedural stand-ins into this (training) simulation, registered like library objects."""
    for _ in range(n):
        name = PROCEDURAL_CATEGORIES[int(rng.integers(len(PROCEDURAL_CATEGORIES)))]
        var = procedural_variant(name, rng)
        cat = dataclasses.replace(assets.category(name), variants=(var,))
        supports = apt._compatible_supports(cat, None)
        oid = apt._spawn(cat, var, supports, rng) if supports else None
        if oid is None:
            continue
        apt._settle()
        if not apt._resting_ok(oid):
            pb.removeBody(apt._placed.pop(oid).body, physicsClientId=apt.client)
            continue
        apt.registry.add(apt._record(oid))
    apt._refresh_all()


def recolour_objects(apt: Apartment, prob: float, rng: np.random.Generator) -> dict[int, str]:
    """Give some objects a random library colour (parts in the variant's own colour change; a
    book's pages or a shoe's sole keep theirs). Textured meshes keep their look. body -> colour."""
    out = {}
    names = list(COLOURS)
    for oid, pl in sorted(apt._placed.items()):
        var = pl.variant
        if var.keep_texture or rng.random() >= prob:
            continue
        colour = names[int(rng.integers(len(names)))]
        rgba = list(COLOURS[colour])
        if var.mesh is not None:
            pb.changeVisualShape(pl.body, -1, rgbaColor=rgba, physicsClientId=apt.client)
        else:
            for link, part in enumerate(var.parts, start=-1):
                if part.colour == var.colour:
                    pb.changeVisualShape(pl.body, link, rgbaColor=rgba, physicsClientId=apt.client)
        out[pl.body] = colour
    return out


def crops_from_apartment(seed: int, config: CropDataConfig, out: CropSet, training: bool,
                         view_cfg: ViewConfig = ViewConfig(), augment_cfg: AugmentConfig | None = None) -> None:
    rng = np.random.default_rng([seed, 77] if augment_cfg is None else [seed, 78])
    if augment_cfg is not None and not training:
        raise ValueError("the augmented pass is for training apartments only")
    n_views, targeted = config.views_per_apartment, config.targeted_fraction
    with build_apartment(ApartmentConfig(seed=seed, template=template_for_seed(seed))) as apt:
        recoloured: dict[int, str] = {}
        if not training:
            add_novel_mesh_objects(apt)
        elif augment_cfg is not None:
            recoloured = recolour_objects(apt, augment_cfg.recolour_prob, rng)
            add_procedural_objects(apt, augment_cfg.procedural_objects, rng)
            n_views, targeted = augment_cfg.views_per_apartment, augment_cfg.targeted_fraction
        records = {o.body_id: o for o in apt.registry}
        furniture = furniture_bodies(apt)
        structural = set(apt.static_body_ids) - set(furniture)
        frac, pick = config.detail_fraction, np.random.default_rng([seed, 83 if augment_cfg is None else 84])
        for view in views_of(apt, rng, n_views, targeted, view_cfg, detail_scale=config.render_scale):
            boxes = instance_boxes(view.body_ids)
            for body, (count, bbox) in boxes.items():
                rec = records.get(body)
                if rec is None or count < config.min_object_px:
                    continue
                novel = (rec.category, rec.variant) in NOVEL_MESH_VARIANTS
                if training and novel:
                    continue  # held out of training entirely
                split = SPLIT_TRAIN if training else (SPLIT_NOVEL if novel else SPLIT_SEEN)
                for _ in range(config.max_crops_per_object_view if training else 1):
                    box = jittered_box(bbox, view.body_ids.shape, rng) if training else bbox
                    crop = cut(view, box, pick, frac)
                    out.add(augment(crop, rng) if training else crop, rec.category,
                            recoloured.get(body, rec.colour), rec.variant, split, seed)
            big = [(b, bb) for b, (c, bb) in boxes.items() if b in furniture and c >= config.min_furniture_px]
            for k in rng.permutation(len(big))[: config.furniture_per_view]:
                body, bbox = big[int(k)]
                crop = cut(view, jittered_box(bbox, view.body_ids.shape, rng), pick, frac)
                out.add(augment(crop, rng) if training else crop,
                        furniture[body], None, "furniture", SPLIT_TRAIN if training else SPLIT_SEEN, seed)
            structure = np.isin(view.body_ids, list(structural)) | (view.body_ids == NO_BODY)
            for _ in range(config.background_per_view):
                box = _background_box(view, structure, rng)
                if box is not None:
                    out.add(augment(cut(view, box, pick, frac), rng), BACKGROUND, None, BACKGROUND,
                            SPLIT_TRAIN if training else SPLIT_SEEN, seed)


# How a mask pass sees a rendered view: [(masks, their crops)], one entry per look (e.g. the
# clean render and the same render through the robot's sensor model).
MaskLooks = Callable[[SimView], list[tuple[np.ndarray, list[np.ndarray]]]]


def crops_from_pipeline_masks(seed: int, n_views: int, out: CropSet, augment_cfg: AugmentConfig, looks: MaskLooks,
                              view_cfg: ViewConfig = ViewConfig(), min_majority: float = 0.5, detail_scale: int = 1) -> None:
    """Training crops cut the way the pipeline cuts them: each of its own masks on a training view,
    labelled by the instance holding >= min_majority of the mask (an object, a furniture piece,
    or walls/floor as background). Masks with no such majority are not used. The scene gets the
    augmented pass's recolouring and procedural objects."""
    rng = np.random.default_rng([seed, 79])
    with build_apartment(ApartmentConfig(seed=seed, template=template_for_seed(seed))) as apt:
        recoloured = recolour_objects(apt, augment_cfg.recolour_prob, rng)
        add_procedural_objects(apt, augment_cfg.procedural_objects, rng)
        records = {o.body_id: o for o in apt.registry}
        furniture = furniture_bodies(apt)
        for view in views_of(apt, rng, n_views, augment_cfg.targeted_fraction, view_cfg, detail_scale=detail_scale):
            for masks, crops in looks(view):
                for m, crop in zip(masks, crops):
                    ids, counts = np.unique(view.body_ids[m], return_counts=True)
                    k = int(np.argmax(counts))
                    if counts[k] < min_majority * counts.sum():
                        continue
                    body = int(ids[k])
                    rec = records.get(body)
                    if rec is not None:
                        if (rec.category, rec.variant) in NOVEL_MESH_VARIANTS:
                            continue
                        out.add(augment(crop, rng), rec.category, recoloured.get(body, rec.colour), rec.variant, SPLIT_TRAIN, seed)
                    elif body in furniture:
                        out.add(augment(crop, rng), furniture[body], None, "furniture", SPLIT_TRAIN, seed)
                    else:
                        out.add(augment(crop, rng), BACKGROUND, None, BACKGROUND, SPLIT_TRAIN, seed)


def add_novel_mesh_objects(apt: Apartment) -> list[str]:
    """Put every held-out mesh into a held-out apartment, so each benchmark/validation world
    contains the shapes training never saw (random population alone rarely picks them)."""
    added = []
    for k, (category, variant) in enumerate(sorted(NOVEL_MESH_VARIANTS)):
        try:
            added.append(apt.add_object(category, variant, seed=k).id)
        except SimError:
            continue  # no free spot on a compatible support in this layout; the others still come
    return added
