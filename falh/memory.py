"""Robot-centric grid memory (paper III-A, equations 2-3).

Each frame's feature set F_t and camera pose p_t go to the cell g = Gamma(p_t) =
(floor(x / s), floor(y / s), yaw_bin); a revisit overwrites (F_g <- F_t, p_g <- p_t), or, with
memory.retain_unrefuted_m > 0, keeps the old features that the new frame does not refute; with
memory.forget_refuted_m > 0 every frame also drops the features of other cells that it refutes.
Queries run on an immutable MemorySnapshot whose packed (N, D) float32 matrix makes equation (3)
one matrix product followed by a segment max, instead of the reference's per-row Python loop.
Entries keep float16 features (the stored, saved form); the packed float32 buffer is the query
copy, because float16 products have no BLAS path on CPUs (measured ~70x slower for 12k x 384).
The buffer is append-only with occasional compaction, so a snapshot costs O(entries), not
O(rows x D), and the writer never blocks on a reader.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import threading
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from falh.config import MemoryConfig
from falh.errors import FalhError
from falh.geometry import Pose2D, camera_ground_pose, invert, transform_points, validate_rigid
from falh.perception.interfaces import NORM_TOLERANCE

# A feature is a unit vector times an object prior >= 1 - ModelsConfig.objectness_prior; far
# shorter rows are a broken encoder, not a weak prior.
MIN_FEATURE_NORM = 0.05

CellKey = tuple[int, int, int]

FILE_FORMAT = "falh-memory"
FILE_VERSION = 2
_PAYLOAD = ("features", "counts", "keys", "poses", "T_world_cam", "stamps", "points")
# Per-entry metadata bytes: key (3 int64) + pose (3 f64) + T_world_cam (16 f64) + stamp + row span.
ENTRY_META_BYTES = 3 * 8 + 3 * 8 + 16 * 8 + 8 + 2 * 8
POINT_BYTES = 3 * 4  # per feature: its float32 world point


def yaw_bin(yaw: float, yaw_bins: int) -> int:
    """Bins centred on 0 rad: bin b covers [b*w - w/2, b*w + w/2), w = 2*pi / yaw_bins."""
    width = 2.0 * math.pi / yaw_bins
    return int(math.floor(((yaw + width / 2.0) % (2.0 * math.pi)) / width)) % yaw_bins


def cell_key(pose: Pose2D, config: MemoryConfig) -> CellKey:
    """Gamma(p): floor, not int(): truncation puts x = -0.2 in cell 0 with x = +0.2."""
    s = config.cell_size_m
    return (math.floor(pose.x / s), math.floor(pose.y / s), yaw_bin(pose.yaw, config.yaw_bins))


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class MemoryEntry:
    key: CellKey
    pose: Pose2D  # the camera's ground pose: where to stand and which way to look
    T_world_cam: np.ndarray  # (4, 4) optical frame, read-only
    stamp: float
    # (n, D) float16, read-only; n may be 0 (an empty view). Each row is a unit vector times its
    # mask's object prior in (0, 1] (PerceptionPipeline.object_priors).
    features: np.ndarray
    # (n, 3) float32 world position of each feature's mask (the median of its depth points),
    # NaN where the mask had no depth: lets a query tell two views of one object from two objects.
    points: np.ndarray


class MemorySnapshot:
    """An immutable view of the memory at one version; safe to query while the thread writes.

    `matrix` is a view of the memory's packed float32 query buffer up to the rows written at
    this version: the writer only appends beyond them or compacts into a new buffer, so these
    rows never change under a reader. Rows of overwritten entries stay in place until the next
    compaction; they are skipped by the segment max."""

    def __init__(self, version: int, entries: tuple[MemoryEntry, ...], starts: np.ndarray, counts: np.ndarray,
                 matrix: np.ndarray, feature_dim: int) -> None:
        self.version = version
        self.entries = entries
        self.feature_dim = feature_dim
        self.matrix = matrix
        self._counts = counts
        self._nonempty = np.flatnonzero(counts)
        self._starts = starts
        self._rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        first = starts[self._nonempty]
        # Segment boundaries: every live entry's first row and one-past-last row, so dead rows
        # between live segments form their own (ignored) segments.
        bounds = np.unique(np.concatenate([first, first + counts[self._nonempty]]))
        self._bounds = bounds[bounds < len(matrix)]
        self._segment_of = np.searchsorted(self._bounds, first)

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def feature_rows(self) -> int:
        return int(self._counts.sum())

    def scores(self, query: np.ndarray) -> np.ndarray:
        """Equation (3) for every entry: s_i = max_f <f, t>; -inf for entries without features.
        One (N, D) x (D,) product over the whole memory plus one segment max. The product is a
        single-threaded einsum, not `@`: OpenBLAS's threaded gemv slowed down 4-8x (p50 8 ms,
        p99 28 ms at 23k x 384) on 2 cores shared with the simulator, einsum stayed ~1.7 ms."""
        t = self._query(query)
        out = np.full(len(self.entries), -np.inf)
        if len(self._nonempty):
            out[self._nonempty] = np.maximum.reduceat(np.einsum("ij,j->i", self.matrix, t), self._bounds)[self._segment_of]
        return out

    def _query(self, query: np.ndarray) -> np.ndarray:
        t = np.asarray(query, dtype=np.float32).reshape(-1)
        if t.shape != (self.feature_dim,):
            raise FalhError(f"query feature: expected dimension {self.feature_dim}, got {t.shape[0]}")
        return t

    def _live_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(feature rows, their entry index, their world points) over live entries; built once
        per snapshot on first use (the snapshot never changes)."""
        if self._rows is None:
            counts = self._counts
            entry_of = np.repeat(np.arange(len(self.entries)), counts)
            first = np.repeat(self._starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
            rows = first + np.arange(int(counts.sum()))
            pts = [e.points for e in self.entries if len(e.points)]
            points = np.concatenate(pts).astype(np.float64) if pts else np.zeros((0, 3))
            self._rows = (rows, entry_of, points)
        return self._rows

    def best_points(self, query: np.ndarray, entries: Sequence[int] | None = None) -> np.ndarray:
        """(N, 3) world point of each entry's best-matching feature (NaN without one): where the
        object behind equation (3)'s s_i is, not where the camera stood. `entries` (indices)
        limits the work to those entries, e.g. the top-K candidates; the rest stay NaN."""
        rows, entry_of, points = self._live_rows()
        out = np.full((len(self.entries), 3), np.nan)
        t = self._query(query)
        if entries is not None:
            pick = np.isin(entry_of, np.asarray(entries, dtype=np.int64))
            rows, entry_of, points = rows[pick], entry_of[pick], points[pick]
        if len(rows):
            if entries is None:
                sims = np.einsum("ij,j->i", self.matrix, t)[rows]  # one product, no copy of the rows
            else:
                sims = np.einsum("ij,j->i", self.matrix[rows], t)
            order = np.lexsort((-sims, entry_of))  # per entry, best row first
            first = order[np.r_[True, entry_of[order][1:] != entry_of[order][:-1]]]
            out[entry_of[first]] = points[first]
        return out

    def mask_scores(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(similarity, world point) of every live stored mask: the whole memory's answer to a
        query, for rankings that group masks into objects rather than cells."""
        rows, _, points = self._live_rows()
        if not len(rows):
            return np.zeros(0), np.zeros((0, 3))
        return np.einsum("ij,j->i", self.matrix, self._query(query))[rows].astype(np.float64), points

    def views_near(self, query: np.ndarray, xyz, radius_m: float) -> np.ndarray:
        """Per entry, the best similarity among its features whose point lies within radius_m of
        xyz (-inf for entries with none): every stored view's verdict on one object."""
        rows, entry_of, points = self._live_rows()
        out = np.full(len(self.entries), -np.inf)
        if len(rows):
            with np.errstate(invalid="ignore"):
                near = np.linalg.norm(points - np.asarray(xyz, dtype=float)[None, :], axis=1) <= radius_m
            if near.any():
                np.maximum.at(out, entry_of[near], np.einsum("ij,j->i", self.matrix[rows[near]], self._query(query)))
        return out

    def top_k(self, query: np.ndarray, k: int, exclude: frozenset | set = frozenset()) -> list[tuple[MemoryEntry, float]]:
        """The k best entries with features, best first; ties broken by key for determinism."""
        ordered, scores = self.top_k_indices(query, k, exclude)
        return [(self.entries[i], float(scores[i])) for i in ordered]

    def top_k_indices(self, query: np.ndarray, k: int, exclude: frozenset | set = frozenset()) -> tuple[list[int], np.ndarray]:
        """top_k as entry indices, with every entry's score."""
        scores = self.scores(query)
        if exclude:
            for i, entry in enumerate(self.entries):
                if entry.key in exclude:
                    scores[i] = -np.inf
        valid = np.flatnonzero(np.isfinite(scores))
        if len(valid) > k:
            valid = valid[np.argpartition(-scores[valid], k - 1)[:k]]
        return sorted(valid, key=lambda i: (-scores[i], self.entries[i].key)), scores


# Query buffer growth / compaction: grow by 1/8 (+64 rows, ~4 frames) so the slack stays small;
# compact when dead rows (overwritten entries) exceed an eighth of the live ones. Compaction
# copies live rows once, so its amortised cost per insert stays O(rows inserted).
GROWTH_ROWS = 64


class Memory:
    """The grid memory. Thread-safe: one writer (the memory thread) and any number of readers."""

    def __init__(self, config: MemoryConfig, feature_dim: int) -> None:
        if feature_dim <= 0:
            raise FalhError(f"feature_dim must be > 0, got {feature_dim}")
        self.config = config
        self.feature_dim = feature_dim
        self._entries: dict[CellKey, MemoryEntry] = {}
        self._slots: dict[CellKey, tuple[int, int]] = {}  # key -> (first row, row count) in _buffer
        self._buffer = np.zeros((0, feature_dim), np.float32)
        self._used = 0  # rows written to _buffer (live + dead)
        self._live = 0
        self._lock = threading.Lock()
        self._version = 0
        self._snapshot: MemorySnapshot | None = None

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def version(self) -> int:
        return self._version

    def insert(self, features: np.ndarray, T_world_cam: np.ndarray, stamp: float,
               points: np.ndarray | None = None, depth: np.ndarray | None = None,
               K: np.ndarray | None = None) -> CellKey:
        """Store one frame's feature set (and, if known, each feature's world point) at its cell,
        overwriting what the cell held; with config.retain_unrefuted_m > 0 the frame's depth and
        intrinsics decide which old features it refutes (the rest stay)."""
        feats = np.asarray(features)
        if feats.ndim != 2 or feats.shape[1] != self.feature_dim:
            raise FalhError(f"memory insert: expected features (n, {self.feature_dim}), got {feats.shape}")
        feats = feats.astype(np.float32)
        if not np.all(np.isfinite(feats)):
            raise FalhError("memory insert: features contain NaN or inf")
        norms = np.linalg.norm(feats, axis=1)
        if len(feats) and not np.all((norms > MIN_FEATURE_NORM) & (norms <= 1.0 + NORM_TOLERANCE)):
            raise FalhError(f"memory insert: feature norms must lie in ({MIN_FEATURE_NORM}, 1] (a unit vector times an "
                            f"object prior), got {norms.min():.3f}..{norms.max():.3f}")
        if not math.isfinite(stamp):
            raise FalhError(f"memory insert: stamp must be finite, got {stamp}")
        if points is None:
            pts = np.full((len(feats), 3), np.nan, np.float32)
        else:
            pts = np.asarray(points, dtype=np.float32)
            if pts.shape != (len(feats), 3):
                raise FalhError(f"memory insert: expected points ({len(feats)}, 3) for {len(feats)} features, got {pts.shape}")
            if np.isinf(pts).any():
                raise FalhError("memory insert: points contain inf (NaN marks an unknown point)")
        T = validate_rigid(T_world_cam, "memory insert T_world_cam")
        pose, key = self.locate(T)
        feats16 = feats.astype(np.float16)
        cfg = self.config
        forgotten: list[MemoryEntry] = []
        if cfg.retain_unrefuted_m > 0 or cfg.forget_refuted_m > 0:
            if depth is None or K is None:
                raise FalhError("memory insert: retain_unrefuted_m > 0 or forget_refuted_m > 0 needs the frame's depth and K")
            depth, K = np.asarray(depth), np.asarray(K, dtype=float)
            with self._lock:
                previous = self._entries.get(key)
            frame_pts = pts  # this frame's own masks, before any retained ones join them
            if previous is not None and cfg.retain_unrefuted_m > 0:
                feats16, pts = self._retain(previous, feats16, pts, T, depth, K)
            if cfg.forget_refuted_m > 0:
                forgotten = self._forget(key, frame_pts, T, depth, K)
        entry = MemoryEntry(key, pose, _frozen(T), float(stamp), _frozen(feats16), _frozen(pts))
        with self._lock:
            for thinned in forgotten:
                self._store(thinned)
            self._store(entry)
            if self._used - self._live > max(GROWTH_ROWS, self._live // 8):
                self._compact()
            self._version += 1
        return key

    def _store(self, entry: MemoryEntry) -> None:
        """Put an entry at its key, its rows appended to the query buffer (caller holds the lock)."""
        rows = entry.features.astype(np.float32)
        old = self._slots.get(entry.key)
        if old is not None:
            self._live -= old[1]
        if self._used + len(rows) > len(self._buffer):
            self._grow(self._used + len(rows))
        self._buffer[self._used : self._used + len(rows)] = rows
        self._slots[entry.key] = (self._used, len(rows))
        self._used += len(rows)
        self._live += len(rows)
        self._entries[entry.key] = entry

    def _forget(self, skip: CellKey, pts: np.ndarray, T_world_cam: np.ndarray, depth: np.ndarray,
                K: np.ndarray) -> list[MemoryEntry]:
        """Other cells' entries, less the features this frame refutes (memory.forget_refuted_m);
        only the entries that lose some. The writer is the only thread that changes entries, so
        reading them first and storing the thinned ones later is safe."""
        cfg = self.config
        with self._lock:
            entries = [e for k, e in self._entries.items() if k != skip and len(e.points)]
        if not entries:
            return []
        counts = np.array([len(e.points) for e in entries])
        points = np.concatenate([e.points for e in entries]).astype(np.float64)
        owner = np.repeat(np.arange(len(entries)), counts)
        here = T_world_cam[:3, 3]
        with np.errstate(invalid="ignore"):
            rng_now = np.linalg.norm(points - here, axis=1)
            near = np.flatnonzero(rng_now <= cfg.refute_range_m)  # NaN points (unjudgeable) drop out
        if not len(near):
            return []
        stored_from = np.array([e.T_world_cam[:3, 3] for e in entries])[owner[near]]
        judged = rng_now[near] <= np.linalg.norm(points[near] - stored_from, axis=1) + cfg.forget_range_slack_m
        near = near[judged]
        near = near[_shows(points[near], T_world_cam, depth, K, cfg.refute_range_m, cfg.occlusion_margin_m)]
        fresh = pts[np.isfinite(pts).all(axis=1)].astype(np.float64)
        if len(near) and len(fresh):
            seen = (np.linalg.norm(points[near][:, None, :] - fresh[None, :, :], axis=2) <= cfg.forget_refuted_m).any(axis=1)
            near = near[~seen]
        if not len(near):
            return []
        drop = np.zeros(len(points), bool)
        drop[near] = True
        starts = np.concatenate([[0], np.cumsum(counts)])
        out = []
        for i in np.unique(owner[near]):
            e = entries[i]
            keep = ~drop[starts[i] : starts[i + 1]]
            out.append(MemoryEntry(e.key, e.pose, e.T_world_cam, e.stamp, _frozen(e.features[keep]), _frozen(e.points[keep])))
        return out

    def _retain(self, previous: MemoryEntry, feats16: np.ndarray, pts: np.ndarray, T_world_cam: np.ndarray,
                depth: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The new features, then the previous entry's unrefuted ones, capped newest first."""
        cfg = self.config
        old = previous.points.astype(np.float64)
        keep = np.isfinite(old).all(axis=1)  # an unknown point cannot be judged: the paper drops it
        if keep.any():
            fresh = pts[np.isfinite(pts).all(axis=1)].astype(np.float64)
            again = np.zeros(len(old), bool)
            if len(fresh):
                again = (np.linalg.norm(old[:, None, :] - fresh[None, :, :], axis=2) <= cfg.retain_unrefuted_m).any(axis=1)
            keep &= again | ~_shows(old, T_world_cam, depth, K, cfg.refute_range_m, cfg.occlusion_margin_m)
        all_feats = np.concatenate([feats16, previous.features[keep]])
        all_pts = np.concatenate([pts, previous.points[keep]])
        chosen: list[int] = []
        for i, p in enumerate(all_pts):
            if i >= len(pts) and len(chosen) >= cfg.retain_max_features:
                break  # the new frame's own features are never cut
            if i >= len(pts) and chosen and np.isfinite(p).all():
                near = np.linalg.norm(all_pts[chosen].astype(np.float64) - p, axis=1) <= cfg.retain_unrefuted_m
                if int(near.sum()) >= cfg.retain_per_object:
                    continue
            chosen.append(i)
        return all_feats[chosen], all_pts[chosen]

    def _grow(self, needed: int) -> None:
        """A new, larger buffer: snapshots keep reading the old one, which never changes."""
        capacity = max(needed, len(self._buffer) + len(self._buffer) // 8 + GROWTH_ROWS)
        buffer = np.empty((capacity, self.feature_dim), np.float32)
        buffer[: self._used] = self._buffer[: self._used]
        self._buffer = buffer

    def _compact(self) -> None:
        """Drop dead rows into a fresh buffer (never in place, for the same reason)."""
        buffer = np.empty((self._live + self._live // 8 + GROWTH_ROWS, self.feature_dim), np.float32)
        row = 0
        for key, (first, count) in self._slots.items():
            buffer[row : row + count] = self._buffer[first : first + count]
            self._slots[key] = (row, count)
            row += count
        self._buffer, self._used = buffer, row

    def locate(self, T_world_cam: np.ndarray) -> tuple[Pose2D, CellKey]:
        """Gamma(p_t): the camera's ground pose and its cell; FalhError for an un-keyable pose."""
        pose = camera_ground_pose(T_world_cam)
        return pose, cell_key(pose, self.config)

    def entry(self, key: CellKey) -> MemoryEntry | None:
        with self._lock:
            return self._entries.get(key)

    def snapshot(self) -> MemorySnapshot:
        """The current state, rebuilt only when it changed since the last snapshot."""
        with self._lock:
            if self._snapshot is None or self._snapshot.version != self._version:
                keys = list(self._entries)
                slots = np.array([self._slots[k] for k in keys], dtype=np.int64).reshape(-1, 2)
                matrix = self._buffer[: self._used]
                matrix.flags.writeable = False
                self._snapshot = MemorySnapshot(
                    self._version, tuple(self._entries[k] for k in keys), slots[:, 0], slots[:, 1], matrix, self.feature_dim
                )
            return self._snapshot

    @property
    def nbytes(self) -> int:
        """Resident bytes: float16 entry features + the allocated float32 query buffer (slack and
        not yet compacted rows included) + per-entry metadata."""
        with self._lock:
            return (self._live * (self.feature_dim * 2 + POINT_BYTES) + self._buffer.nbytes
                    + len(self._entries) * ENTRY_META_BYTES)

    # ---- persistence -------------------------------------------------------------------
    def _payload(self, snap: MemorySnapshot) -> dict[str, np.ndarray]:
        entries = sorted(snap.entries, key=lambda e: e.key)  # canonical order: same memory, same file
        dim = self.feature_dim
        return {
            "features": np.concatenate([e.features for e in entries]) if entries else np.zeros((0, dim), np.float16),
            "counts": np.array([len(e.features) for e in entries], dtype=np.int64),
            "keys": np.array([e.key for e in entries], dtype=np.int64).reshape(-1, 3),
            "poses": np.array([e.pose.as_array() for e in entries], dtype=np.float64).reshape(-1, 3),
            "T_world_cam": np.array([e.T_world_cam for e in entries], dtype=np.float64).reshape(-1, 4, 4),
            "stamps": np.array([e.stamp for e in entries], dtype=np.float64),
            "points": np.concatenate([e.points for e in entries]) if entries else np.zeros((0, 3), np.float32),
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write atomically (temp file + os.replace): a crash never leaves a half-written file."""
        path = Path(path)
        snap = self.snapshot()
        payload = self._payload(snap)
        header = {
            "format": FILE_FORMAT,
            "version": FILE_VERSION,
            "feature_dim": self.feature_dim,
            "cell_size_m": self.config.cell_size_m,
            "yaw_bins": self.config.yaw_bins,
            "n_entries": len(snap.entries),
            "n_rows": int(len(payload["features"])),
            "sha256": _digest(payload),
        }
        arrays = dict(payload, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as handle:
                np.savez(handle, **arrays)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path: str | os.PathLike, config: MemoryConfig, feature_dim: int) -> "Memory":
        """Read a saved memory; refuse corrupt files and files made with other cells or dims."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in (*_PAYLOAD, "header") if name in data.files}
        except FileNotFoundError:
            raise FalhError(f"{path}: memory file not found") from None
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise FalhError(f"{path}: not a readable FALH memory file ({exc})") from None
        try:
            header = json.loads(arrays.pop("header").tobytes().decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise FalhError(f"{path}: corrupt header ({exc})") from None
        if not isinstance(header, dict) or header.get("format") != FILE_FORMAT:
            raise FalhError(f"{path}: not a FALH memory file")
        if header.get("version") not in (1, FILE_VERSION):
            raise FalhError(f"{path}: format version {header.get('version')!r}, this build reads 1 and {FILE_VERSION}")
        required = _PAYLOAD if header["version"] >= 2 else _PAYLOAD[:-1]  # version 1 had no points
        missing = [name for name in required if name not in arrays]
        if missing:
            raise FalhError(f"{path}: missing arrays {', '.join(missing)}")
        expected = {"feature_dim": feature_dim, "cell_size_m": config.cell_size_m, "yaw_bins": config.yaw_bins}
        for name, value in expected.items():
            if header.get(name) != value:
                raise FalhError(f"{path}: {name} is {header.get(name)!r} in the file but {value!r} in the config")
        if _digest(arrays) != header.get("sha256"):
            raise FalhError(f"{path}: checksum mismatch (file corrupt or edited)")
        counts = arrays["counts"]
        n = int(header["n_entries"])
        shapes_ok = (
            arrays["features"].dtype == np.float16
            and arrays["features"].shape == (int(header["n_rows"]), feature_dim)
            and counts.shape == (n,) and int(counts.sum()) == int(header["n_rows"])
            and arrays["keys"].shape == (n, 3) and arrays["T_world_cam"].shape == (n, 4, 4)
            and arrays["stamps"].shape == (n,)
            and arrays.get("points", np.zeros((int(header["n_rows"]), 3))).shape == (int(header["n_rows"]), 3)
        )
        if not shapes_ok:
            raise FalhError(f"{path}: array shapes disagree with the header")
        memory = cls(config, feature_dim)
        offsets = np.concatenate([[0], np.cumsum(counts)])
        for i in range(n):
            feats = arrays["features"][offsets[i] : offsets[i + 1]].astype(np.float32)
            pts = arrays["points"][offsets[i] : offsets[i + 1]] if "points" in arrays else None
            key = memory.insert(feats, arrays["T_world_cam"][i], float(arrays["stamps"][i]), pts)
            if key != tuple(int(v) for v in arrays["keys"][i]):
                raise FalhError(f"{path}: entry {i} key {tuple(arrays['keys'][i])} does not match its pose")
        return memory


def _shows(points_world: np.ndarray, T_world_cam: np.ndarray, depth: np.ndarray, K: np.ndarray,
           max_range_m: float, occlusion_margin_m: float) -> np.ndarray:
    """Per point: does this frame show its place (inside the image, in range, with depth there
    that is not in front of it by more than the margin)?"""
    cam = transform_points(invert(T_world_cam), points_world)
    z = cam[:, 2]
    out = np.zeros(len(points_world), bool)
    ahead = (z > 1e-3) & (z <= max_range_m)
    if not ahead.any():
        return out
    idx = np.flatnonzero(ahead)
    u = np.floor(K[0, 0] * cam[idx, 0] / z[idx] + K[0, 2]).astype(np.int64)
    v = np.floor(K[1, 1] * cam[idx, 1] / z[idx] + K[1, 2]).astype(np.int64)
    h, w = depth.shape[:2]
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    idx, u, v = idx[inside], u[inside], v[inside]
    d = depth[v, u].astype(np.float64)
    with np.errstate(invalid="ignore"):
        out[idx] = np.isfinite(d) & (d > 0) & (d >= z[idx] - occlusion_margin_m)
    return out


def _digest(arrays: dict[str, np.ndarray]) -> str:
    sha = hashlib.sha256()
    for name in (n for n in _PAYLOAD if n in arrays):
        arr = np.ascontiguousarray(arrays[name])
        sha.update(f"{name}:{arr.dtype.str}:{arr.shape};".encode())
        sha.update(arr.tobytes())
    return sha.hexdigest()
