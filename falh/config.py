"""FalhConfig: the single source of every FALH default, with the reason for each value.

Presets are named configs; `config_from_dict` overrides fields by name (YAML scenarios) and
refuses unknown fields, naming them, so a typo never silently keeps a default.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from falh.errors import FalhError
from falh.models.config import ModelsConfig


def _check(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise FalhError(f"{name}: {message}")


DETAIL_CROPS = ("off", "detail", "average")


@dataclass(frozen=True)
class PerceptionConfig:
    # Backend names (see falh.perception registries). The defaults are the offline embedded
    # models (falh/models, docs/models.md): RGB-D geometric masks, EfficientNet-Lite0 + trained
    # head image encoder, MiniLM text encoder, encoder-scored detection. The deterministic test
    # doubles ("test-*") are only for unit tests, through the "test-doubles" preset.
    box_proposer: str = "rgbd-islands"
    box_segmenter: str = "depth-box-refine"
    # The colour-geometric source plus the learned objectness map's regions (falh/models/objectness.py).
    full_segmenter: str = "rgbd-colour-geometric-objectness"
    image_encoder: str = "effnet-lite0-minilm"
    text_encoder: str = "minilm-l6"
    detector: str = "encoder-scored"
    # 384 = output width of the default encoders (MiniLM space) and of small CLIP/SigLIP-class
    # models; the memory budget (bench) is sized for it.
    feature_dim: int = 384
    # Equation (1) merge. IoU 0.5: the reference's duplicate threshold; a full-image mask
    # overlapping a kept mask by half is the same object seen by two proposers.
    merge_iou_threshold: float = 0.5
    # Boundary check on one-pixel dilations: a full-image mask whose (dilated) contour lies
    # mostly on kept contours is a re-segmentation of kept parts (e.g. the union of two kept
    # objects) even when its IoU with each one is low. Dropped above 0.5 = more than half its contour.
    merge_boundary_overlap_max: float = 0.5
    # The reference drops full-image masks with more than 0.8 of their area inside box masks:
    # they only repeat extents the box path already covers.
    merge_inside_box_max: float = 0.8
    # Median filter (pixels, 3 or 5; 0 = off) on depth before segmentation. The geometric
    # segmenters find planes within 1.5 cm and normals from 2-pixel differences; a D435i's depth
    # noise (sigma ~ 1 % z^2: 4 cm at 2 m) hides every plane, and the frame falls apart into
    # ~29 noise masks. On bench seeds 4-7 with the simulator's D435i model: top-1 0.18 raw, 0.67
    # with a 5 px median (0.62 with two passes; a bilateral on top did not help). Lifting goals
    # uses the raw depth (its largest cluster already rejects the noise).
    depth_median_px: int = 5
    # The depth sensor's noise, sigma = k z^2 per pixel (m); 0 = clean depth (renders). Under noise
    # the plane finder takes edge-aware wide normals and grows planes by the expected noise
    # (falh/models/geometric.py): a D435i (k ~ 0.01) left ~2/3 of its walls off the planes, as
    # speckle masks. Whoever owns the sensor sets it (the closed loop, from the robot's camera).
    depth_noise_k: float = 0.0
    # Adjacent-fragment unions: after equation (1), every pair of masks at most pair_union_gap_px
    # empty pixels apart whose union covers at most this share of the image is also proposed, so
    # an object split into two pieces (by colour, or by a depth step across it) has one mask for
    # all of it. On bench seeds 4-11 (never the reported 0-3) 0.03 added ~5 masks a frame and raised
    # the share of targets that some mask covers by half from 0.85 to 0.89 (top-1 0.73 -> 0.75).
    # 0 = off. The unions come after the merged masks and within max_masks_per_frame.
    pair_union_max_fraction: float = 0.03
    pair_union_gap_px: int = 1
    # Object trims: after equation (1), a mask whose pixels the full-image segmenter's objectness
    # map calls structure in at least this share (a cup merged with the shelf board it stands
    # on, by depth or by colour) is also proposed cut down to its object pixels, each connected
    # piece as a mask: box masks take precedence in the merge, so a finer full-image mask inside
    # a merged box mask never survives it. Only segmenters with an objectness map (the default's)
    # give trims, as only they give object priors. A piece must also differ from every kept mask,
    # its parent included, by IoU < merge_iou_threshold, so one piece is added only where the cut
    # removes over half of its parent: 0.15, 0.3 and 0.5 gave the same bench figures. 0 = off
    # (preset untrimmed). 0.3 (session 50,
    # chosen on bench seeds 4-19 and the tuning-b suite): on seeds 4-19 the best mask covered the
    # target in 0.748 -> 0.803 of name-query views, apartment name top-1 233 -> 242 of 314;
    # tuning-b 33 -> 37 of 50 (+4 -0).
    object_trim_min_cut: float = 0.3
    # Masks grow by this many pixels into neighbouring pixels without depth. A D435i voids the
    # pixels on both sides of every depth jump and the stereo shadow beside each object, so a mask
    # of valid depth misses an object's rim: ~21 % of a target's pixels on the simulator's D435i
    # model, ~28 % for objects under 200 px. On bench seeds 4-11 with that sensor model (never the
    # reported 0-3): 2 px raised the share of targets that some mask covers by half from 0.78 to
    # 0.86, and top-1 from 0.62 to 0.74 (1 px: 0.71, 3 px: 0.72). Clean renders have no such
    # holes, so nothing changes there. 0 = off.
    mask_hole_grow_px: int = 2
    # Masks that reach this many pixels from the image's edge are carried over those last pixels
    # where the depth is continuous (no jump of 3 % + 2 cm, the segmenters' depth-edge test). The
    # geometric segmenters leave the rim out (no central-difference normal, so no plane label
    # there), which cut up to a fifth off an object at the frame's edge; a mask already covering
    # the rim (SAM's) is unchanged. Bench seeds 4-19, clean: see docs/models.md (session 25). 0 = off.
    mask_rim_px: int = 2
    # Crops of masks whose long side is under crop_context_below_px take crop_context x that side
    # of surroundings on every side (falh/perception/crops.py). Clean depth only: under depth
    # noise the masks already reach mask_hole_grow_px past the object's rim, and the margin on
    # top lowered text top-1. Bench seeds (never the reported 0-3), text top-1 / top-3, off -> on:
    # clean 4-11 0.848 / 0.883 -> 0.840 / 0.902, clean 12-19 0.803 / 0.900 -> 0.837 / 0.908;
    # D435i model 4-11 0.789 / 0.844 -> 0.777 / 0.852, 12-19 0.770 / 0.808 -> 0.757 / 0.808.
    crop_context: float = 0.1
    crop_context_below_px: int = 60
    # Where the frame carries a colour image at a multiple of its size (RGBDFrame.rgb_detail),
    # "detail" encodes each mask's crop cut from it and "average" the mean of that and the plain
    # crop's unit features; "off" never looks at it. The masks are still found at the plain size.
    # Why average: on the tuning seeds under the D435i model it gained 8 of 314 apartment-level
    # text queries and kept every per-frame figure; "detail" alone gained 11 and lost per-frame
    # top-1, image and novel-mesh queries (docs/models.md, session 30). Closed loop: docs/scenarios.md.
    detail_crops: str = "average"
    # Each mask is also encoded from copies of its crops whose pixels off the mask are dimmed to
    # this share of their brightness, and all its crops' unit features are averaged: the box crop
    # shows the object's support (what tells a 20 px object), the dimmed one says which of the
    # box's things is meant (a spatula in a frying pan's box, a mug before a lamp). On the bench's
    # tuning seeds under the D435i model 0.4 raised apartment-level hits of 314 name / 314
    # paraphrase / 328 colour / 277 reference-image queries from 233 / 218 / 267 / 220 to
    # 241 / 226 / 272 / 224. The closed loop did not follow (static 0.84 -> 0.80, dynamic 0.74 ->
    # 0.72, tuning-b 0.66 -> 0.74: +10 -9 in 150 queries, session 48), and each crop is encoded
    # twice, so it is off (None); preset dimmed-crops turns it on (docs/models.md, docs/scenarios.md).
    crop_background_dim: float | None = None
    # Masks under 64 px (8x8) give crops too small for a 224 px encoder to describe.
    min_mask_area_px: int = 64
    # ~10-20 masks per indoor frame is typical; 32 bounds memory and encoder time per frame
    # while keeping every plausible object.
    max_masks_per_frame: int = 32
    # Settings of the learned backends (weights, checkpoints); see falh/models/config.py.
    models: ModelsConfig = field(default_factory=ModelsConfig)

    def __post_init__(self) -> None:
        _check(self.feature_dim > 0, "perception.feature_dim", "must be > 0")
        for name in ("merge_iou_threshold", "merge_boundary_overlap_max", "merge_inside_box_max"):
            _check(0.0 <= getattr(self, name) <= 1.0, f"perception.{name}", "must be in [0, 1]")
        _check(self.min_mask_area_px >= 1, "perception.min_mask_area_px", "must be >= 1")
        _check(self.depth_median_px in (0, 3, 5), "perception.depth_median_px", "must be 0 (off), 3 or 5 (OpenCV's float median)")
        _check(0.0 <= self.pair_union_max_fraction <= 1.0, "perception.pair_union_max_fraction", "must be in [0, 1]")
        _check(self.pair_union_gap_px >= 0, "perception.pair_union_gap_px", "must be >= 0")
        _check(0.0 <= self.object_trim_min_cut < 1.0, "perception.object_trim_min_cut", "must be in [0, 1)")
        _check(self.max_masks_per_frame >= 1, "perception.max_masks_per_frame", "must be >= 1")
        _check(self.mask_hole_grow_px >= 0, "perception.mask_hole_grow_px", "must be >= 0")
        _check(self.mask_rim_px >= 0, "perception.mask_rim_px", "must be >= 0")
        _check(0.0 <= self.crop_context <= 1.0, "perception.crop_context", "must be in [0, 1]")
        _check(self.crop_context_below_px >= 0, "perception.crop_context_below_px", "must be >= 0")
        _check(self.crop_background_dim is None or (math.isfinite(self.crop_background_dim)
                                                    and 0.0 <= self.crop_background_dim < 1.0),
               "perception.crop_background_dim", "must be in [0, 1) or None (off)")
        _check(self.detail_crops in DETAIL_CROPS, "perception.detail_crops", f"must be one of {', '.join(DETAIL_CROPS)}")
        _check(math.isfinite(self.depth_noise_k) and self.depth_noise_k >= 0, "perception.depth_noise_k",
               "must be a finite number >= 0 (sigma = k z^2 in metres)")


@dataclass(frozen=True)
class MemoryConfig:
    # 0.5 m cells (the reference README's grid): about the robot's footprint, so one cell holds
    # one standpoint; the launch file's 0.05 m makes nearly every frame a new entry and
    # defeats the overwrite policy's memory bound.
    cell_size_m: float = 0.5
    # 8 yaw bins of 45 deg: narrower than the D435i's 69 deg horizontal FOV, so adjacent bins
    # overlap and no heading is unrepresented, while views facing away from each other in
    # one cell do not overwrite each other. 1 = the paper's pure (x, y) cells.
    yaw_bins: int = 8
    # The latest-frame queue: 1 = process only the newest frame (the reference's policy);
    # older frames are stale once a newer pose is available.
    queue_size: int = 1
    # 0 = the paper's overwrite (F_g <- F_t). Above 0, a revisit keeps each old feature that the
    # new frame does not refute, i.e. unless the frame shows the feature's world point (inside the
    # image, within refute_range_m, depth there not in front of it by more than
    # occlusion_margin_m) and none of its masks lies within this distance of it: an object the new
    # view does not show, or shows again, keeps its earlier views, and only a view of its empty
    # place drops them. Why: in closed loop the queries' own views overwrite the exploration views
    # that ranked the target best (a teddy bear scored 0.50 after exploration, 0.31 two queries on).
    retain_unrefuted_m: float = 0.0
    retain_per_object: int = 4  # at most this many features within retain_unrefuted_m of each other, newest first
    retain_max_features: int = 64  # per cell, newest first: bounds memory at twice a frame's masks
    # 0 = each frame judges only its own cell's stored features (above). Above 0, every frame also
    # judges every other cell's: a feature whose place this frame shows, from no farther than the
    # view that stored it plus forget_range_slack_m, with no mask of this frame within this
    # distance, is dropped wherever it is stored. Why: a moved object's old place is usually seen
    # empty from a cell other than the ones that saw it, so its views would otherwise linger
    # until each of those cells is revisited at the same heading.
    forget_refuted_m: float = 0.0
    # A farther view than the one that stored a feature is weaker evidence (small objects get no
    # mask at a distance), so it may refute only within this slack.
    forget_range_slack_m: float = 0.5
    refute_range_m: float = 4.0  # farther points are not judged: small objects there get no mask
    occlusion_margin_m: float = 0.2  # depth this much in front of a point hides it (D435i noise at 3 m ~ 9 cm)

    def __post_init__(self) -> None:
        _check(math.isfinite(self.cell_size_m) and self.cell_size_m > 0, "memory.cell_size_m", "must be > 0")
        _check(self.yaw_bins >= 1, "memory.yaw_bins", "must be >= 1")
        _check(self.queue_size >= 1, "memory.queue_size", "must be >= 1")
        _check(math.isfinite(self.retain_unrefuted_m) and self.retain_unrefuted_m >= 0, "memory.retain_unrefuted_m",
               "must be >= 0 (0 = the paper's overwrite)")
        _check(math.isfinite(self.forget_refuted_m) and self.forget_refuted_m >= 0, "memory.forget_refuted_m",
               "must be >= 0 (0 = judge only the frame's own cell)")
        _check(math.isfinite(self.forget_range_slack_m) and self.forget_range_slack_m >= 0,
               "memory.forget_range_slack_m", "must be >= 0")
        _check(self.retain_per_object >= 1, "memory.retain_per_object", "must be >= 1")
        _check(self.retain_max_features >= 1, "memory.retain_max_features", "must be >= 1")
        for name in ("refute_range_m", "occlusion_margin_m"):
            _check(math.isfinite(getattr(self, name)) and getattr(self, name) > 0, f"memory.{name}", "must be > 0")


VISIT_ORDERS = ("path", "greedy")


@dataclass(frozen=True)
class LocalizerConfig:
    # Top-5 candidates (the reference): retrieval Top-3 is 0.625 in the paper, so 5 covers most
    # successes while keeping the exact visit-order solver trivially cheap.
    top_k: int = 5
    # lambda in score units per metre of travel. Cosine scores of CLIP-like encoders span
    # ~0.1-0.35, so 0.05/m makes 1 m of extra travel worth 0.05 of score: a 2 m detour is
    # accepted for a clearly better match, a 10 m one is not.
    lambda_per_m: float = 0.05
    # K <= 8: exact Held-Karp (2^8 * 8^2 steps, well under a millisecond); beyond, heuristic.
    exact_max_k: int = 8
    # "greedy": equation (4) one step at a time, the next stop minimising lambda*Dist - s, so a
    # much better match is visited first unless it is far away. "path": the ordering minimising
    # J over complete orderings (every score is counted once, so it is the shortest open path
    # through the K candidates). The runner re-plans after every candidate and drives to the
    # first stop only, and under "path" that stop is the nearest of the top-K: each visit pulls
    # the next weak cell along the way into the top-K, and the best cell can starve (session 12:
    # three targets ranked first by the memory went unvisited after 8 candidates). "greedy" does
    # reach them, but lost in closed loop: 13/30 against 18/30 on three flats (session 13,
    # docs/scenarios.md); max_waits below keeps "path" and bounds the wait instead.
    visit_order: str = "path"
    # > 0: a candidate that waited behind the first stop in this many plans of one query goes
    # first (the best such one), so re-planning after each visit cannot starve the best cell
    # under the "path" order while the nearest stops still come first. 0 = off. With the
    # runner's look_within_m, 20/30 against 18/30 on static/303, static/305 and dynamic/203
    # (session 14, docs/scenarios.md).
    max_waits: int = 2
    # > 0: cells whose best-matching masks lie within this distance of a better cell's are views
    # of one object and collapse into that candidate, so the K candidates are K objects (in the
    # static suite's memories the top-5 cells held ~2 distinct objects). 0, the default, keeps
    # the paper's top-K cells: in closed loop, object candidates have not yet beaten them.
    object_separation_m: float = 0.0
    # With object candidates: an object's score is the mean of its best score in each of its
    # object_views best stored views (1 = equation (3)'s max, one view). On the static suite's
    # post-exploration memories the best object was the target for 32/50 queries by the max and
    # 35/50 by the mean of two views: one odd view of a distractor outranks it less often.
    object_views: int = 1
    # Once the robot has looked this many times at the object behind a candidate (its best mask's
    # world point within look_radius_m of the points looked at), further cells showing that
    # object stop being candidates; 0 is the paper's top-K cells (preset every-look). Why: in
    # failed queries the eight visits looked at only ~3.4 distinct objects, often one distractor
    # from eight cells, while the target's new place went unseen.
    max_looks_per_object: int = 2
    look_radius_m: float = 0.5
    # A cell still shows an object looked at max_looks_per_object times, but scores more than this
    # above every view it was looked from: it stays a candidate, since a weak view's refutation
    # says little about a strong one (static/304: a pan's 0.53 view went unvisited after looks
    # from its 0.31 and 0.34 views found nothing). None = off: with 0.1, static/304 gave 7/10, as
    # without it (the pan found, two later queries lost), which one flat cannot tell from noise.
    relook_margin: float | None = None

    def __post_init__(self) -> None:
        _check(self.top_k >= 1, "localizer.top_k", "must be >= 1")
        _check(self.object_views >= 1, "localizer.object_views", "must be >= 1")
        _check(self.visit_order in VISIT_ORDERS, "localizer.visit_order", f"must be one of {', '.join(VISIT_ORDERS)}")
        _check(self.max_waits >= 0, "localizer.max_waits", "must be >= 0 (0 = off)")
        _check(self.max_looks_per_object >= 0, "localizer.max_looks_per_object", "must be >= 0 (0 = no limit)")
        _check(math.isfinite(self.look_radius_m) and self.look_radius_m > 0, "localizer.look_radius_m", "must be > 0")
        _check(self.relook_margin is None or (math.isfinite(self.relook_margin) and self.relook_margin >= 0),
               "localizer.relook_margin", "must be None or >= 0")
        _check(math.isfinite(self.object_separation_m) and self.object_separation_m >= 0,
               "localizer.object_separation_m", "must be >= 0")
        _check(math.isfinite(self.lambda_per_m) and self.lambda_per_m > 0, "localizer.lambda_per_m", "must be > 0")
        _check(1 <= self.exact_max_k <= 12, "localizer.exact_max_k", "must be in [1, 12] (2^K states)")


@dataclass(frozen=True)
class LiftConfig:
    # D435i useful depth range (the reference's [0.1, 10] m): nearer is inside the minimum
    # range, farther is too noisy to place a goal.
    depth_min_m: float = 0.1
    depth_max_m: float = 10.0
    # One 3x3 erosion drops boundary pixels whose depth mixes object and background.
    erode_px: int = 1
    # Clustering radius 2 cm (the reference's DBSCAN eps): smaller than gaps between an object
    # and the wall behind it, larger than pixel spacing on the object up to a few metres.
    cluster_radius_m: float = 0.02
    cluster_min_points: int = 5
    # When no cluster reaches cluster_min_points at cluster_radius_m (a far mask under depth
    # noise), cluster again at this many noise sigmas (sigma = perception.depth_noise_k z^2 at
    # the mask's median depth); 0 = never.
    noise_cluster_sigmas: float = 1.0
    # 5000 points (the reference) are plenty for a centroid/AABB and keep clustering fast.
    max_points: int = 5000
    seed: int = 0

    def __post_init__(self) -> None:
        _check(0 <= self.depth_min_m < self.depth_max_m, "lift.depth_min_m", "need 0 <= depth_min_m < depth_max_m")
        _check(self.erode_px >= 0, "lift.erode_px", "must be >= 0")
        _check(self.cluster_radius_m > 0, "lift.cluster_radius_m", "must be > 0")
        _check(self.cluster_min_points >= 1, "lift.cluster_min_points", "must be >= 1")
        _check(math.isfinite(self.noise_cluster_sigmas) and self.noise_cluster_sigmas >= 0,
               "lift.noise_cluster_sigmas", "must be >= 0")
        _check(self.max_points >= 1, "lift.max_points", "must be >= 1")


@dataclass(frozen=True)
class FineSearchConfig:
    # The reference trusts the open-vocabulary detector's box only at score >= 0.5; below, its
    # boxes are guesses and the prompt-free path is the better evidence.
    detector_confidence: float = 0.5
    # tau = 0.15 (the reference's acceptance cosine): text-image cosines of CLIP-like encoders
    # rarely exceed ~0.35, so a higher tau rejects true matches.
    tau: float = 0.15
    # Reference-image queries compare two image features, whose cosines run far higher than
    # text-image ones (other objects score 0.3-0.6, the target ~0.45-0.7 with the embedded
    # encoder), so they get their own tau; the runner takes the best possible goal anyway.
    tau_image: float = 0.4
    # A view this sure ends the search at once; an accepted view below it is kept as a possible
    # goal while the remaining candidates are checked, and the best of them is taken at the end.
    # tau alone cannot separate a true match from the first plausible distractor.
    confident_text: float = 0.45
    confident_image: float = 0.8
    lift: LiftConfig = field(default_factory=LiftConfig)

    def __post_init__(self) -> None:
        _check(0.0 <= self.detector_confidence <= 1.0, "fine_search.detector_confidence", "must be in [0, 1]")
        for name in ("tau", "tau_image", "confident_text", "confident_image"):
            _check(-1.0 <= getattr(self, name) <= 1.0, f"fine_search.{name}", "must be in [-1, 1] (a cosine)")
        _check(self.confident_text >= self.tau, "fine_search.confident_text", "must be >= tau")
        _check(self.confident_image >= self.tau_image, "fine_search.confident_image", "must be >= tau_image")


@dataclass(frozen=True)
class FalhConfig:
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    localizer: LocalizerConfig = field(default_factory=LocalizerConfig)
    fine_search: FineSearchConfig = field(default_factory=FineSearchConfig)


# The offline embedded models: the defaults, under their own name too.
EMBEDDED_PERCEPTION = PerceptionConfig()
# Deterministic flat-colour test doubles (falh/perception/doubles.py): known right answers for
# unit tests, never a reported pipeline.
TEST_DOUBLES_PERCEPTION = PerceptionConfig(
    box_proposer="test-component-boxes", box_segmenter="test-box-fill", full_segmenter="test-connected-components",
    image_encoder="test-color-encoder", text_encoder="test-color-text-encoder", detector="test-color-detector",
    # Each flat-colour component is one whole object: nothing to join; and the colour encoder
    # describes a crop by its colours, which surroundings would only dilute, and which a detail
    # image would only repeat at four times the render cost.
    pair_union_max_fraction=0.0, crop_context=0.0, detail_crops="off")

PRESETS: dict[str, FalhConfig] = {
    "default": FalhConfig(),
    "embedded": FalhConfig(perception=EMBEDDED_PERCEPTION),
    # Deterministic colour-based doubles: fast unit and closed-loop tests only, never reported.
    "test-doubles": FalhConfig(perception=TEST_DOUBLES_PERCEPTION),
    # The paper's pure (x, y) cells (one feature set per cell, no yaw bins).
    "paper": FalhConfig(memory=MemoryConfig(yaw_bins=1)),
    # Revisits keep the earlier views of objects they do not refute (memory.retain_unrefuted_m):
    # static suite 30/50 against 23/50 for the paper's overwrite, but relocated targets 10/25
    # against 13/25 (a kept view of a moved object lingers), and 1.4-3.4x the memory
    # (docs/scenarios.md). So a preset for static scenes, not the default.
    # Measured with the paper's top-K candidates, which it keeps.
    "retain": FalhConfig(memory=MemoryConfig(retain_unrefuted_m=0.25), localizer=LocalizerConfig(max_looks_per_object=0)),
    # retain, and every frame also drops other cells' views of places it shows empty
    # (memory.forget_refuted_m): static 27/50, dynamic 25/50 (relocated 11/25). It forgets
    # too eagerly (docs/scenarios.md); kept to reproduce those figures.
    "retain-forget": FalhConfig(memory=MemoryConfig(retain_unrefuted_m=0.25, forget_refuted_m=0.25),
                                localizer=LocalizerConfig(max_looks_per_object=0)),
    # The paper's top-K cells however often their object was looked at (no
    # localizer.max_looks_per_object).
    "every-look": FalhConfig(localizer=LocalizerConfig(max_looks_per_object=0)),
    # Candidates that are objects, not cells (localizer.object_separation_m 0.4): cells whose best
    # masks lie within 0.4 m of a better cell's are one object, so the top-K are K objects and an
    # object looked at once leaves the plan. An early screen, with far weaker perception and
    # search, gave static 8/30 against 13/30 (docs/scenarios.md, "Object candidates and
    # squeezing"). Session 56, tuning-b: 42 -> 41 of 50 (relocated +3 -1, static +0 -3), queries
    # 37 % longer; not the default.
    "object-candidates": FalhConfig(localizer=LocalizerConfig(object_separation_m=0.4)),
    # Crops from the 424x240 colour alone (perception.detail_crops off), as before session 30:
    # no detail image is rendered.
    "plain-crops": FalhConfig(perception=PerceptionConfig(detail_crops="off")),
    # Each mask also encoded from its crops with the background dimmed to 0.4, features averaged
    # (perception.crop_background_dim): better bench retrieval, no closed-loop gain (session 48).
    "dimmed-crops": FalhConfig(perception=PerceptionConfig(crop_background_dim=0.4)),
    # No object trims (perception.object_trim_min_cut 0), the default before session 50.
    "untrimmed": FalhConfig(perception=PerceptionConfig(object_trim_min_cut=0.0)),
    # Ablation only, never reported: the simulator's instance masks of movable objects in place of
    # both pathways' segmenters (backends registered by scenarios/oracle.py, which hands them each
    # frame's truth), so what the closed loop still loses is the encoder's and the search's. No
    # fragment unions: the oracle's masks are never fragments.
    "oracle-masks": FalhConfig(perception=PerceptionConfig(
        box_proposer="oracle-sim-boxes", box_segmenter="oracle-sim-box-masks", full_segmenter="oracle-sim-seg",
        pair_union_max_fraction=0.0)),
    # For slow machines: fewer masks per frame, 4 yaw bins, lighter lifting.
    "fast": FalhConfig(
        perception=PerceptionConfig(max_masks_per_frame=16),
        memory=MemoryConfig(yaw_bins=4),
        fine_search=FineSearchConfig(lift=LiftConfig(max_points=2000)),
    ),
}


def preset(name: str) -> FalhConfig:
    try:
        return PRESETS[name]
    except KeyError:
        raise FalhError(f"unknown FALH preset {name!r}; valid presets: {', '.join(sorted(PRESETS))}") from None


def _override(base: Any, data: Mapping[str, Any], path: str) -> Any:
    if not isinstance(data, Mapping):
        raise FalhError(f"{path or 'config'}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(base)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = path or "config"
        raise FalhError(f"{where}: unknown field(s) {', '.join(unknown)}; valid: {', '.join(fields)}")
    changes: dict[str, Any] = {}
    for key, value in data.items():
        current = getattr(base, key)
        name = f"{path}.{key}" if path else key
        if dataclasses.is_dataclass(current):
            changes[key] = _override(current, value, name)
            continue
        expected = type(current)
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not expected:
            raise FalhError(f"{name}: expected {expected.__name__}, got {type(value).__name__} {value!r}")
        changes[key] = value
    return dataclasses.replace(base, **changes)


def config_from_dict(data: Mapping[str, Any], base: str | FalhConfig = "default") -> FalhConfig:
    """Apply overrides by field name on top of a preset (or a given config)."""
    start = preset(base) if isinstance(base, str) else base
    return _override(start, data, "")
