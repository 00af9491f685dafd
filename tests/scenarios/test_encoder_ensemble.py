"""Merging ensemble members into one head keeps the file format and computes the scaled sum."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from falh.models.embedded import BACKBONE_DIM, TEXT_DIM, ProjectionHead, l2_normalise
from scenarios.encoder_training import merge_heads


def _member(rng: np.random.Generator, hidden: int = 8) -> dict[str, np.ndarray]:
    return {"feat_mean": np.zeros(BACKBONE_DIM, np.float32), "feat_std": np.ones(BACKBONE_DIM, np.float32),
            "w1": (rng.normal(size=(BACKBONE_DIM, hidden)) * 0.05).astype(np.float16),
            "b1": rng.normal(size=hidden).astype(np.float16),
            "w2": rng.normal(size=(hidden, TEXT_DIM)).astype(np.float16), "b2": rng.normal(size=TEXT_DIM).astype(np.float16)}


def test_merged_head_is_the_scaled_sum_of_its_members():
    rng = np.random.default_rng(0)
    members = [_member(rng), _member(rng)]
    feats = rng.normal(size=(50, BACKBONE_DIM)).astype(np.float32)
    merged = ProjectionHead({**merge_heads(members, feats), "crop_size": np.array(96)}, Path("m"))

    def raw(m):  # un-normalised member output
        h = ProjectionHead({**m, "crop_size": np.array(96)}, Path("x"))
        x = feats @ h.layers[0][0] + h.layers[0][1]
        x = 0.5 * x * (1.0 + np.tanh(0.7978845608 * (x + 0.044715 * x ** 3)))
        return x @ h.layers[1][0] + h.layers[1][1]

    outs = [raw(m) for m in members]
    expected = l2_normalise(sum(o / np.linalg.norm(o, axis=1).mean() for o in outs))
    assert merged.layers[0][0].shape == (BACKBONE_DIM, 16)
    assert np.allclose(merged(feats), expected, atol=2e-2)
    assert merge_heads(members[:1], feats) is members[0]


def test_same_look_labels_and_loss():
    import torch

    from scenarios.encoder_texts import BACKGROUND
    from scenarios.encoder_training import _same_look_loss, look_labels

    looks = look_labels(np.array(["mug", "mug", "mug", BACKGROUND, BACKGROUND]), np.array(["a", "a", "b", "", ""]),
                        np.array(["red", "red", "red", "", ""]))
    assert looks[0] == looks[1] and len(set(looks.tolist())) == 4  # background crops are never one look
    neg_inf = torch.tensor(-1e9)
    a, b = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 1.0])
    labels = torch.tensor([0, 0, 1, 1])
    together = _same_look_loss(torch.stack([a, a, b, b]), labels, 0.1, neg_inf)
    apart = _same_look_loss(torch.stack([a, b, a, b]), labels, 0.1, neg_inf)
    assert float(together) < 0.1 < float(apart)
    assert float(_same_look_loss(torch.stack([a, b]), torch.tensor([0, 1]), 0.1, neg_inf)) == 0.0  # no pairs: no signal
