"""Robot-centric grid memory (paper III-A, equations 2-3).

Each frame's feature set F_t and camera pose p_t go to the cell g = Gamma(p_t) =
(floor(x / s), floor(y / s), yaw_bin); a revisit overwrites (F_g <- F_t, p_g <- p_t).
Queries run on an immutable MemorySnapshot whose packed (N, D) float32 matrix makes equation (3)
one matrix product followed by a segment max, instead of the reference's per-row Python loop.
Entries keep float16 features (the stored, saved form); the float32 matrix is the query copy,
because float16 products have no BLAS path on CPUs and would be ~50x slower.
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

import numpy as np

from falh.config import MemoryConfig
from falh.errors import FalhError
from falh.geometry import Pose2D, camera_ground_pose, validate_rigid
from falh.perception.interfaces import NORM_TOLERANCE

CellKey = tuple[int, int, int]

FILE_FORMAT = "falh-memory"
FILE_VERSION = 1
_PAYLOAD = ("features", "counts", "keys", "poses", "T_world_cam", "stamps")
# Per-entry metadata bytes: key (3 int64) + pose (3 f64) + T_world_cam (16 f64) + stamp + row span.
ENTRY_META_BYTES = 3 * 8 + 3 * 8 + 16 * 8 + 8 + 2 * 8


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
    features: np.ndarray  # (n, D) float16, unit norm, read-only; n may be 0 (an empty view)


class MemorySnapshot:
    """An immutable view of the memory at one version; safe to query while the thread writes."""

    def __init__(self, version: int, entries: tuple[MemoryEntry, ...], feature_dim: int) -> None:
        self.version = version
        self.entries = entries
        self.feature_dim = feature_dim
        counts = np.array([len(e.features) for e in entries], dtype=np.int64)
        nonempty = np.flatnonzero(counts)
        self._segment_entry = nonempty
        self._segment_starts = np.concatenate([[0], np.cumsum(counts[nonempty])[:-1]]).astype(np.int64)
        if len(nonempty):
            self.matrix = _frozen(np.concatenate([entries[i].features for i in nonempty]).astype(np.float32))
        else:
            self.matrix = _frozen(np.zeros((0, feature_dim), np.float32))

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def feature_rows(self) -> int:
        return len(self.matrix)

    def scores(self, query: np.ndarray) -> np.ndarray:
        """Equation (3) for every entry: s_i = max_f <f, t>; -inf for entries without features."""
        t = np.asarray(query, dtype=np.float32).reshape(-1)
        if t.shape != (self.feature_dim,):
            raise FalhError(f"query feature: expected dimension {self.feature_dim}, got {t.shape[0]}")
        out = np.full(len(self.entries), -np.inf)
        if len(self._segment_entry):
            out[self._segment_entry] = np.maximum.reduceat(self.matrix @ t, self._segment_starts)
        return out

    def top_k(self, query: np.ndarray, k: int, exclude: frozenset | set = frozenset()) -> list[tuple[MemoryEntry, float]]:
        """The k best entries with features, best first; ties broken by key for determinism."""
        scores = self.scores(query)
        if exclude:
            for i, entry in enumerate(self.entries):
                if entry.key in exclude:
                    scores[i] = -np.inf
        valid = np.flatnonzero(np.isfinite(scores))
        if len(valid) > k:
            valid = valid[np.argpartition(-scores[valid], k - 1)[:k]]
        ordered = sorted(valid, key=lambda i: (-scores[i], self.entries[i].key))
        return [(self.entries[i], float(scores[i])) for i in ordered]


class Memory:
    """The grid memory. Thread-safe: one writer (the memory thread) and any number of readers."""

    def __init__(self, config: MemoryConfig, feature_dim: int) -> None:
        if feature_dim <= 0:
            raise FalhError(f"feature_dim must be > 0, got {feature_dim}")
        self.config = config
        self.feature_dim = feature_dim
        self._entries: dict[CellKey, MemoryEntry] = {}
        self._lock = threading.Lock()
        self._version = 0
        self._snapshot: MemorySnapshot | None = None
        self._rows = 0

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def version(self) -> int:
        return self._version

    def insert(self, features: np.ndarray, T_world_cam: np.ndarray, stamp: float) -> CellKey:
        """Store one frame's feature set at its cell, overwriting what the cell held."""
        feats = np.asarray(features)
        if feats.ndim != 2 or feats.shape[1] != self.feature_dim:
            raise FalhError(f"memory insert: expected features (n, {self.feature_dim}), got {feats.shape}")
        feats = feats.astype(np.float32)
        if not np.all(np.isfinite(feats)):
            raise FalhError("memory insert: features contain NaN or inf")
        if len(feats) and not np.allclose(np.linalg.norm(feats, axis=1), 1.0, atol=NORM_TOLERANCE):
            raise FalhError("memory insert: features are not L2-normalised")
        if not math.isfinite(stamp):
            raise FalhError(f"memory insert: stamp must be finite, got {stamp}")
        T = validate_rigid(T_world_cam, "memory insert T_world_cam")
        pose = camera_ground_pose(T)
        key = cell_key(pose, self.config)
        entry = MemoryEntry(key, pose, _frozen(T), float(stamp), _frozen(feats.astype(np.float16)))
        with self._lock:
            old = self._entries.get(key)
            self._rows += len(entry.features) - (len(old.features) if old else 0)
            self._entries[key] = entry
            self._version += 1
        return key

    def entry(self, key: CellKey) -> MemoryEntry | None:
        with self._lock:
            return self._entries.get(key)

    def snapshot(self) -> MemorySnapshot:
        """The current state, rebuilt only when it changed since the last snapshot."""
        with self._lock:
            if self._snapshot is None or self._snapshot.version != self._version:
                entries = tuple(sorted(self._entries.values(), key=lambda e: e.key))
                self._snapshot = MemorySnapshot(self._version, entries, self.feature_dim)
            return self._snapshot

    @property
    def nbytes(self) -> int:
        """Resident bytes: float16 features + per-entry metadata + the float32 query matrix."""
        with self._lock:
            rows = self._rows
            count = len(self._entries)
        return rows * self.feature_dim * (2 + 4) + count * ENTRY_META_BYTES

    # ---- persistence -------------------------------------------------------------------
    def _payload(self, snap: MemorySnapshot) -> dict[str, np.ndarray]:
        entries = snap.entries
        dim = self.feature_dim
        return {
            "features": np.concatenate([e.features for e in entries]) if entries else np.zeros((0, dim), np.float16),
            "counts": np.array([len(e.features) for e in entries], dtype=np.int64),
            "keys": np.array([e.key for e in entries], dtype=np.int64).reshape(-1, 3),
            "poses": np.array([e.pose.as_array() for e in entries], dtype=np.float64).reshape(-1, 3),
            "T_world_cam": np.array([e.T_world_cam for e in entries], dtype=np.float64).reshape(-1, 4, 4),
            "stamps": np.array([e.stamp for e in entries], dtype=np.float64),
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
                arrays = {name: data[name] for name in (*_PAYLOAD, "header")}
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
        if header.get("version") != FILE_VERSION:
            raise FalhError(f"{path}: format version {header.get('version')!r}, this build reads {FILE_VERSION}")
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
        )
        if not shapes_ok:
            raise FalhError(f"{path}: array shapes disagree with the header")
        memory = cls(config, feature_dim)
        offsets = np.concatenate([[0], np.cumsum(counts)])
        for i in range(n):
            feats = arrays["features"][offsets[i] : offsets[i + 1]].astype(np.float32)
            key = memory.insert(feats, arrays["T_world_cam"][i], float(arrays["stamps"][i]))
            if key != tuple(int(v) for v in arrays["keys"][i]):
                raise FalhError(f"{path}: entry {i} key {tuple(arrays['keys'][i])} does not match its pose")
        return memory


def _digest(arrays: dict[str, np.ndarray]) -> str:
    sha = hashlib.sha256()
    for name in _PAYLOAD:
        arr = np.ascontiguousarray(arrays[name])
        sha.update(f"{name}:{arr.dtype.str}:{arr.shape};".encode())
        sha.update(arr.tobytes())
    return sha.hexdigest()
