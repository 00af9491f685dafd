"""Grid geometry, the inflated cost grid every planner/follower reads, and grid graph searches.

One `CostGrid` snapshot is what crosses from mapping to planning, following and exploration, so
those parts work the same on a mapped grid and on a ground-truth grid built by a benchmark.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from navigation.errors import NavigationError

UNKNOWN, FREE, OCCUPIED = -1, 0, 1

# 8-neighbourhood offsets (dy, dx) and their step lengths in cells.
_NEIGHBOURS_8 = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass(frozen=True)
class CostGrid:
    """Inflated planning grid. Cell (iy, ix) has its centre at origin + (ix + 0.5, iy + 0.5) * res.

    blocked: the robot centre may not be in the cell (near an obstacle, or unknown when the
    builder says unknown blocks). clearance_m: a lower bound of the distance from any point of
    the cell to the nearest occupied cell (inf where none; 0 in occupied cells). state: UNKNOWN / FREE / OCCUPIED per cell.
    traversed: cells the robot centre has already stood on (None: not tracked). `relaxed()`
    blocks them only within traversed_inflation_m (the robot's bare radius) of an obstacle: the
    robot has fitted there. A 0.7 m doorway leaves one free cell under radius + margin, and one
    wall cell more from a later scan must not cut the rooms apart; planners use the relaxed grid
    only when the plain one has no connection.
    """

    blocked: np.ndarray
    clearance_m: np.ndarray
    state: np.ndarray
    origin_xy: tuple[float, float]
    resolution: float
    inflation_radius_m: float
    traversed: np.ndarray | None = None
    traversed_inflation_m: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) in metres."""
        ny, nx = self.blocked.shape
        x0, y0 = self.origin_xy
        return (x0, y0, x0 + nx * self.resolution, y0 + ny * self.resolution)

    def world_to_cell(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices (iy, ix) of points (..., 2); may be out of range (see `inside`)."""
        xy = np.asarray(xy, dtype=float)
        ix = np.floor((xy[..., 0] - self.origin_xy[0]) / self.resolution).astype(np.int64)
        iy = np.floor((xy[..., 1] - self.origin_xy[1]) / self.resolution).astype(np.int64)
        return iy, ix

    def cell_to_world(self, iy, ix) -> np.ndarray:
        iy = np.asarray(iy, dtype=float)
        ix = np.asarray(ix, dtype=float)
        return np.stack([self.origin_xy[0] + (ix + 0.5) * self.resolution,
                         self.origin_xy[1] + (iy + 0.5) * self.resolution], axis=-1)

    def inside(self, iy, ix) -> np.ndarray:
        ny, nx = self.blocked.shape
        return (iy >= 0) & (iy < ny) & (ix >= 0) & (ix < nx)

    def contains_xy(self, x: float, y: float) -> bool:
        iy, ix = self.world_to_cell(np.array([x, y]))
        return bool(self.inside(iy, ix))

    def with_inflation(self, inflation_radius_m: float) -> "CostGrid":
        """The same map inflated differently (unknown still blocks where it did)."""
        blocked = (self.clearance_m <= inflation_radius_m) | (self.blocked & (self.state == UNKNOWN))
        return CostGrid(blocked=blocked, clearance_m=self.clearance_m, state=self.state, origin_xy=self.origin_xy,
                        resolution=self.resolution, inflation_radius_m=float(inflation_radius_m),
                        traversed=self.traversed, traversed_inflation_m=self.traversed_inflation_m)

    def relaxed(self) -> "CostGrid":
        """The same grid with the cells the robot has stood on open down to traversed_inflation_m
        (itself when no layer is tracked). Its traversed layer is None: relaxing twice is once."""
        if self.traversed is None:
            return self
        opened = self.traversed & (self.clearance_m > min(self.inflation_radius_m, self.traversed_inflation_m))
        return CostGrid(blocked=self.blocked & ~opened, clearance_m=self.clearance_m, state=self.state,
                        origin_xy=self.origin_xy, resolution=self.resolution, inflation_radius_m=self.inflation_radius_m)

    def _lookup(self, layer: np.ndarray, xy, outside):
        iy, ix = self.world_to_cell(xy)
        ok = self.inside(iy, ix)
        out = np.full(np.shape(iy), outside, dtype=layer.dtype)
        out[ok] = layer[iy[ok], ix[ok]]
        return out

    def blocked_at(self, xy) -> np.ndarray:
        """Blocked lookup for points (..., 2); outside the grid counts as blocked."""
        return self._lookup(self.blocked, xy, True)

    def clearance_at(self, xy) -> np.ndarray:
        """Clearance lookup for points (..., 2); 0 outside the grid."""
        return self._lookup(self.clearance_m, xy, 0.0)

    def segment_free(self, a, b) -> bool:
        """Whether the straight segment a->b stays in unblocked cells, sampled at res/2."""
        return bool(not np.any(self.blocked_at(densify(np.array([a, b], dtype=float), self.resolution / 2))))

    def path_free(self, path_xy: np.ndarray) -> bool:
        """Validity of a polyline at grid resolution (independent of the planner's own checks)."""
        return bool(not np.any(self.blocked_at(densify(path_xy, self.resolution / 2))))


def densify(path_xy: np.ndarray, step: float) -> np.ndarray:
    """Points along a polyline at most `step` apart, vertices included."""
    path_xy = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if len(path_xy) < 2:
        return path_xy
    pieces = []
    for a, b in zip(path_xy[:-1], path_xy[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        t = np.arange(n)[:, None] / n
        pieces.append(a + t * (b - a))
    pieces.append(path_xy[-1:])
    return np.concatenate(pieces)


def polyline_length(path_xy: np.ndarray) -> float:
    path_xy = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    return float(np.sum(np.linalg.norm(np.diff(path_xy, axis=0), axis=1))) if len(path_xy) > 1 else 0.0


def build_cost_grid(state: np.ndarray, origin_xy, resolution: float, inflation_radius_m: float,
                    unknown_blocks: bool = True, traversed: np.ndarray | None = None,
                    traversed_inflation_m: float = 0.0) -> CostGrid:
    """Inflate occupied cells by `inflation_radius_m` (robot radius + margin); `traversed` rides
    along for `CostGrid.relaxed`.

    Unknown cells block the robot centre but are not inflated: the robot may drive up to the
    edge of the known map (that is where frontiers are), never into it.
    """
    state = np.asarray(state, dtype=np.int8)
    occupied = state == OCCUPIED
    if occupied.any():
        # centre-to-centre distance minus one cell: a lower bound (axis-aligned) for the gap
        # between any point of this cell and the obstacle cell's edge, so discretisation does
        # not eat the inflation margin
        clearance = np.maximum(ndimage.distance_transform_edt(~occupied) - 1.0, 0.0) * resolution
    else:
        clearance = np.full(state.shape, np.inf)
    if traversed is not None:
        traversed = np.asarray(traversed, dtype=bool)
        if traversed.shape != state.shape:
            raise NavigationError(f"traversed layer {traversed.shape} does not match the map {state.shape}")
    blocked = clearance <= inflation_radius_m
    if unknown_blocks:
        blocked |= state == UNKNOWN
    return CostGrid(blocked=blocked, clearance_m=clearance, state=state,
                    origin_xy=(float(origin_xy[0]), float(origin_xy[1])), resolution=float(resolution),
                    inflation_radius_m=float(inflation_radius_m), traversed=traversed,
                    traversed_inflation_m=float(traversed_inflation_m))


def free_components(grid: CostGrid) -> np.ndarray:
    """Labels of 4-connected components of unblocked cells (0 = blocked): the O(cells) test of
    whether two cells can be joined at all, done before any sampling-based planner runs.
    4-connected because a continuous path cannot squeeze between two diagonal blocked cells."""
    labels, _ = ndimage.label(~grid.blocked)
    return labels


def _grid_graph(free: np.ndarray, resolution: float) -> csr_matrix:
    ny, nx = free.shape
    index = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, weights = [], [], []
    for dy, dx in _NEIGHBOURS_8:
        src_y, dst_y = slice(max(0, -dy), ny - max(0, dy)), slice(max(0, dy), ny - max(0, -dy))
        src_x, dst_x = slice(max(0, -dx), nx - max(0, dx)), slice(max(0, dx), nx - max(0, -dx))
        both = free[src_y, src_x] & free[dst_y, dst_x]
        if dy and dx:  # no corner cutting past a blocked side cell
            both &= free[src_y, dst_x] & free[dst_y, src_x]
        ia = index[src_y, src_x][both]
        rows.append(ia)
        cols.append(index[dst_y, dst_x][both])
        weights.append(np.full(ia.shape, resolution * math.hypot(dx, dy)))
    rows, cols, weights = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    return csr_matrix((weights, (rows, cols)), shape=(ny * nx, ny * nx))


def geodesic_distance(grid: CostGrid, source_cell: tuple[int, int], limit_m: float = np.inf) -> np.ndarray:
    """8-connected shortest-path distance (m) from one cell over unblocked cells; inf = unreachable."""
    graph = _grid_graph(~grid.blocked, grid.resolution)
    ny, nx = grid.shape
    src = int(source_cell[0]) * nx + int(source_cell[1])
    dist = dijkstra(graph, directed=True, indices=src, limit=limit_m)
    return dist.reshape(ny, nx)


def grid_shortest_path(grid: CostGrid, start_cell, goal_cell) -> tuple[float, np.ndarray]:
    """Reference 8-connected shortest path (length m, (N, 2) cell centres); (inf, empty) if none."""
    graph = _grid_graph(~grid.blocked, grid.resolution)
    ny, nx = grid.shape
    src = int(start_cell[0]) * nx + int(start_cell[1])
    dst = int(goal_cell[0]) * nx + int(goal_cell[1])
    dist, pred = dijkstra(graph, directed=True, indices=src, return_predecessors=True)
    if not np.isfinite(dist[dst]):
        return math.inf, np.empty((0, 2))
    chain = [dst]
    while chain[-1] != src:
        chain.append(int(pred[chain[-1]]))
    chain = np.array(chain[::-1])
    return float(dist[dst]), grid.cell_to_world(chain // nx, chain % nx)


def nearest_unblocked_cell(grid: CostGrid, cell: tuple[int, int]) -> tuple[int, int] | None:
    """Closest unblocked cell by straight-line distance (for backing a robot out of inflation)."""
    if not (~grid.blocked).any():
        return None
    _, (iy, ix) = ndimage.distance_transform_edt(grid.blocked, return_indices=True)
    return int(iy[cell]), int(ix[cell])
