"""Shared fixtures: in-memory MJCF worlds with a Khepera IV attached (dm_control.mjcf)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from dm_control import mjcf

from khepera_mj.robot import KheperaIV


def _build_world(robot=None, floor_friction=1.0, boxes=()):
    """A floor (friction `floor_friction`, condim 3), optional boxes, and the robot (free).

    Args:
        robot: A fresh `KheperaIV` (default one if None).
        floor_friction: Sliding friction of the floor.
        boxes: Iterable of (pos (3,), half-sizes (3,)) for static boxes named box_0, box_1...

    Returns:
        (physics, robot, root) where root is the world's `mjcf.RootElement`.
    """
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
        root.worldbody.add("geom", name=f"box_{i}", type="box", pos=pos, size=size)
    frame = root.attach(robot.mjcf_model)
    frame.add("freejoint")
    physics = mjcf.Physics.from_mjcf_model(root)
    return physics, robot, root


@pytest.fixture
def build_world():
    """Factory fixture: `build_world(robot=None, floor_friction=1.0, boxes=())`."""
    return _build_world
