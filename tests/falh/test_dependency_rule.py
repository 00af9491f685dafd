"""falh must import with pybullet, robot_sim, navigation and scenarios unavailable."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = r"""
import importlib, pkgutil, sys
BLOCKED = {"pybullet", "pybullet_data", "robot_sim", "navigation", "scenarios"}

class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"falh must not import {name}")
        return None

sys.meta_path.insert(0, Block())
import falh
assert falh.__file__.startswith(sys.argv[1]), falh.__file__
names = [m.name for m in pkgutil.walk_packages(falh.__path__, "falh.")]
for name in names:
    importlib.import_module(name)
print(len(names))
"""


def test_every_falh_module_imports_without_the_other_packages():
    out = subprocess.run([sys.executable, "-c", PROBE, str(ROOT)], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip()) >= 12  # every module was walked, not just the package
