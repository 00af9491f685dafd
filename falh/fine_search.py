"""Fine search at a candidate view (paper III-C) and 3D lifting with equation (5).

Language query: open-vocabulary detector boxes with confidence >= threshold, refined by the
box-guided segmenter; no confident box -> the prompt-free pathway of the memory. Image query:
the prompt-free pathway. The best mask by <f_r, t> is accepted when >= tau, then lifted:
P(u) = D(u) K^-1 [u_x, u_y, 1]^T in the camera optical frame, mapped by T_world_cam, after
depth-range limits and mask erosion, keeping the largest spatial cluster (stray background
pixels at mask edges form separate, smaller clusters).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from falh.config import FalhConfig, FineSearchConfig, LiftConfig
from falh.frames import RGBDFrame
from falh.geometry import mask_points_world, transform_points
from falh.localize import QueryLike, encode_query
from falh.perception.interfaces import DETECTORS, TEXT_ENCODERS, OpenVocabDetector, TextEncoder
from falh.perception.pipeline import PerceptionPipeline

REASON_NO_MASK = "no mask"
REASON_BELOW_TAU = "below tau"
REASON_NO_DEPTH = "no valid depth"
PATH_DETECTOR = "detector"
PATH_PROMPT_FREE = "prompt-free"


@dataclass(frozen=True)
class Goal3D:
    points: np.ndarray  # (N, 3) world frame, the largest cluster
    centroid: np.ndarray  # (3,) mean of points
    aabb_min: np.ndarray  # (3,)
    aabb_max: np.ndarray  # (3,)
    score: float  # <f_r*, t>
    mask: np.ndarray  # (H, W) bool, the accepted mask before erosion

    @property
    def aabb_center(self) -> np.ndarray:
        """The reference's 3D goal: robust to a one-sided point distribution (a visible face)."""
        return (self.aabb_min + self.aabb_max) / 2.0


@dataclass(frozen=True)
class FineResult:
    accepted: bool
    reason: str | None  # None when accepted, else REASON_*
    score: float  # best similarity, NaN when there was no mask
    path: str  # PATH_DETECTOR or PATH_PROMPT_FREE
    mask: np.ndarray | None
    goal: Goal3D | None
    confident: bool = False  # score >= the confident threshold: no need to look further


def back_project(mask: np.ndarray, depth: np.ndarray, K: np.ndarray, depth_min: float, depth_max: float) -> np.ndarray:
    """Equation (5) for the mask's pixels with valid depth in [depth_min, depth_max]: (N, 3)
    camera optical-frame points. u = (column, row), integer coordinates at pixel centres."""
    with np.errstate(invalid="ignore"):
        valid = mask & np.isfinite(depth) & (depth >= depth_min) & (depth <= depth_max)
    rows, cols = np.nonzero(valid)
    d = depth[rows, cols].astype(np.float64)
    pixels = np.stack([cols, rows, np.ones_like(cols)], axis=1).astype(np.float64)
    return d[:, None] * (pixels @ np.linalg.inv(K).T)


def largest_cluster(points: np.ndarray, radius: float, min_points: int) -> np.ndarray:
    """Points of the biggest cluster, where voxels of size `radius` touching in 26-connectivity
    are one cluster (a DBSCAN-like linkage in O(N log N), no sklearn). Empty if the biggest
    cluster has fewer than min_points."""
    if len(points) == 0:
        return points
    vox = np.floor(points / radius).astype(np.int64)
    uniq, inverse, counts = np.unique(vox, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    shifted = uniq - uniq.min(axis=0) + 1  # margin of one so -1 offsets never borrow a digit
    dims = shifted.max(axis=0) + 2
    code = (shifted[:, 0] * dims[1] + shifted[:, 1]) * dims[2] + shifted[:, 2]  # sorted, as uniq is
    rows, cols = [], []
    for dx, dy, dz in np.ndindex(3, 3, 3):
        off = ((dx - 1) * dims[1] + (dy - 1)) * dims[2] + (dz - 1)
        if off <= 0:
            continue  # each undirected edge once
        idx = np.searchsorted(code, code + off)
        hit = idx < len(code)
        hit[hit] = code[idx[hit]] == code[hit] + off
        rows.append(np.flatnonzero(hit))
        cols.append(idx[hit])
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(len(uniq), len(uniq)))
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels, weights=counts)
    best = int(np.argmax(sizes))
    if sizes[best] < min_points:
        return points[:0]
    return points[labels[inverse] == best]


def lift_mask(mask: np.ndarray, frame: RGBDFrame, config: LiftConfig, depth_noise_k: float = 0.0) -> np.ndarray:
    """World-frame points of the accepted mask (possibly empty: no valid depth). When the
    eroded mask leaves no cluster, the whole mask is lifted: a thin or leafy object (a plant's
    leaves, whose edge pixels the camera voids) can lose every valid pixel to erosion, and its
    edge-mixed depth is a better goal than none. depth_noise_k is the sensor's sigma = k z^2."""
    if config.erode_px > 0:
        kernel = np.ones((2 * config.erode_px + 1,) * 2, np.uint8)
        eroded = cv2.erode(mask.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
        points = _lift_pixels(eroded, frame, config, depth_noise_k)
        if len(points):
            return points
    return _lift_pixels(mask, frame, config, depth_noise_k)


def _lift_pixels(m: np.ndarray, frame: RGBDFrame, config: LiftConfig, depth_noise_k: float) -> np.ndarray:
    cam = back_project(m, frame.depth, frame.K, config.depth_min_m, config.depth_max_m)
    if len(cam) > config.max_points:
        keep = np.sort(np.random.default_rng(config.seed).choice(len(cam), config.max_points, replace=False))
        cam = cam[keep]
    world = transform_points(frame.T_world_cam, cam)
    points = largest_cluster(world, config.cluster_radius_m, config.cluster_min_points)
    if len(points) or not len(world):
        return points
    # Far away, the depth noise scatters one surface over more than a cluster radius along the
    # ray and no cluster reaches cluster_min_points (dynamic/203: a plant 6.4 m away scored
    # 0.71 on 92 valid pixels, sigma 0.41 m, and was dropped as depth-less). Link at the noise
    # scale instead: at that range the sensor cannot separate surfaces nearer than that anyway.
    noise_radius = config.noise_cluster_sigmas * depth_noise_k * float(np.median(cam[:, 2])) ** 2
    if noise_radius <= config.cluster_radius_m:
        return points
    return largest_cluster(world, noise_radius, config.cluster_min_points)


def make_goal(points: np.ndarray, score: float, mask: np.ndarray) -> Goal3D:
    return Goal3D(points, points.mean(axis=0), points.min(axis=0), points.max(axis=0), score, mask)


class FineSearch:
    def __init__(self, pipeline: PerceptionPipeline, detector: OpenVocabDetector, text_encoder: TextEncoder,
                 config: FineSearchConfig) -> None:
        self.pipeline = pipeline
        self.detector = detector
        self.text_encoder = text_encoder
        self.config = config
        self._noise_k = pipeline.config.depth_noise_k  # the sensor the pipeline was set up for

    @classmethod
    def from_config(cls, config: FalhConfig, pipeline: PerceptionPipeline | None = None) -> "FineSearch":
        pc = config.perception
        pipeline = pipeline or PerceptionPipeline.from_config(pc)
        detector = DETECTORS.create(pc.detector, pc)
        if hasattr(detector, "share_pipeline"):  # detectors built on the prompt-free masks
            detector.share_pipeline(pipeline)
        return cls(pipeline, detector, TEXT_ENCODERS.create(pc.text_encoder, pc), config.fine_search)

    def _detector_masks(self, frame: RGBDFrame, text: str) -> np.ndarray:
        boxes = self.detector.detect(frame, text)
        confident = boxes.boxes[boxes.scores >= self.config.detector_confidence]
        if len(confident) == 0:
            return np.zeros((0, *frame.shape), bool)
        masks = self.pipeline.segment_boxes(frame, confident)
        return masks[masks.reshape(len(masks), -1).any(axis=1)]

    def _masks(self, frame: RGBDFrame, encoded, prompt_free_only: bool = False) -> tuple[np.ndarray, np.ndarray, str]:
        """The paper's two pathways: confident detector boxes for a text query, else prompt-free masks."""
        if encoded.query.is_text and not prompt_free_only:
            masks = self._detector_masks(frame, encoded.query.text)
            if len(masks):
                return masks, self.pipeline.encode_masks(frame, masks), PATH_DETECTOR
        result = self.pipeline(frame)
        return result.masks, result.features, PATH_PROMPT_FREE

    def search(self, frame: RGBDFrame, query: QueryLike) -> FineResult:
        encoded = encode_query(query, self.pipeline.image_encoder, self.text_encoder)
        masks, features, path = self._masks(frame, encoded)
        if not len(masks):
            return FineResult(False, REASON_NO_MASK, float("nan"), path, None, None)
        sims = features @ encoded.vector
        best = int(np.argmax(sims))
        score = float(sims[best])
        is_text = encoded.query.is_text
        if score < (self.config.tau if is_text else self.config.tau_image):
            return FineResult(False, REASON_BELOW_TAU, score, path, masks[best], None)
        points = lift_mask(masks[best], frame, self.config.lift, self._noise_k)
        goal = make_goal(points, score, masks[best]) if len(points) else None
        return self._decide(is_text, score, path, masks[best], goal)

    def verify_near(self, frame: RGBDFrame, query: QueryLike, near_xyz, radius_m: float, max_masks: int = 5) -> FineResult:
        """Re-score one possible goal from a new (usually closer) view, by the same pathways as
        search(): the best mask whose lifted AABB centre lies within radius_m of near_xyz (masks
        elsewhere in the frame are other objects). Also gives a goal lifted from close by."""
        encoded = encode_query(query, self.pipeline.image_encoder, self.text_encoder)
        near = np.asarray(near_xyz, dtype=float)
        for prompt_free_only in ((False, True) if encoded.query.is_text else (True,)):
            masks, features, path = self._masks(frame, encoded, prompt_free_only)
            if not len(masks):
                continue
            sims = features @ encoded.vector
            for i in np.argsort(-sims, kind="stable")[:max_masks]:
                points = lift_mask(masks[i], frame, self.config.lift, self._noise_k)
                if len(points) == 0:
                    continue
                goal = make_goal(points, float(sims[i]), masks[i])
                if np.linalg.norm(goal.aabb_center - near) <= radius_m:
                    return self._decide(encoded.query.is_text, float(sims[i]), path, masks[i], goal)
            if path == PATH_PROMPT_FREE:
                break
        return FineResult(False, REASON_NO_MASK, float("nan"), PATH_PROMPT_FREE, None, None)

    def search_near(self, frame: RGBDFrame, query: QueryLike, near_xyz, radius_m: float) -> FineResult:
        """Fine search for one object the memory placed at near_xyz: of the masks whose world
        point (the median of their depth points) lies within radius_m of it, the best by <f, t>,
        lifted. Unlike verify_near, proximity comes first: a close-up has many masks, and the
        object need not be among the frame's best-scoring few."""
        encoded = encode_query(query, self.pipeline.image_encoder, self.text_encoder)
        near = np.asarray(near_xyz, dtype=float)
        for prompt_free_only in ((False, True) if encoded.query.is_text else (True,)):
            masks, features, path = self._masks(frame, encoded, prompt_free_only)
            if len(masks):
                points = mask_points_world(masks, frame.depth, frame.K, frame.T_world_cam,
                                           self.config.lift.depth_min_m, self.config.lift.depth_max_m)
                with np.errstate(invalid="ignore"):
                    close = np.flatnonzero(np.linalg.norm(points - near[None, :], axis=1) <= radius_m)
                if len(close):
                    sims = features[close] @ encoded.vector
                    i = int(close[int(np.argmax(sims))])
                    lifted = lift_mask(masks[i], frame, self.config.lift, self._noise_k)
                    goal = make_goal(lifted, float(sims.max()), masks[i]) if len(lifted) else None
                    return self._decide(encoded.query.is_text, float(sims.max()), path, masks[i], goal)
            if path == PATH_PROMPT_FREE:
                break
        return FineResult(False, REASON_NO_MASK, float("nan"), PATH_PROMPT_FREE, None, None)

    def _decide(self, is_text: bool, score: float, path: str, mask: np.ndarray, goal: Goal3D | None) -> FineResult:
        tau = self.config.tau if is_text else self.config.tau_image
        if score < tau:
            return FineResult(False, REASON_BELOW_TAU, score, path, mask, None)
        if goal is None:
            return FineResult(False, REASON_NO_DEPTH, score, path, mask, None)
        confident = score >= (self.config.confident_text if is_text else self.config.confident_image)
        return FineResult(True, None, score, path, mask, goal, confident)
