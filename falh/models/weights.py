"""Small trained weights as plain npz arrays: loaded with allow_pickle=False, never pickle."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from falh.errors import FalhError

TRAIN_HINT = "reproduce it with `falh-sim train-encoder` (see docs/models.md)"


def load_npz(path: Path, required: tuple[str, ...], what: str, hint: str = TRAIN_HINT) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FalhError(f"{what}: weights file {path} not found; {hint}")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise FalhError(f"{what}: cannot read weights file {path}: {exc}") from exc
    missing = [k for k in required if k not in arrays]
    if missing:
        raise FalhError(f"{what}: weights file {path} lacks arrays {missing}; {hint}")
    return arrays


def save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Atomic: a crash mid-write never leaves a truncated weights file behind."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    os.close(fd)
    try:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; weights are package data
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
