"""Exact shortest paths on the inflated map (the distance-optimal baseline)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planners.errors import InvalidEndpointError, NoPathError
from planners.maps import grid_maze, random_clutter
from planners.visibility import shortest_path, tangent_path
from planners.world import Box, Circle, WorldMap


def test_direct_line_when_visible():
    world = WorldMap(4.0, 4.0, (Box(1.0, 2.5, 2.0, 3.0),))
    length, poly = shortest_path(world, (0.5, 0.5), (3.5, 1.5), 0.1)
    assert length == pytest.approx(math.hypot(3.0, 1.0), rel=1e-12)
    np.testing.assert_allclose(poly, [[0.5, 0.5], [3.5, 1.5]])


def test_wrap_around_a_circle_matches_closed_form():
    world = WorldMap(4.0, 4.0, (Circle(2.0, 2.0, 0.5),))
    length, _ = shortest_path(world, (0.5, 2.0), (3.5, 2.0), 0.1)
    big_r, d = 0.6, 1.5
    expected = 2.0 * math.sqrt(d * d - big_r * big_r) + big_r * (
        math.pi - 2.0 * math.acos(big_r / d)
    )
    assert length == pytest.approx(expected, rel=1e-12)


def test_wrap_over_a_box_matches_closed_form():
    # Box from the floor up to y = 2: the path climbs over its rounded top corners.
    world = WorldMap(4.0, 4.0, (Box(1.0, 0.0, 2.0, 2.0),))
    r = 0.1
    p, c = np.array([0.5, 1.0]), np.array([1.0, 2.0])
    dist = float(np.hypot(*(p - c)))
    tangent = math.sqrt(dist * dist - r * r)
    # Tangent point angle on the corner disc (upper-left quadrant), then the arc up to 90 deg.
    phi = math.atan2(*(p - c)[::-1])
    theta = (phi - math.acos(r / dist)) % (2.0 * math.pi)
    expected = 2.0 * (tangent + r * (theta - 0.5 * math.pi)) + 1.0
    length, _ = shortest_path(world, (0.5, 1.0), (2.5, 1.0), r)
    assert length == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_optimal_polyline_is_feasible_and_consistent(seed):
    case = random_clutter(np.random.default_rng(seed))
    margin = 0.12
    path = tangent_path(case.world, case.start_xy, case.goal_xy, margin)
    poly = path.polyline()
    np.testing.assert_array_equal(poly[0], case.start_xy)
    np.testing.assert_array_equal(poly[-1], case.goal_xy)
    # The pieces join up.
    ends = [case.start_xy]
    for piece in path.pieces:
        if piece[0] == "line":
            np.testing.assert_allclose(piece[1], ends[-1], atol=1e-12)
            ends.append(piece[2])
        else:
            _, c, rad, th0, dth = piece
            np.testing.assert_allclose(c + rad * np.array([math.cos(th0), math.sin(th0)]), ends[-1],
                                       atol=1e-12)  # fmt: skip
            ends.append(c + rad * np.array([math.cos(th0 + dth), math.sin(th0 + dth)]))
    np.testing.assert_allclose(ends[-1], case.goal_xy, atol=1e-12)
    # Arc points sit exactly on the inflated boundary; chords cut inside by the sagitta only.
    dense = case.world.densify(poly, 0.001)
    sag = 0.4 * (1.0 - math.cos(math.radians(2.5)))
    assert case.world.clearance(dense).min() >= margin - sag - 1e-9
    poly_len = float(np.hypot(*np.diff(poly, axis=0).T).sum())
    assert poly_len <= path.length_m + 1e-12
    assert poly_len >= path.length_m * (1.0 - 1e-3)


def test_scaling_the_map_scales_the_optimum_linearly():
    case = random_clutter(np.random.default_rng(4))
    base = tangent_path(case.world, case.start_xy, case.goal_xy, 0.12).length_m
    for factor in (0.5, 3.0):
        scaled = tangent_path(
            case.world.scaled(factor),
            np.multiply(case.start_xy, factor),
            np.multiply(case.goal_xy, factor),
            0.12 * factor,
        ).length_m
        assert scaled == pytest.approx(factor * base, rel=1e-9)


def _grid_shortest(world: WorldMap, start, goal, margin: float, h: float) -> float:
    """8-connected grid shortest path over free grid points (exact edge checks)."""
    xs = np.arange(margin, world.width_m - margin + 1e-12, h)
    ys = np.arange(margin, world.height_m - margin + 1e-12, h)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    pts = np.vstack([pts, start, goal])
    free = world.clearance(pts) >= margin
    idx = np.arange(len(xs) * len(ys)).reshape(len(xs), len(ys))
    a_list, b_list = [], []
    nx_, ny_ = len(xs), len(ys)
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        # Grid point (i, j) and its neighbour (i + dx, j + dy), both inside the grid.
        a = idx[0 : nx_ - dx, max(0, -dy) : ny_ - max(0, dy)]
        b = idx[dx:nx_, max(0, dy) : ny_ + min(0, dy)]
        a_list.append(a.ravel())
        b_list.append(b.ravel())
    a = np.concatenate(a_list)
    b = np.concatenate(b_list)
    n_grid = len(xs) * len(ys)
    s_id, g_id = n_grid, n_grid + 1
    near_s = np.flatnonzero(np.hypot(*(pts[:n_grid] - start).T) < 3 * h)
    near_g = np.flatnonzero(np.hypot(*(pts[:n_grid] - goal).T) < 3 * h)
    a = np.concatenate([a, np.full(len(near_s), s_id), np.full(len(near_g), g_id)])
    b = np.concatenate([b, near_s, near_g])
    keep = free[a] & free[b]
    a, b = a[keep], b[keep]
    ok = world.segments_free(pts[a], pts[b], margin)
    a, b = a[ok], b[ok]
    w = np.hypot(*(pts[a] - pts[b]).T)
    graph = coo_matrix((w, (a, b)), shape=(len(pts), len(pts))).tocsr()
    return float(dijkstra(graph, directed=False, indices=s_id)[g_id])


@pytest.mark.parametrize("seed", range(2))
def test_optimum_is_a_tight_lower_bound_of_grid_paths(seed):
    case = grid_maze(np.random.default_rng(seed), rows=4, cols=4, loop_fraction=0.3)
    margin = 0.12
    opt = tangent_path(case.world, case.start_xy, case.goal_xy, margin).length_m
    grid = _grid_shortest(case.world, np.array(case.start_xy), np.array(case.goal_xy), margin,
                          0.02)  # fmt: skip
    assert math.isfinite(grid)
    assert opt <= grid
    # 8-connected grid metric overestimates by at most ~8 %.
    assert grid <= 1.09 * opt


def test_offset_matches_exact_optimum_of_grown_map():
    world = WorldMap(4.0, 4.0, (Circle(2.0, 2.0, 0.5), Box(2.8, 0.0, 3.0, 1.5)))
    base = tangent_path(world, (0.5, 2.0), (3.5, 0.5), 0.1)
    grown = base.offset(0.02)
    exact = tangent_path(world, (0.5, 2.0), (3.5, 0.5), 0.12)
    assert grown is not None
    assert grown.length_m == pytest.approx(exact.length_m, rel=1e-12)


def test_errors():
    wall = WorldMap(4.0, 4.0, (Box(1.9, 0.0, 2.1, 3.85, "divider"),))
    with pytest.raises(NoPathError, match="clearance_m"):
        shortest_path(wall, (0.5, 0.5), (3.5, 0.5), 0.1)
    # The same gap (0.15 m) is wide enough for a thinner robot.
    assert shortest_path(wall, (0.5, 0.5), (3.5, 0.5), 0.07)[0] > 3.0
    with pytest.raises(InvalidEndpointError, match=r"start.*divider"):
        shortest_path(wall, (2.0, 1.0), (3.5, 0.5), 0.1)
    with pytest.raises(InvalidEndpointError, match=r"goal.*outside the arena"):
        shortest_path(wall, (0.5, 0.5), (4.5, 0.5), 0.1)
    with pytest.raises(ValueError, match="margin_m"):
        shortest_path(wall, (0.5, 0.5), (3.5, 0.5), 0.0)


def test_start_exactly_on_a_rounded_corner():
    # The start sits on the inflated corner arc of the box (clearance exactly the margin), so
    # no tangent leaves it towards that corner: the path must still wrap the corner from it.
    r = 0.1
    world = WorldMap(4.0, 4.0, (Box(1.0, 1.0, 2.0, 2.0),))
    rho = r + 1e-15  # on the arc up to round-off, on the free side
    start = (2.0 + rho * math.cos(math.pi / 4), 2.0 + rho * math.sin(math.pi / 4))
    goal = np.array([1.5, 0.8])
    c = np.array([2.0, 1.0])
    dist = float(np.hypot(*(goal - c)))
    phi = math.atan2(*(goal - c)[::-1])
    theta = phi + math.acos(r / dist)  # clockwise departure point on the lower-right disc
    expected = r * math.pi / 4 + 1.0 + r * (0.0 - theta) + math.sqrt(dist * dist - r * r)
    length, poly = shortest_path(world, start, goal, r)
    assert length == pytest.approx(expected, rel=1e-9)
    assert world.clearance(world.densify(poly, 0.001)).min() >= r - 1e-3


def test_dijkstra_on_plain_dicts_is_networkx_step_for_step():
    # The tangent graph's search (planners.visibility._Digraph) replicates networkx's
    # bidirectional Dijkstra so that the optimum keeps its route and float length: on random
    # directed graphs with float weights, repeated edges and unreachable goals, both return
    # the same node list and the same float total (or both find no path).
    import networkx as nx

    from planners.visibility import _Digraph

    rng = np.random.default_rng(4)
    for trial in range(200):
        n = int(rng.integers(2, 60))
        m = int(rng.integers(0, 4 * n))
        u = rng.integers(0, n, m).tolist()
        v = rng.integers(0, n, m).tolist()
        w = rng.uniform(0.0, 1.0, m)
        w[rng.random(m) < 0.1] = 0.0  # zero-length links, as at a start on a disc
        if trial % 4 == 0:
            w = np.round(w, 1)  # equal-length routes
        ours, theirs = _Digraph(), nx.DiGraph()
        ours.add(u, v, w.tolist())
        theirs.add_weighted_edges_from(zip(u, v, w.tolist(), strict=True))
        try:
            expected = nx.bidirectional_dijkstra(theirs, 0, 1, weight="weight")
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            expected = None
        got = ours.bidirectional_dijkstra(0, 1)
        if expected is None:
            assert got is None
        else:
            assert got is not None
            assert got[1] == expected[1]
            assert got[0] == expected[0] and type(got[0]) is type(expected[0])
