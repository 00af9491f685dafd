"""Train the projection head: frozen EfficientNet-Lite0 features -> the frozen MiniLM text space.

Loss: multi-positive InfoNCE in both directions. Image -> text over a pool of training texts (a crop's
positives are the texts that describe its category with its colour or with no colour; texts of
its category with another colour are negatives, which is what makes colour words matter).
Text -> image over the batch (a query must rank its object above walls, furniture and other
objects, which is what retrieval asks). Image -> image over the batch (crops of the same look
are positives: reference-image queries compare two image embeddings). Backbone features are computed once and cached on disk,
so a rerun with the same data settings trains in seconds.
"""
from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.models.config import DEFAULT_HEAD, ModelsConfig
from falh.models.embedded import BACKBONE_DIM, TUNED_PREFIX, EfficientNetBackbone, MiniLMTextEncoder
from falh.models.weights import load_npz, save_npz
from falh.perception.crops import tight_crop
from scenarios.encoder_data import (NOVEL_MESH_VARIANTS, SPLIT_NOVEL, SPLIT_SEEN, SPLIT_TRAIN, TRAIN_SEEDS, VALIDATION_SEEDS,
                                    AugmentConfig, CropDataConfig, CropSet, MaskLooks, crops_from_apartment, crops_from_pipeline_masks)
from scenarios.encoder_texts import BACKGROUND, TrainText, training_texts
from robot_sim.errors import SimError
from scenarios.errors import ScenarioError
from robot_sim.world.assets import CATEGORIES, COLOURS

if TYPE_CHECKING:
    from falh.perception.pipeline import PerceptionPipeline

DATA_VERSION = 4


@dataclass(frozen=True)
class TrainConfig:
    seed: int = 0
    n_train_apartments: int = 64  # val top-1 0.55 -> 0.61 from 32 to 64 (seed 145 has no layout)
    n_val_apartments: int = 6
    data: CropDataConfig = field(default_factory=CropDataConfig)
    # A second pass over the first n training apartments with recoloured objects and procedural
    # stand-ins of the held-out-mesh categories (AugmentConfig); 0 = none.
    n_augment_apartments: int = 64
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    # A third pass over the first n training apartments (same scene changes, own views): crops of
    # the pipeline's own masks, labelled by majority instance, so training sees the bench's input.
    n_mask_apartments: int = 40
    mask_views: int = 20
    # How the mask pass segments and cuts (MASK_PASSES): "session-3" reproduces the committed head;
    # "clean-and-sensor" cuts today's pipeline's masks of each view, clean and through the D435i model.
    mask_pass: str = "session-3"
    crop_size_px: int = ModelsConfig.crop_size_px
    hidden: int = 512  # 0 = a linear head
    # 10 epochs with weight decay 0.05 and input dropout 0.4: train top-1 0.86 instead of 0.99
    # (20 epochs, 1e-4, 0.2), the same validation top-1 and better tuning-bench retrieval.
    epochs: int = 10
    # 512: the same-look term needs pairs in a batch (766 looks among the training crops).
    batch: int = 512
    lr: float = 2e-3
    weight_decay: float = 0.05
    input_dropout: float = 0.4
    temperature: float = 0.05
    text_to_image_weight: float = 1.0
    # Supervised contrastive term between crops of the same look (category, variant, colour) in a
    # batch: reference-image queries compare two image embeddings, and the text terms alone only
    # pull both towards their category's text, not towards each other. 0 = text terms only.
    # 1.0 (tuned on bench seeds 4-11 with one head: reference-image top-1 0.62 -> 0.70, text top-1
    # 0.72 -> 0.73; 0.5 and 2.0 gave about the same).
    image_to_image_weight: float = 1.0
    text_pool: int = 1024  # random negative texts per step (besides each crop's positive); 0 = every text
    # Cosine subtracted from each crop's positive texts' similarity in the image -> text term (an
    # additive margin, as CosFace): a crop must beat its look-alikes' texts (a bottle's, for a vase)
    # by this much before the loss lets go of it. 0 = plain InfoNCE (the committed head).
    positive_margin: float = 0.0
    # Heads trained from seeds seed, seed+1, ... and merged into one wider head whose output is
    # the sum of theirs (each scaled to unit mean output norm): an ensemble at one head's cost.
    ensemble: int = 3
    # Fine-tune the backbone from this MBConv block on (0 = a frozen backbone): blocks
    # [tune_from_block:], the 1x1 head conv and its batch norm (statistics frozen) train with the
    # first ensemble member, at tune_lr; the other members' heads then train on the tuned
    # features. The tuned layers are stored in the head file. Block outputs below it are cached.
    # Block 15 at 1e-3 (the committed head, session 12): validation top-1 0.634 -> 0.754 against
    # the frozen backbone, for ~5 ms a crop a step (blocks 12-15: ~20 ms, too slow on 2 cores).
    tune_from_block: int = 15
    tune_lr: float = 1e-3
    # One intra-op thread: the head is small, a second thread on a shared 2-core machine makes a
    # step 2x slower, and one thread makes the float summation order (so the weights) reproducible.
    threads: int = 1

    def __post_init__(self) -> None:
        if not 0 <= self.tune_from_block <= 15:  # EfficientNet-Lite0 has MBConv blocks 0-15
            raise ScenarioError(f"train-encoder: tune_from_block must be in [0, 15], got {self.tune_from_block}")
        if self.mask_pass not in MASK_PASSES:
            raise ScenarioError(f"train-encoder: unknown mask pass {self.mask_pass!r}; valid: {', '.join(sorted(MASK_PASSES))}")
        if self.text_pool < 0 or not 0 <= self.positive_margin < 1:
            raise ScenarioError(f"train-encoder: need text_pool >= 0 and positive_margin in [0, 1), got "
                                f"{self.text_pool} and {self.positive_margin}")
        if self.tune_lr <= 0:
            raise ScenarioError(f"train-encoder: tune_lr must be > 0, got {self.tune_lr}")
        try:  # a head the perception config could not load is not worth training
            ModelsConfig(crop_size_px=self.crop_size_px)
        except FalhError as exc:
            raise ScenarioError(f"train-encoder: {exc}") from exc


def _apartment_key(cfg: TrainConfig, seed: int, training: bool, kind: str = "plain") -> str:
    """Identifies one apartment's rendered crops (each apartment draws from its own seed, so
    adding apartments never changes the others'). The crop size only enters the feature
    cache's name: a new input size re-runs the backbone on stored crops, not the renderer."""
    data = asdict(cfg.data)
    if not cfg.data.detail_fraction:  # plain crops: the keys of caches rendered before detail crops
        data.pop("detail_fraction"), data.pop("detail_scale")
    fields = {"v": DATA_VERSION, "seed": seed, "training": training, "data": data,
              "novel": sorted(NOVEL_MESH_VARIANTS)}
    if kind != "plain":
        fields["augment"] = asdict(cfg.augment)
    if kind == "masks":
        fields["masks"] = {"views": cfg.mask_views, **MASK_PASSES[cfg.mask_pass].cache_fields()}
    payload = json.dumps(fields, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


LABEL_ARRAYS = ("category", "colour", "variant", "split", "seed")


def _apartments(cfg: TrainConfig) -> list[tuple[int, bool, str]]:
    """(seed, training, pass) of every apartment pass the head is trained / validated on."""
    return ([(s, True, "plain") for s in TRAIN_SEEDS[: cfg.n_train_apartments]]
            + [(s, True, "augmented") for s in TRAIN_SEEDS[: cfg.n_augment_apartments]]
            + [(s, True, "masks") for s in TRAIN_SEEDS[: cfg.n_mask_apartments]]
            + [(s, False, "plain") for s in VALIDATION_SEEDS[: cfg.n_val_apartments]])


@lru_cache(maxsize=None)
def _pipeline(**overrides) -> "PerceptionPipeline":
    """The default pipeline with overrides, built once per process (the mask passes only segment)."""
    from falh.config import EMBEDDED_PERCEPTION
    from falh.perception.pipeline import PerceptionPipeline

    return PerceptionPipeline.from_config(replace(EMBEDDED_PERCEPTION, **overrides))


def _either(plain: list[np.ndarray], detail: list[np.ndarray] | None, rng: np.random.Generator,
            detail_fraction: float) -> list[np.ndarray]:
    """Per mask, its detail crop with probability detail_fraction, else its plain crop."""
    if detail is None or detail_fraction <= 0:
        return plain
    return [d if rng.random() < detail_fraction else c for c, d in zip(plain, detail)]


def _session3_looks(seed: int, data: CropDataConfig) -> MaskLooks:
    """The committed head's mask pass: clean renders, box crops, the segmentation of session 3
    (before the adjacent-fragment unions, the depth median and the objectness map), which its
    cache key names."""
    pipeline = _pipeline(pair_union_max_fraction=0.0, depth_median_px=0, full_segmenter="rgbd-colour-geometric")
    rng = np.random.default_rng([seed, 82])

    def looks(view):
        masks = pipeline.segment(view.frame()).masks
        detail = None if view.rgb_detail is None else [
            tight_crop(view.rgb_detail, m, scale=view.detail_scale) for m in masks]
        return [(masks, _either([tight_crop(view.rgb, m) for m in masks], detail, rng, data.detail_fraction))]
    return looks


def _clean_and_sensor_looks(seed: int, data: CropDataConfig) -> MaskLooks:
    """Each view twice, as the default pipeline sees it: the clean render (the benchmark's input,
    small masks cut with context) and the render through the robot's D435i model, segmented with
    the sensor's noise known (the closed loop's input)."""
    from robot_sim.robot.camera import D435iCamera, D435iConfig

    sensor_cfg = D435iConfig()
    sensor = D435iCamera(-1, sensor_cfg, np.random.default_rng([seed, 81]))  # no client: it only adds noise
    clean, noisy = _pipeline(), _pipeline(depth_noise_k=sensor_cfg.depth_noise_k)
    rng = np.random.default_rng([seed, 82])

    def looks(view):
        frame = view.frame()
        rgb, depth = sensor.apply_sensor_model(view.rgb, view.depth)
        noisy_detail = None if view.rgb_detail is None else sensor.apply_detail_noise(view.rgb_detail)
        noisy_frame = replace(frame, rgb=rgb, depth=depth, rgb_detail=noisy_detail)
        out = []
        for pipeline, f in ((clean, frame), (noisy, noisy_frame)):
            masks = pipeline.segment(f).masks
            detail = None if f.rgb_detail is None else pipeline.crops(f, masks, detail=True)
            out.append((masks, _either(pipeline.crops(f, masks), detail, rng, data.detail_fraction)))
        return out
    return looks


@dataclass(frozen=True)
class MaskPass:
    # (apartment seed, crop data settings) -> how each of its views is segmented and cut
    looks: Callable[[int, CropDataConfig], MaskLooks]
    cache_fields: Callable[[], dict]  # what the pass's crops depend on, for the cache key


def _current_pipeline_fields() -> dict:
    from falh.config import EMBEDDED_PERCEPTION
    from robot_sim.robot.camera import D435iConfig

    return {"pass": "clean-and-sensor", "perception": json.loads(json.dumps(asdict(EMBEDDED_PERCEPTION), default=str)),
            "sensor": json.loads(json.dumps(asdict(D435iConfig()), default=str))}


MASK_PASSES: dict[str, MaskPass] = {
    "session-3": MaskPass(_session3_looks, lambda: {"perception": "embedded-default"}),  # the committed head's cache
    "clean-and-sensor": MaskPass(_clean_and_sensor_looks, _current_pipeline_fields),
}


def apartment_crops(cfg: TrainConfig, seed: int, training: bool, cache_dir: Path, kind: str = "plain") -> dict[str, np.ndarray]:
    """One apartment's labelled crops, rendered or from the cache. Stored raw (their own sizes,
    concatenated) so that any input size can be tried without rendering again."""
    path = cache_dir / f"encoder-crops-{_apartment_key(cfg, seed, training, kind)}.npz"
    if path.is_file():
        return load_npz(path, ("pixels", "shapes", *LABEL_ARRAYS), "crop cache")
    crops = CropSet.empty()
    if kind == "masks":
        crops_from_pipeline_masks(seed, cfg.mask_views, crops, cfg.augment, MASK_PASSES[cfg.mask_pass].looks(seed, cfg.data),
                                  detail_scale=cfg.data.render_scale)
    else:
        crops_from_apartment(seed, cfg.data, crops, training, augment_cfg=cfg.augment if kind == "augmented" else None)
    arrays = {"pixels": np.concatenate([c.reshape(-1) for c in crops.crops]).astype(np.uint8),
              "shapes": np.array([c.shape[:2] for c in crops.crops], np.int32),
              "category": np.array(crops.category), "colour": np.array([c or "" for c in crops.colour]),
              "variant": np.array(crops.variant), "split": np.array(crops.split, np.int8), "seed": np.array(crops.seed, np.int32)}
    save_npz(path, arrays)
    return arrays


def unpack_crops(pixels: np.ndarray, shapes: np.ndarray) -> list[np.ndarray]:
    ends = np.cumsum(shapes[:, 0].astype(np.int64) * shapes[:, 1] * 3)
    starts = np.concatenate([[0], ends[:-1]])
    return [pixels[a:b].reshape(int(h), int(w), 3) for a, b, (h, w) in zip(starts, ends, shapes)]


def trunk_outputs(model, x, upto_block: int):
    """The backbone's activations entering MBConv block `upto_block` (what fine-tuning starts from)."""
    x = model._swish(model._bn0(model._conv_stem(x)))
    for block in model._blocks[:upto_block]:
        x = block(x)
    return x


def _trunk_features(backbone: EfficientNetBackbone, crops: list[np.ndarray], upto_block: int) -> np.ndarray:
    import torch

    out = []
    with torch.inference_mode():
        for start in range(0, len(crops), backbone.batch):
            x = torch.from_numpy(backbone.preprocess(crops[start:start + backbone.batch]))
            out.append(trunk_outputs(backbone.model, x, upto_block).numpy().astype(np.float16))
    return np.concatenate(out) if out else np.zeros((0,), np.float16)


def build_features(cfg: TrainConfig, cache_dir: Path, log, skipped: list[int] | None = None,
                   trunk_block: int = 0) -> dict[str, np.ndarray]:
    """Backbone features of every apartment's crops at cfg.crop_size_px (pooled, or with
    trunk_block > 0 the activations entering that block), cached per apartment, input size and
    layer (rendering + features: ~15 s an apartment on 2 shared cores)."""
    skipped = [] if skipped is None else skipped
    parts = []
    t0 = time.perf_counter()
    backbone = None
    apartments = _apartments(cfg)
    layer = f"-block{trunk_block}" if trunk_block else ""
    for i, (seed, training, kind) in enumerate(apartments):
        path = cache_dir / f"encoder-features-{_apartment_key(cfg, seed, training, kind)}-{cfg.crop_size_px}px{layer}.npz"
        if not path.is_file():
            try:
                data = apartment_crops(cfg, seed, training, cache_dir, kind)
            except SimError as exc:
                # Some seeds have no valid layout; they are skipped by name, and the report lists them.
                log(f"apartment seed {seed} skipped: {exc}")
                if seed not in skipped:
                    skipped.append(seed)
                continue
            backbone = backbone or EfficientNetBackbone(cfg.crop_size_px)
            crops = unpack_crops(data["pixels"], data["shapes"])
            features = (_trunk_features(backbone, crops, trunk_block) if trunk_block
                        else backbone.features(crops))
            save_npz(path, {"features": features.astype(np.float16), **{k: data[k] for k in LABEL_ARRAYS}})
            log(f"apartment {i + 1}/{len(apartments)} (seed {seed}{'' if kind == 'plain' else ', ' + kind}): {len(features)} crops, {time.perf_counter() - t0:.0f} s")
        parts.append(load_npz(path, ("features", *LABEL_ARRAYS), "feature cache"))
    return {k: np.concatenate([p[k] for p in parts]) for k in ("features", *LABEL_ARRAYS)}


def text_embeddings(encoder: MiniLMTextEncoder, texts: list[str], cache_dir: Path, log) -> np.ndarray:
    """MiniLM embeddings of the training texts (~1 min for 4k texts on 2 cores), cached."""
    key = hashlib.sha256("\n".join(texts).encode()).hexdigest()[:16]
    path = cache_dir / f"encoder-texts-{key}.npz"
    if path.is_file():
        cached = load_npz(path, ("embeddings",), "text cache")["embeddings"]
        if cached.shape == (len(texts), encoder.dim):
            return cached.astype(np.float32)
    log(f"encoding {len(texts)} training texts")
    emb = encoder.encode_texts(texts)
    save_npz(path, {"embeddings": emb})
    return emb


def look_labels(categories: np.ndarray, variants: np.ndarray, colours: np.ndarray) -> np.ndarray:
    """One id per (category, mesh variant, colour): crops that a reference photo of one should
    find. Background crops are each their own look (a wall is not a wall's reference)."""
    keys = [f"{c}|{v}|{k}" if c != BACKGROUND else f"background|{i}"
            for i, (c, v, k) in enumerate(zip(categories.tolist(), variants.tolist(), colours.tolist()))]
    index = {k: i for i, k in enumerate(sorted(set(keys)))}
    return np.array([index[k] for k in keys], np.int64)


def label_tables(texts: list[TrainText], categories: np.ndarray, colours: np.ndarray):
    """Per distinct (category, colour) label: which texts are positives and which count at all."""
    labels = sorted(set(zip(categories.tolist(), colours.tolist())))
    index = {lab: i for i, lab in enumerate(labels)}
    pos = np.zeros((len(labels), len(texts)), bool)
    for i, (cat, col) in enumerate(labels):
        for j, t in enumerate(texts):
            pos[i, j] = cat in t.categories and (t.colour is None or t.colour == col)
    crop_label = np.array([index[(c, k)] for c, k in zip(categories.tolist(), colours.tolist())])
    return labels, pos, crop_label


def _new_head(cfg: TrainConfig, dim: int):
    import torch

    if cfg.hidden:
        return torch.nn.Sequential(torch.nn.Dropout(cfg.input_dropout), torch.nn.Linear(BACKBONE_DIM, cfg.hidden),
                                   torch.nn.GELU(approximate="tanh"), torch.nn.Linear(cfg.hidden, dim))
    return torch.nn.Sequential(torch.nn.Dropout(cfg.input_dropout), torch.nn.Linear(BACKBONE_DIM, dim))


def _head_arrays(head, mean: np.ndarray, std: np.ndarray) -> dict[str, np.ndarray]:
    import torch

    linears = [m for m in head if isinstance(m, torch.nn.Linear)]
    arrays = {"feat_mean": mean.astype(np.float32), "feat_std": std.astype(np.float32)}
    for i, lin in enumerate(linears, 1):
        arrays[f"w{i}"] = lin.weight.detach().numpy().T.astype(np.float16)
        arrays[f"b{i}"] = lin.bias.detach().numpy().astype(np.float16)
    return arrays


def _fit(cfg: TrainConfig, n: int, embed, params, crop_label: np.ndarray, pos: np.ndarray, text_emb: np.ndarray, log,
         look: np.ndarray | None, rng: np.random.Generator) -> None:
    """The shared training loop: embed(batch indices) -> unnormalised 384-d outputs."""
    import torch

    t_emb = torch.from_numpy(text_emb)
    pos_t = torch.from_numpy(pos)
    lab_t = torch.from_numpy(crop_label)
    look_t = torch.from_numpy(np.zeros(n, np.int64) if look is None else look.astype(np.int64))
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = max(1, n // cfg.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, [g["lr"] for g in opt.param_groups],
                                                total_steps=cfg.epochs * steps_per_epoch)
    neg_inf = torch.tensor(-1e9)
    n_texts = len(text_emb)
    for epoch in range(cfg.epochs):
        order = torch.from_numpy(rng.permutation(n))
        total = 0.0
        t0 = time.perf_counter()
        for k in range(steps_per_epoch):
            idx = order[k * cfg.batch:(k + 1) * cfg.batch]
            z = torch.nn.functional.normalize(embed(idx), dim=1)
            p_all = pos_t[lab_t[idx]]
            # One positive text per crop, plus a random share of all texts as negatives: the
            # full 4k-text softmax costs 4x more per step for the same ranking signal.
            choice = torch.multinomial(p_all.float(), 1).squeeze(1)
            if cfg.text_pool and cfg.text_pool < n_texts:
                pool = torch.unique(torch.cat([choice, torch.from_numpy(rng.choice(n_texts, cfg.text_pool, replace=False))]))
            else:
                pool = torch.arange(n_texts)
            p = p_all[:, pool]
            logits = (z @ t_emb[pool].T - cfg.positive_margin * p.float()) / cfg.temperature
            loss_i2t = (torch.logsumexp(logits, 1) - torch.logsumexp(torch.where(p, logits, neg_inf), 1)).mean()
            # text -> image: each crop's chosen positive text, ranked against every crop in the batch.
            t2i = (z @ t_emb[choice].T / cfg.temperature).T  # [text_k, crop_j]
            p2 = p_all[:, choice].T
            loss_t2i = (torch.logsumexp(t2i, 1) - torch.logsumexp(torch.where(p2, t2i, neg_inf), 1)).mean()
            loss = loss_i2t + cfg.text_to_image_weight * loss_t2i
            if cfg.image_to_image_weight and look is not None:
                loss = loss + cfg.image_to_image_weight * _same_look_loss(z, look_t[idx], cfg.temperature, neg_inf)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach())
        log(f"epoch {epoch + 1}/{cfg.epochs} loss {total / steps_per_epoch:.3f} ({time.perf_counter() - t0:.0f} s)")


def train_head(cfg: TrainConfig, feats: np.ndarray, crop_label: np.ndarray, pos: np.ndarray, text_emb: np.ndarray, log,
               look: np.ndarray | None = None):
    import torch

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng(cfg.seed)
    mean, std = feats.mean(0), feats.std(0) + 1e-4
    x_all = torch.from_numpy(((feats - mean) / std).astype(np.float32))
    head = _new_head(cfg, text_emb.shape[1])
    _fit(cfg, len(x_all), lambda idx: head(x_all[idx]), head.parameters(), crop_label, pos, text_emb, log, look, rng)
    head.eval()
    return _head_arrays(head, mean, std)


def _tunable_top(model, start: int):
    """Blocks [start:] + head conv + pooling of a copy of the backbone, as one module; batch-norm
    statistics stay frozen (batches of 3x3 maps would make them noisy)."""
    import copy

    import torch

    model = copy.deepcopy(model)

    class Top(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = model

        def forward(self, x):
            m = self.net
            blocks = m._blocks
            for idx in range(start, len(blocks)):
                rate = m._global_params.drop_connect_rate
                x = blocks[idx](x, drop_connect_rate=rate * float(idx) / len(blocks) if rate else None)
            return m._swish(m._bn1(m._conv_head(x))).mean(dim=(2, 3))

        def train(self, mode: bool = True):
            super().train(mode)
            for mod in self.modules():
                if isinstance(mod, torch.nn.modules.batchnorm._BatchNorm):
                    mod.eval()
            return self

        def tuned_parameters(self):
            for idx in range(start, len(model._blocks)):
                yield from model._blocks[idx].parameters()
            yield from model._conv_head.parameters()
            yield from model._bn1.parameters()

        def tuned_state(self) -> dict[str, np.ndarray]:
            keep = tuple(f"_blocks.{i}." for i in range(start, len(model._blocks))) + ("_conv_head.", "_bn1.")
            out = {}
            for key, value in model.state_dict().items():
                if key.startswith(keep) and not key.endswith("num_batches_tracked"):
                    v = value.detach().numpy()
                    # Batch-norm statistics in float32 (tiny, and a variance in fp16 loses digits).
                    out[key] = v.astype(np.float32 if "running" in key else np.float16)
            return out

    for p in model.parameters():
        p.requires_grad_(False)
    top = Top()
    for p in top.tuned_parameters():
        p.requires_grad_(True)
    return top


def pooled_from_trunk(top, trunk: np.ndarray, batch: int = 1024) -> np.ndarray:
    import torch

    top.eval()
    out = []
    with torch.inference_mode():
        for start in range(0, len(trunk), batch):
            out.append(top(torch.from_numpy(trunk[start:start + batch].astype(np.float32))).numpy())
    return np.concatenate(out).astype(np.float32)


def train_tuned(cfg: TrainConfig, trunk: np.ndarray, crop_label: np.ndarray, pos: np.ndarray, text_emb: np.ndarray, log,
                look: np.ndarray | None = None):
    """The first ensemble member with the backbone's top layers: (head arrays, tuned top)."""
    import torch

    top = _tunable_top(EfficientNetBackbone(cfg.crop_size_px).model, cfg.tune_from_block)
    # Seeded after the backbone load, whose random initialisation (before the checkpoint replaces
    # it) draws from torch's generator the first time only; threads too, which the load sets.
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng(cfg.seed)
    # The standardisation stays that of the ImageNet features the layers start from.
    frozen = pooled_from_trunk(top, trunk)
    mean, std = frozen.mean(0), frozen.std(0) + 1e-4
    mean_t, std_t = torch.from_numpy(mean), torch.from_numpy(std)
    head = _new_head(cfg, text_emb.shape[1])
    top.train()
    head.train()
    params = [{"params": list(top.tuned_parameters()), "lr": cfg.tune_lr}, {"params": list(head.parameters()), "lr": cfg.lr}]

    def embed(idx):
        x = top(torch.from_numpy(trunk[idx.numpy()].astype(np.float32)))
        return head((x - mean_t) / std_t)

    _fit(cfg, len(trunk), embed, params, crop_label, pos, text_emb, log, look, rng)
    head.eval()
    top.eval()
    return _head_arrays(head, mean, std), top


def _same_look_loss(z, looks, temperature: float, neg_inf):
    """SupCon over the batch: each crop against the others, positives = crops of the same look;
    crops without a same-look partner in the batch do not count."""
    import torch

    sims = z @ z.T / temperature
    self_mask = torch.eye(len(z), dtype=torch.bool)
    sims = torch.where(self_mask, neg_inf, sims)
    same = (looks[:, None] == looks[None, :]) & ~self_mask
    has = same.any(1)
    if not bool(has.any()):
        return sims.sum() * 0.0
    loss = torch.logsumexp(sims, 1) - torch.logsumexp(torch.where(same, sims, neg_inf), 1)
    return loss[has].mean()


def merge_heads(members: list[dict[str, np.ndarray]], feats: np.ndarray) -> dict[str, np.ndarray]:
    """One MLP head computing sum_k f_k(x) / s_k, with s_k head k's mean output norm on the
    training features: hidden layers side by side, output layers stacked. Same file format."""
    if len(members) == 1:
        return members[0]
    from falh.models.embedded import ProjectionHead

    if any("w2" not in m for m in members):
        raise ValueError("an ensemble needs MLP heads (hidden > 0)")
    sample = feats[:: max(1, len(feats) // 4000)]
    scales = []
    for m in members:
        head = ProjectionHead({**m, "crop_size": np.array(0)}, Path("<member>"))
        x = (sample - head.feat_mean) / head.feat_std
        hidden = x @ head.layers[0][0] + head.layers[0][1]
        hidden = 0.5 * hidden * (1.0 + np.tanh(0.7978845608 * (hidden + 0.044715 * hidden ** 3)))
        scales.append(float(np.linalg.norm(hidden @ head.layers[1][0] + head.layers[1][1], axis=1).mean()))
    out = {"feat_mean": members[0]["feat_mean"], "feat_std": members[0]["feat_std"],
           "w1": np.concatenate([m["w1"] for m in members], axis=1),
           "b1": np.concatenate([m["b1"] for m in members]),
           "w2": np.concatenate([m["w2"].astype(np.float32) / s for m, s in zip(members, scales)]).astype(np.float16),
           "b2": sum(m["b2"].astype(np.float32) / s for m, s in zip(members, scales)).astype(np.float16)}
    return out


def _rank_metrics(z: np.ndarray, categories: np.ndarray, colours: np.ndarray, mask: np.ndarray, encode) -> dict[str, float]:
    """Crop -> category among all 38 object categories ("a {name}"), and crop -> colour among
    its category's library colours ("a {colour} {name}")."""
    names = [c.name for c in CATEGORIES]
    cat_emb = encode([f"a {n}" for n in names])
    sel = np.flatnonzero(mask & np.isin(categories, names))
    if len(sel) == 0:
        return {"n": 0}
    sims = z[sel] @ cat_emb.T
    truth = np.array([names.index(c) for c in categories[sel]])
    ranks = (sims > sims[np.arange(len(sel)), truth][:, None]).sum(1)
    colour_hits = []
    for i in sel:
        cat = next(c for c in CATEGORIES if c.name == categories[i])
        options = sorted({v.colour for v in cat.variants})
        if len(options) < 2:
            continue
        emb = encode([f"a {k} {cat.name}" for k in options])
        colour_hits.append(options[int(np.argmax(emb @ z[i]))] == colours[i])
    return {"n": int(len(sel)), "top1": float(np.mean(ranks == 0)), "top3": float(np.mean(ranks < 3)),
            "colour_top1": float(np.mean(colour_hits)) if colour_hits else float("nan")}


def fit_calibration(z: np.ndarray, crop_label: np.ndarray, pos: np.ndarray, text_emb: np.ndarray, texts: list[TrainText],
                    rng: np.random.Generator) -> tuple[float, float]:
    """Logistic p(match | cosine) = sigmoid(a * cos + b), fit on validation crops: each crop
    against one of its positive texts and three texts of other categories."""
    cos, y = [], []
    for i in range(len(z)):
        p = pos[crop_label[i]]
        plain = np.array([t.colour is None for t in texts])
        pos_idx, neg_idx = np.flatnonzero(p), np.flatnonzero(~p & plain)
        if len(pos_idx):
            cos.append(float(z[i] @ text_emb[rng.choice(pos_idx)]))
            y.append(1.0)
        for j in rng.choice(neg_idx, 3, replace=False):
            cos.append(float(z[i] @ text_emb[j]))
            y.append(0.0)
    c, t = np.array(cos), np.array(y)
    from scipy.optimize import minimize

    ridge = 1e-3  # keeps the slope finite when validation pairs separate perfectly

    def loss(ab: np.ndarray) -> float:
        z = ab[0] * c + ab[1]
        return float(np.mean(np.logaddexp(0.0, z) - t * z) + ridge * ab[0] ** 2)

    a, b = minimize(loss, np.array([10.0, -3.0]), method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-8}).x
    return float(a), float(b)


def run_training(cfg: TrainConfig, cache_dir: Path, out_path: Path = DEFAULT_HEAD, log=print) -> dict:
    t0 = time.perf_counter()
    texts = training_texts()
    text_encoder = MiniLMTextEncoder(PerceptionConfig())
    text_emb = text_embeddings(text_encoder, [t.text for t in texts], cache_dir, log)
    skipped: list[int] = []
    data = build_features(cfg, cache_dir, log, skipped, trunk_block=cfg.tune_from_block)
    t_data = time.perf_counter() - t0
    categories, colours, split = data["category"], data["colour"], data["split"]
    labels, pos, crop_label = label_tables(texts, categories, colours)
    train = split == SPLIT_TRAIN
    look = look_labels(categories, data["variant"], colours)
    t1 = time.perf_counter()
    members, tuned = [], {}
    if cfg.tune_from_block:
        trunk = data["features"]
        first, top = train_tuned(cfg, trunk[train], crop_label[train], pos, text_emb, log, look=look[train])
        members.append(first)
        tuned = {TUNED_PREFIX + k: v for k, v in top.tuned_state().items()}
        feats = pooled_from_trunk(top, trunk)
        del trunk, data["features"]
    else:
        feats = data["features"].astype(np.float32)
    members += [train_head(replace(cfg, seed=cfg.seed + k), feats[train], crop_label[train], pos, text_emb, log,
                           look=look[train])
                for k in range(len(members), cfg.ensemble)]
    arrays = merge_heads(members, feats[train])
    arrays.update(tuned)
    t_train = time.perf_counter() - t1
    arrays["crop_size"] = np.array(cfg.crop_size_px, np.int32)
    from falh.models.embedded import ProjectionHead

    head = ProjectionHead(arrays, out_path)
    z = head(feats)
    seen, novel = split == SPLIT_SEEN, split == SPLIT_NOVEL
    val_seen = _rank_metrics(z, categories, colours, seen, text_encoder.encode_texts)
    val_novel = _rank_metrics(z, categories, colours, novel, text_encoder.encode_texts)
    train_metrics = _rank_metrics(z, categories, colours, train, text_encoder.encode_texts)
    val_idx = np.flatnonzero(seen & (categories != BACKGROUND))
    a, b = fit_calibration(z[val_idx], crop_label[val_idx], pos, text_emb, texts, np.random.default_rng(cfg.seed))
    arrays["calib_a"], arrays["calib_b"] = np.array(a, np.float32), np.array(b, np.float32)
    report = {
        "seed": cfg.seed, "train_crops": int(train.sum()), "val_crops": int(seen.sum()), "novel_mesh_crops": int(novel.sum()),
        "train_apartments": cfg.n_train_apartments, "augment_apartments": cfg.n_augment_apartments,
        "mask_apartments": cfg.n_mask_apartments, "mask_pass": cfg.mask_pass,
        "ensemble": cfg.ensemble, "epochs": cfg.epochs, "tune_from_block": cfg.tune_from_block, "skipped_seeds": skipped, "texts": len(texts), "train_top1": round(train_metrics.get("top1", float("nan")), 4),
        "val_top1": round(val_seen.get("top1", float("nan")), 4), "val_top3": round(val_seen.get("top3", float("nan")), 4),
        "val_colour_top1": round(val_seen.get("colour_top1", float("nan")), 4),
        "val_novel_mesh_top1": round(val_novel.get("top1", float("nan")), 4),
        "val_novel_mesh_top3": round(val_novel.get("top3", float("nan")), 4),
        "calibration": [round(a, 3), round(b, 3)], "data_s": round(t_data, 1), "train_s": round(t_train, 1),
        "head": str(out_path),
    }
    arrays["train_report"] = np.array(json.dumps(report, sort_keys=True))
    save_npz(out_path, arrays)
    return report
