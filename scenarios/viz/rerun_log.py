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
