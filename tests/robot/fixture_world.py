"""A tiny stand-in world (plane, walls, boxes) with the attribute names of robot_sim.world.Apartment."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as p
import pybullet_data


@dataclass
class FreeGrid:
    free: np.ndarray
    origin_xy: tuple
    resolution: float


@dataclass
class FixtureWorld:
    client: int
    static_body_ids: frozenset
    object_body_ids: frozenset = field(default_factory=frozenset)
    spawn_pose: tuple = (0.0, 0.0, 0.0)
    time_step: float = 1.0 / 240.0
    bounds: tuple = (-4.0, -3.0, 4.0, 3.0)

    def free_space_grid(self, resolution: float = 0.05, clearance: float = 0.0) -> FreeGrid:
        """Same contract as Apartment.free_space_grid, from the bodies' AABBs."""
        x0, y0, x1, y1 = self.bounds
        nx, ny = int(round((x1 - x0) / resolution)), int(round((y1 - y0) / resolution))
        xs = x0 + (np.arange(nx) + 0.5) * resolution
        ys = y0 + (np.arange(ny) + 0.5) * resolution
        X, Y = np.meshgrid(xs, ys)
        free = np.ones((ny, nx), dtype=bool)
        for body in self.static_body_ids:
            lo, hi = p.getAABB(body, physicsClientId=self.client)
            if hi[2] < 0.01 or lo[2] > 1.4:
                continue
            free &= ~((X > lo[0] - clearance) & (X < hi[0] + clearance)
                      & (Y > lo[1] - clearance) & (Y < hi[1] + clearance))
        return FreeGrid(free, (x0, y0), resolution)

    def close(self) -> None:
        p.disconnect(self.client)


def add_box(client: int, centre, half_extents, rgba=(0.7, 0.6, 0.5, 1.0), mass=0.0) -> int:
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half_extents, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half_extents, rgbaColor=rgba, physicsClientId=client)
    return p.createMultiBody(mass, col, vis, basePosition=centre, physicsClientId=client)


def build_fixture_world(boxes: bool = True, walls: bool = True) -> FixtureWorld:
    """An 8 x 6 m walled room with a few box 'furniture' pieces; the robot spawns at the origin."""
    client = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    p.setTimeStep(1.0 / 240.0, physicsClientId=client)
    ids = [p.loadURDF("plane.urdf", physicsClientId=client)]
    if walls:
        for c, h in (((0, 3.05, 1.2), (4.1, 0.05, 1.2)), ((0, -3.05, 1.2), (4.1, 0.05, 1.2)),
                     ((4.05, 0, 1.2), (0.05, 3.0, 1.2)), ((-4.05, 0, 1.2), (0.05, 3.0, 1.2))):
            ids.append(add_box(client, c, h, (0.85, 0.85, 0.8, 1)))
    if boxes:
        for c, h, rgba in (((2.0, 1.5, 0.4), (0.4, 0.3, 0.4), (0.6, 0.3, 0.2, 1)),
                           ((-2.2, -1.4, 0.45), (0.5, 0.5, 0.45), (0.2, 0.4, 0.7, 1)),
                           ((-2.5, 1.8, 0.5), (0.3, 0.6, 0.5), (0.3, 0.6, 0.3, 1)),
                           ((1.5, -2.0, 0.3), (0.6, 0.25, 0.3), (0.7, 0.7, 0.2, 1))):
            ids.append(add_box(client, c, h, rgba))
    return FixtureWorld(client, frozenset(ids))
