"""Cell keys (floor, yaw bins), equation (3) scores, overwrite policy, save / load."""
import math

import numpy as np
import pytest

from falh.config import MemoryConfig
from falh.errors import FalhError
from falh.geometry import Pose2D, camera_pose_from_ground
from falh.memory import Memory, cell_key, yaw_bin
from tests.falh.scene import unit

DIM = 16
CFG = MemoryConfig(cell_size_m=0.5, yaw_bins=8)


def cam(x, y, yaw=0.0):
    return camera_pose_from_ground(Pose2D(x, y, yaw), height=1.0)


@pytest.mark.parametrize(
    "x, y, expected",
    [(0.2, 0.2, (0, 0)), (-0.2, 0.2, (-1, 0)), (-0.5, -0.5, (-1, -1)), (-0.51, 0.49, (-2, 0)), (1.0, -1.01, (2, -3))],
)
def test_cell_index_floors_negative_coordinates(x, y, expected):
    assert cell_key(Pose2D(x, y, 0.0), CFG)[:2] == expected


@pytest.mark.parametrize(
    "yaw, expected",
    [(0.0, 0), (math.pi / 8 - 1e-9, 0), (math.pi / 8, 1), (-math.pi / 8, 0), (-math.pi / 8 - 1e-9, 7),
     (math.pi, 4), (-math.pi, 4), (math.pi / 2, 2), (-math.pi / 2, 6)],
)
def test_yaw_bins_are_centred_on_zero(yaw, expected):
    assert yaw_bin(yaw, 8) == expected
    assert yaw_bin(yaw, 1) == 0


def test_equation_3_max_inner_product_per_entry():
    mem = Memory(CFG, DIM)
    a = mem.insert(np.stack([unit(DIM, (0, 1)), unit(DIM, (1, 1))]), cam(0.1, 0.1), 1.0)
    b = mem.insert(unit(DIM, (0, 1), (2, 1))[None], cam(-3.0, 0.1), 2.0)
    snap = mem.snapshot()
    keys = [e.key for e in snap.entries]
    s = dict(zip(keys, snap.scores(unit(DIM, (0, 1)))))
    assert s[a] == pytest.approx(1.0, abs=1e-3) and s[b] == pytest.approx(1 / math.sqrt(2), abs=1e-3)
    s = dict(zip(keys, snap.scores(unit(DIM, (1, 1), (2, 1)))))
    assert s[a] == pytest.approx(1 / math.sqrt(2), abs=1e-3) and s[b] == pytest.approx(0.5, abs=1e-3)
    top = snap.top_k(unit(DIM, (1, 1), (2, 1)), 1)
    assert [e.key for e, _ in top] == [a]
    assert [e.key for e, _ in snap.top_k(unit(DIM, (0, 1)), 5, exclude={a})] == [b]


def test_revisit_overwrites_and_empty_view_is_never_a_candidate():
    mem = Memory(CFG, DIM)
    first = mem.insert(unit(DIM, (0, 1))[None], cam(0.1, 0.1), 1.0)
    before = mem.snapshot()
    again = mem.insert(unit(DIM, (3, 1))[None], cam(0.3, 0.4, 0.2), 2.0)  # same cell, same yaw bin
    assert first == again and len(mem) == 1
    assert mem.entry(first).stamp == 2.0 and mem.entry(first).pose.x == pytest.approx(0.3)
    assert before.scores(unit(DIM, (0, 1)))[0] == pytest.approx(1.0, abs=1e-3)  # old snapshot unchanged
    assert mem.snapshot().scores(unit(DIM, (0, 1)))[0] == pytest.approx(0.0, abs=1e-3)
    mem.insert(np.zeros((0, DIM), np.float32), cam(0.1, 0.1), 3.0)  # the object left the view
    assert mem.snapshot().top_k(unit(DIM, (3, 1)), 5) == []
    # a different heading in the same cell is a separate entry
    mem.insert(unit(DIM, (0, 1))[None], cam(0.1, 0.1, math.pi), 4.0)
    assert len(mem) == 2


def test_features_stored_float16_and_bytes_reported():
    mem = Memory(CFG, DIM)
    assert mem.snapshot().top_k(unit(DIM, (0, 1)), 3) == []  # query before any memory: empty answer
    key = mem.insert(np.stack([unit(DIM, (0, 1))] * 3), cam(0.0, 0.0), 0.0)
    assert mem.entry(key).features.dtype == np.float16
    assert mem.nbytes >= 3 * DIM * (2 + 4)


@pytest.mark.parametrize(
    "features, words",
    [(np.ones((2, DIM), np.float32), "norms must lie"), (np.full((2, DIM), 1e-3, np.float32), "norms must lie"),
     (np.ones((2, DIM + 1), np.float32), "expected features"),
     (np.full((1, DIM), np.nan, np.float32), "NaN")],
)
def test_bad_features_refused(features, words):
    with pytest.raises(FalhError, match=words):
        Memory(CFG, DIM).insert(features, cam(0, 0), 0.0)


def _filled_memory():
    mem = Memory(CFG, DIM)
    rng = np.random.default_rng(3)
    for i in range(6):
        feats = rng.standard_normal((i % 3, DIM)).astype(np.float32)
        feats /= np.linalg.norm(feats, axis=1, keepdims=True)
        mem.insert(feats, cam(-1.3 + 0.6 * i, 0.7 * i, 0.9 * i), float(i))
    return mem


def test_save_load_round_trip(tmp_path):
    mem = _filled_memory()
    path = tmp_path / "memory.npz"
    mem.save(path)
    loaded = Memory.load(path, CFG, DIM)
    a = sorted(mem.snapshot().entries, key=lambda e: e.key)
    b = sorted(loaded.snapshot().entries, key=lambda e: e.key)
    assert [e.key for e in a] == [e.key for e in b]
    for ea, eb in zip(a, b):
        assert np.array_equal(ea.features, eb.features) and np.allclose(ea.T_world_cam, eb.T_world_cam)
        assert ea.stamp == eb.stamp
    assert [p.name for p in tmp_path.iterdir()] == ["memory.npz"]  # no temp file left behind


def test_corrupt_and_mismatched_files_refused(tmp_path):
    path = tmp_path / "memory.npz"
    _filled_memory().save(path)
    with pytest.raises(FalhError, match="memory.npz: cell_size_m"):
        Memory.load(path, MemoryConfig(cell_size_m=0.25), DIM)
    with pytest.raises(FalhError, match="feature_dim"):
        Memory.load(path, CFG, DIM * 2)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["stamps"] = arrays["stamps"] + 1.0  # edited payload, header untouched
    edited = tmp_path / "edited.npz"
    np.savez(edited, **arrays)
    with pytest.raises(FalhError, match="edited.npz: checksum mismatch"):
        Memory.load(edited, CFG, DIM)
    raw = bytearray(path.read_bytes())
    raw_flipped = bytearray(raw)
    raw_flipped[len(raw) // 2] ^= 0xFF
    flipped = tmp_path / "flipped.npz"
    flipped.write_bytes(bytes(raw_flipped))
    with pytest.raises(FalhError, match="flipped.npz"):
        Memory.load(flipped, CFG, DIM)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(bytes(raw[: len(raw) // 2]))
    with pytest.raises(FalhError, match="truncated.npz"):
        Memory.load(truncated, CFG, DIM)
    with pytest.raises(FalhError, match="missing.npz: memory file not found"):
        Memory.load(tmp_path / "missing.npz", CFG, DIM)


def test_packed_buffer_survives_overwrites_growth_and_compaction():
    """Scores from the packed buffer equal a per-entry brute force, and a snapshot taken
    before thousands of overwrites (growth + compactions) still answers for its own version."""
    rng = np.random.default_rng(7)
    mem = Memory(CFG, DIM)
    query = unit(DIM, (0, 1), (5, 1))

    def brute(snap):
        return np.array([np.max(e.features.astype(np.float32) @ query) if len(e.features) else -np.inf
                         for e in snap.entries])

    old = None
    for i in range(3000):
        n = int(rng.integers(0, 6))
        feats = rng.standard_normal((n, DIM)).astype(np.float32)
        feats /= np.linalg.norm(feats, axis=1, keepdims=True) if n else 1.0
        mem.insert(feats, cam(0.5 * rng.integers(-6, 6), 0.5 * rng.integers(-6, 6), rng.uniform(-3, 3)), float(i))
        if i == 200:
            old = mem.snapshot()
            old_scores = old.scores(query).copy()
    now = mem.snapshot()
    assert np.allclose(now.scores(query), brute(now), atol=1e-6)
    assert np.array_equal(old.scores(query), old_scores) and np.allclose(old_scores, brute(old), atol=1e-6)
    assert len(now.matrix) <= now.feature_rows * 9 // 8 + 64 + 5  # dead rows were compacted away


def test_points_locate_each_entrys_best_feature_and_its_views(tmp_path):
    """best_points gives the world point of each entry's best-matching feature; views_near gives
    every entry's best score among its features near one point; both survive save / load."""
    mem = Memory(CFG, DIM)
    red, blue = unit(DIM, (0, 1)), unit(DIM, (1, 1))
    mug, cup = np.array([2.0, 1.0, 0.8]), np.array([-3.0, 0.5, 0.4])
    a = mem.insert(np.stack([red, blue]), cam(0.1, 0.1), 1.0, points=np.stack([mug, cup]))
    b = mem.insert(np.stack([blue, unit(DIM, (0, 1), (2, 1))]), cam(1.1, 0.1), 2.0, points=np.stack([cup, mug + 0.05]))
    c = mem.insert(red[None], cam(2.1, 0.1), 3.0)  # no depth: point unknown
    snap = mem.snapshot()
    index = {e.key: i for i, e in enumerate(snap.entries)}
    best = snap.best_points(red)
    assert np.allclose(best[index[a]], mug) and np.allclose(best[index[b]], mug + 0.05, atol=1e-6)
    assert np.isnan(best[index[c]]).all()
    near = snap.views_near(red, mug, 0.1)
    assert near[index[a]] == pytest.approx(1.0, abs=1e-3) and near[index[b]] == pytest.approx(2 ** -0.5, abs=1e-3)
    assert near[index[c]] == -np.inf  # its point is unknown, so it says nothing about the mug
    assert snap.views_near(red, cup, 0.1)[index[a]] == pytest.approx(0.0, abs=1e-3)  # it saw the cup as not red
    path = tmp_path / "memory.npz"
    mem.save(path)
    loaded = Memory.load(path, CFG, DIM).snapshot()
    reloaded = {e.key: p for e, p in zip(loaded.entries, loaded.best_points(red))}
    assert all(np.allclose(reloaded[key], best[i], equal_nan=True) for key, i in index.items())
    with pytest.raises(FalhError, match=r"points \(1, 3\)"):
        mem.insert(red[None], cam(0, 0), 4.0, points=np.zeros((2, 3)))


def test_version_1_files_load_with_unknown_points(tmp_path):
    """Memories saved before points existed still load; their points are unknown (NaN)."""
    from falh.memory import _PAYLOAD, _digest
    import json

    path = tmp_path / "memory.npz"
    _filled_memory().save(path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "points"}
    header = json.loads(arrays.pop("header").tobytes().decode())
    header.update(version=1, sha256=_digest({k: arrays[k] for k in _PAYLOAD[:-1]}))
    old = tmp_path / "old.npz"
    np.savez(old, **arrays, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))
    loaded = Memory.load(old, CFG, DIM).snapshot()
    assert len(loaded) == 6 and all(np.isnan(e.points).all() for e in loaded.entries)
    header.update(version=2)  # a version 2 file must have its points
    np.savez(old, **arrays, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))
    with pytest.raises(FalhError, match="old.npz: missing arrays points"):
        Memory.load(old, CFG, DIM)


def _view(z_ahead: float, shape=(48, 64)) -> tuple[np.ndarray, np.ndarray]:
    """A flat depth image z_ahead metres away everywhere, and pinhole intrinsics for it."""
    h, w = shape
    return np.full(shape, z_ahead, np.float32), np.array([[40.0, 0, w / 2], [0, 40.0, h / 2], [0, 0, 1]])


def test_retained_features_survive_unless_a_view_of_their_place_has_no_mask_there():
    cfg = MemoryConfig(cell_size_m=0.5, yaw_bins=8, retain_unrefuted_m=0.25, retain_per_object=2)
    mem = Memory(cfg, DIM)
    ahead, behind = np.array([2.1, 0.1, 1.0]), np.array([-2.0, 0.1, 1.0])  # camera at (0.1, 0.1), 1 m up, facing +x
    old = np.stack([unit(DIM, (0, 1)), unit(DIM, (1, 1))])
    depth, K = _view(2.0)
    key = mem.insert(old, cam(0.1, 0.1), 1.0, np.stack([ahead, behind]), depth, K)
    # Seen again (a new mask 10 cm away): both old features stay, after the new one.
    mem.insert(unit(DIM, (2, 1))[None], cam(0.2, 0.1), 2.0, (ahead + [0.0, 0.1, 0.0])[None], depth, K)
    assert len(mem.entry(key).features) == 3
    assert mem.snapshot().scores(unit(DIM, (0, 1)))[0] == pytest.approx(1.0, abs=1e-3)
    # Hidden behind something 1 m in front of it: kept.
    mem.insert(unit(DIM, (3, 1))[None], cam(0.1, 0.1), 3.0, np.full((1, 3), np.nan), *_view(1.0))
    assert len(mem.entry(key).features) == 1 + 2 + 1  # new, two views of the object ahead, the one behind
    # Seen a third time: at most retain_per_object views of it, newest first (the oldest goes);
    # the feature without a point cannot be judged and goes too.
    mem.insert(unit(DIM, (5, 1))[None], cam(0.1, 0.1), 3.5, ahead[None], depth, K)
    assert len(mem.entry(key).features) == 3
    assert mem.snapshot().scores(unit(DIM, (0, 1)))[0] < 0.5
    # Its place in plain view, no mask near it: the object left; the point behind the camera stays.
    mem.insert(unit(DIM, (4, 1))[None], cam(0.1, 0.1), 4.0, np.full((1, 3), np.nan), depth, K)
    entry = mem.entry(key)
    assert len(entry.features) == 2 and np.allclose(entry.points[1], behind)
    assert mem.snapshot().scores(unit(DIM, (5, 1)))[0] < 0.5
    with pytest.raises(FalhError, match="depth and K"):
        mem.insert(old, cam(0.1, 0.1), 5.0, np.stack([ahead, behind]))
    paper = Memory(CFG, DIM)  # the default: a revisit replaces the cell's features
    paper.insert(old, cam(0.1, 0.1), 1.0, np.stack([ahead, behind]), depth, K)
    paper.insert(unit(DIM, (2, 1))[None], cam(0.2, 0.1), 2.0, ahead[None], depth, K)
    assert len(paper.entry(key).features) == 1


def test_forgetting_drops_other_cells_views_of_a_place_seen_empty_from_as_near():
    cfg = MemoryConfig(cell_size_m=0.5, yaw_bins=8, forget_refuted_m=0.25, forget_range_slack_m=0.5)
    ahead, behind = np.array([2.1, 0.1, 1.0]), np.array([-2.0, 0.1, 1.0])  # seen from (0.1, 0.1): 2 m ahead
    depth, K = _view(2.0)
    blank = np.zeros((0, DIM), np.float32), np.zeros((0, 3))

    def stored() -> tuple[Memory, tuple]:
        mem = Memory(cfg, DIM)
        key = mem.insert(np.stack([unit(DIM, (0, 1)), unit(DIM, (1, 1))]), cam(0.1, 0.1), 1.0, np.stack([ahead, behind]), depth, K)
        return mem, key

    # From another cell, 2.24 m away (within 2 m + slack), its place in view and no mask near it: gone
    # from the cell that saw it, whose other feature (behind that camera) stays.
    mem, key = stored()
    mem.insert(*blank[:1], cam(0.1, 1.1), 2.0, blank[1], depth, K)
    assert len(mem.entry(key).features) == 1 and np.allclose(mem.entry(key).points[0], behind)
    assert mem.snapshot().scores(unit(DIM, (0, 1)))[list(mem.snapshot().entries).index(mem.entry(key))] < 0.5
    # The same view with a mask 10 cm from it: seen again, kept.
    mem, key = stored()
    mem.insert(unit(DIM, (2, 1))[None], cam(0.1, 1.1), 2.0, (ahead + [0.0, 0.1, 0.0])[None], depth, K)
    assert len(mem.entry(key).features) == 2
    # Hidden behind something 1 m in front of the camera: kept.
    mem, key = stored()
    mem.insert(*blank[:1], cam(0.1, 1.1), 2.0, blank[1], *_view(1.0))
    assert len(mem.entry(key).features) == 2
    # From 3.1 m, farther than the storing view plus the slack: too weak to refute, kept.
    mem, key = stored()
    mem.insert(*blank[:1], cam(-1.0, 0.1), 2.0, blank[1], *_view(3.1))
    assert len(mem.entry(key).features) == 2
    # Off (the default): other cells are never judged.
    mem = Memory(CFG, DIM)
    key = mem.insert(np.stack([unit(DIM, (0, 1)), unit(DIM, (1, 1))]), cam(0.1, 0.1), 1.0, np.stack([ahead, behind]), depth, K)
    mem.insert(*blank[:1], cam(0.1, 1.1), 2.0, blank[1], depth, K)
    assert len(mem.entry(key).features) == 2
    with pytest.raises(FalhError, match="forget_refuted_m > 0 needs the frame's depth and K"):
        Memory(cfg, DIM).insert(unit(DIM, (0, 1))[None], cam(0.1, 0.1), 1.0, ahead[None])
