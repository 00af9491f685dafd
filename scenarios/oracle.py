"""Oracle perception: the simulator's instance masks of objects in place of the segmenters. For
ablations only (how far would the closed loop get with perfect masks, with FALH's own encoder
and search?); it is ground truth and must never be the segmenter of a reported pipeline. It
lives in scenarios/ because it needs simulator data: each frame carries its instance image
(`OracleFrame`), built by the runner from the camera's segmentation buffer, and the three
backends below read it. FALH preset `oracle-masks` names them."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from falh.config import PerceptionConfig
from falh.errors import FalhError
from falh.frames import RGBDFrame
from falh.perception import BOX_PROPOSERS, BOX_SEGMENTERS, FULL_SEGMENTERS, BoxSet, MaskSet
from falh.perception.crops import mask_bbox

ORACLE_NAME = "oracle-sim-seg"
ORACLE_BOXES = "oracle-sim-boxes"
ORACLE_BOX_MASKS = "oracle-sim-box-masks"
ORACLE_BACKENDS = frozenset({ORACLE_NAME, ORACLE_BOXES, ORACLE_BOX_MASKS})


@dataclass(frozen=True)
class OracleFrame(RGBDFrame):
    """An RGBDFrame with the simulator's instance image: (H, W) int32, an object's body id on its
    pixels and -1 elsewhere (furniture, walls, floor, no hit). Simulator truth, oracles only."""

    instance_ids: np.ndarray | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        ids = np.asarray(self.instance_ids) if self.instance_ids is not None else None
        if ids is None or ids.shape != self.shape or not np.issubdtype(ids.dtype, np.integer):
            raise FalhError(f"OracleFrame.instance_ids: expected an integer image of shape {self.shape}, got "
                            f"{None if ids is None else (ids.shape, ids.dtype)}")
        view = ids.view()
        view.flags.writeable = False
        object.__setattr__(self, "instance_ids", view)


def oracle_frame(frame: RGBDFrame, body_ids: np.ndarray, object_bodies) -> OracleFrame:
    """The frame with its instance image: body_ids is the camera's segmentation (body id, -1 no
    hit); only the bodies in object_bodies (the registry's movable objects) are kept."""
    body_ids = np.asarray(body_ids)
    keep = np.isin(body_ids, np.fromiter(object_bodies, dtype=np.int64))
    return OracleFrame(rgb=frame.rgb, depth=frame.depth, K=frame.K, T_world_cam=frame.T_world_cam, stamp=frame.stamp,
                       rgb_detail=frame.rgb_detail, instance_ids=np.where(keep, body_ids, -1).astype(np.int32))


def uses_oracle(config: PerceptionConfig) -> bool:
    return bool({config.box_proposer, config.box_segmenter, config.full_segmenter} & ORACLE_BACKENDS)


def _instances(frame: RGBDFrame, who: str) -> np.ndarray:
    if not isinstance(frame, OracleFrame):
        raise FalhError(f"{who}: the frame carries no instance image (an OracleFrame, built from the simulator's "
                        f"segmentation, is needed; got {type(frame).__name__})")
    return frame.instance_ids


class OracleSimSegmenter:
    """Full-image segmenter: one mask per object instance in view."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.min_area = config.min_mask_area_px

    def segment(self, frame: RGBDFrame) -> MaskSet:
        ids = _instances(frame, ORACLE_NAME)
        masks = [ids == b for b in np.unique(ids) if b >= 0]
        masks = [m for m in masks if m.sum() >= self.min_area]
        return MaskSet(np.stack(masks) if masks else np.zeros((0, *frame.shape), bool), np.ones(len(masks)))


class OracleBoxProposer:
    """The boxes of the instances the full-image oracle returns, so both pathways agree."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.segmenter = OracleSimSegmenter(config)

    def propose(self, frame: RGBDFrame) -> BoxSet:
        masks = self.segmenter.segment(frame).masks
        return BoxSet(np.array([mask_bbox(m) for m in masks], np.float64).reshape(-1, 4), np.ones(len(masks)))


class OracleBoxSegmenter:
    """Box-guided: the whole mask of the instance with the most pixels inside each box (an empty
    mask where the box holds none), as a perfect box-prompted segmenter would give."""

    def __init__(self, config: PerceptionConfig) -> None:
        pass

    def segment_boxes(self, frame: RGBDFrame, boxes: np.ndarray) -> np.ndarray:
        ids = _instances(frame, ORACLE_BOX_MASKS)
        out = np.zeros((len(boxes), *frame.shape), bool)
        for k, (x0, y0, x1, y1) in enumerate(np.asarray(boxes, dtype=np.float64).reshape(-1, 4)):
            inside = ids[max(0, int(y0)):int(np.ceil(y1)), max(0, int(x0)):int(np.ceil(x1))]
            values, counts = np.unique(inside[inside >= 0], return_counts=True)
            if len(values):
                out[k] = ids == values[int(np.argmax(counts))]
        return out


for _registry, _name, _factory in ((FULL_SEGMENTERS, ORACLE_NAME, OracleSimSegmenter),
                                   (BOX_PROPOSERS, ORACLE_BOXES, OracleBoxProposer),
                                   (BOX_SEGMENTERS, ORACLE_BOX_MASKS, OracleBoxSegmenter)):
    if _name not in _registry:
        _registry.register(_name, _factory)
