"""Perception benchmarks (paper section IV-D on our own renders): class-agnostic AP@50 against the
simulator's instance masks, text / paraphrase / reference-image / novel-mesh mask retrieval, FPS.

Frames are rendered from benchmark seeds that training never used (scenarios.encoder_data), from
the robot's camera height and pitch, and every held-out mesh is added to each apartment. The
instance image is used for scoring only; the pipeline sees RGB-D + pose.

Retrieval, per frame and per visible target object: the frame's masks are ranked by
<f(mask), t(query)>; a rank is a hit when that mask covers >= 0.5 of the area of an object that
answers the query (the issue's definition; same category and colour for "a {colour} {category}",
same category for a paraphrase, same category and variant for a reference image). The `*_strict`
figures also need >= 0.5 of the mask to lie on that object (a mask of the whole table with the
mug on it is then no hit).
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass, field, replace

import numpy as np

from falh.config import EMBEDDED_PERCEPTION, PerceptionConfig
from falh.localize import Query, encode_query
from falh.perception import TEXT_ENCODERS
from falh.perception.pipeline import PerceptionPipeline
from falh.perception.process import PerceptionProcess
from robot_sim.robot.camera import D435iCamera, D435iConfig
from robot_sim.world import ApartmentConfig, build_apartment
from scenarios.bench_queries import PARAPHRASES
from scenarios.encoder_data import (BENCH_SEEDS, NOVEL_MESH_VARIANTS, REPORTED_BENCH_SEEDS, TUNING_BENCH_SEEDS,
                                    add_novel_mesh_objects, instance_boxes, views_of)
from scenarios.encoder_texts import training_texts
from scenarios.sim_views import ViewConfig, template_for_seed

COVER = 0.5
TARGETS = {"top1": 0.70, "top3": 0.90, "paraphrase_top1": 0.60, "image_top1": 0.70, "novel_mesh_top1": 0.60,
           "ap50": 0.50, "fps": 5.0}


@dataclass(frozen=True)
class BenchConfig:
    # Apartment seeds rendered. The reported figures use REPORTED_BENCH_SEEDS; settings are chosen
    # on TUNING_BENCH_SEEDS (e.g. seeds=tuple(range(4, 12))), so the reported seeds stay unseen.
    seeds: tuple[int, ...] = REPORTED_BENCH_SEEDS
    views_per_apartment: int = 12
    targeted_fraction: float = 0.75
    min_target_px: int = 100  # targets smaller than a 10x10 patch are not asked for
    min_gt_px: int = 64  # = PerceptionConfig.min_mask_area_px: smaller instances cannot be proposed
    perception: PerceptionConfig = field(default_factory=lambda: EMBEDDED_PERCEPTION)
    # Pass the renders through the robot's D435i sensor model (robot_sim.robot.camera: depth noise
    # ~1 % z^2, edge and stereo holes, RGB noise), seeded per apartment: what the closed loop sees.
    sensor_noise: bool = False
    # The colour detail image's scale, rendered only when perception.detail_crops asks for one.
    detail_scale: int = 2

    @property
    def rendered_detail_scale(self) -> int:
        return self.detail_scale if self.perception.detail_crops != "off" else 1


@dataclass
class BenchFrame:
    view: object  # SimView
    objects: dict[int, tuple[str, str, str]]  # body -> (category, colour, variant) visible in it
    areas: dict[int, int]
    boxes: dict[int, tuple[int, int, int, int]]


def bench_seeds(cfg: BenchConfig) -> list[int]:
    """The seeds, checked: a training or validation apartment would flatter the figures."""
    seeds = list(cfg.seeds)
    outside = [s for s in seeds if s not in BENCH_SEEDS]
    if not seeds or outside:
        raise ValueError(f"benchmark seeds must be a non-empty subset of {BENCH_SEEDS[0]}-{BENCH_SEEDS[-1]} "
                         f"(the rest are training or validation apartments); got {outside or 'none'}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"benchmark seeds repeat: {seeds}")
    return seeds


def render_bench_frames(cfg: BenchConfig) -> list[list[BenchFrame]]:
    """Frames grouped by apartment (reference-image queries take their crop from another frame)."""
    groups = []
    view_cfg = ViewConfig()
    for seed in bench_seeds(cfg):
        rng = np.random.default_rng([seed, 31])
        with build_apartment(ApartmentConfig(seed=seed, template=template_for_seed(seed))) as apt:
            add_novel_mesh_objects(apt)
            records = {o.body_id: (o.category, o.colour, o.variant) for o in apt.registry}
            frames = []
            sensor = D435iCamera(apt.client, D435iConfig(), np.random.default_rng([seed, 37])) if cfg.sensor_noise else None
            for view in views_of(apt, rng, cfg.views_per_apartment, cfg.targeted_fraction, view_cfg, random_pitch=False,
                                 detail_scale=cfg.rendered_detail_scale):
                if sensor is not None:
                    rgb, depth = sensor.apply_sensor_model(view.rgb, view.depth)
                    detail = None if view.rgb_detail is None else sensor.apply_detail_noise(view.rgb_detail)
                    view = replace(view, rgb=rgb, depth=depth, rgb_detail=detail)
                inst = instance_boxes(view.body_ids)
                objects = {b: records[b] for b, (n, _) in inst.items() if b in records and n >= cfg.min_gt_px}
                frames.append(BenchFrame(view, objects, {b: inst[b][0] for b in objects}, {b: inst[b][1] for b in objects}))
            groups.append(frames)
    return groups


def iou_matrix(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    p = pred.reshape(len(pred), -1).astype(np.float32)
    g = gt.reshape(len(gt), -1).astype(np.float32)
    inter = p @ g.T
    union = p.sum(1)[:, None] + g.sum(1)[None, :] - inter
    return inter / np.maximum(union, 1.0)


def average_precision(scored: list[tuple[float, bool]], n_gt: int) -> float:
    """COCO-style 101-point interpolated AP from (score, is-true-positive) over all frames."""
    if n_gt == 0:
        return float("nan")
    if not scored:
        return 0.0
    order = sorted(scored, key=lambda s: -s[0])
    tp = np.cumsum([1.0 if t else 0.0 for _, t in order])
    fp = np.cumsum([0.0 if t else 1.0 for _, t in order])
    recall, precision = tp / n_gt, tp / np.maximum(tp + fp, 1e-9)
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    points = np.linspace(0, 1, 101)
    idx = np.searchsorted(recall, points, side="left")
    return float(np.mean([precision[i] if i < len(precision) else 0.0 for i in idx]))


def _covers(mask: np.ndarray, answer: np.ndarray, strict: bool) -> bool:
    inter = np.count_nonzero(mask & answer)
    return inter >= COVER * np.count_nonzero(answer) and (not strict or inter >= COVER * np.count_nonzero(mask))


def _hits(masks: np.ndarray, order: np.ndarray, answers: list[np.ndarray], k: int, strict: bool = False) -> bool:
    """The issue's hit: one of the top-k masks covers >= 0.5 of an answer's area. Strict also
    needs >= 0.5 of the mask on that answer (a whole table with the mug on it is no hit)."""
    return any(_covers(masks[i], a, strict) for i in order[:k] for a in answers)


RETRIEVAL_KEYS = ("top1", "top3", "paraphrase_top1", "image_top1", "novel_mesh_top1", "paraphrase_far_top1",
                  "apartment_top1", "apartment_paraphrase_top1",
                  "top1_strict", "top3_strict", "paraphrase_top1_strict", "image_top1_strict", "novel_mesh_top1_strict",
                  "paraphrase_far_top1_strict", "apartment_top1_strict", "apartment_paraphrase_top1_strict")
# Apartment-level queries: "a {category}" and the category's first paraphrase, asked once per
# apartment for every category that some frame shows at >= min_target_px.
APARTMENT_QUERIES = (("apartment_top1", lambda cat: f"{_article(cat)} {cat}"),
                     ("apartment_paraphrase_top1", lambda cat: PARAPHRASES[cat][0]))

_STOP_WORDS = frozenset("a an the for of to with in on you your my and or is it something that from by at its one some".split())


def _stems(text: str) -> set[str]:
    return {w[:5] for w in re.findall(r"[a-z]+", text.lower()) if w not in _STOP_WORDS}


def near_training_text(phrase: str, training: set[str]) -> bool:
    """A paraphrase that shares most of its content words with some training text (e.g. "a
    twisty puzzle cube" and "a puzzle cube") tests recall of that text, not paraphrase; such
    queries are also reported apart (`paraphrase_far_top1` counts only the others)."""
    mine = _stems(phrase)
    for text in training:
        theirs = _stems(text)
        common = mine & theirs
        if len(common) >= 2 and len(common) / len(mine | theirs) >= 0.6:
            return True
    return False


def _article(word: str) -> str:
    return "an" if word[0] in "aeiou" else "a"


def check_paraphrases_held_out() -> None:
    training = {t.text for t in training_texts()}
    leaked = [p for ps in PARAPHRASES.values() for p in ps if p in training]
    if leaked:
        raise RuntimeError(f"paraphrase queries coincide with training texts: {leaked}")


def run_retrieval_bench(cfg: BenchConfig = BenchConfig(), log=lambda msg: None, groups=None) -> dict:
    check_paraphrases_held_out()
    training = {t.text for t in training_texts() if t.colour is None}
    near_phrases = {p for ps in PARAPHRASES.values() for p in ps if near_training_text(p, training)}
    t0 = time.perf_counter()
    groups = render_bench_frames(cfg) if groups is None else groups
    render_s = time.perf_counter() - t0
    perception = cfg.perception
    if cfg.sensor_noise:  # the segmenters are told the noise of the sensor the frames went through
        perception = replace(perception, depth_noise_k=D435iConfig().depth_noise_k)
    pipeline = PerceptionPipeline.from_config(perception)
    text_encoder = TEXT_ENCODERS.create(perception.text_encoder, perception)
    scored: list[tuple[float, bool]] = []
    n_gt = 0
    hits: dict[str, list[bool]] = {k: [] for k in RETRIEVAL_KEYS}

    def record(key: str, masks: np.ndarray, scores: np.ndarray | None, answers: list[np.ndarray], k: int = 1) -> None:
        order = np.argsort(-scores, kind="stable") if scores is not None else np.zeros(0, int)
        for strict, name in ((False, key), (True, f"{key}_strict")):
            hits[name].append(_hits(masks, order, answers, k, strict))

    categories = sorted(PARAPHRASES)
    apartment_texts = {key: text_encoder.encode_texts([text(cat) for cat in categories]) for key, text in APARTMENT_QUERIES}
    pipeline_s, n_frames, n_masks = 0.0, 0, 0
    misses: dict[str, int] = {}  # missed apartment name queries by what their best mask lies on
    for g, frames in enumerate(groups):
        best: dict[tuple[str, str], tuple[float, bool, bool, str]] = {}  # (key, category) -> apartment's best mask so far
        asked: set[str] = set()
        for f_idx, fr in enumerate(frames):
            frame = fr.view.frame(float(f_idx))
            t = time.perf_counter()
            result = pipeline(frame)
            pipeline_s += time.perf_counter() - t
            n_frames += 1
            n_masks += len(result.masks)
            gt = {b: fr.view.body_ids == b for b in fr.objects}
            n_gt += len(gt)
            if len(result.masks) and gt:
                bodies = list(gt)
                ious = iou_matrix(result.masks, np.stack([gt[b] for b in bodies]))
                taken = set()
                for i in np.argsort(-result.scores, kind="stable"):
                    j = int(np.argmax(np.where([b in taken for b in bodies], -1, ious[i])))
                    ok = ious[i, j] >= 0.5 and bodies[j] not in taken
                    if ok:
                        taken.add(bodies[j])
                    scored.append((float(result.scores[i]), bool(ok)))
            else:
                scored.extend((float(s), False) for s in result.scores)
            has_masks = len(result.masks) > 0
            for body, (cat, colour, variant) in fr.objects.items():
                if fr.areas[body] < cfg.min_target_px:
                    continue
                same = [gt[b] for b, (c, k, v) in fr.objects.items() if c == cat and k == colour]
                query = text_encoder.encode_texts([f"{_article(colour)} {colour} {cat}"])[0]
                sims = result.features @ query if has_masks else None
                if (cat, variant) in NOVEL_MESH_VARIANTS:
                    record("novel_mesh_top1", result.masks, sims, same)
                    continue
                record("top1", result.masks, sims, same)
                record("top3", result.masks, sims, same, k=3)
                same_cat = [gt[b] for b, (c, _, _) in fr.objects.items() if c == cat]
                phrases = PARAPHRASES[cat]
                phrase = phrases[(g + f_idx + body) % len(phrases)]
                pq = text_encoder.encode_texts([phrase])[0]
                record("paraphrase_top1", result.masks, result.features @ pq if has_masks else None, same_cat)
                if phrase not in near_phrases:
                    record("paraphrase_far_top1", result.masks, result.features @ pq if has_masks else None, same_cat)
                ref = _reference_crop(frames, f_idx, body)
                if ref is not None:
                    iq = encode_query(Query(image=ref), pipeline.image_encoder, text_encoder).vector
                    same_look = [gt[b] for b, (c, k, v) in fr.objects.items() if c == cat and v == variant]
                    record("image_top1", result.masks, result.features @ iq if has_masks else None, same_look)
            asked.update(cat for body, (cat, _, _) in fr.objects.items() if fr.areas[body] >= cfg.min_target_px)
            if has_masks:
                _apartment_best(best, result.masks, result.features, apartment_texts, categories, fr.objects, gt)
        for key, _ in APARTMENT_QUERIES:
            for cat in sorted(asked):
                _, hit, hit_strict, kind = best.get((key, cat), (0.0, False, False, "no_mask"))
                hits[key].append(hit)
                hits[f"{key}_strict"].append(hit_strict)
                if key == "apartment_top1" and not hit:
                    misses[kind] = misses.get(kind, 0) + 1
        log(f"apartment {g + 1}/{len(groups)} done")
    out = {name: round(float(np.mean(v)), 4) if v else float("nan") for name, v in hits.items()}
    out["ap50"] = round(average_precision(scored, n_gt), 4)
    out["fps"] = round(n_frames / pipeline_s, 2) if pipeline_s else float("nan")
    out.update({"frames": n_frames, "gt_instances": n_gt, "masks_per_frame": round(n_masks / max(1, n_frames), 2),
                "queries": {k: len(v) for k, v in hits.items() if not k.endswith("_strict")},
                "apartment_misses": {k: misses.get(k, 0) for k in (*MISS_KINDS, "no_mask")},
                "seeds": bench_seeds(cfg), "tuning_seeds": sorted(set(bench_seeds(cfg)) & set(TUNING_BENCH_SEEDS)),
                "sensor_noise": cfg.sensor_noise,
                "render_s": round(render_s, 1), "targets": TARGETS,
                "passed": {k: bool(out[k] >= v) for k, v in TARGETS.items() if out.get(k) == out.get(k)}})
    return out


def _apartment_best(best: dict, masks: np.ndarray, features: np.ndarray, texts: dict[str, np.ndarray],
                    categories: list[str], objects: dict, gt: dict) -> None:
    """Fold one frame into the apartment's best mask per query: a memory ranks the masks of all
    its views together, so a look-alike in another frame can outrank the target's best mask,
    which per-frame top-1 never sees."""
    for key, text_matrix in texts.items():
        scores = features @ text_matrix.T  # (masks, categories)
        for c, cat in enumerate(categories):
            i = int(np.argmax(scores[:, c]))
            if (key, cat) in best and best[(key, cat)][0] >= scores[i, c]:
                continue
            answers = [gt[b] for b, (k, _, _) in objects.items() if k == cat]
            best[(key, cat)] = (float(scores[i, c]), any(_covers(masks[i], a, False) for a in answers),
                                any(_covers(masks[i], a, True) for a in answers), _winner_kind(masks[i], cat, objects, gt))


# What holds the apartment's best mask for a name query it missed (`apartment_misses`): the
# target, but under half of it ("target_part"); mostly one other object ("other_object", a
# look-alike); or neither ("structure": walls, furniture, mixtures that cover no target). A mask
# covering half the target is a hit however much else it holds. In the closed loop a part of the
# target still lifts a goal at its place, the other two kinds do not.
MISS_KINDS = ("target_part", "other_object", "structure")


def _winner_kind(mask: np.ndarray, category: str, objects: dict, gt: dict) -> str:
    """What the best mask for a query asking for `category` lies on (MISS_KINDS, or "target")."""
    area = max(1, np.count_nonzero(mask))
    overlap = {b: np.count_nonzero(mask & g) for b, g in gt.items()}
    targets = [b for b in gt if objects[b][0] == category]
    if any(_covers(mask, gt[b], False) for b in targets):
        return "target"
    if any(overlap[b] >= COVER * area for b in targets):
        return "target_part"
    if any(n >= COVER * area for n in overlap.values()):
        return "other_object"
    return "structure"


def _reference_crop(frames: list[BenchFrame], f_idx: int, body: int) -> np.ndarray | None:
    """The same object's ground-truth box crop from the apartment frame that shows it largest,
    other than the query frame: a reference photo taken from another viewpoint."""
    best, best_area = None, 0
    for j, other in enumerate(frames):
        if j == f_idx or body not in other.areas:
            continue
        if other.areas[body] > best_area:
            best, best_area = other, other.areas[body]
    if best is None:
        return None
    x0, y0, x1, y1 = best.boxes[body]
    return np.ascontiguousarray(best.view.rgb[y0:y1, x0:x1])


def run_perception_bench(cfg: BenchConfig = BenchConfig(seeds=(0, 1), views_per_apartment=10), warmup: int = 2,
                         workers: int = 2) -> dict:
    """Masks + encoding per frame at 424x240 (the pipeline the memory thread runs): the latency in
    one process, and the throughput of `workers` processes taking frames in turn (one per core:
    Python runs one thread at a time, so processes are how the pipeline uses a second core)."""
    frames = [fr.view.frame(float(i)) for group in render_bench_frames(cfg) for i, fr in enumerate(group)]
    pipeline = PerceptionPipeline.from_config(cfg.perception)
    for f in frames[:warmup]:
        pipeline(f)
    masks, t0 = 0, time.perf_counter()
    for f in frames:
        masks += len(pipeline(f).masks)
    dt = time.perf_counter() - t0
    fps_one = len(frames) / dt
    fps = fps_one
    if workers > 1:
        with PerceptionProcess(cfg.perception, workers=workers) as pool:
            for f in frames[:warmup * workers]:  # each child warms up on `warmup` frames
                pool.submit(f)
            while pool.in_flight:
                pool.result()
            pool_masks, t0 = 0, time.perf_counter()
            for f in frames:
                pool.submit(f)
                if pool.in_flight >= 2 * workers:
                    pool_masks += len(pool.result()[0])
            while pool.in_flight:
                pool_masks += len(pool.result()[0])
            fps = len(frames) / (time.perf_counter() - t0)
        if pool_masks != masks:
            raise RuntimeError(f"perception processes found {pool_masks} masks where one process found {masks}")
    h, w = frames[0].shape
    return {"fps": round(fps, 2), "ms_per_frame": round(1000 * dt / len(frames), 1), "fps_one_process": round(fps_one, 2),
            "workers": workers, "masks_per_frame": round(masks / len(frames), 2), "frames": len(frames),
            "resolution": f"{w}x{h}", "torch_threads": cfg.perception.models.torch_threads,
            "target_fps": TARGETS["fps"], "passed": bool(fps >= TARGETS["fps"])}
