"""A labelled top-down picture of an apartment, for people (not for the robot)."""
from __future__ import annotations

import os
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

from robot_sim.world.apartment import Apartment
from robot_sim.world.assets import COLOURS

PIXELS_PER_METRE = 80
MARGIN_PX = 30


def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType: the fixed bitmap font still reads
        return ImageFont.load_default()


def render_topdown(apt: Apartment, path: str | Path | None = None, scale: int = PIXELS_PER_METRE) -> Image.Image:
    """Rooms (floor colours), walls, doorways, furniture and every object with its id."""
    xmin, ymin, xmax, ymax = apt.bounds
    width = int((xmax - xmin) * scale) + 2 * MARGIN_PX
    height = int((ymax - ymin) * scale) + 2 * MARGIN_PX + 24
    img = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    small, label_font, title_font = _font(11), _font(14), _font(16)

    def px(x: float, y: float) -> tuple[int, int]:  # world x right, world y up in the picture
        return int(MARGIN_PX + (x - xmin) * scale), int(MARGIN_PX + 24 + (ymax - y) * scale)

    def rect(r, **kw) -> None:
        (x0, y0), (x1, y1) = px(r.xmin, r.ymax), px(r.xmax, r.ymin)
        draw.rectangle([x0, y0, x1, y1], **kw)

    floor_tint = {"living": (236, 222, 200), "bedroom": (228, 214, 236), "kitchen": (214, 230, 236), "bathroom": (210, 236, 232),
                  "office": (232, 236, 210), "corridor": (240, 232, 220), "studio": (236, 222, 200)}
    for room in apt.rooms:
        rect(room.outer, fill=floor_tint.get(room.kind, (235, 235, 235)))
    for f in apt.layout.furniture:
        rect(f.footprint, fill=(150, 130, 110), outline=(90, 70, 50))
    for wall in apt.layout.walls:
        rect(wall.rect, fill=(40, 40, 40))
    for room in apt.rooms:
        cx, cy = px(*room.interior.centre)
        draw.text((cx, cy), f"{room.name} ({room.area:.1f} m2)", fill=(70, 70, 70), font=title_font, anchor="mm")
    for f in apt.layout.furniture:
        cx, cy = px(*f.footprint.centre)
        draw.text((cx, cy), f.kind, fill=(255, 255, 255), font=small, anchor="mm")
    for obj in apt.registry:
        (x0, y0, _), (x1, y1, _) = obj.aabb
        colour = tuple(int(255 * c) for c in COLOURS[obj.colour][:3])
        a, b = px(x0, y1), px(x1, y0)
        draw.rectangle([a[0] - 2, a[1] - 2, b[0] + 2, b[1] + 2], fill=colour, outline=(0, 0, 0), width=2)
        lx, ly = px((x0 + x1) / 2, y1)
        draw.text((lx, ly - 4), obj.id, fill=(0, 0, 0), font=label_font, anchor="md", stroke_width=2, stroke_fill=(255, 255, 255))
    title = f"seed {apt.config.seed} · {apt.config.template} · {apt.area_m2:.1f} m2 · {len(apt.registry)} objects"
    draw.text((MARGIN_PX, 8), title, fill=(0, 0, 0), font=title_font)
    # 1 m scale bar
    sx, sy = width - MARGIN_PX - scale, 14
    draw.line([sx, sy, sx + scale, sy], fill=(0, 0, 0), width=3)
    draw.text((sx + scale / 2, sy + 2), "1 m", fill=(0, 0, 0), font=small, anchor="ma")
    if path is not None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.png")
        img.save(tmp)
        os.replace(tmp, path)
    return img
