"""Train the objectness map (falh/models/objectness.py) on frames rendered from the training
apartments, validate it on the validation apartments, and write its weights atomically.

Loss: per-pixel binary cross-entropy, objects weighted up (they cover ~4 % of a frame), held-out
meshes ignored. Rendered frames are cached per apartment, so a rerun trains without rendering.
"""
from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from falh.models.config import DEFAULT_OBJECTNESS
from falh.models.objectness import WIDTHS, build_network, objectness_inputs, state_to_arrays
from falh.models.weights import load_npz, save_npz
from robot_sim.errors import SimError
from scenarios.encoder_data import NOVEL_MESH_VARIANTS, TRAIN_SEEDS, VALIDATION_SEEDS
from scenarios.objectness_data import LABEL_IGNORE, LABEL_OBJECT, ObjectnessDataConfig, frames_from_apartment

DATA_VERSION = 1
FRAME_ARRAYS = ("rgb", "depth", "K", "T_world_cam", "label", "noisy")


@dataclass(frozen=True)
class ObjectnessTrainConfig:
    seed: int = 0
    n_train_apartments: int = 64
    n_val_apartments: int = 6
    data: ObjectnessDataConfig = field(default_factory=ObjectnessDataConfig)
    # Validation objects found: 0.72 at 12 epochs, 0.79 at 24, 0.83 at 48 (object IoU 0.60, 0.71,
    # 0.71; session 25, docs/models.md).
    epochs: int = 48
    batch: int = 8
    lr: float = 3e-3
    # Objects are ~4 % of the pixels; without weight the map under-covers their rims.
    object_weight: float = 2.0
    torch_threads: int = 2
    widths: tuple[int, ...] = WIDTHS
    crop: tuple[int, int] = (96, 176)  # training window at the network's half resolution (rows, cols)
    # A validation object counts as found when at least this share of its pixels is above 0.5.
    found_share: float = 0.5
    min_object_px: int = 100


def _apartment_key(cfg: ObjectnessTrainConfig, seed: int) -> str:
    fields = {"v": DATA_VERSION, "seed": seed, "data": asdict(cfg.data), "novel": sorted(NOVEL_MESH_VARIANTS)}
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def apartment_frames(cfg: ObjectnessTrainConfig, seed: int, cache_dir: Path) -> dict[str, np.ndarray]:
    path = cache_dir / f"objectness-frames-{_apartment_key(cfg, seed)}.npz"
    if path.is_file():
        return load_npz(path, FRAME_ARRAYS, "objectness frame cache")
    frames = frames_from_apartment(seed, cfg.data)
    arrays = {"rgb": np.stack(frames.rgb), "depth": np.stack(frames.depth), "K": np.stack(frames.K),
              "T_world_cam": np.stack(frames.T_world_cam), "label": np.stack(frames.label), "noisy": np.array(frames.noisy)}
    save_npz(path, arrays)
    return arrays


def _dataset(cfg: ObjectnessTrainConfig, seeds: list[int], cache_dir: Path, log, skipped: list[int]):
    inputs, labels, noisy = [], [], []
    for seed in seeds:
        try:
            a = apartment_frames(cfg, seed, cache_dir)
        except SimError as exc:  # some seeds have no valid layout: skipped by name, listed in the report
            log(f"apartment seed {seed} skipped: {exc}")
            skipped.append(seed)
            continue
        for i in range(len(a["rgb"])):
            inputs.append(objectness_inputs(a["rgb"][i], a["depth"][i], a["K"][i], a["T_world_cam"][i]))
            h, w = inputs[-1].shape[1:]
            labels.append(a["label"][i][: 2 * h: 2, : 2 * w: 2])
            noisy.append(bool(a["noisy"][i]))
        log(f"objectness frames: apartment {seed} ({len(inputs)} frames)")
    if not inputs:
        return np.zeros((0, 6, 1, 1), np.float32), np.zeros((0, 1, 1), np.uint8), np.zeros(0, bool)
    return np.stack(inputs), np.stack(labels), np.array(noisy)


def _loss(logits, labels, object_weight: float):
    import torch

    keep = labels != LABEL_IGNORE
    target = (labels == LABEL_OBJECT).float()
    weight = torch.where(target > 0, object_weight, 1.0) * keep
    loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, target, weight=weight, reduction="sum")
    return loss / weight.sum().clamp(min=1.0)


def validate(prob: np.ndarray, labels: np.ndarray, noisy: np.ndarray, cfg: ObjectnessTrainConfig) -> dict:
    """Pixel IoU of the object class, and the share of objects (connected label regions of at
    least min_object_px at full resolution) whose pixels are mostly predicted as object."""
    import cv2

    out = {}
    for name, sel in (("all", np.ones(len(prob), bool)), ("clean", ~noisy), ("sensor", noisy)):
        if not sel.any():
            continue
        p, lab = prob[sel] > 0.5, labels[sel]
        keep = lab != LABEL_IGNORE
        obj = lab == LABEL_OBJECT
        inter, union = np.count_nonzero(p & obj & keep), np.count_nonzero((p | obj) & keep)
        found, total = 0, 0
        for pi, oi in zip(p, obj):
            count, comp = cv2.connectedComponents(oi.astype(np.uint8), connectivity=4)
            for c in range(1, count):
                region = comp == c
                if region.sum() * 4 < cfg.min_object_px:
                    continue
                total += 1
                found += pi[region].mean() >= cfg.found_share
        out[f"{name}_object_iou"] = round(inter / max(1, union), 4)
        out[f"{name}_objects_found"] = round(found / max(1, total), 4)
        out[f"{name}_structure_as_object"] = round(np.count_nonzero(p & ~obj & keep) / max(1, np.count_nonzero(~obj & keep)), 4)
    return out


def run_objectness_training(cfg: ObjectnessTrainConfig, cache_dir: Path, out_path: Path = DEFAULT_OBJECTNESS, log=print) -> dict:
    import torch

    t0 = time.perf_counter()
    skipped: list[int] = []
    x_train, y_train, _ = _dataset(cfg, list(TRAIN_SEEDS[: cfg.n_train_apartments]), cache_dir, log, skipped)
    x_val, y_val, noisy_val = _dataset(cfg, list(VALIDATION_SEEDS[: cfg.n_val_apartments]), cache_dir, log, skipped)
    if not len(x_train):
        raise SimError("objectness training: no training frames (every apartment was skipped)")
    t_data = time.perf_counter() - t0
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.torch_threads)
    rng = np.random.default_rng(cfg.seed)
    net = build_network(cfg.widths)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=1e-4)
    steps = cfg.epochs * int(np.ceil(len(x_train) / cfg.batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=max(1, steps))
    t1 = time.perf_counter()
    for epoch in range(cfg.epochs):
        net.train()
        total, n = 0.0, 0
        order = rng.permutation(len(x_train))
        for start in range(0, len(order), cfg.batch):
            idx = order[start: start + cfg.batch]
            # A random window of each batch (the same for all its frames): cheaper steps, and the
            # network does not learn where in the image objects usually are.
            hh, ww = cfg.crop
            y0 = int(rng.integers(0, x_train.shape[2] - hh + 1))
            x0 = int(rng.integers(0, x_train.shape[3] - ww + 1))
            x = x_train[idx, :, y0:y0 + hh, x0:x0 + ww].copy()
            y = y_train[idx, y0:y0 + hh, x0:x0 + ww].copy()
            flip = rng.random(len(idx)) < 0.5
            x[flip] = x[flip][..., ::-1]
            y[flip] = y[flip][..., ::-1]
            # Lighting varies between renders and sensors: scale each frame's RGB a little.
            x[:, :3] *= rng.uniform(0.8, 1.2, (len(idx), 1, 1, 1)).astype(np.float32)
            logits = net(torch.from_numpy(np.ascontiguousarray(x)))
            loss = _loss(logits, torch.from_numpy(np.ascontiguousarray(y)), cfg.object_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total, n = total + loss.item() * len(idx), n + len(idx)
        log(f"objectness epoch {epoch + 1}/{cfg.epochs}: loss {total / max(1, n):.4f}")
    t_train = time.perf_counter() - t1
    net.eval()
    with torch.inference_mode():
        prob = np.concatenate([torch.sigmoid(net(torch.from_numpy(x_val[s: s + 16]))).numpy()
                               for s in range(0, len(x_val), 16)]) if len(x_val) else np.zeros((0, 1, 1))
    report = {"seed": cfg.seed, "train_frames": len(x_train), "val_frames": len(x_val), "epochs": cfg.epochs,
              "widths": list(cfg.widths), "skipped_seeds": skipped, **validate(prob, y_val, noisy_val, cfg),
              "data_s": round(t_data, 1), "train_s": round(t_train, 1), "weights": str(out_path)}
    arrays = state_to_arrays(net, cfg.widths)
    arrays["train_report"] = np.array(json.dumps(report, sort_keys=True))
    save_npz(out_path, arrays)
    return report
