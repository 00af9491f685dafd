"""Prompt-free, class-agnostic RGB-D segmentation: the default mask sources of equation (1).

No category list and no learned weights: objects are what stands out of the scene's large planes.
- FrameGeometry: back-projection, world-frame normals, large planes (floor, walls, furniture tops
  and sides) found as peaks of plane offsets per normal direction, depth discontinuities;
  islands lying on their enclosing plane in its colour rejoin it (stereo noise breaks planes).
- GeometricBoxProposer (source i, "box proposals"): boxes of the connected non-plane islands.
- DepthBoxSegmenter (box-guided refinement): inside each box, the non-plane pixels that are
  depth-continuous with the box's nearest dominant surface.
- ColourGeometricSegmenter (source ii, "full image"): colour regions (k-means colour labels) cut
  by depth edges, over non-plane pixels and over raised horizontal planes, so flat objects lying
  on a table top (a plate, a book) appear although they barely rise above it.
Up is taken from the camera pose (T_world_cam), which the robot knows from odometry.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

import cv2
import numpy as np

from falh.config import PerceptionConfig
from falh.frames import RGBDFrame
from falh.perception.crops import box_to_pixels
from falh.perception.interfaces import BoxSet, MaskSet
from falh.perception.merge import DEPTH_STEP_ABS_M, DEPTH_STEP_REL, mean_over_masks

# A jump of 3 % + 2 cm between neighbouring pixels is a surface boundary (falh.perception.merge).
DEPTH_EDGE_REL = DEPTH_STEP_REL
DEPTH_EDGE_ABS_M = DEPTH_STEP_ABS_M
# A "large plane" covers >= 1.2 % of the image (~1200 px at 424x240): floors, walls, table tops.
# Object faces are smaller at the distances the robot sees them from.
PLANE_MIN_FRACTION = 0.012
PLANE_TOL_M = 0.015
# Rendered depth is exact, so on clean frames (depth_noise_k = 0) a horizontal plane keeps only
# the pixels within 1 cm of its median height: at 1.5 cm it took in what lies flat on it (a
# remote, a plate, a laptop's base). Bench seeds 4-11, clean (never the reported 0-3): top-1
# 0.816 -> 0.836, top-3 0.863 -> 0.875, image 0.787 -> 0.809; 5-6 mm fragmented planes and lost
# retrieval (top-1 0.81), and a tight tolerance for vertical planes as well lost more (0.79).
PLANE_TOL_CLEAN_M = 0.010
# ... and >= 0.06 m^2 on its surface: furniture tops and sides, walls, floors. Object faces
# (a mug, a lamp shade, a cushion side) are smaller, however close they are.
PLANE_MIN_AREA_M2 = 0.06
PLANE_WHOLE_AREA_M2 = 0.25
PLANE_PIECE_AREA_M2 = 0.01
# Object-sized plane parts (a cushion lying flat, a basket's top, a laptop's lid) stay planes,
# so what stands on them is still cut off, and are also proposed as masks: as planes they had
# no mask at all. A horizontal part counts when it measures under OBJECT_MAX_EXTENT_M and lies
# above the floor (PART_MIN_HEIGHT_M); a vertical one when its whole plane does (a wall seen in
# small pieces between furniture is not an object). They are one flat face by construction, so
# geometric_prior's flat penalty would drop them all: they take PLANE_PART_WEIGHT x objectness,
# ranking after regular masks of the same shape. Bench seeds 4-11, clean: top-1 0.836 -> 0.848,
# top-3 0.875 -> 0.883.
# Enclosed holes at a mask's own depth are filled (fill_coplanar_holes): clean seeds 4-11,
# targets some mask covers 0.934 -> 0.938, top-k unchanged.
# Both only on clean depth: under sensor noise (planes grown by colour) together they changed
# text top-1 by +1, 0 and -1 queries on seeds 4-11 (256), 12-15 and 16-19 (~120 each), and by -2 on
# the reported seeds 0-3, so the noisy path (the closed loop's) runs without them.
PLANE_PARTS = True
PART_MIN_HEIGHT_M = 0.03
PLANE_PART_WEIGHT = 0.25
FILL_HOLES = True
MIN_SLANT_COS = 0.25
PLANE_STRIDE = 2  # grazing views: cap the per-pixel area stretch at 4x
UP_COS = 0.9  # normals within ~25 deg of up are horizontal surfaces
VERTICAL_SIN = 0.25
AZIMUTH_BINS = 36
# Islands larger than this share of the image are structure (a wall seen edge-on, a sofa), not
# a household object; they are not proposed.
MAX_OBJECT_FRACTION = 0.2
MIN_CONTRAST = 2.0  # an image with less std than this is a dead/black frame: no evidence at all
COLOUR_CLUSTERS = 8
# Median filter (px, 0 = off) on the RGB before k-means: D435i RGB noise splits a uniform wall
# between two colour clusters into speckle masks. Off until a closed-loop run shows a gain
# (bench seeds 4-7 with sensor noise, with SPECK_UNFOUND_PLANES: top-1 0.763 -> 0.778, top-3
# 0.800 -> 0.830; docs/models.md, "Speckle masks on noisy walls").
COLOUR_DENOISE_PX = 0
RAISED_PLANE_M = 0.15
BORDER_PX = 2
# Islands filling less than this share of their box are furniture frames joined to the objects
# they hold (a bookshelf and its cans); proposing them would swallow those objects.
MIN_ISLAND_FILL = 0.35
# Half the thickness of the structures cut away from frame-like islands: a table's edge, legs
# and shelf boards are 3-6 px wide at the distances the robot sees them from.
THIN_PX = 3
CUT_THIN = False
OBJECT_MAX_EXTENT_M = 0.7
OBJECT_MIN_EXTENT_M = 0.03
FLAT_COS = float(np.cos(np.radians(15)))
FLAT_FREE = 0.4  # up to this share of normals on one face, no penalty
FLAT_FLOOR = 0.05
# Normals beside a depth hole (a stereo camera voids both sides of every silhouette) are taken
# from the depth filled by its farthest neighbour within this many pixels: without it, every hole
# is ringed by pixels without a normal, i.e. not on any plane, and the ring becomes an "object".
# On bench seeds 4-11 with the D435i model (never the reported 0-3): ap50 0.33 -> 0.37, top-1
# 0.74 -> 0.75.
NORMAL_HOLE_FILL_PX = 2
# Depth noise (PerceptionConfig.depth_noise_k > 0: the sensor's sigma = k z^2 per pixel). Under
# a D435i's noise (k = 0.01: ~1.3 cm at 2.5 m after the 5 px median) 2-pixel normals scatter by
# 20-30 degrees, so only ~33 % of the structure's pixels passed the plane test on noisy bench
# frames (seeds 4-5) and the rest broke into speckle masks. Then:
# - where no depth edge or hole lies within NORMAL_WIDE_PX along an axis, that axis's difference
#   spans +-NORMAL_WIDE_PX pixels (edge-aware: objects keep their sharp 2-pixel normals at their
#   silhouettes). Structure on planes 0.33 -> 0.57, object pixels on planes 0.05 -> 0.06;
# - each plane found by the normal test grows over the connected pixels whose points lie on it
#   within max(its tolerance, PLANE_GROW_NOISE_RATIO k z^2) and whose colour (Lab of a 5 px RGB
#   median) is within PLANE_GROW_COLOUR_DE of the plane's median: noisy normals no longer decide,
#   and an object touching the plane differs in colour. Structure on planes 0.79, object pixels
#   0.07. Bench seeds 4-7 / 8-11 with sensor noise (docs/models.md): top-1 0.763 -> 0.800 /
#   0.736 -> 0.744, top-3 0.800 -> 0.844 / 0.802 -> 0.843, image 0.692 -> 0.745 / 0.629 -> 0.685,
#   masks per frame 22.4 -> 15.7 / 22.7 -> 13.3.
# Clean depth (k = 0) keeps the 2-pixel normals and the plain plane test: on clean renders the
# growth cost top-1 (0.800 -> 0.770 on seeds 4-7), as precise normals already find the planes.
NORMAL_WIDE_PX = 6
PLANE_GROW_NOISE_RATIO = 0.4  # the 5 px median leaves ~0.4 of the per-pixel sigma
PLANE_GROW_COLOUR_DE = 15.0
PLANE_GROW_MAX_NZ = 0.7  # a vertical plane does not grow onto up-facing pixels (a table top at its foot)
# Plane specks: an island enclosed by a plane (>= SPECK_ENCLOSED of the ring SPECK_RING_PX around
# it lies on planes) whose points sit on the ring's fitted plane (90th percentile of |residual|
# below max(SPECK_MIN_M, SPECK_NOISE_K z^2): the depth noise of a median-filtered D435i) and whose
# colour is the ring's (median Lab distance <= SPECK_COLOUR_DE) is a piece of that wall or floor
# whose noisy normals failed the plane test. A flat object lying on a table differs in colour, so
# it stays. On seeds 4-11 with sensor noise: ap50 0.37 -> 0.42, 25 -> 22.5 masks per frame; on
# clean renders: top-3 0.848 -> 0.859, ap50 0.545 -> 0.562 (without the colour test top-3 fell to 0.824).
SPECK_RING_PX = 2
SPECK_ENCLOSED = 0.6
SPECK_MIN_M = 0.015
SPECK_NOISE_K = 0.006
SPECK_COLOUR_DE = 10.0
# Specks whose ring was not found on a plane (the plane test misses noisy walls) count when the
# ring is flat by itself within SPECK_UNFOUND_TOLERANCE x the speck tolerance. Off, as above.
SPECK_UNFOUND_PLANES = False
SPECK_UNFOUND_TOLERANCE = 1.0
MIN_SIDE_PX = 3  # slivers thinner than this are plane borders, not objects  # horizontal planes above this are furniture tops (below: the floor)


@dataclass
class FrameGeometry:
    valid: np.ndarray  # (H, W) finite positive depth
    plane: np.ndarray  # (H, W) pixels on a large plane
    raised: np.ndarray  # (H, W) pixels on a large horizontal plane above the floor
    edges: np.ndarray  # (H, W) far side of a depth discontinuity
    islands: np.ndarray  # (H, W) int32 labels of connected non-plane regions (0 = none)
    island_stats: np.ndarray  # cv2 stats per label
    depth: np.ndarray
    world: np.ndarray | None = None  # (H, W, 3) world points (NaN where invalid)
    normals: np.ndarray | None = None  # (H, W, 3) unit normals facing the camera (0 where invalid)
    plane_parts: np.ndarray | None = None  # (H, W) int32 labels of object-sized plane parts (0 = none)

    @property
    def empty(self) -> bool:
        return not self.valid.any()


def _depth_edges(depth: np.ndarray) -> np.ndarray:
    d = np.where(np.isfinite(depth), depth, np.inf)
    edges = np.zeros(depth.shape, bool)
    for axis in (0, 1):
        a = d[:-1, :] if axis == 0 else d[:, :-1]
        b = d[1:, :] if axis == 0 else d[:, 1:]
        with np.errstate(invalid="ignore"):
            thresh = DEPTH_EDGE_REL * np.minimum(a, b) + DEPTH_EDGE_ABS_M
            far_b = (b - a) > thresh  # b is farther: b is on the far side
            far_a = (a - b) > thresh
        if axis == 0:
            edges[1:, :] |= far_b
            edges[:-1, :] |= far_a
        else:
            edges[:, 1:] |= far_b
            edges[:, :-1] |= far_a
    return edges


def _camera_to_world(K: np.ndarray, R: np.ndarray, t: np.ndarray, z: np.ndarray) -> list[np.ndarray]:
    """World x, y, z planes of the back-projected depth z (optical frame -> world by R, t)."""
    h, w = z.shape
    xc = ((np.arange(w, dtype=np.float32) - np.float32(K[0, 2])) / np.float32(K[0, 0]))[None, :] * z
    yc = ((np.arange(h, dtype=np.float32) - np.float32(K[1, 2])) / np.float32(K[1, 1]))[:, None] * z
    return [R[i, 0] * xc + R[i, 1] * yc + R[i, 2] * z + t[i] for i in range(3)]


def _world_points_and_normals(frame: RGBDFrame, valid: np.ndarray, wide: int = 0):
    """World points, camera-facing unit normals, their validity and each pixel's metric area.
    Component-wise (one contiguous (H, W) plane per coordinate): ~3x faster than (H, W, 3) ops.
    wide > 0: edge-aware +-wide pixel differences where the window stays on one surface."""
    K = frame.K
    z = np.where(valid, frame.depth, np.nan).astype(np.float32)
    R = frame.T_world_cam[:3, :3].astype(np.float32)
    t = frame.T_world_cam[:3, 3].astype(np.float32)
    p = _camera_to_world(K, R, t, z)
    # Normals from 2-pixel central differences (less noise than 1-pixel ones, still sharp edges),
    # over the depth with its holes filled from their farthest neighbour.
    window = np.ones((2 * NORMAL_HOLE_FILL_PX + 1,) * 2, np.uint8)
    farthest = cv2.dilate(np.where(valid, frame.depth, 0).astype(np.float32), window)
    z_filled = np.where(valid, z, np.where(farthest > 0, farthest, np.nan)).astype(np.float32)
    if wide:  # the axes along which a +-wide window stays on one surface and inside the image
        broken = (_depth_edges(frame.depth) | ~np.isfinite(z_filled)).astype(np.uint8)
        wide_x = cv2.dilate(broken, np.ones((1, 2 * wide + 1), np.uint8)) == 0
        wide_y = cv2.dilate(broken, np.ones((2 * wide + 1, 1), np.uint8)) == 0
        wide_x[:, :wide] = wide_x[:, -wide:] = False
        wide_y[:wide, :] = wide_y[-wide:, :] = False
    dx, dy = [], []
    for c in _camera_to_world(K, R, t, z_filled):
        ddx = np.zeros_like(c)
        ddy = np.zeros_like(c)
        ddx[:, 2:-2] = c[:, 4:] - c[:, :-4]
        ddy[2:-2, :] = c[4:, :] - c[:-4, :]
        if wide:  # scaled to the 4-pixel span, so the cross product keeps its magnitude's meaning
            wx = np.zeros_like(c)
            wy = np.zeros_like(c)
            wx[:, wide:-wide] = (c[:, 2 * wide:] - c[:, :-2 * wide]) * np.float32(2.0 / wide)
            wy[wide:-wide, :] = (c[2 * wide:, :] - c[:-2 * wide, :]) * np.float32(2.0 / wide)
            ddx = np.where(wide_x, wx, ddx)
            ddy = np.where(wide_y, wy, ddy)
        dx.append(ddx)
        dy.append(ddy)
    n = [dx[1] * dy[2] - dx[2] * dy[1], dx[2] * dy[0] - dx[0] * dy[2], dx[0] * dy[1] - dx[1] * dy[0]]
    norm = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    to_cam = [t[i] - p[i] for i in range(3)]
    dist = np.sqrt(to_cam[0] * to_cam[0] + to_cam[1] * to_cam[1] + to_cam[2] * to_cam[2])
    with np.errstate(invalid="ignore", divide="ignore"):
        facing = (n[0] * to_cam[0] + n[1] * to_cam[1] + n[2] * to_cam[2]) / norm
        ok = valid & np.isfinite(facing) & (norm > 0)
        # Orient every normal towards the camera.
        scale = np.where(ok, np.where(facing < 0, -1.0, 1.0) / norm, 0.0).astype(np.float32)
        # Metric area each pixel covers on its surface: z^2 / (fx fy), stretched by the viewing slant.
        slant = np.abs(facing) / dist
    normals = np.stack([c * scale for c in n], axis=-1)
    pixel_area = np.where(ok, z * z / np.float32(K[0, 0] * K[1, 1]) / np.maximum(slant, MIN_SLANT_COS), 0.0).astype(np.float32)
    return np.stack(p, axis=-1), normals, ok, pixel_area


def _large_parts(on: np.ndarray, pixel_area: np.ndarray, min_area_m2: float) -> np.ndarray:
    """The connected parts of a plane hypothesis that are large in metres, not only in pixels:
    a lamp shade or a laptop lid close to the camera fills many pixels but is no wall or table."""
    count, labels = cv2.connectedComponents(on.astype(np.uint8), connectivity=4)
    if count <= 1:
        return on
    area = np.bincount(labels.ravel(), weights=pixel_area.ravel(), minlength=count)
    # A large plane seen in pieces (a shelf's back panel between its boards): every piece of it
    # that is not tiny belongs to it.
    keep = (area >= min_area_m2) | ((area[1:].sum() >= PLANE_WHOLE_AREA_M2) & (area >= PLANE_PIECE_AREA_M2))
    keep[0] = False
    return keep[labels]


def _peaks(values: np.ndarray, bin_m: float, min_count: int) -> list[float]:
    if len(values) < min_count:
        return []
    values = values[np.isfinite(values)].astype(np.float64)
    if len(values) < min_count:
        return []
    lo = np.floor(values.min() / bin_m) * bin_m
    # Rounding can put the minimum a hair below its own bin's edge: bin -1 would crash bincount.
    bins = np.maximum(np.floor((values - lo) / bin_m).astype(np.int64), 0)
    counts = np.bincount(bins)
    # Sum of 3 neighbouring bins, so a plane straddling a bin border is still one peak.
    smooth = counts.astype(np.int64).copy()
    smooth[1:] += counts[:-1]
    smooth[:-1] += counts[1:]
    peaks = []
    for b in np.argsort(-smooth):
        if smooth[b] < min_count:
            break
        if any(abs(b - q) <= 2 for q in peaks):
            continue
        peaks.append(int(b))
        if len(peaks) >= 8:
            break
    return [lo + (b + 0.5) * bin_m for b in peaks]


def _grow_plane(seed: np.ndarray, near: np.ndarray, lab: np.ndarray | None) -> np.ndarray:
    """The seed plus the pixels of `near` (on the plane's equation) connected to it, of its colour."""
    if lab is not None and PLANE_GROW_COLOUR_DE > 0:
        near = near & (np.linalg.norm(lab - np.median(lab[seed], 0), axis=-1) < PLANE_GROW_COLOUR_DE)
    count, labels = cv2.connectedComponents((near | seed).astype(np.uint8), connectivity=4)
    hit = np.zeros(count, bool)
    hit[labels[seed]] = True
    hit[0] = False
    return hit[labels]


def _find_planes(world: np.ndarray, n: np.ndarray, ok: np.ndarray, pixel_area: np.ndarray, min_count: int,
                 z: np.ndarray | None = None, lab: np.ndarray | None = None, depth_noise_k: float = 0.0):
    """Large horizontal planes (peaks of height among up-facing pixels) and large vertical ones
    (peaks of offset per normal azimuth), each kept where it is large in metres; under depth
    noise (depth_noise_k > 0) each then grows over the pixels on its equation (z: depth, lab:
    colour, both at the same stride as the rest). On clean depth, also the labels of their
    object-sized parts (PLANE_PARTS)."""
    plane = np.zeros(ok.shape, bool)
    raised = np.zeros(ok.shape, bool)
    parts = np.zeros(ok.shape, np.int32)
    grow = depth_noise_k > 0 and z is not None
    if grow:
        noise = PLANE_GROW_NOISE_RATIO * depth_noise_k * z * z
        tol_h, tol_v = np.maximum(PLANE_TOL_M, noise), np.maximum(2 * PLANE_TOL_M, 2 * noise)
    up = ok & (n[..., 2] > UP_COS)
    heights = world[..., 2]
    for z0 in _peaks(heights[up], 0.01, min_count):
        on = up & (np.abs(heights - z0) < PLANE_TOL_M)
        if not grow and PLANE_TOL_CLEAN_M < PLANE_TOL_M and on.any():
            z0 = float(np.median(heights[on]))
            on = up & (np.abs(heights - z0) < PLANE_TOL_CLEAN_M)
        if on.sum() >= min_count:
            on = _large_parts(on, pixel_area, PLANE_MIN_AREA_M2)
            if grow and on.any():
                on = _grow_plane(on, ok & (np.abs(heights - z0) < tol_h), lab)
            plane |= on
            if z0 > RAISED_PLANE_M:
                raised |= on
            if PLANE_PARTS and not grow and z0 > PART_MIN_HEIGHT_M:
                _add_object_sized_parts(parts, on, world, pixel_area, whole=False)
    vertical = ok & (np.abs(n[..., 2]) < VERTICAL_SIN)
    # Pixels without a normal are NaN; they are never `vertical`, so any bin will do for them.
    azimuth = np.nan_to_num(np.arctan2(n[..., 1], n[..., 0]))
    abin = np.floor((azimuth + np.pi) / (2 * np.pi) * AZIMUTH_BINS).astype(np.int64) % AZIMUTH_BINS
    counts = np.bincount(abin[vertical], minlength=AZIMUTH_BINS)
    for b in np.flatnonzero(counts >= min_count):
        centre = -np.pi + (b + 0.5) * 2 * np.pi / AZIMUTH_BINS
        normal = np.array([np.cos(centre), np.sin(centre)], np.float32)
        near = vertical & (np.cos(azimuth - centre) > np.cos(np.radians(12)))
        offsets = world[..., 0] * normal[0] + world[..., 1] * normal[1]
        for d0 in _peaks(offsets[near], 0.02, min_count):
            on = near & (np.abs(offsets - d0) < 2 * PLANE_TOL_M)
            if on.sum() >= min_count:
                on = _large_parts(on, pixel_area, PLANE_MIN_AREA_M2)
                if grow and on.any():
                    on = _grow_plane(on, ok & (np.abs(offsets - d0) < tol_v) & (np.abs(n[..., 2]) < PLANE_GROW_MAX_NZ), lab)
                plane |= on
                if PLANE_PARTS and not grow:
                    _add_object_sized_parts(parts, on, world, pixel_area, whole=True)
    return plane, raised, parts


def _extent(points: np.ndarray) -> float:
    points = points[np.isfinite(points).all(1)]
    if len(points) < 8:
        return 0.0
    if len(points) > 400:
        points = points[:: len(points) // 400]
    lo, hi = np.percentile(points, [5, 95], axis=0)
    return float(np.linalg.norm(hi - lo))


def _add_object_sized_parts(parts: np.ndarray, on: np.ndarray, world: np.ndarray, pixel_area: np.ndarray,
                            whole: bool) -> None:
    """Label the connected parts of a plane that measure like an object: a laptop lid, a
    cushion lying flat, the top of a basket. They stay planes (what stands on them is still cut
    off), and are also proposed as masks. `whole`: the plane as a whole must be object-sized
    (a wall seen in small pieces between furniture is not)."""
    if not on.any() or (whole and _extent(world[on]) >= OBJECT_MAX_EXTENT_M):
        return
    count, labels, stats, _ = cv2.connectedComponentsWithStats(on.astype(np.uint8), connectivity=4)
    # A flat part spanning under OBJECT_MAX_EXTENT_M covers under its square: larger ones (the
    # floor, a table top) need no extent.
    area = np.bincount(labels.ravel(), weights=pixel_area.ravel(), minlength=count)
    next_label = int(parts.max()) + 1
    for label in np.flatnonzero(area[1:] < OBJECT_MAX_EXTENT_M ** 2) + 1:
        x, y, w, h = (int(v) for v in stats[label, :4])
        part = labels[y:y + h, x:x + w] == label
        if whole or _extent(world[y:y + h, x:x + w][part]) < OBJECT_MAX_EXTENT_M:
            parts[y:y + h, x:x + w][part] = next_label
            next_label += 1


def fill_coplanar_holes(mask: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The mask with its enclosed holes filled where they lie at the mask's own depth (a
    laptop's screen inside its bezel, a label on a bottle taken into a plane): an object seen
    whole has no holes, except those that show what is behind it (a mug's handle)."""
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return mask
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    crop = mask[y0:y1, x0:x1]
    count, labels = cv2.connectedComponents((~crop).astype(np.uint8), connectivity=4)
    if count <= 1:
        return mask
    enclosed = np.ones(count, bool)
    enclosed[0] = False
    enclosed[np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])] = False
    if not enclosed.any():
        return mask
    d = depth[y0:y1, x0:x1]
    z_mask = float(np.median(d[crop & (d > 0)])) if (crop & (d > 0)).any() else 0.0
    out = mask.copy()
    for label in np.flatnonzero(enclosed):
        hole = labels == label
        z_hole = d[hole & (d > 0)]
        if len(z_hole) and abs(float(np.median(z_hole)) - z_mask) <= z_mask * DEPTH_EDGE_REL + DEPTH_EDGE_ABS_M:
            out[y0:y1, x0:x1] |= hole
    return out


def analyse(frame: RGBDFrame, min_area: int, depth_noise_k: float = 0.0) -> FrameGeometry:
    h, w = frame.shape
    depth = frame.depth
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth) & (depth > 0)
    if frame.rgb.std() < MIN_CONTRAST:
        valid = np.zeros_like(valid)
    plane = np.zeros((h, w), bool)
    raised = np.zeros((h, w), bool)
    plane_parts = np.zeros((h, w), np.int32)
    edges = _depth_edges(depth)
    world = n = None
    if valid.sum() >= min_area:
        world, n, ok, pixel_area = _world_points_and_normals(frame, valid, NORMAL_WIDE_PX if depth_noise_k > 0 else 0)
        # Planes are large by definition: finding them on every PLANE_STRIDE-th pixel loses
        # nothing but a pixel of their border, and costs a quarter.
        st = PLANE_STRIDE
        lab = None
        if depth_noise_k > 0 and PLANE_GROW_COLOUR_DE > 0:
            lab = cv2.cvtColor(cv2.medianBlur(np.ascontiguousarray(frame.rgb), 5), cv2.COLOR_RGB2LAB)[::st, ::st].astype(np.float32)
        plane_s, raised_s, parts_s = _find_planes(world[::st, ::st], n[::st, ::st], ok[::st, ::st], pixel_area[::st, ::st] * st * st,
                                         int(PLANE_MIN_FRACTION * h * w) // (st * st),
                                         np.where(valid, depth, 0.0)[::st, ::st].astype(np.float32), lab, depth_noise_k)
        plane = cv2.resize(plane_s.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
        raised = cv2.resize(raised_s.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
        plane_parts = cv2.resize(parts_s, (w, h), interpolation=cv2.INTER_NEAREST)
    # Plane masks are ragged at their borders (normals blur across edges): close small holes.
    plane = cv2.morphologyEx(plane.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).astype(bool) & valid
    objects = valid & ~plane & ~edges
    # The 2-pixel image rim has no central-difference normal, so no plane label: leave it out.
    objects[:BORDER_PX, :] = objects[-BORDER_PX:, :] = False
    objects[:, :BORDER_PX] = objects[:, -BORDER_PX:] = False
    objects = cv2.morphologyEx(objects.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    if CUT_THIN:
        objects = _cut_thin_structures(objects, min_area)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(objects, connectivity=4)
    if world is not None:
        specks, raised_specks = _plane_specks(labels, stats, plane, raised, world, depth, frame.rgb, min_area)
        if specks.any():
            plane = plane | specks
            raised = raised | raised_specks
            objects[specks] = 0
            count, labels, stats, _ = cv2.connectedComponentsWithStats(objects, connectivity=4)
    return FrameGeometry(valid, plane, raised, edges, labels.astype(np.int32), stats, depth, world, n,
                         np.where(valid & ~edges, plane_parts, 0))


def _plane_specks(labels: np.ndarray, stats: np.ndarray, plane: np.ndarray, raised: np.ndarray, world: np.ndarray,
                  depth: np.ndarray, rgb: np.ndarray, min_area: int) -> tuple[np.ndarray, np.ndarray]:
    """The islands that are pieces of the plane around them (see SPECK_ENCLOSED), and those of
    them that lie on a raised plane (a table top), which stay raised like their plane."""
    h, w = labels.shape
    specks = np.zeros((h, w), bool)
    raised_specks = np.zeros((h, w), bool)
    r = SPECK_RING_PX
    kernel = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
    for label in range(1, len(stats)):
        x, y, bw, bh, area = (int(v) for v in stats[label])
        if area < min_area or area > MAX_OBJECT_FRACTION * h * w:
            continue
        x0, y0, x1, y1 = max(0, x - r), max(0, y - r), min(w, x + bw + r), min(h, y + bh + r)
        island = labels[y0:y1, x0:x1] == label
        ring = cv2.dilate(island.astype(np.uint8), kernel).astype(bool) & ~island
        ring_plane = ring & plane[y0:y1, x0:x1]
        on_found_plane = ring_plane.sum() >= max(8, SPECK_ENCLOSED * ring.sum())
        if not on_found_plane:
            if not SPECK_UNFOUND_PLANES:
                continue
            ring_plane = ring  # the plane test may have missed a noisy wall: the ring must then be flat by itself
        window = world[y0:y1, x0:x1]
        around, inside = window[ring_plane].astype(np.float64), window[island].astype(np.float64)
        around, inside = around[np.isfinite(around).all(1)], inside[np.isfinite(inside).all(1)]
        if len(around) < 8 or len(inside) < 8:
            continue
        centre = around.mean(0)
        normal = np.linalg.svd(around - centre, full_matrices=False)[2][-1]  # the ring's least-squares plane
        z = float(np.nanmedian(depth[y0:y1, x0:x1][island]))
        tolerance = max(SPECK_MIN_M, SPECK_NOISE_K * z * z) * (1.0 if on_found_plane else SPECK_UNFOUND_TOLERANCE)
        if not on_found_plane and np.percentile(np.abs((around - centre) @ normal), 90) >= tolerance:
            continue  # the ring itself is not one plane: the island stands among several surfaces
        if np.percentile(np.abs((inside - centre) @ normal), 90) >= tolerance:
            continue  # stands out of the plane: an object
        lab = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2LAB).astype(np.float32)
        if np.linalg.norm(np.median(lab[island], 0) - np.median(lab[ring_plane], 0)) > SPECK_COLOUR_DE:
            continue  # lies on the plane but is not of it: a flat object (a book, a plate)
        specks[y0:y1, x0:x1] |= island
        if (ring_plane & raised[y0:y1, x0:x1]).sum() * 2 > ring_plane.sum():
            raised_specks[y0:y1, x0:x1] |= island
    return specks, raised_specks


def _cut_thin_structures(objects: np.ndarray, min_area: int) -> np.ndarray:
    """Split frame-like islands (a table's front edge and legs with the things standing on it, a
    shelf's boards with its cans) into their thick parts: pixels within THIN_PX of the island's
    border are dropped, each remaining core grows back by THIN_PX inside the island. Structures
    thinner than 2 * THIN_PX vanish, objects keep their outline."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(objects, connectivity=4)
    out = objects.astype(bool)
    h, w = objects.shape
    for label in range(1, count):
        x, y, bw, bh, area = (int(v) for v in stats[label])
        if area < min_area or (area >= MIN_ISLAND_FILL * bw * bh and area <= MAX_OBJECT_FRACTION * h * w):
            continue
        x0, y0, x1, y1 = max(0, x - 1), max(0, y - 1), min(w, x + bw + 1), min(h, y + bh + 1)
        island = (labels[y0:y1, x0:x1] == label).astype(np.uint8)
        core = (cv2.distanceTransform(island, cv2.DIST_L2, 3) > THIN_PX).astype(np.uint8)
        grown = cv2.dilate(core, np.ones((2 * THIN_PX + 1, 2 * THIN_PX + 1), np.uint8)) & island
        # Cores that touch after growing stay one part; thin links between them are cut.
        n_parts, parts = cv2.connectedComponents(core, connectivity=8)
        if n_parts <= 2:
            continue  # one thick part: nothing to split
        region = out[y0:y1, x0:x1]
        region[island.astype(bool)] = False
        region |= grown.astype(bool)
        # Keep the grown cores apart: a pixel claimed by two cores is a seam, not an object.
        owner = cv2.dilate(parts.astype(np.float32), np.ones((2 * THIN_PX + 1, 2 * THIN_PX + 1), np.uint8))
        owner_min = -cv2.dilate(-np.where(parts > 0, parts, n_parts + 1).astype(np.float32),
                                np.ones((2 * THIN_PX + 1, 2 * THIN_PX + 1), np.uint8))
        region &= ~((owner != owner_min) & grown.astype(bool))
    return out.astype(np.uint8)


class _GeometryCache:
    """The three default backends analyse the same frame; compute it once per frame object."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frame: RGBDFrame | None = None
        self._key: tuple | None = None
        self._geometry: FrameGeometry | None = None

    def get(self, frame: RGBDFrame, min_area: int, depth_noise_k: float = 0.0) -> FrameGeometry:
        key = (min_area, depth_noise_k)
        with self._lock:
            if self._frame is frame and self._key == key and self._geometry is not None:
                return self._geometry
        geometry = analyse(frame, min_area, depth_noise_k)
        with self._lock:
            self._frame, self._key, self._geometry = frame, key, geometry
        return geometry


GEOMETRY = _GeometryCache()


def objectness(mask_area: int, bbox_w: int, bbox_h: int, touches_border: bool) -> float:
    """Compact, not too thin, not cut by the image border: what household objects look like.
    A prior on shape only; it names no category."""
    fill = mask_area / max(1, bbox_w * bbox_h)
    aspect = max(bbox_w, bbox_h) / max(1, min(bbox_w, bbox_h))
    score = fill * min(1.0, 3.0 / aspect) * min(1.0, mask_area / 400.0) ** 0.25
    return float(score * (0.6 if touches_border else 1.0))


def geometric_prior(geometry: FrameGeometry, mask: np.ndarray, x: int = 0, y: int = 0, flat_penalty: bool = True) -> float:
    """How much a region looks like a household object in 3-D, from depth alone (no category
    list): (a) size: objects measure ~3-70 cm (5-95 % extent of their points); much larger is
    furniture or structure, much smaller a plane's ragged border; (b) shape: objects are curved
    or many-faced, while a region whose normals nearly all agree is one flat face, i.e. a
    furniture part or a piece of wall (measured on held-out tuning renders: regions with more
    than half their normals within 15 deg of the median normal were objects ~5 % of the time,
    the others ~34 %). `mask` may be a crop whose top-left corner is (x, y)."""
    if geometry.world is None:
        return 1.0
    h, w = mask.shape
    pts = geometry.world[y:y + h, x:x + w][mask]
    normals = geometry.normals[y:y + h, x:x + w][mask]
    good = np.isfinite(pts).all(1)
    pts, normals = pts[good], normals[good]
    if len(pts) < 8:
        return 0.0
    if len(pts) > 400:
        normals = normals[:: len(pts) // 400]
    extent = _extent(pts)
    if extent > OBJECT_MAX_EXTENT_M:
        prior = max(0.05, OBJECT_MAX_EXTENT_M / extent) ** 2
    elif extent < OBJECT_MIN_EXTENT_M:
        prior = extent / OBJECT_MIN_EXTENT_M
    else:
        prior = 1.0
    normals = normals[np.abs(normals).sum(1) > 0]
    if flat_penalty and len(normals) >= 8:
        median = np.median(normals, axis=0)
        median /= max(float(np.linalg.norm(median)), 1e-9)
        flat = float(np.mean(normals @ median > FLAT_COS))
        prior *= float(np.clip((1.0 - flat) / (1.0 - FLAT_FREE), FLAT_FLOOR, 1.0))
    return float(prior)


def _region_objectness(x: int, y: int, bw: int, bh: int, area: int, shape: tuple[int, int], min_area: int) -> float | None:
    """objectness of a region with this box and area; None when it cannot be an object: under
    min_area, a large share of the image (structure), or a sliver (a plane's border)."""
    h, w = shape
    if area < min_area or area > MAX_OBJECT_FRACTION * h * w or min(bw, bh) < MIN_SIDE_PX:
        return None
    border = x <= BORDER_PX or y <= BORDER_PX or x + bw >= w - BORDER_PX or y + bh >= h - BORDER_PX
    return objectness(area, bw, bh, border)


def _island_boxes(geometry: FrameGeometry, shape: tuple[int, int], min_area: int) -> tuple[np.ndarray, np.ndarray]:
    boxes, scores = [], []
    for label in range(1, len(geometry.island_stats)):
        x, y, bw, bh, area = (int(v) for v in geometry.island_stats[label])
        shape_score = _region_objectness(x, y, bw, bh, area, shape, min_area)
        if shape_score is None:
            continue
        if area < MIN_ISLAND_FILL * bw * bh:
            continue  # a frame-like island (shelf, chair, table legs + what stands on them): left to the colour source
        boxes.append([x, y, x + bw, y + bh])
        scores.append(shape_score * geometric_prior(geometry, geometry.islands[y:y + bh, x:x + bw] == label, x, y))
    return np.array(boxes, np.float64).reshape(-1, 4), np.array(scores, np.float64)


class GeometricBoxProposer:
    def __init__(self, config: PerceptionConfig) -> None:
        self.min_area = config.min_mask_area_px
        self.depth_noise_k = config.depth_noise_k
        self.min_score = config.models.min_region_score

    def propose(self, frame: RGBDFrame) -> BoxSet:
        geometry = GEOMETRY.get(frame, self.min_area, self.depth_noise_k)
        if geometry.empty:
            return BoxSet.empty()
        boxes, scores = _island_boxes(geometry, frame.shape, self.min_area)
        keep = scores >= self.min_score
        return BoxSet(boxes[keep], scores[keep])


class DepthBoxSegmenter:
    """Box-guided refinement: the object in a box is the non-plane surface nearest the camera
    that fills the box's centre; pixels joined to it without a depth jump belong to it."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.min_area = config.min_mask_area_px
        self.depth_noise_k = config.depth_noise_k

    def segment_boxes(self, frame: RGBDFrame, boxes: np.ndarray) -> np.ndarray:
        geometry = GEOMETRY.get(frame, self.min_area, self.depth_noise_k)
        masks = np.zeros((len(boxes), *frame.shape), bool)
        if geometry.empty:
            return masks
        free = geometry.valid & ~geometry.plane & ~geometry.edges
        for i, box in enumerate(boxes):
            x0, y0, x1, y1 = box_to_pixels(box, frame.shape)
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            region = free[y0:y1, x0:x1].astype(np.uint8)
            count, labels, stats, _ = cv2.connectedComponentsWithStats(region, connectivity=4)
            if count <= 1:
                continue
            # The component with most pixels in the box's central half wins; ties -> the larger.
            cy0, cy1 = (y1 - y0) // 4, max((y1 - y0) * 3 // 4, (y1 - y0) // 4 + 1)
            cx0, cx1 = (x1 - x0) // 4, max((x1 - x0) * 3 // 4, (x1 - x0) // 4 + 1)
            centre = np.bincount(labels[cy0:cy1, cx0:cx1].ravel(), minlength=count)[1:]
            best = 1 + int(np.argmax(centre * 1e6 + stats[1:, cv2.CC_STAT_AREA]))
            masks[i, y0:y1, x0:x1] = labels == best
            if FILL_HOLES and self.depth_noise_k == 0:
                masks[i] = fill_coplanar_holes(masks[i], geometry.depth)
        return masks


# Full-image regions score at half their shape and 3-D prior, so box masks keep precedence in
# equation (1).
COLOUR_REGION_WEIGHT = 0.5


def scored_regions(region: np.ndarray, geometry: FrameGeometry, min_area: int, min_score: float, weight: float,
                   flat_penalty: bool = True) -> list[tuple[np.ndarray, float]]:
    """The 4-connected components of a candidate map that can be objects, with their scores
    (weight x pixel shape x 3-D prior), those below min_score dropped."""
    h, w = region.shape
    count, comp, stats, _ = cv2.connectedComponentsWithStats(region.astype(np.uint8), connectivity=4)
    out = []
    for label in range(1, count):
        x, y, bw, bh, area = (int(v) for v in stats[label])
        shape_score = _region_objectness(x, y, bw, bh, area, (h, w), min_area)
        if shape_score is None:
            continue
        score = weight * shape_score * geometric_prior(geometry, comp[y:y + bh, x:x + bw] == label, x, y, flat_penalty)
        if score >= min_score:
            out.append((comp == label, score))
    return out


class ColourGeometricSegmenter:
    """Full-image source: colour regions split by depth edges, over non-plane pixels and raised
    horizontal planes (table tops), dropping each raised plane's dominant colour (the top itself)."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.min_area = config.min_mask_area_px
        self.depth_noise_k = config.depth_noise_k
        self.min_score = config.models.min_region_score
        self._criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 10, 1.0)

    def _colour_labels(self, rgb: np.ndarray, where: np.ndarray) -> np.ndarray:
        rows, cols = np.nonzero(where)
        if COLOUR_DENOISE_PX:
            rgb = cv2.medianBlur(np.ascontiguousarray(rgb), COLOUR_DENOISE_PX)
        lab = cv2.cvtColor(np.ascontiguousarray(rgb[rows, cols][None]), cv2.COLOR_RGB2LAB)[0].astype(np.float32)
        sample = lab[:: max(1, len(lab) // 4000)]
        k = min(COLOUR_CLUSTERS, len(sample))
        cv2.setRNGSeed(0)  # deterministic k-means for the same frame
        _, _, centres = cv2.kmeans(sample, k, None, self._criteria, 1, cv2.KMEANS_PP_CENTERS)
        # |x - c|^2 = |x|^2 - 2 x.c + |c|^2; |x|^2 is the same for every centre.
        nearest = np.argmin(centres @ (-2.0 * lab.T) + (centres ** 2).sum(1)[:, None], axis=0)
        labels = np.full(rgb.shape[:2], -1, np.int64)
        labels[rows, cols] = nearest
        return labels

    def segment(self, frame: RGBDFrame) -> MaskSet:
        h, w = frame.shape
        geometry = GEOMETRY.get(frame, self.min_area, self.depth_noise_k)
        empty = MaskSet(np.zeros((0, h, w), bool), np.zeros(0))
        if geometry.empty:
            return empty
        candidates = geometry.valid & ~geometry.edges & (~geometry.plane | geometry.raised)
        candidates[:BORDER_PX, :] = candidates[-BORDER_PX:, :] = False
        candidates[:, :BORDER_PX] = candidates[:, -BORDER_PX:] = False
        if candidates.sum() < self.min_area:
            return empty
        labels = self._colour_labels(frame.rgb, candidates)
        # On a table top, the top's own colour is not an object.
        on_top = geometry.raised & candidates
        top_colours = np.bincount(labels[on_top].ravel(), minlength=COLOUR_CLUSTERS) if on_top.any() else None
        masks, scores = [], []
        fill = FILL_HOLES and self.depth_noise_k == 0
        for c in range(COLOUR_CLUSTERS):
            region = candidates & (labels == c)
            if top_colours is not None and top_colours[c] > 0.3 * top_colours.sum():
                region &= ~geometry.raised
            for region_mask, score in scored_regions(region, geometry, self.min_area, self.min_score, COLOUR_REGION_WEIGHT):
                masks.append(fill_coplanar_holes(region_mask, geometry.depth) if fill else region_mask)
                scores.append(score)
        n_parts = int(geometry.plane_parts.max()) if geometry.plane_parts is not None else 0
        for label in range(1, n_parts + 1):
            part = geometry.plane_parts == label
            x, y, bw, bh = cv2.boundingRect(part.astype(np.uint8))
            shape_score = _region_objectness(x, y, bw, bh, int(part.sum()), (h, w), self.min_area)
            # One flat face by construction: the flat penalty of geometric_prior would drop every
            # one of them; they rank after the other masks at equal shape.
            if shape_score is not None and PLANE_PART_WEIGHT * shape_score >= self.min_score:
                masks.append(part)
                scores.append(PLANE_PART_WEIGHT * shape_score)
        if not masks:
            return empty
        return MaskSet(np.stack(masks), np.array(scores))


# Regions of the learned objectness map (falh/models/objectness.py) score like colour regions
# (0.25 was worse under sensor noise on bench seeds 4-11, 1.0 the same).
OBJECTNESS_WEIGHT = COLOUR_REGION_WEIGHT
# The flatness penalty of geometric_prior is for regions nothing else vouches for; the map
# vouches for its own (a plate, a remote or a book lying flat is one flat face).
OBJECTNESS_FLAT_PENALTY = False
# Colour-geometric masks the map calls structure (mean p(object) below this: wall strips, shelf
# boards, skirting) are dropped before the merge: a fifth to a quarter of all masks, and bench
# seeds 4-19 kept their retrieval figures within a query or two each way (0.05 dropped more and
# lost 3 text top-3 queries of 239 on seeds 12-19).
OBJECTNESS_MIN_MEAN = 0.02


class ObjectnessColourGeometricSegmenter(ColourGeometricSegmenter):
    """The colour-geometric source plus the connected regions of a learned objectness map, cut at
    depth edges: objects that touch a shelf's frame or a table's edge form one non-planar island
    with it, and flat ones lie inside the plane under them, so neither geometry nor colour
    separates them; a map trained to tell things from structure does."""

    def __init__(self, config: PerceptionConfig) -> None:
        super().__init__(config)
        from falh.models.objectness import ObjectnessMap

        self.threshold = config.models.objectness_threshold
        self.objectness = ObjectnessMap(config.models.objectness_weights(), config.models.torch_threads)
        self._last_map: tuple[RGBDFrame, np.ndarray] | None = None

    def object_map(self, frame: RGBDFrame) -> np.ndarray:
        """p(object) per pixel; the pipeline asks again for the frame it just segmented, to weigh
        each mask's feature by its object prior, so the last frame's map is kept."""
        last = self._last_map
        if last is not None and last[0] is frame:
            return last[1]
        prob = self.objectness(frame)
        self._last_map = (frame, prob)
        return prob

    def segment(self, frame: RGBDFrame) -> MaskSet:
        base = super().segment(frame)
        geometry = GEOMETRY.get(frame, self.min_area, self.depth_noise_k)
        if geometry.empty:
            return base
        prob = self.object_map(frame)
        if OBJECTNESS_MIN_MEAN > 0 and len(base):
            keep = mean_over_masks(base.masks, prob) >= OBJECTNESS_MIN_MEAN
            base = MaskSet(base.masks[keep], base.scores[keep])
        region = (prob > self.threshold) & geometry.valid & ~geometry.edges
        region[:BORDER_PX, :] = region[-BORDER_PX:, :] = False
        region[:, :BORDER_PX] = region[:, -BORDER_PX:] = False
        found = scored_regions(region, geometry, self.min_area, self.min_score, OBJECTNESS_WEIGHT, OBJECTNESS_FLAT_PENALTY)
        if not found:
            return base
        return MaskSet(np.concatenate([base.masks, np.stack([m for m, _ in found])]),
                       np.concatenate([base.scores, np.asarray([sc for _, sc in found])]))
