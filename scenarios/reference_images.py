"""Reference-image queries: a photo-like crop of an asset, rendered alone from the asset library.

The picture shows the same kind of object (category and variant) as the target, but it is rendered
in its own empty PyBullet world from a seeded viewpoint, never taken from the apartment being
searched, so an image query cannot leak where the target is.
"""
from __future__ import annotations

import math

import numpy as np
import pybullet as p

from robot_sim.world import assets
from robot_sim.world.bodies import create_compound, create_mesh_body, quat_from_euler
from scenarios.errors import ScenarioError


def render_reference(category: str, variant: str | None = None, seed: int = 0, size: int = 224) -> np.ndarray:
    """RGB uint8 crop (about size x size) of one asset on a plain floor, seen from a seeded viewpoint."""
    try:
        cat = assets.category(category)
        var = cat.variant(variant) if variant is not None else cat.variants[0]
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    rng = np.random.default_rng([seed, 31])
    client = p.connect(p.DIRECT)
    try:
        floor = p.createVisualShape(p.GEOM_BOX, halfExtents=[3, 3, 0.001], rgbaColor=[0.8, 0.78, 0.74, 1], physicsClientId=client)
        p.createMultiBody(0, -1, floor, [0, 0, -0.001], physicsClientId=client)
        orn = quat_from_euler(*var.mesh_euler) if var.mesh is not None else quat_from_euler(0, 0, 0)
        if var.mesh is not None:
            body = create_mesh_body(client, var, [0, 0, 0], orn, 0.0)
        else:
            body = create_compound(client, var.parts, [0, 0, 0], orn, mass=0.0)
        lo = np.array(p.getAABB(body, -1, physicsClientId=client)[0])
        hi = np.array(p.getAABB(body, -1, physicsClientId=client)[1])
        for link in range(p.getNumJoints(body, physicsClientId=client)):
            a, b = p.getAABB(body, link, physicsClientId=client)
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        p.resetBasePositionAndOrientation(body, [0, 0, -lo[2] + 0.0], orn, physicsClientId=client)
        centre = (lo + hi) / 2 + np.array([0, 0, -lo[2]])
        radius = float(np.linalg.norm(hi - lo)) / 2
        azimuth = rng.uniform(-math.pi, math.pi)
        elevation = math.radians(rng.uniform(20, 45))
        distance = max(0.35, radius * rng.uniform(2.4, 3.2))
        eye = centre + distance * np.array([math.cos(azimuth) * math.cos(elevation), math.sin(azimuth) * math.cos(elevation),
                                            math.sin(elevation)])
        view = p.computeViewMatrix(eye.tolist(), centre.tolist(), [0, 0, 1])
        proj = p.computeProjectionMatrixFOV(45, 1.0, 0.05, 10.0)
        light = [float(v) for v in rng.uniform([-1, -1, 1.5], [1, 1, 3])]
        _, _, rgba, _, seg = p.getCameraImage(size, size, view, proj, lightDirection=light, renderer=p.ER_TINY_RENDERER,
                                              physicsClientId=client)
    finally:
        p.disconnect(client)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(size, size, 4)[:, :, :3]
    ys, xs = np.nonzero(np.asarray(seg).reshape(size, size) == body)
    if len(ys) == 0:
        raise ScenarioError(f"reference image of {category}/{var.name} shows nothing (seed {seed})")
    margin = 6
    y0, y1 = max(0, ys.min() - margin), min(size, ys.max() + margin + 1)
    x0, x1 = max(0, xs.min() - margin), min(size, xs.max() + margin + 1)
    return np.ascontiguousarray(rgb[y0:y1, x0:x1])
