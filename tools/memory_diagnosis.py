"""Why does the memory not rank a query's target first? A ground-truth diagnosis, never a pipeline.

Runs a scenario's exploration (and its after-exploration events) as the closed loop does, then,
instead of searching, prints one JSON line per query:
- `rank`, `score`: the memory's own object rank and score for the target (as in the query records);
- `top`, `top_object`: the best stored mask's score and the object it lies on (None: furniture,
  structure or nothing within 0.3 m);
- `target_masks`: stored masks within 0.3 m of the target;
- `close`: the two unoccluded views of the target from 0.9, 1.3 or 1.8 m that show most of it,
  through the robot's D435i model: the pipeline's best mask on it (`on`: at least half the mask on
  the target, covering at least 0.3 of it), the best mask elsewhere in the view (`off`), and the
  encoder's score of the target's own ground-truth mask (`gt_mask`), which separates the masks
  from the encoder.

Before-query events fire as in the suites, but no query runs, so the memory is the one the
exploration left (relocated targets show what a look at their new place would give).

    python tools/memory_diagnosis.py scenarios/tuning/401_two_room.yaml [more.yaml ...]
"""
from __future__ import annotations

import json
import math
import sys

import numpy as np

from falh.frames import RGBDFrame
from falh.localize import Query
from falh.perception import PerceptionPipeline
from robot_sim.robot.frames import se3_from_pose2d
from scenarios.metrics import memory_rank_of_target, point_to_aabb
from scenarios.reference_images import render_reference
from scenarios.runner import EpisodeRunner, RunnerConfig
from scenarios.sim_views import ViewConfig, render_view
from scenarios.spec import load_scenario

RINGS_M = (0.9, 1.3, 1.8)
MIN_TARGET_PX = 150
NEAR_M = 0.3


class MemoryDiagnosis(EpisodeRunner):
    def _query(self, index: int, spec) -> dict:
        truth = self._truth(spec, (0.0, 0.0))
        query = Query(text=spec.text) if spec.text is not None else Query(
            image=render_reference(spec.image.category, spec.image.variant, spec.image.seed))
        encoded = self.localizer.encode(query)
        self.thread.flush()
        sims, points = self.thread.snapshot().mask_scores(encoded.vector)
        rank, score = memory_rank_of_target(sims, points, truth.target_aabbs)
        known = np.isfinite(points).all(axis=1)
        objects = list(self.apt.registry)
        line = {"episode": self.episode_id, "query_index": index,
                "query": spec.text or f"image of a {spec.image.variant} {spec.image.category}",
                "relocated": truth.relocated, "rank": rank, "score": None if score is None else round(score, 3)}
        if known.any():
            top = int(np.argmax(np.where(known, sims, -np.inf)))
            gaps = [point_to_aabb(points[top], o.aabb) for o in objects]
            line["top"] = round(float(sims[top]), 3)
            line["top_object"] = objects[int(np.argmin(gaps))].id if min(gaps) <= NEAR_M else None
        line["target_masks"] = int(sum(min(point_to_aabb(p, a) for a in truth.target_aabbs) <= NEAR_M
                                       for p in points[known])) if truth.target_aabbs else 0
        targets = self._targets(spec)
        line["close"] = self._close_views(encoded, targets[0]) if targets else []
        print(json.dumps(line), flush=True)
        return {"episode": self.episode_id, "query_index": index, "success": 0.0}

    def _close_views(self, encoded, target) -> list[dict]:
        if not hasattr(self, "_pipeline"):
            self._pipeline = PerceptionPipeline.from_config(self.cfg.perception)
            self._free = self.apt.free_space_grid(0.05, clearance=self.session.nav.config.occupancy.robot_radius_m)
        rig, free = self.session.rig, self._free
        centre = np.array([(a + b) / 2 for a, b in zip(*target.aabb)])
        views = []
        for r in RINGS_M:
            for k in range(24):
                a = 2 * math.pi * k / 24
                x, y = centre[0] + r * math.cos(a), centre[1] + r * math.sin(a)
                ix, iy = int((x - free.origin_xy[0]) / free.resolution), int((y - free.origin_xy[1]) / free.resolution)
                if not (0 <= iy < free.free.shape[0] and 0 <= ix < free.free.shape[1]) or not free.free[iy, ix]:
                    continue
                T = se3_from_pose2d(x, y, math.atan2(centre[1] - y, centre[0] - x)) @ rig.T_base_cam
                view = render_view(self.apt.client, T, ViewConfig())
                px = int((view.body_ids == target.body_id).sum())
                if px >= MIN_TARGET_PX:
                    views.append((px, r, view))
        views.sort(key=lambda v: -v[0])
        out = []
        q = np.asarray(encoded.vector, dtype=np.float32)
        for px, r, view in views[:2]:
            rgb, depth = rig.camera.apply_sensor_model(view.rgb, view.depth)
            frame = RGBDFrame(rgb, depth, rig.camera.K.copy(), view.T_world_cam, 0.0)
            result = self._pipeline(frame)
            scores = result.features @ q if len(result.features) else np.zeros(0)
            gt = view.body_ids == target.body_id
            on = [(result.masks[i] & gt).sum() >= 0.5 * result.masks[i].sum() and (result.masks[i] & gt).sum() >= 0.3 * gt.sum()
                  for i in range(len(scores))]
            out.append({"range_m": r, "target_px": px,
                        "on": round(float(max(s for s, o in zip(scores, on) if o)), 3) if any(on) else None,
                        "off": round(float(max((s for s, o in zip(scores, on) if not o), default=-1.0)), 3),
                        "gt_mask": round(float(self._pipeline.encode_masks(frame, gt[None])[0] @ q), 3)})
        return out


def main(paths: list[str]) -> None:
    if not paths:
        raise SystemExit(__doc__)
    for path in paths:
        MemoryDiagnosis(load_scenario(path), RunnerConfig()).run()


if __name__ == "__main__":
    main(sys.argv[1:])
