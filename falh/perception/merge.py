"""Equation (1): Merge^{box |> full}(M_box, M_full).

Box-driven masks take precedence; full-image masks only complete missing extents. A full mask
is kept only if (a) its IoU with every kept mask is below the threshold, (b) its contour does
not mostly lie on kept contours (both contours thickened by a one-pixel dilation, so a one-pixel
misalignment still counts as overlap), and (c) not most of its area already lies inside box
masks. Box masks are deduplicated among themselves by IoU only (mask-level NMS).
Setting a fraction threshold to 1.0 disables that rule (a fraction never exceeds 1).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from falh.config import PerceptionConfig

# Depth noise of a D435i-class sensor at 1-4 m is ~1 % of range; a jump of 3 % + 2 cm between
# neighbouring pixels is a surface boundary, not noise (also the geometric segmenters' edge test).
DEPTH_STEP_REL = 0.03
DEPTH_STEP_ABS_M = 0.02

_KERNEL3 = np.ones((3, 3), np.uint8)

SOURCE_BOX = "box"
SOURCE_FULL = "full"
SOURCE_PAIR = "pair"  # the union of two adjacent merged masks
SOURCE_TRIM = "trim"  # a merged mask cut down to its object pixels


@dataclass(frozen=True)
class MergedMasks:
    masks: np.ndarray  # (N, H, W) bool
    sources: tuple[str, ...]  # SOURCE_BOX or SOURCE_FULL per mask
    scores: np.ndarray  # (N,) the proposing backend's score


def dilated_boundary(mask: np.ndarray) -> np.ndarray:
    """The mask's inner contour, dilated by one pixel (a 3-pixel-wide band)."""
    m = mask.astype(np.uint8)
    contour = m & (1 - cv2.erode(m, _KERNEL3, borderType=cv2.BORDER_CONSTANT, borderValue=0))
    return cv2.dilate(contour, _KERNEL3).astype(bool)


def mean_over_masks(masks: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Each mask's mean of a per-pixel map (NaN for an empty mask). einsum, not `@`: OpenBLAS's
    threaded gemv spins when two perception processes share two cores (bench perception: 4.6
    against 5.2 fps with `@`)."""
    flat = masks.reshape(len(masks), -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.einsum("ij,j->i", flat.astype(np.float32), values.reshape(-1).astype(np.float32)) / np.count_nonzero(flat, axis=1)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 0.0


class _Boxed:
    """A mask with its bounding box and area, so pairwise IoU only touches the boxes' overlap
    (most mask pairs in a frame do not overlap at all: full-frame IoUs dominated the merge)."""

    def __init__(self, mask: np.ndarray) -> None:
        rows = np.flatnonzero(mask.any(axis=1))
        cols = np.flatnonzero(mask.any(axis=0))
        self.mask = mask
        self.area = int(np.count_nonzero(mask))
        self.box = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) if len(rows) else (0, 0, 0, 0)

    def iou(self, other: "_Boxed") -> float:
        y0, y1 = max(self.box[0], other.box[0]), min(self.box[1], other.box[1])
        x0, x1 = max(self.box[2], other.box[2]), min(self.box[3], other.box[3])
        if y0 >= y1 or x0 >= x1:
            return 0.0
        inter = np.count_nonzero(self.mask[y0:y1, x0:x1] & other.mask[y0:y1, x0:x1])
        union = self.area + other.area - inter
        return inter / union if union else 0.0


def merge_masks(
    box_masks: np.ndarray,
    box_scores: np.ndarray,
    full_masks: np.ndarray,
    full_scores: np.ndarray,
    config: PerceptionConfig,
) -> MergedMasks:
    height, width = (box_masks if len(box_masks) else full_masks).shape[1:]
    kept: list[_Boxed] = []
    sources: list[str] = []
    scores: list[float] = []
    min_area = config.min_mask_area_px

    for idx in np.argsort(-np.asarray(box_scores), kind="stable"):
        mask = _Boxed(box_masks[idx])
        if mask.area < min_area:
            continue
        if any(mask.iou(other) >= config.merge_iou_threshold for other in kept):
            continue
        kept.append(mask)
        sources.append(SOURCE_BOX)
        scores.append(float(box_scores[idx]))

    box_union = np.zeros((height, width), bool)
    contour_union = np.zeros((height, width), bool)
    for boxed in kept:
        box_union |= boxed.mask
        contour_union |= dilated_boundary(boxed.mask)

    # Larger full masks first at equal score: they complete extents; fragments come after.
    full_areas = full_masks.reshape(len(full_masks), -1).sum(axis=1) if len(full_masks) else np.zeros(0)
    order = np.lexsort((-full_areas, -np.asarray(full_scores))) if len(full_masks) else []
    for idx in order:
        mask = full_masks[idx]
        area = int(full_areas[idx])
        if area < min_area:
            continue
        boxed = _Boxed(mask)
        if any(boxed.iou(other) >= config.merge_iou_threshold for other in kept):
            continue
        if np.count_nonzero(mask & box_union) / area > config.merge_inside_box_max:
            continue
        contour = dilated_boundary(mask)
        contour_px = np.count_nonzero(contour)
        if contour_px and np.count_nonzero(contour & contour_union) / contour_px > config.merge_boundary_overlap_max:
            continue
        kept.append(boxed)
        sources.append(SOURCE_FULL)
        scores.append(float(full_scores[idx]))
        contour_union |= contour

    kept = kept[: config.max_masks_per_frame]
    stacked = np.stack([k.mask for k in kept]) if kept else np.zeros((0, height, width), bool)
    return MergedMasks(stacked, tuple(sources[: len(kept)]), np.asarray(scores[: len(kept)], dtype=np.float64))


def add_adjacent_unions(merged: MergedMasks, config: PerceptionConfig) -> MergedMasks:
    """Propose the union of every two masks that (nearly) touch and stay object-sized: proposers
    split many objects in two (a two-coloured toy, a bear's arm in front of its body), and then
    no single mask shows the whole object. The union keeps both parts' masks; it only adds one,
    scored half the weaker part's score so it ranks after both (AP and fine-search order)."""
    n = len(merged.masks)
    room = config.max_masks_per_frame - n
    if n < 2 or room <= 0 or config.pair_union_max_fraction <= 0:
        return merged
    height, width = merged.masks.shape[1:]
    max_area = config.pair_union_max_fraction * height * width
    boxed = [_Boxed(m) for m in merged.masks]
    reach = config.pair_union_gap_px + 1  # a dilation by gap + 1 px bridges gap empty pixels
    kernel = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
    unions, scores = [], []
    for i in range(n):
        if boxed[i].area >= max_area:
            continue
        grown = cv2.dilate(merged.masks[i].astype(np.uint8), kernel).astype(bool)
        for j in range(i + 1, n):
            if boxed[i].area + boxed[j].area > max_area or not _boxes_near(boxed[i].box, boxed[j].box, reach):
                continue
            if np.any(grown & merged.masks[j]):
                unions.append(merged.masks[i] | merged.masks[j])
                scores.append(0.5 * min(merged.scores[i], merged.scores[j]))
                if len(unions) == room:
                    break
        if len(unions) == room:
            break
    return _appended(merged, unions, SOURCE_PAIR, scores)


def add_object_trims(merged: MergedMasks, object_prob: np.ndarray, threshold: float, config: PerceptionConfig) -> MergedMasks:
    """Each merged mask that the objectness map calls structure in at least
    config.object_trim_min_cut of its pixels, also proposed as the connected pieces of its pixels
    above threshold (a piece that repeats a kept mask by IoU, its parent included, is not added).
    A piece scores half its mask's score, so it ranks after the masks of equation (1)."""
    room = config.max_masks_per_frame - len(merged.masks)
    if config.object_trim_min_cut <= 0 or room <= 0 or not len(merged.masks):
        return merged
    objects = object_prob > threshold
    boxed = [_Boxed(m) for m in merged.masks]
    trims: list[np.ndarray] = []
    scores: list[float] = []
    for mask, box, score in zip(merged.masks, boxed, merged.scores):
        y0, y1, x0, x1 = box.box
        kept = mask[y0:y1, x0:x1] & objects[y0:y1, x0:x1]
        n = int(np.count_nonzero(kept))
        if n < config.min_mask_area_px or n > (1.0 - config.object_trim_min_cut) * box.area:
            continue
        count, labels, stats, _ = cv2.connectedComponentsWithStats(kept.astype(np.uint8), connectivity=4)
        for label in range(1, count):
            if stats[label, cv2.CC_STAT_AREA] < config.min_mask_area_px:
                continue
            piece = np.zeros_like(mask)
            piece[y0:y1, x0:x1] = labels == label
            piece_boxed = _Boxed(piece)
            if any(piece_boxed.iou(other) >= config.merge_iou_threshold for other in boxed):
                continue
            boxed.append(piece_boxed)
            trims.append(piece)
            scores.append(0.5 * float(score))
            if len(trims) == room:
                break
        if len(trims) == room:
            break
    return _appended(merged, trims, SOURCE_TRIM, scores)


def _appended(merged: MergedMasks, masks: list[np.ndarray], source: str, scores: list[float]) -> MergedMasks:
    if not masks:
        return merged
    return MergedMasks(np.concatenate([merged.masks, np.stack(masks)]), merged.sources + (source,) * len(masks),
                       np.concatenate([merged.scores, np.asarray(scores, np.float64)]))


def _boxes_near(a: tuple, b: tuple, reach: int) -> bool:
    """(y0, y1, x0, x1) boxes within reach pixels of each other (cheap reject before the pixel test)."""
    return a[0] - reach < b[1] and b[0] - reach < a[1] and a[2] - reach < b[3] and b[2] - reach < a[3]


def grow_into_depth_holes(masks: np.ndarray, depth: np.ndarray, grow_px: int) -> np.ndarray:
    """Each mask plus the depth-less pixels within grow_px of it: a stereo camera voids an
    object's silhouette rim, and the object's crop and extent should still include it. Pixels
    with depth are never added, so a mask cannot grow onto its neighbours."""
    if grow_px <= 0 or not len(masks):
        return masks
    with np.errstate(invalid="ignore"):
        holes = ~(np.isfinite(depth) & (depth > 0))
    if not holes.any():
        return masks
    kernel = np.ones((2 * grow_px + 1, 2 * grow_px + 1), np.uint8)
    grown = masks.copy()
    height, width = depth.shape
    for mask in grown:
        y0, y1, x0, x1 = _Boxed(mask).box
        if y1 == y0:
            continue
        y0, y1, x0, x1 = max(0, y0 - grow_px), min(height, y1 + grow_px), max(0, x0 - grow_px), min(width, x1 + grow_px)
        window = mask[y0:y1, x0:x1]  # a view: growing it grows the mask
        window |= cv2.dilate(window.astype(np.uint8), kernel).astype(bool) & holes[y0:y1, x0:x1]
    return grown


def extend_over_image_rim(masks: np.ndarray, depth: np.ndarray, rim_px: int) -> np.ndarray:
    """Each rim pixel joins the masks holding the first pixel inside the rim on its row (top and
    bottom) or column (left and right) when the two depths are continuous: segmenters that
    cannot judge the rim leave it out, and an object at the frame's edge then loses a strip of
    itself. Rows first, so the corners follow the extended rows."""
    if rim_px <= 0 or not len(masks):
        return masks
    height, width = depth.shape
    if min(height, width) <= 2 * rim_px:
        return masks
    d = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan).astype(np.float32)

    def continuous(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.abs(a - b) <= DEPTH_STEP_REL * np.minimum(a, b) + DEPTH_STEP_ABS_M  # NaN -> False

    out = masks.copy()
    for r in range(rim_px):
        for rim, inner in ((r, rim_px), (height - 1 - r, height - 1 - rim_px)):
            out[:, rim, :] |= out[:, inner, :] & continuous(d[rim], d[inner])
    for c in range(rim_px):
        for rim, inner in ((c, rim_px), (width - 1 - c, width - 1 - rim_px)):
            out[:, :, rim] |= out[:, :, inner] & continuous(d[:, rim], d[:, inner])
    return out
