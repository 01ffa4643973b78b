"""Passive safety in simulation: a mover driven head-on at the robot along its route. Whatever
happens, the robot never drives into it: any contact is passive (the robot at rest or backing
away when it is hit)."""

from __future__ import annotations

import tomllib

from khepera_mj.evaluation import evaluate
from khepera_mj.scenario import parse_scenario

HEAD_ON = """
name = "head-on"
description = "a mover coming down the robot's route at 0.25 m/s"
[arena]
size = [2.0, 0.8]
[[unexpected]]
circle = [1.7, 0.4, 0.06]
moving = { path = [[1.7, 0.4], [0.3, 0.4]], speed = 0.25, pause_s = 1.0 }
[start]
pose = [0.2, 0.4, 0.0]
[goal]
position = [1.85, 0.4]
[physics]
time_limit = 12.0
"""


def test_a_mover_coming_head_on_is_never_driven_into():
    scenario = parse_scenario(tomllib.loads(HEAD_ON), "head-on.toml")
    metrics = evaluate(scenario, seed=0).metrics
    assert metrics["physics_error"] is None and not metrics["left_arena"]
    assert metrics["at_fault_contacts"] == 0, metrics
    assert metrics["collisions"] == metrics["at_fault_contacts"] + metrics["passive_contacts"]
