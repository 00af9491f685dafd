"""The one module that owns Rerun entity paths; other packages return data and this logs it."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from robot_sim.world.assets import COLOURS

APARTMENT = "world/apartment"
OBJECTS = "world/objects"
TOPDOWN = "overview/topdown"
EVENTS = "events"


def open_recording(path: str | Path, application: str = "falh-sim", recording_id: str | None = None) -> rr.RecordingStream:
    """A recording stream that writes straight to `path`; call `close_recording` to finalise it."""
    rec = rr.RecordingStream(application, recording_id=recording_id)
    rec.save(str(path))
    return rec


def close_recording(rec: rr.RecordingStream) -> None:
    rec.flush()
    rec.disconnect()


def _boxes(rects: list, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    centres = np.array([[(r.xmin + r.xmax) / 2, (r.ymin + r.ymax) / 2, (z0 + z1) / 2] for r in rects])
    halves = np.array([[r.width / 2, r.height / 2, (z1 - z0) / 2] for r in rects])
    return centres, halves


def log_apartment(rec: rr.RecordingStream, apt) -> None:
    """Walls, furniture and room floors as static geometry: they never move."""
    from robot_sim.world.layout import WALL_HEIGHT

    walls = [w.rect for w in apt.layout.walls]
    c, h = _boxes(walls, 0.0, WALL_HEIGHT)
    rec.log(f"{APARTMENT}/walls", rr.Boxes3D(centers=c, half_sizes=h, colors=[(180, 180, 180, 90)], fill_mode="solid"), static=True)
    floors = [r.interior for r in apt.rooms]
    c, h = _boxes(floors, -0.01, 0.0)
    rec.log(f"{APARTMENT}/floors", rr.Boxes3D(centers=c, half_sizes=h, labels=[r.name for r in apt.rooms],
                                               colors=[(225, 215, 200)], fill_mode="solid"), static=True)
    furniture = apt.layout.furniture
    if furniture:
        centres = np.array([[f.footprint.centre[0], f.footprint.centre[1], f.spec.height / 2] for f in furniture])
        halves = np.array([[f.footprint.width / 2, f.footprint.height / 2, f.spec.height / 2] for f in furniture])
        rec.log(f"{APARTMENT}/furniture", rr.Boxes3D(centers=centres, half_sizes=halves, labels=[f.kind for f in furniture],
                                                      colors=[(150, 125, 100)]), static=True)


def log_objects(rec: rr.RecordingStream, registry, entity: str = OBJECTS) -> None:
    """Ground-truth object boxes (for people looking at a replay; never fed to the robot)."""
    objects = list(registry)
    if not objects:
        rec.log(entity, rr.Clear(recursive=True))
        return
    lo = np.array([o.aabb[0] for o in objects])
    hi = np.array([o.aabb[1] for o in objects])
    colours = [tuple(int(255 * v) for v in COLOURS[o.colour][:3]) for o in objects]
    rec.log(entity, rr.Boxes3D(centers=(lo + hi) / 2, half_sizes=(hi - lo) / 2, labels=[o.id for o in objects], colors=colours))


def log_image(rec: rr.RecordingStream, entity: str, image: np.ndarray, static: bool = False) -> None:
    rec.log(entity, rr.Image(image), static=static)


def log_event(rec: rr.RecordingStream, text: str, level: str = "INFO") -> None:
    rec.log(EVENTS, rr.TextLog(text, level=level))


# ---- live streams of an episode (plain arrays in, so other packages never import rerun) ------
ROBOT_TRUE = "world/robot/true"
ROBOT_EST = "world/robot/estimated"
TRAJ_TRUE = "world/trajectory/true"
TRAJ_EST = "world/trajectory/estimated"
CAMERA = "world/robot/camera"
LIDAR = "world/lidar/scan"
OCCUPANCY = "world/map/occupancy"
MEMORY_CELLS = "world/memory/cells"
CANDIDATES = "world/candidates"
PLAN = "world/plan"
GOAL = "world/goal"
METRICS = "metrics"


def set_time(rec: rr.RecordingStream, sim_time_s: float) -> None:
    rec.set_time("sim_time", duration=float(sim_time_s))


def log_pose(rec: rr.RecordingStream, entity: str, T_world_base: np.ndarray) -> None:
    rec.log(entity, rr.Transform3D(translation=T_world_base[:3, 3], mat3x3=T_world_base[:3, :3]))


def log_trajectory(rec: rr.RecordingStream, entity: str, xy: np.ndarray, colour: tuple[int, int, int]) -> None:
    if len(xy) >= 2:
        pts = np.column_stack([xy, np.full(len(xy), 0.02)])
        rec.log(entity, rr.LineStrips3D([pts], colors=[colour]))


def log_camera(rec: rr.RecordingStream, K: np.ndarray, T_world_cam: np.ndarray, rgb: np.ndarray, depth: np.ndarray | None,
               masks: np.ndarray | None = None) -> None:
    """Pinhole at the camera entity links the 2D images to 3D (camera optical frame: RDF)."""
    h, w = rgb.shape[:2]
    rec.log(CAMERA, rr.Transform3D(translation=T_world_cam[:3, 3], mat3x3=T_world_cam[:3, :3]))
    rec.log(CAMERA, rr.Pinhole(image_from_camera=K, resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.3))
    # JPEG colour and millimetre depth: raw frames at the log rate made a 15-minute demo 1 GB.
    rec.log(f"{CAMERA}/rgb", rr.Image(rgb).compress(jpeg_quality=85))
    if depth is not None:
        depth_mm = np.clip(np.nan_to_num(depth, nan=0.0) * 1000.0, 0, 65535).astype(np.uint16)
        rec.log(f"{CAMERA}/depth", rr.DepthImage(depth_mm, meter=1000.0))
    if masks is not None:
        labels = np.zeros((h, w), dtype=np.uint16)
        for i, m in enumerate(masks):
            labels[m] = i + 1
        rec.log(f"{CAMERA}/masks", rr.SegmentationImage(labels))


def log_scan(rec: rr.RecordingStream, points_world_xy: np.ndarray, z: float) -> None:
    pts = np.column_stack([points_world_xy, np.full(len(points_world_xy), z)])
    rec.log(LIDAR, rr.Points3D(pts, colors=[(255, 60, 60)], radii=0.015))


def log_occupancy(rec: rr.RecordingStream, image_rgb: np.ndarray, origin_xy: tuple[float, float], resolution: float) -> None:
    """The map as an image on the floor plane: row 0 is the lowest y."""
    h, w = image_rgb.shape[:2]
    rec.log(OCCUPANCY, rr.Image(image_rgb))
    rec.log(f"{OCCUPANCY}/extent", rr.Boxes3D(centers=[[origin_xy[0] + w * resolution / 2, origin_xy[1] + h * resolution / 2, 0.0]],
                                              half_sizes=[[w * resolution / 2, h * resolution / 2, 0.0]], colors=[(90, 90, 90)]))


def log_occupancy_points(rec: rr.RecordingStream, occupied_xy: np.ndarray) -> None:
    pts = np.column_stack([occupied_xy, np.zeros(len(occupied_xy))])
    rec.log(f"{OCCUPANCY}/occupied", rr.Points3D(pts, colors=[(30, 30, 30)], radii=0.025))


def _score_colours(scores: np.ndarray) -> np.ndarray:
    s = np.asarray(scores, dtype=float)
    if len(s) == 0:
        return np.zeros((0, 3), dtype=np.uint8)
    t = (s - s.min()) / max(1e-9, s.max() - s.min())
    return np.column_stack([255 * t, 60 + 120 * (1 - np.abs(t - 0.5) * 2), 255 * (1 - t)]).astype(np.uint8)


def log_memory_cells(rec: rr.RecordingStream, cells_xy: np.ndarray, cell_size: float, scores: np.ndarray | None = None) -> None:
    """Memory grid cells, coloured by the current query's scores (blue low, red high)."""
    if len(cells_xy) == 0:
        rec.log(MEMORY_CELLS, rr.Clear(recursive=False))
        return
    centres = np.column_stack([cells_xy, np.full(len(cells_xy), 0.01)])
    colours = _score_colours(scores) if scores is not None else [(120, 120, 200)]
    rec.log(MEMORY_CELLS, rr.Boxes3D(centers=centres, half_sizes=[[cell_size / 2, cell_size / 2, 0.005]], colors=colours,
                                     fill_mode="solid"))


def log_candidates(rec: rr.RecordingStream, xy: np.ndarray, scores: np.ndarray, visit_order: list[int]) -> None:
    if len(xy) == 0:
        rec.log(CANDIDATES, rr.Clear(recursive=False))
        return
    rank = {idx: k for k, idx in enumerate(visit_order)}
    labels = [f"#{rank.get(i, -1) + 1} s={scores[i]:.2f}" for i in range(len(xy))]
    pts = np.column_stack([xy, np.full(len(xy), 0.1)])
    rec.log(CANDIDATES, rr.Points3D(pts, labels=labels, colors=_score_colours(scores), radii=0.08))
    ordered = pts[[i for i in visit_order if i < len(pts)]]
    if len(ordered) >= 2:
        rec.log(f"{CANDIDATES}/order", rr.LineStrips3D([ordered], colors=[(255, 200, 0)]))


def log_plan(rec: rr.RecordingStream, path_xy: np.ndarray | None) -> None:
    if path_xy is None or len(path_xy) < 2:
        rec.log(PLAN, rr.Clear(recursive=False))
        return
    rec.log(PLAN, rr.LineStrips3D([np.column_stack([path_xy, np.full(len(path_xy), 0.05)])], colors=[(0, 200, 90)], radii=0.02))


def log_goal(rec: rr.RecordingStream, points: np.ndarray, aabb_lo: np.ndarray, aabb_hi: np.ndarray, label: str) -> None:
    rec.log(f"{GOAL}/points", rr.Points3D(points, colors=[(255, 0, 255)], radii=0.01))
    rec.log(f"{GOAL}/aabb", rr.Boxes3D(centers=[(aabb_lo + aabb_hi) / 2], half_sizes=[(aabb_hi - aabb_lo) / 2], labels=[label],
                                       colors=[(255, 0, 255)]))


def log_scalar(rec: rr.RecordingStream, name: str, value: float) -> None:
    rec.log(f"{METRICS}/{name}", rr.Scalars(float(value)))


def blueprint():
    """Fixed layout: 3D world left, camera RGB / depth / masks right, events and metrics below."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(name="world", origin="world"), rrb.TextLogView(name="events", origin=EVENTS),
                         row_shares=[3, 1]),
            rrb.Vertical(rrb.Spatial2DView(name="rgb + masks", origin=CAMERA, contents=[f"{CAMERA}/rgb", f"{CAMERA}/masks"]),
                         rrb.Spatial2DView(name="depth", origin=f"{CAMERA}/depth"),
                         rrb.TimeSeriesView(name="metrics", origin=METRICS)),
            column_shares=[3, 2]),
        collapse_panels=True)
