"""World map: obstacle validation, signed clearance, collision queries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.errors import InvalidEndpointError
from planners.world import Box, Circle, WorldMap, distance_to_polyline, require_free


def test_box_and_circle_validate():
    with pytest.raises(ValueError, match="x_max_m"):
        Box(1.0, 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="y_max_m"):
        Box(0.0, 2.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="radius_m"):
        Circle(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        Circle(math.nan, 0.0, 1.0)
    with pytest.raises(ValueError, match="name"):
        Box(0, 0, 1, 1, name=3)
    with pytest.raises(ValueError, match="width_m"):
        WorldMap(0.0, 1.0)
    with pytest.raises(ValueError, match=r"obstacles\[0\]"):
        WorldMap(1.0, 1.0, ("box",))
    assert Box(0, 0, 1, 1).name == ""
    assert WorldMap(2.0, 2.0, [Box(0, 0, 1, 1)]).obstacles == (Box(0, 0, 1, 1),)


def test_clearance_exact_values():
    world = WorldMap(4.0, 3.0, (Box(1.0, 1.0, 2.0, 2.0, "b"), Circle(3.0, 2.0, 0.25, "c")))
    pts = np.array(
        [
            [1.5, 1.5],  # box centre: 0.5 deep
            [0.5, 1.5],  # left of the box: 0.5 from it, 0.5 from the wall
            [2.3, 2.4],  # off the box corner (2, 2): distance 0.5
            [3.0, 2.5],  # 0.25 above the circle
            [3.0, 2.0],  # circle centre
            [-0.1, 1.0],  # outside the arena
        ]
    )
    expected = [-0.5, 0.5, 0.5, 0.25, -0.25, -0.1]
    np.testing.assert_allclose(world.clearance(pts), expected, atol=1e-12)
    assert world.clearance(pts.reshape(2, 3, 2)).shape == (2, 3)


def test_first_blocking_and_point_free():
    box = Box(1.0, 1.0, 2.0, 2.0, "b")
    world = WorldMap(4.0, 4.0, (box,))
    assert world.first_blocking((1.5, 1.5), 0.1) is box
    assert world.first_blocking((2.05, 1.5), 0.1) is box
    assert world.first_blocking((5.0, 1.0), 0.1) == "arena"
    assert world.first_blocking((0.05, 3.0), 0.1) == "arena"
    assert world.first_blocking((3.0, 3.0), 0.1) is None
    assert world.point_free((3.0, 3.0), 0.1)
    assert not world.point_free((2.05, 1.5), 0.1)


def test_require_free_messages():
    world = WorldMap(4.0, 4.0, (Box(1.0, 1.0, 2.0, 2.0, "pillar"),))
    with pytest.raises(InvalidEndpointError, match=r"start \(1\.500, 1\.500\).*pillar"):
        require_free(world, "start", (1.5, 1.5), 0.12)
    with pytest.raises(InvalidEndpointError, match=r"goal \(5\.000, 1\.000\).*outside the arena"):
        require_free(world, "goal", (5.0, 1.0), 0.12)
    with pytest.raises(InvalidEndpointError, match="arena wall"):
        require_free(world, "goal", (0.05, 3.0), 0.12)


def test_exact_segment_clearance_matches_dense_sampling():
    rng = np.random.default_rng(3)
    world = WorldMap(
        4.0, 4.0, (Box(1.0, 1.0, 2.0, 1.4), Circle(3.0, 3.0, 0.3), Box(2.5, 0.5, 2.7, 2.5))
    )
    a = rng.uniform(0.0, 4.0, size=(300, 2))
    b = rng.uniform(0.0, 4.0, size=(300, 2))
    exact = world.segments_clearance(a, b)
    for i in range(len(a)):
        dense = world.clearance(world.densify(np.vstack([a[i], b[i]]), 0.0005)).min()
        if dense > 0.0:
            # Sampling can only overestimate the minimum, by at most half a step.
            assert exact[i] <= dense + 1e-12
            assert exact[i] >= dense - 0.00026
        else:
            assert exact[i] <= 1e-12


def test_segment_and_polyline_free():
    world = WorldMap(4.0, 4.0, (Box(1.0, 1.0, 2.0, 2.0),))
    assert world.segment_free((0.5, 0.5), (3.5, 0.5), 0.1)
    assert not world.segment_free((0.5, 0.5), (3.5, 3.5), 0.1)
    # Passing 0.12 below the box: free at margin 0.1, not at 0.15.
    assert world.segment_free((0.5, 0.88), (3.5, 0.88), 0.1)
    assert not world.segment_free((0.5, 0.88), (3.5, 0.88), 0.15)
    poly = np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 3.5]])
    assert world.polyline_free(poly, 0.1)
    assert not world.polyline_free(np.vstack([poly, [[1.5, 1.5]]]), 0.1)


def test_densify_gap_bound_and_keeps_vertices():
    poly = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0037], [0.2, 0.9]])
    dense = WorldMap.densify(poly, 0.01)
    gaps = np.hypot(*np.diff(dense, axis=0).T)
    assert gaps.max() <= 0.01 + 1e-12
    for p in poly:
        assert np.min(np.hypot(*(dense - p).T)) == 0.0
    np.testing.assert_array_equal(dense[-1], poly[-1])


def test_scaled_world_scales_clearance():
    world = WorldMap(4.0, 3.0, (Box(1.0, 1.0, 2.0, 2.0, "b"), Circle(3.0, 2.0, 0.25)))
    big = world.scaled(2.5)
    assert big.width_m == 10.0 and big.height_m == 7.5
    assert big.obstacles[0].name == "b"
    pts = np.random.default_rng(0).uniform(0.0, 3.0, size=(50, 2))
    np.testing.assert_allclose(big.clearance(2.5 * pts), 2.5 * world.clearance(pts), rtol=1e-12)
    with pytest.raises(ValueError, match="factor"):
        world.scaled(0.0)


def test_distance_to_polyline_is_exact_between_vertices():
    line = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    points = np.array([[0.5, 0.3], [0.5, 0.0], [1.4, 0.5], [2.0, 2.0], [-3.0, -4.0]])
    expected = [0.3, 0.0, 0.4, np.hypot(1.0, 1.0), 5.0]
    np.testing.assert_allclose(distance_to_polyline(points, line), expected, atol=1e-15)
    np.testing.assert_allclose(distance_to_polyline(points, line[:1]), np.hypot(*points.T))
    with pytest.raises(ValueError, match="polyline_xy"):
        distance_to_polyline(points, np.zeros((0, 2)))


def test_distance_to_polyline_tree_search_agrees_with_every_segment():
    # Enough pairs to take the k-d tree path; a wiggly path that comes back near itself.
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 6.0 * np.pi, 900)
    line = np.column_stack((np.cos(s) * (1 + 0.02 * s), np.sin(2 * s)))
    points = rng.uniform(-1.5, 1.5, (400, 2))
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("nmj,mj->nm", points[:, None] - a, ab) / (ab**2).sum(axis=1), 0, 1)
    brute = np.hypot(*(a + t[..., None] * ab - points[:, None]).transpose(2, 0, 1)).min(axis=1)
    np.testing.assert_allclose(distance_to_polyline(points, line), brute, atol=1e-12)


def test_clearance_of_a_few_points_is_the_same_number_as_against_every_obstacle():
    # A few points go through the per-cell candidate index; the general form measures every
    # obstacle: bitwise the same, on and off faces, corners, circles, cell edges and walls.
    rng = np.random.default_rng(7)
    for _ in range(6):
        obstacles = []
        for _ in range(int(rng.integers(1, 14))):
            x, y = rng.uniform(0.0, 2.5, 2)
            if rng.random() < 0.5:
                w, h = rng.uniform(0.05, 0.6, 2)
                obstacles.append(Box(x, y, x + w, y + h))
            else:
                obstacles.append(Circle(x, y, rng.uniform(0.03, 0.3)))
        world = WorldMap(2.7, 2.3, tuple(obstacles))
        for _ in range(400):
            k = int(rng.integers(1, 9))
            p = np.column_stack((rng.uniform(-0.05, 2.75, k), rng.uniform(-0.05, 2.35, k)))
            if rng.random() < 0.3:
                p = np.round(p, 1)  # on cell edges and obstacle faces
            every = np.minimum(world.wall_clearance(p), world.obstacle_clearance(p))
            np.testing.assert_array_equal(world.clearance(p), every)


def test_clearance_of_many_points_is_the_same_number_as_against_every_obstacle():
    # Many points go through one array pass over their cells' candidates (with a far row for
    # cells without a candidate of a kind); bitwise the same as measuring every obstacle, for
    # boxes only, circles only and both, points on cell edges and faces, and any array shape.
    rng = np.random.default_rng(11)
    for trial in range(40):
        obstacles = []
        for _ in range(int(rng.integers(1, 40))):
            x, y = rng.uniform(0.0, 2.5, 2)
            kind = ("box", "circle", "either")[trial % 3]
            if kind == "box" or (kind == "either" and rng.random() < 0.5):
                w, h = rng.uniform(0.01, 0.6, 2)
                obstacles.append(Box(x, y, x + w, y + h))
            else:
                obstacles.append(Circle(x, y, rng.uniform(0.01, 0.3)))
        world = WorldMap(2.7, 2.3, tuple(obstacles))
        p = np.column_stack((rng.uniform(0.0, 2.7, 3000), rng.uniform(0.0, 2.3, 3000)))
        if trial % 2:
            p = np.round(p, 1)  # on cell edges and obstacle faces
        every = np.minimum(world.wall_clearance(p), world.obstacle_clearance(p))
        np.testing.assert_array_equal(world.clearance(p), every)
        np.testing.assert_array_equal(world.clearance(p.reshape(60, 50, 2)), every.reshape(60, 50))
        p[17] = (-0.01, 1.0)  # one outside the arena: measured against everything
        every = np.minimum(world.wall_clearance(p), world.obstacle_clearance(p))
        np.testing.assert_array_equal(world.clearance(p), every)


def _segment_box_reference(a, b, box):
    """Segment-to-box distance spelled one corner at a time (0 where they meet)."""

    def point_segment(p, a, b):
        d = b - a
        dd = np.einsum("ij,ij->i", d, d)
        t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
        q = a + t[:, None] * d - p
        return np.hypot(q[:, 0], q[:, 1])

    x0, y0, x1, y1 = box.T

    def point_box(p):
        dx = np.maximum(np.maximum(x0 - p[:, 0], p[:, 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - p[:, 1], p[:, 1] - y1), 0.0)
        return np.hypot(dx, dy)

    d = b - a
    dist = np.minimum(point_box(a), point_box(b))
    sides = []
    for cx, cy in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
        dist = np.minimum(dist, point_segment(np.column_stack([cx, cy]), a, b))
        sides.append(d[:, 0] * (cy - a[:, 1]) - d[:, 1] * (cx - a[:, 0]))
    sides = np.array(sides)
    overlap = (
        (np.minimum(a[:, 0], b[:, 0]) <= x1)
        & (np.maximum(a[:, 0], b[:, 0]) >= x0)
        & (np.minimum(a[:, 1], b[:, 1]) <= y1)
        & (np.maximum(a[:, 1], b[:, 1]) >= y0)
    )
    return np.where(overlap & (sides.min(0) <= 0.0) & (sides.max(0) >= 0.0), 0.0, dist)


def test_segment_clearance_is_the_corner_by_corner_distance_bit_for_bit():
    # segments_clearance works out the four corners of every box at once; the numbers must
    # be those of the corner-by-corner formula, minimised over the boxes and the walls.
    rng = np.random.default_rng(5)
    boxes = []
    for _ in range(12):
        x, y = rng.uniform(0.2, 3.0, 2)
        w, h = rng.uniform(0.02, 0.7, 2)
        boxes.append(Box(x, y, x + w, y + h))
    world = WorldMap(4.0, 4.0, tuple(boxes))
    a = rng.uniform(0.0, 4.0, (4000, 2))
    b = np.where(rng.random((4000, 1)) < 0.2, a, a + rng.normal(0.0, 0.6, (4000, 2)))
    b[:50] = np.round(b[:50], 1)  # on faces and corners
    box = np.array([[o.x_min_m, o.y_min_m, o.x_max_m, o.y_max_m] for o in boxes])
    per_box = np.array([_segment_box_reference(a, b, np.repeat(bx[None], len(a), 0)) for bx in box])
    walls = np.minimum(world.wall_clearance(a), world.wall_clearance(b))
    np.testing.assert_array_equal(world.segments_clearance(a, b), np.minimum(walls, per_box.min(0)))
