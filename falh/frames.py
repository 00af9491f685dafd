"""The RGB-D frame FALH consumes; validated once at construction so no stage downstream (and no
background thread) meets a malformed frame."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from falh.errors import FalhError
from falh.geometry import validate_rigid


def _read_only(arr: np.ndarray) -> np.ndarray:
    """A read-only view (no pixel copy): the memory thread and the caller share the frame."""
    view = arr.view()
    view.flags.writeable = False
    return view


@dataclass(frozen=True)
class RGBDFrame:
    """rgb (H,W,3) uint8; depth (H,W) float32 metres along the optical axis, NaN = invalid;
    K (3,3) pinhole intrinsics; T_world_cam (4,4) optical frame; stamp in seconds.

    rgb_detail, optional: the same view's colour at an integer multiple s >= 2 of rgb's size
    (sH, sW, 3), pixel block [s u, s u + s) x [s v, s v + s) covering rgb's pixel (u, v). A colour
    sensor often has more pixels than the depth it is aligned to; masks are found at rgb's size
    and their crops may be cut from this image (PerceptionConfig.detail_crops)."""

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_cam: np.ndarray
    stamp: float
    rgb_detail: np.ndarray | None = None

    def __post_init__(self) -> None:
        rgb = np.asarray(self.rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise FalhError(f"RGBDFrame.rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
        height, width = rgb.shape[:2]
        if height == 0 or width == 0:
            raise FalhError("RGBDFrame.rgb: empty image")
        depth = np.asarray(self.depth)
        if depth.dtype != np.float32:
            raise FalhError(f"RGBDFrame.depth: expected float32 metres, got {depth.dtype}")
        if depth.shape != (height, width):
            raise FalhError(f"RGBDFrame.depth: shape {depth.shape} does not match rgb {(height, width)}")
        finite = depth[np.isfinite(depth)]
        if np.any(np.isinf(depth)) or np.any(finite < 0.0):
            raise FalhError("RGBDFrame.depth: negative or infinite values; mark invalid pixels NaN")
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise FalhError(f"RGBDFrame.K: expected a finite 3x3 matrix, got shape {K.shape}")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
            raise FalhError("RGBDFrame.K: expected [[fx,skew,cx],[0,fy,cy],[0,0,1]] with fx, fy > 0")
        T = validate_rigid(self.T_world_cam, "RGBDFrame.T_world_cam")
        stamp = float(self.stamp)
        if not np.isfinite(stamp):
            raise FalhError(f"RGBDFrame.stamp must be finite, got {self.stamp}")
        if self.rgb_detail is not None:
            detail = np.asarray(self.rgb_detail)
            scale = detail.shape[0] // height if detail.ndim == 3 else 0
            if (detail.ndim != 3 or detail.dtype != np.uint8 or scale < 2
                    or detail.shape != (scale * height, scale * width, 3)):
                raise FalhError(f"RGBDFrame.rgb_detail: expected (s*{height}, s*{width}, 3) uint8 with an "
                                f"integer s >= 2, got {detail.shape} {detail.dtype}")
            object.__setattr__(self, "rgb_detail", _read_only(detail))
        object.__setattr__(self, "rgb", _read_only(rgb))
        object.__setattr__(self, "depth", _read_only(depth))
        object.__setattr__(self, "K", _read_only(K))
        object.__setattr__(self, "T_world_cam", _read_only(T))
        object.__setattr__(self, "stamp", stamp)

    @property
    def shape(self) -> tuple[int, int]:
        return self.rgb.shape[0], self.rgb.shape[1]

    @property
    def detail_scale(self) -> int:
        """rgb_detail's size over rgb's (1 without a detail image)."""
        return 1 if self.rgb_detail is None else self.rgb_detail.shape[0] // self.rgb.shape[0]
