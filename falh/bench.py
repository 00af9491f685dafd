"""Memory benchmark: size, query latency, visit-order latency and thread ingest rate on synthetic
exploration runs through a 20 m^2 room and a 200 m^2 home.

Synthetic on purpose: memory cost depends on how many (cell, yaw bin) entries a trajectory
creates and how many masks a frame yields, not on what the pixels show. The trajectory is a
lawn-mower sweep (rows 1 m apart, 0.4 m/s, 5 Hz frames), a 360 deg look-around every 4 m and a
second, perpendicular sweep that revisits cells; each frame stores 10-20 unit float16 features of
dimension 384 (the default encoder's width), located on the fixed objects in view (one per 2 m^2),
so that memory.retain_unrefuted_m keeps what a real revisit would. Perception is benched separately.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from falh.config import FalhConfig, MemoryConfig
from falh.frames import RGBDFrame
from falh.geometry import Pose2D, camera_pose_from_ground, invert, transform_points
from falh.localize import solve_visit_order
from falh.memory import Memory
from falh.memory_thread import MemoryThread

SPEED_MPS = 0.4
FRAME_HZ = 5.0
ROW_SPACING_M = 1.0
WALL_MARGIN_M = 0.4
LOOK_AROUND_EVERY_M = 4.0
TURN_RAD_PER_FRAME = 0.3  # 1.5 rad/s at 5 Hz
CAMERA_HEIGHT_M = 0.9
HEADING_JITTER_RAD = 0.05

HFOV_RAD = math.radians(69.0)  # the D435i's colour camera
VIEW_RANGE_M = 4.0
M2_PER_OBJECT = 2.0  # the synthetic scene's object density (the sim's apartments: ~1.5-3 m^2 each)

TARGETS = {"mb_per_20m2": 8.0, "query_ms_p50_200m2": 2.0, "order_ms_k8": 5.0}


@dataclass(frozen=True)
class Site:
    name: str
    width_m: float
    depth_m: float

    @property
    def area_m2(self) -> float:
        return self.width_m * self.depth_m


ROOM = Site("20m2", 5.0, 4.0)
HOME = Site("200m2", 20.0, 10.0)


def _turn(poses: list[Pose2D], x: float, y: float, yaw_from: float, yaw_to: float) -> None:
    steps = max(1, int(abs(yaw_to - yaw_from) / TURN_RAD_PER_FRAME))
    poses.extend(Pose2D(x, y, yaw_from + (yaw_to - yaw_from) * k / steps) for k in range(1, steps + 1))


def _sweep(site: Site, transpose: bool, rng: np.random.Generator) -> list[Pose2D]:
    long_len, short_len = (site.depth_m, site.width_m) if transpose else (site.width_m, site.depth_m)
    step = SPEED_MPS / FRAME_HZ
    rows = np.arange(WALL_MARGIN_M, short_len - WALL_MARGIN_M + 1e-9, ROW_SPACING_M)
    poses: list[Pose2D] = []
    travelled = 0.0
    for r, row in enumerate(rows):
        forward = r % 2 == 0
        if transpose:  # columns run along world y
            heading = math.pi / 2 if forward else -math.pi / 2
        else:
            heading = 0.0 if forward else math.pi
        along = np.arange(WALL_MARGIN_M, long_len - WALL_MARGIN_M + 1e-9, step)
        for a in along if forward else along[::-1]:
            x, y = (row, a) if transpose else (a, row)
            yaw = heading + rng.normal(0, HEADING_JITTER_RAD)
            poses.append(Pose2D(float(x), float(y), yaw))
            travelled += step
            if travelled >= LOOK_AROUND_EVERY_M:
                travelled = 0.0
                _turn(poses, x, y, yaw, yaw + 2 * math.pi)
        last = poses[-1]
        _turn(poses, last.x, last.y, last.yaw, last.yaw + math.pi)
    return poses


def exploration_trajectory(site: Site, seed: int) -> list[Pose2D]:
    rng = np.random.default_rng(seed)
    return _sweep(site, False, rng) + _sweep(site, True, rng)


def _unit_rows(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    feats = rng.standard_normal((n, dim)).astype(np.float32)
    return feats / np.linalg.norm(feats, axis=1, keepdims=True)


def _view_points(objects: np.ndarray, T_world_cam: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """World points for a frame's n features: the objects in view (nearest first, 3 cm of noise),
    NaN for features beyond them; so revisits see the same objects again, as a real scene does."""
    cam = transform_points(invert(T_world_cam), objects)
    with np.errstate(divide="ignore", invalid="ignore"):
        seen = (cam[:, 2] > 0.3) & (cam[:, 2] <= VIEW_RANGE_M) & (np.abs(cam[:, 0] / cam[:, 2]) <= math.tan(HFOV_RAD / 2))
    order = np.flatnonzero(seen)[np.argsort(cam[seen, 2])][:n]
    out = np.full((n, 3), np.nan)
    out[: len(order)] = objects[order] + rng.normal(0.0, 0.03, (len(order), 3))
    return out


def build_memory(site: Site, config: MemoryConfig, dim: int, seed: int, masks=(10, 20)) -> tuple[Memory, int]:
    rng = np.random.default_rng(seed)
    place_rng = np.random.default_rng(seed + 1)  # its own stream: the features stay those of earlier benches
    objects = np.column_stack([place_rng.uniform(0, site.width_m, int(site.area_m2 / M2_PER_OBJECT)),
                               place_rng.uniform(0, site.depth_m, int(site.area_m2 / M2_PER_OBJECT)),
                               place_rng.uniform(0.0, 1.0, int(site.area_m2 / M2_PER_OBJECT))])
    depth, K = _far_view()
    memory = Memory(config, dim)
    poses = exploration_trajectory(site, seed)
    for i, pose in enumerate(poses):
        n = int(rng.integers(masks[0], masks[1] + 1))
        T = camera_pose_from_ground(pose, CAMERA_HEIGHT_M)
        memory.insert(_unit_rows(rng, n, dim), T, i / FRAME_HZ, _view_points(objects, T, n, place_rng), depth, K)
    return memory, len(poses)


def _far_view() -> tuple[np.ndarray, np.ndarray]:
    """A depth image with nothing nearer than the view range: every object in view is shown."""
    w, h = 64, 36
    fx = (w / 2) / math.tan(HFOV_RAD / 2)
    return np.full((h, w), VIEW_RANGE_M + 2.0, np.float32), np.array([[fx, 0, w / 2], [0, fx, h / 2], [0, 0, 1]])


def _percentiles_ms(samples: list[float]) -> tuple[float, float]:
    arr = np.asarray(samples) * 1e3
    return float(np.percentile(arr, 50)), float(np.percentile(arr, 99))


def _refresh_ms(memory: Memory, repeats: int = 50) -> float:
    """p50 of overwrite-one-entry + snapshot: what an online re-rank pays after the memory changed."""
    entry = memory.snapshot().entries[0]
    depth, K = _far_view()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        memory.insert(entry.features.astype(np.float32), entry.T_world_cam, entry.stamp, entry.points, depth, K)
        memory.snapshot()
        samples.append(time.perf_counter() - t0)
    return _percentiles_ms(samples)[0]


def _query_latency(memory: Memory, dim: int, top_k: int, queries: int, seed: int) -> tuple[float, float]:
    """Equation (3) over the whole memory + top-K, on a snapshot (the query vector is given:
    encoder time belongs to the perception bench)."""
    rng = np.random.default_rng(seed)
    snap = memory.snapshot()
    vectors = _unit_rows(rng, queries, dim)
    samples = []
    for t in vectors:
        t0 = time.perf_counter()
        snap.top_k(t, top_k)
        samples.append(time.perf_counter() - t0)
    return _percentiles_ms(samples)


def _order_latency(lam: float, repeats: int, seed: int) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    samples = []
    for _ in range(repeats):
        poses = [Pose2D(*rng.uniform(0, [HOME.width_m, HOME.depth_m]), 0.0) for _ in range(8)]
        scores = rng.uniform(0.1, 0.35, 8)
        t0 = time.perf_counter()
        _, _, method = solve_visit_order(Pose2D(1.0, 1.0, 0.0), poses, scores, lam)
        samples.append(time.perf_counter() - t0)
        assert method == "exact"
    return _percentiles_ms(samples)


def _ingest_hz(config: MemoryConfig, dim: int, frames: int, seed: int) -> float:
    """Thread throughput (queue + frame hand-off + insert) with perception replaced by
    precomputed features; every frame is processed (no drops) so the rate is the thread's."""
    rng = np.random.default_rng(seed)
    poses = exploration_trajectory(HOME, seed)[:frames]
    K = np.array([[8.0, 0, 4.0], [0, 8.0, 3.0], [0, 0, 1]])
    rgb, depth = np.zeros((6, 8, 3), np.uint8), np.ones((6, 8), np.float32)
    batch = [RGBDFrame(rgb, depth, K, camera_pose_from_ground(p, CAMERA_HEIGHT_M), float(i)) for i, p in enumerate(poses)]
    features = {float(i): _unit_rows(rng, int(rng.integers(10, 21)), dim) for i in range(len(batch))}
    thread = MemoryThread(Memory(config, dim), lambda f: features[f.stamp], queue_size=len(batch))
    t0 = time.perf_counter()
    for frame in batch:
        thread.submit(frame)
    thread.flush()
    elapsed = time.perf_counter() - t0
    thread.close()
    return len(batch) / elapsed


def memory_bench(seed: int = 0, config: FalhConfig | None = None, queries: int = 300,
                 order_repeats: int = 100, ingest_frames: int = 500) -> dict:
    config = config or FalhConfig()
    dim = config.perception.feature_dim
    result: dict = {"feature_dim": dim, "cell_size_m": config.memory.cell_size_m, "yaw_bins": config.memory.yaw_bins}
    for site in (ROOM, HOME):
        memory, frames = build_memory(site, config.memory, dim, seed)
        p50, p99 = _query_latency(memory, dim, config.localizer.top_k, queries, seed)
        snap = memory.snapshot()
        nbytes = memory.nbytes
        buffer = snap.matrix.base if snap.matrix.base is not None else snap.matrix
        result[f"frames_{site.name}"] = frames
        result[f"entries_{site.name}"] = len(memory)
        result[f"feature_rows_{site.name}"] = snap.feature_rows
        result[f"mb_{site.name}"] = round(nbytes / 1e6, 3)
        result[f"mb_features_f16_{site.name}"] = round(snap.feature_rows * dim * 2 / 1e6, 3)
        result[f"mb_query_buffer_f32_{site.name}"] = round(buffer.nbytes / 1e6, 3)
        result["mb_per_20m2" if site is ROOM else f"mb_per_20m2_at_{site.name}"] = round(
            nbytes / 1e6 * 20.0 / site.area_m2, 3)
        result[f"query_ms_p50_{site.name}"] = round(p50, 4)
        result[f"query_ms_p99_{site.name}"] = round(p99, 4)
        result[f"refresh_ms_{site.name}"] = round(_refresh_ms(memory), 3)  # mutates: measured last
    result["entries"] = result["entries_20m2"]
    result["order_ms_k8"], result["order_ms_k8_p99"] = (round(v, 4) for v in _order_latency(
        config.localizer.lambda_per_m, order_repeats, seed))
    result["ingest_hz"] = round(_ingest_hz(config.memory, dim, ingest_frames, seed), 1)
    # Latencies are wall-clock: on a shared 2-core machine they scale with the load, so the load
    # during the run is part of the figure.
    result["cpu_count"] = os.cpu_count()
    result["loadavg_1m"] = round(os.getloadavg()[0], 2)
    result["targets_met"] = {
        "mb_per_20m2<=8": result["mb_per_20m2"] <= TARGETS["mb_per_20m2"],
        "query_ms_p50_200m2<=2": result["query_ms_p50_200m2"] <= TARGETS["query_ms_p50_200m2"],
        "order_ms_k8<=5": result["order_ms_k8"] <= TARGETS["order_ms_k8"],
    }
    return result
