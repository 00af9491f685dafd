"""Ground-truth registry of the small household objects: what is where, for scoring only."""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from robot_sim.errors import SimError


@dataclass
class ObjectRecord:
    id: str
    body_id: int
    category: str
    variant: str
    colour: str
    room: str
    support: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]  # quaternion x, y, z, w
    aabb: tuple[tuple[float, float, float], tuple[float, float, float]]

    def to_json(self) -> dict:
        d = asdict(self)
        d["position"] = [round(v, 4) for v in self.position]
        d["orientation"] = [round(v, 5) for v in self.orientation]
        d["aabb"] = [[round(v, 4) for v in corner] for corner in self.aabb]
        return d


class ObjectRegistry:
    """Per object id: category, variant, colour, room, support, pose and AABB.

    The apartment keeps it true through every move, removal and addition; nothing here is ever
    given to the robot's perception or planning.
    """

    def __init__(self) -> None:
        self.objects: dict[str, ObjectRecord] = {}

    def __len__(self) -> int:
        return len(self.objects)

    def __iter__(self):
        return iter(self.objects.values())

    def __contains__(self, object_id: str) -> bool:
        return object_id in self.objects

    def get(self, object_id: str) -> ObjectRecord:
        try:
            return self.objects[object_id]
        except KeyError:
            raise SimError(f"unknown object id {object_id!r}; known: {sorted(self.objects)[:10]}...") from None

    def by_category(self, category: str) -> list[ObjectRecord]:
        return [o for o in self.objects.values() if o.category == category]

    def add(self, record: ObjectRecord) -> None:
        if record.id in self.objects:
            raise SimError(f"object id {record.id!r} already exists")
        self.objects[record.id] = record

    def remove(self, object_id: str) -> ObjectRecord:
        record = self.get(object_id)
        del self.objects[object_id]
        return record

    def to_json(self) -> list[dict]:
        return [o.to_json() for o in sorted(self.objects.values(), key=lambda o: o.id)]

    def save(self, path: str | Path) -> None:
        """Written atomically, so a crash never leaves half a registry behind."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps({"version": 1, "objects": self.to_json()}, indent=1))
        os.replace(tmp, path)
