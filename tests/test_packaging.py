"""Package boundaries: the pure packages never import MuJoCo, the wheel ships its data."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

BLOCKER = """
import importlib.abc, sys

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("mujoco", "dm_control", "dm_env"):
            raise ImportError(f"{name} is blocked")
        return None

sys.meta_path.insert(0, Block())
import planners, controllers
from planners import roadmap, trajectory, visibility, world, bspline, maps
from controllers import avoider, fuzzy_tracker, kanayama, kinematics, smc, sugeno, wall_follower
import khepera_mj.navigation, khepera_mj.geometry, khepera_mj.safety
import khepera_mj.localization, khepera_mj.scenario
print("clean", sorted(m for m in sys.modules if m.split(".")[0] in ("mujoco", "dm_control")))
"""


def test_pure_packages_import_with_mujoco_blocked():
    proc = subprocess.run(
        [sys.executable, "-c", BLOCKER], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "clean []"


@pytest.mark.skipif(not (ROOT / "pyproject.toml").exists(), reason="needs the source tree")
def test_wheel_ships_models_and_scenarios(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w",
         str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    wheel = next(tmp_path.glob("khepera_mj-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in (
        "khepera_mj/models/khepera_iv.xml",
        "khepera_mj/models/scene.xml",
        "khepera_mj/scenarios/paper-s1.toml",
        "khepera_mj/scenarios/paper-s4.toml",
        "planners/roadmap.py",
        "controllers/smc.py",
    ):
        assert required in names, required
