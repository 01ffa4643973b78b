"""Shared fixtures: the test scenarios of ``data/`` and in-memory MJCF worlds with a Khepera IV.

dm_control is imported only by the fixtures that build worlds, so that the pure-numpy tests
here (scenario and study formats, plug-in registry, odometry) run without it.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

DATA_DIR = Path(__file__).resolve().parent / "data"
SMALL_SCENARIO = DATA_DIR / "small.toml"
"""A short corridor with one unexpected can on the way (2 x 1.2 m, 40 s limit)."""
TINY_SCENARIO = DATA_DIR / "tiny.toml"
"""1.5 m square, one known wall, one unexpected can on the route (20 s limit)."""


@pytest.fixture(scope="session")
def small_path() -> Path:
    """Path of the small corridor scenario (``data/small.toml``)."""
    return SMALL_SCENARIO


@pytest.fixture(scope="session")
def tiny_text() -> str:
    """Text of the tiny scenario (``data/tiny.toml``), for tests that write it beside a study."""
    return TINY_SCENARIO.read_text(encoding="utf-8")


def _build_world(robot=None, floor_friction=1.0, boxes=()):
    """A floor (friction `floor_friction`, condim 3), optional boxes, and the robot (free).

    Args:
        robot: A fresh `KheperaIV` (default one if None).
        floor_friction: Sliding friction of the floor.
        boxes: Iterable of (pos (3,), half-sizes (3,)) for static boxes named box_0, box_1...

    Returns:
        (physics, robot, root) where root is the world's `mjcf.RootElement`.
    """
    from dm_control import mjcf

    from khepera_mj.geometry import OBSTACLE_CONAFFINITY
    from khepera_mj.robot import KheperaIV

    robot = robot if robot is not None else KheperaIV()
    root = mjcf.RootElement(model="test_world")
    root.worldbody.add(
        "geom",
        name="floor",
        type="plane",
        size=[5, 5, 0.1],
        condim=3,
        friction=[floor_friction, 0.005, 0.0001],
    )
    for i, (pos, size) in enumerate(boxes):
        root.worldbody.add(
            "geom",
            name=f"box_{i}",
            type="box",
            pos=pos,
            size=size,
            conaffinity=OBSTACLE_CONAFFINITY,
        )
    frame = root.attach(robot.mjcf_model)
    frame.add("freejoint")
    physics = mjcf.Physics.from_mjcf_model(root)
    return physics, robot, root


@pytest.fixture
def build_world():
    """Factory fixture: `build_world(robot=None, floor_friction=1.0, boxes=())`."""
    return _build_world
