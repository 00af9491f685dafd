"""Asset library coverage, top-down picture, and the `falh-sim world` command's contract."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
from PIL import Image

from robot_sim.world import assets
from robot_sim.world.topdown import render_topdown


def test_asset_library_has_enough_categories_variants_and_licences():
    assets.validate_library()
    assert len(assets.CATEGORIES) >= 30
    assert all(len(c.variants) >= 2 for c in assets.CATEGORIES)
    assert all(c.synonyms for c in assets.CATEGORIES)
    assert all(lic.licence for lic in assets.licences())
    assert assets.category("football").name == "soccer ball"


def test_topdown_png_is_written(two_room_apartment, tmp_path):
    path = tmp_path / "top.png"
    render_topdown(two_room_apartment, path)
    img = Image.open(path)
    assert img.width > 500 and img.height > 400
    assert len(np.unique(np.asarray(img.convert("RGB")).reshape(-1, 3), axis=0)) > 20  # rooms, walls, furniture, objects in colour


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scenarios.cli", *args], capture_output=True, text=True, timeout=120)


def test_world_json_contract_and_determinism():
    a = run_cli("world", "--seed", "2", "--template", "corridor", "--relocate", "2", "--json")
    b = run_cli("world", "--seed", "2", "--template", "corridor", "--relocate", "2", "--json")
    assert a.returncode == 0, a.stderr
    ja, jb = json.loads(a.stdout.strip().splitlines()[-1]), json.loads(b.stdout.strip().splitlines()[-1])
    for key in ("seed", "template", "area_m2", "rooms", "objects", "relocations", "build_s"):
        assert key in ja
    assert {"id", "category", "variant", "room", "position", "aabb"} <= set(ja["objects"][0])
    assert len(ja["relocations"]) == 2 and {"id", "from", "to"} <= set(ja["relocations"][0])
    assert ja["objects"] == jb["objects"] and ja["relocations"] == jb["relocations"]


def test_world_bad_input_is_one_line_and_nonzero():
    for args, needle in [(["--seed", "-1"], "non-negative integer"), (["--seed", "1.5"], "non-negative integer"),
                         (["--seed", "1", "--template", "castle"], "unknown template 'castle'"),
                         (["--seed", "3", "--move", "mug_01=attic/floor"], "error")]:
        r = run_cli("world", *args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and needle in lines[0], (args, r.stderr)
        assert "Traceback" not in r.stderr and r.stdout == ""
