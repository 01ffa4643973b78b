"""The IR-SIM peer world of ``benchmarks/bench_peer_irsim.py`` is the scenario's map."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.scenario import load_scenario


def _peer():
    from benchmarks import bench_peer_irsim

    return bench_peer_irsim


def _footprint(entry: dict) -> tuple[float, ...]:
    x, y, _ = entry["state"]
    shape = entry["shape"]
    if shape["name"] == "circle":
        return ("circle", x, y, shape["radius"])
    half_x, half_y = shape["length"] / 2, shape["width"] / 2
    return ("box", x - half_x, y - half_y, x + half_x, y + half_y)


def test_the_peer_world_holds_every_obstacle_walls_and_the_route():
    peer = _peer()
    scenario = load_scenario("paper-s1")
    route = np.array([[0.25, 3.75], [0.5, 3.5], [3.0, 0.8]])
    config = peer.world_config(scenario, route, 0.02)
    width, height = scenario.arena_size_m
    assert config["world"]["width"] == width and config["world"]["step_time"] == 0.02
    found = [_footprint(e) for e in config["obstacle"]]
    shapes = list(scenario.known) + [u.shape for u in scenario.unexpected]
    assert len(found) == 4 + len(shapes)
    for shape, got in zip(shapes, found[4:], strict=True):
        if hasattr(shape, "radius_m"):
            expected = ("circle", shape.x_m, shape.y_m, shape.radius_m)
        else:
            expected = ("box", shape.x_min_m, shape.y_min_m, shape.x_max_m, shape.y_max_m)
        assert got[0] == expected[0] and got[1:] == pytest.approx(expected[1:], abs=1e-12)
    # The outer walls lie outside the arena and close it.
    walls = found[:4]
    assert min(w[1] for w in walls) == pytest.approx(-peer.WALL_M)
    assert max(w[3] for w in walls) == pytest.approx(width + peer.WALL_M)
    assert max(w[4] for w in walls) == pytest.approx(height + peer.WALL_M)
    for w in walls:  # each wall touches the arena from outside, never overlaps it
        assert w[3] <= 0 or w[1] >= width or w[4] <= 0 or w[2] >= height
    robot = config["robot"][0]
    assert robot["shape"]["radius"] == KHEPERA_IV.body_radius_m
    assert robot["state"] == list(scenario.start_pose)
    assert [p[:2] for p in robot["goal"][0]] == route[1:].tolist()
    assert robot["vel_max"][0] == scenario.navigator.speed_mps
    lidar = robot["sensors"][0]
    assert lidar["number"] == 13 and lidar["range_max"] == 2.0
    # 13 beams over 12/13 of a turn: evenly spaced, the first and last not on top of each other.
    assert lidar["angle_range"] / 12 == pytest.approx(2 * np.pi / 13)
