"""The robot's shell collides reliably: driven into a crate (faces and corners) and a can from
every direction (5 deg apart), it gets a contact with a force and never sinks 1 mm in; it
never touches the floor."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from khepera_mj.geometry import KHEPERA_IV, OBSTACLE_CONAFFINITY
from khepera_mj.robot import KheperaIV

CRATE_HALF_M = (0.06, 0.06, 0.05)  # a 12 cm crate, 10 cm high, at the origin
CAN_RADIUS_M = 0.05  # a can of 5 cm radius, 10 cm high, at (1, 0), as the arena builds one
CAN_XY = (1.0, 0.0)
APPROACH_GAP_M = 0.02  # the robot starts this far from the surface, facing it
DRIVE_MPS = 0.3  # twice the built-in scenarios' reference speed
STEPS = 150  # 0.3 s at 2 ms: it reaches the surface after ~0.07 s, then pushes


def _world():
    from dm_control import mjcf

    robot = KheperaIV()
    root = mjcf.RootElement(model="shell_world")
    root.option.integrator = "implicitfast"
    root.option.timestep = 0.002
    root.worldbody.add("geom", name="floor", type="plane", size=[5, 5, 0.1], condim=3)
    root.worldbody.add(
        "geom", name="crate", type="box", pos=(0, 0, 0.05), size=CRATE_HALF_M,
        conaffinity=OBSTACLE_CONAFFINITY,
    )  # fmt: skip
    root.worldbody.add(
        "geom", name="can", type="cylinder", pos=(*CAN_XY, 0.05), size=(CAN_RADIUS_M, 0.05),
        conaffinity=OBSTACLE_CONAFFINITY,
    )  # fmt: skip
    frame = root.attach(robot.mjcf_model)
    frame.add("freejoint")
    return mjcf.Physics.from_mjcf_model(root), robot, root


def _surface_distance(target: str, direction: np.ndarray) -> float:
    """Distance from the obstacle's centre to its surface along ``direction`` (m)."""
    if target == "can":
        return CAN_RADIUS_M
    hx, hy, _ = CRATE_HALF_M
    return min(hx / max(abs(direction[0]), 1e-12), hy / max(abs(direction[1]), 1e-12))


@pytest.fixture(scope="module")
def world():
    return _world()


def _shell_contacts(physics, shell: int, other: int) -> list[int]:
    return [
        i
        for i in range(physics.data.ncon)
        if {int(physics.data.contact[i].geom1), int(physics.data.contact[i].geom2)}
        == {shell, other}
    ]


@pytest.mark.parametrize("target", ["crate", "can"])
def test_driven_into_an_obstacle_from_every_direction_the_shell_touches_it(world, target):
    physics, robot, root = world
    shell = physics.bind(robot.mjcf_model.find("geom", "shell_collision")).element_id
    other = physics.bind(root.find("geom", target)).element_id
    floor = physics.bind(root.find("geom", "floor")).element_id
    centre = np.array((0.0, 0.0) if target == "crate" else CAN_XY)
    radius = KHEPERA_IV.body_radius_m
    failures = []
    for degrees in range(0, 360, 5):
        u = np.array([math.cos(math.radians(degrees)), math.sin(math.radians(degrees))])
        start = centre + u * (_surface_distance(target, u) + radius + APPROACH_GAP_M)
        physics.reset()
        robot.set_pose(physics, start[0], start[1], math.atan2(-u[1], -u[0]))
        deepest = 0.0
        for _ in range(STEPS):
            robot.apply_action(physics, (DRIVE_MPS, DRIVE_MPS), None, period_s=0.002)
            physics.step()
            assert not _shell_contacts(physics, shell, floor), "the shell touched the floor"
            for i in _shell_contacts(physics, shell, other):
                deepest = max(deepest, -float(physics.data.contact[i].dist))
        # Still pushing at the end: the contact holds the robot back with a normal force.
        mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
        force = 0.0
        for i in _shell_contacts(physics, shell, other):
            wrench = np.zeros(6)
            mujoco.mj_contactForce(physics.model.ptr, physics.data.ptr, i, wrench)
            force += float(wrench[0])
        if not (force > 0.1 and deepest < 1e-3):
            failures.append((degrees, round(force, 3), round(deepest * 1e3, 2)))
    assert not failures, f"(deg, normal force N, deepest mm): {failures}"
