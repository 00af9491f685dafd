"""A learned objectness map: per pixel, is this a movable object or structure / furniture?

The geometric segmenters join an object to whatever non-planar pixels touch it (a shelf's
board edges, a table's legs, the rim of a TV stand), and those frame-like islands are not
proposed; flat objects vanish into the plane under them. This small RGB-D network, trained on
our own renders (`falh-sim train-objectness`), says which pixels are "things": its connected
regions, cut at depth edges, become one more full-image mask source. It names no category: the
label it was trained on is "any object the registry places" against walls, floors and furniture.

Input at half resolution: RGB, depth, depth validity and each pixel's height above the floor
(from the camera pose), so a table top and a plate on it differ by more than colour.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.models.weights import load_npz

INPUT_CHANNELS = 6
DEPTH_SCALE_M = 4.0
HEIGHT_SCALE_M = 2.0
WIDTHS = (16, 24, 32, 48)
TRAIN_HINT = "reproduce it with `falh-sim train-objectness` (see docs/models.md)"


def objectness_inputs(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """(6, H/2, W/2) float32 network input from a frame (depth as the segmenters see it)."""
    h, w = depth.shape
    hh, ww = h // 2, w // 2
    small_rgb = cv2.resize(np.ascontiguousarray(rgb), (ww, hh), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    z = np.ascontiguousarray(depth[: 2 * hh: 2, : 2 * ww: 2], dtype=np.float32)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(z) & (z > 0)
    z = np.where(valid, z, 0.0).astype(np.float32)
    vs, us = np.mgrid[0: 2 * hh: 2, 0: 2 * ww: 2].astype(np.float32)
    # Height of each pixel's point in the world: row 2 of T_world_cam applied to K^-1 [u v 1] z.
    x_cam = (us - K[0, 2]) / K[0, 0] * z
    y_cam = (vs - K[1, 2]) / K[1, 1] * z
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    height = R[2, 0] * x_cam + R[2, 1] * y_cam + R[2, 2] * z + t[2]
    height = np.where(valid, height, 0.0)
    out = np.empty((INPUT_CHANNELS, hh, ww), np.float32)
    out[:3] = small_rgb.transpose(2, 0, 1)
    out[3] = z / DEPTH_SCALE_M
    out[4] = valid
    out[5] = height / HEIGHT_SCALE_M
    return out


def build_network(widths: tuple[int, ...] = WIDTHS):
    """A four-level U-Net of depthwise-separable blocks: ~20-40 k parameters, 10-20 ms a frame on
    one core at 212x120 (channels-last)."""
    import torch
    from torch import nn

    def block(cin: int, cout: int) -> nn.Module:
        return nn.Sequential(nn.Conv2d(cin, cin, 3, padding=1, groups=cin), nn.Conv2d(cin, cout, 1), nn.ReLU(inplace=True))

    class ObjectnessNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            c = widths
            self.stem = nn.Sequential(nn.Conv2d(INPUT_CHANNELS, c[0], 3, padding=1), nn.ReLU(inplace=True))
            self.enc1 = block(c[0], c[0])
            self.down1 = nn.Conv2d(c[0], c[1], 3, stride=2, padding=1)
            self.enc2 = nn.Sequential(block(c[1], c[1]), block(c[1], c[1]))
            self.down2 = nn.Conv2d(c[1], c[2], 3, stride=2, padding=1)
            self.enc3 = nn.Sequential(block(c[2], c[2]), block(c[2], c[2]))
            self.down3 = nn.Conv2d(c[2], c[3], 3, stride=2, padding=1)
            self.enc4 = nn.Sequential(block(c[3], c[3]), block(c[3], c[3]))
            self.up3 = block(c[3] + c[2], c[2])
            self.up2 = block(c[2] + c[1], c[1])
            self.up1 = block(c[1] + c[0], c[0])
            self.logits = nn.Conv2d(c[0], 1, 1)

        def forward(self, x: "torch.Tensor") -> "torch.Tensor":
            def up(a, like):
                return nn.functional.interpolate(a, size=like.shape[-2:], mode="bilinear", align_corners=False)

            x1 = self.enc1(self.stem(x))
            x2 = self.enc2(self.down1(x1))
            x3 = self.enc3(self.down2(x2))
            x4 = self.enc4(self.down3(x3))
            y = self.up3(torch.cat([up(x4, x3), x3], 1))
            y = self.up2(torch.cat([up(y, x2), x2], 1))
            y = self.up1(torch.cat([up(y, x1), x1], 1))
            return self.logits(y)[:, 0]

    return ObjectnessNet()


def state_to_arrays(net, widths: tuple[int, ...] = WIDTHS) -> dict[str, np.ndarray]:
    arrays = {k: v.detach().cpu().numpy().astype(np.float16) for k, v in net.state_dict().items()}
    arrays["widths"] = np.array(widths, np.int32)
    return arrays


class ObjectnessMap:
    """Per-pixel p(object) at full resolution for a frame, from committed weights."""

    def __init__(self, path: Path, torch_threads: int = 1) -> None:
        import torch

        arrays = load_npz(path, ("widths",), "objectness map", TRAIN_HINT)
        widths = tuple(int(w) for w in arrays["widths"])
        if len(widths) != len(WIDTHS) or min(widths) < 1:
            raise FalhError(f"objectness map: weights file {path} has widths {widths}, not {len(WIDTHS)} positive ones; {TRAIN_HINT}")
        self.net = build_network(widths)
        names = tuple(self.net.state_dict())
        missing = [k for k in names if k not in arrays]
        if missing:
            raise FalhError(f"objectness map: weights file {path} lacks arrays {missing}; {TRAIN_HINT}")
        try:
            self.net.load_state_dict({k: torch.from_numpy(arrays[k].astype(np.float32)) for k in names})
        except RuntimeError as exc:
            raise FalhError(f"objectness map: weights file {path} does not fit the network ({exc}); {TRAIN_HINT}") from exc
        # Channels-last runs the depthwise convolutions ~1.6x faster on one CPU thread.
        self.net = self.net.eval().to(memory_format=torch.channels_last)
        self.torch_threads = torch_threads

    def __call__(self, frame: RGBDFrame) -> np.ndarray:
        import torch

        x = objectness_inputs(frame.rgb, frame.depth, frame.K, frame.T_world_cam)
        if torch.get_num_threads() != self.torch_threads:
            torch.set_num_threads(self.torch_threads)
        with torch.inference_mode():
            logits = self.net(torch.from_numpy(x)[None].to(memory_format=torch.channels_last))[0].numpy()
        prob = 1.0 / (1.0 + np.exp(-logits))
        h, w = frame.shape
        return cv2.resize(prob.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
