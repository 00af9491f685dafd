"""Turning primitives and meshes into PyBullet bodies."""
from __future__ import annotations

import math
from typing import Sequence

import pybullet as p

from robot_sim.world.assets import COLOURS, Part, Variant


def quat_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    return tuple(p.getQuaternionFromEuler([roll, pitch, yaw]))


def _shape_args(part: Part) -> dict:
    if part.shape == "box":
        return {"shapeType": p.GEOM_BOX, "halfExtents": list(part.size)}
    if part.shape == "cylinder":
        return {"shapeType": p.GEOM_CYLINDER, "radius": part.size[0], "length": part.size[1]}
    if part.shape == "sphere":
        return {"shapeType": p.GEOM_SPHERE, "radius": part.size[0]}
    raise ValueError(f"unknown primitive {part.shape!r}")


def _volume(part: Part) -> float:
    if part.shape == "box":
        return 8 * part.size[0] * part.size[1] * part.size[2]
    if part.shape == "cylinder":
        return math.pi * part.size[0] ** 2 * part.size[1]
    return 4 / 3 * math.pi * part.size[0] ** 3


def create_compound(client: int, parts: Sequence[Part], position: Sequence[float], orientation: Sequence[float],
                    mass: float = 0.0, collision: bool = True, colour_override: str | None = None) -> int:
    """One multibody: the first part is the base, the others are fixed links, each with its own colour.

    PyBullet cannot colour the shapes of one shape array differently, hence links.
    """
    total_volume = sum(_volume(q) for q in parts) or 1.0

    def shapes(part: Part) -> tuple[int, int]:
        args = _shape_args(part)
        rgba = COLOURS[colour_override or part.colour]
        vis = p.createVisualShape(rgbaColor=rgba, physicsClientId=client, **args)
        if not collision:
            return -1, vis
        if part.shape == "cylinder":  # PyBullet calls the cylinder's length "height" for collision shapes
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=part.size[0], height=part.size[1], physicsClientId=client)
        else:
            col = p.createCollisionShape(physicsClientId=client, **args)
        return col, vis

    base, links = parts[0], parts[1:]
    if any(base.euler):
        raise ValueError("the first part of a compound must not be rotated")
    base_col, base_vis = shapes(base)
    link_shapes = [shapes(q) for q in links]
    # The body frame sits on the base part; `position` is the object's origin (floor contact).
    base_position, _ = p.multiplyTransforms(list(position), list(orientation), list(base.position), [0, 0, 0, 1])
    return p.createMultiBody(
        baseMass=mass * _volume(base) / total_volume if mass > 0 else 0.0,
        baseCollisionShapeIndex=base_col,
        baseVisualShapeIndex=base_vis,
        basePosition=list(base_position),
        baseOrientation=list(orientation),
        linkMasses=[mass * _volume(q) / total_volume if mass > 0 else 0.0 for q in links],
        linkCollisionShapeIndices=[c for c, _ in link_shapes],
        linkVisualShapeIndices=[v for _, v in link_shapes],
        linkPositions=[[q.position[i] - base.position[i] for i in range(3)] for q in links],
        linkOrientations=[quat_from_euler(*q.euler) for q in links],
        linkInertialFramePositions=[[0, 0, 0]] * len(links),
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * len(links),
        linkParentIndices=[0] * len(links),
        linkJointTypes=[p.JOINT_FIXED] * len(links),
        linkJointAxis=[[0, 0, 1]] * len(links),
        physicsClientId=client,
    )


def create_mesh_body(client: int, variant: Variant, position: Sequence[float], orientation: Sequence[float], mass: float) -> int:
    scale = [variant.mesh_scale] * 3
    rgba = [1, 1, 1, 1] if variant.keep_texture else list(COLOURS[variant.colour])
    vis = p.createVisualShape(p.GEOM_MESH, fileName=str(variant.mesh), meshScale=scale, rgbaColor=rgba, physicsClientId=client)
    col = p.createCollisionShape(p.GEOM_MESH, fileName=str(variant.mesh), meshScale=scale, physicsClientId=client)
    return p.createMultiBody(baseMass=mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                             basePosition=list(position), baseOrientation=list(orientation), physicsClientId=client)


def create_box(client: int, half_extents: Sequence[float], centre: Sequence[float], colour: tuple[float, float, float, float],
               collision: bool = True) -> int:
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(colour), physicsClientId=client)
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half_extents), physicsClientId=client) if collision else -1
    return p.createMultiBody(0, col, vis, list(centre), physicsClientId=client)


def create_boxes(client: int, boxes: Sequence[tuple[Sequence[float], Sequence[float]]], colour: tuple[float, float, float, float],
                 collision: bool = True) -> int:
    """Many same-coloured boxes (half extents, centre) as one static body: walls of one room."""
    n = len(boxes)
    vis = p.createVisualShapeArray([p.GEOM_BOX] * n, halfExtents=[list(h) for h, _ in boxes],
                                   visualFramePositions=[list(c) for _, c in boxes], physicsClientId=client)
    col = -1
    if collision:
        col = p.createCollisionShapeArray([p.GEOM_BOX] * n, halfExtents=[list(h) for h, _ in boxes],
                                          collisionFramePositions=[list(c) for _, c in boxes], physicsClientId=client)
    body = p.createMultiBody(0, col, vis, [0, 0, 0], physicsClientId=client)
    p.changeVisualShape(body, -1, rgbaColor=list(colour), physicsClientId=client)
    return body
