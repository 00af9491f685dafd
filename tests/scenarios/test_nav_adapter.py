import math
from types import SimpleNamespace

import numpy as np

from navigation.grid import FREE, OCCUPIED, build_cost_grid
from scenarios.nav_adapter import cost_grid_from_free_space, depth_points_world, observed_fraction, reachable_truth_mask


def test_depth_back_projection_puts_a_wall_where_it_is_in_the_world():
    # camera optical frame at (1, 2, 0.5) looking along world +x (z_opt = x, x_opt = -y, y_opt = -z)
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)
    T[:3, 3] = (1.0, 2.0, 0.5)
    K = np.array([[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]])
    depth = np.full((60, 80), 2.0, dtype=np.float32)
    depth[0, 0] = np.nan
    frame = SimpleNamespace(depth=depth, K=K, T_world_cam_est=T, stamp=1.5)
    pts = depth_points_world(frame, stride=2).points_world
    assert np.allclose(pts[:, 0], 3.0)                       # a wall 2 m ahead
    centre = pts[np.argmin(np.hypot(pts[:, 1] - 2.0, pts[:, 2] - 0.5))]
    assert np.allclose(centre, (3.0, 2.0, 0.5), atol=0.03)
    top_left = pts[np.argmax(pts[:, 1] + pts[:, 2])]          # image left = world +y, image up = +z
    assert top_left[1] > 2.0 and top_left[2] > 0.5
    assert not np.any(np.isnan(pts))


def test_truth_grid_border_and_coverage_fraction():
    free = np.ones((20, 30), dtype=bool)
    fsg = SimpleNamespace(free=free, origin_xy=(0.0, 0.0), resolution=0.05)
    truth = cost_grid_from_free_space(fsg)
    assert truth.shape == (22, 32) and truth.state[0, 0] == OCCUPIED
    mask = reachable_truth_mask(truth, (0.75, 0.5))
    assert mask.any() and not mask[0].any()
    half = truth.state.copy()
    half[:, 16:] = -1
    observed = build_cost_grid(half, truth.origin_xy, truth.resolution, truth.inflation_radius_m)
    assert 0.2 < observed_fraction(truth, mask, observed) < 0.8
    assert observed_fraction(truth, mask, truth) == 1.0
    assert math.isclose(float((truth.state == FREE).sum()), 600.0)
