"""The roadmap planner: collision-free roadmaps and paths, determinism, errors, shortcut."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
from scipy.spatial import cKDTree

from planners.bspline import arc_length, dense_samples
from planners.errors import InvalidEndpointError, NoPathError, PlanningError
from planners.maps import grid_maze, paper_like_maze, random_clutter
from planners.roadmap import Plan, PlannerParams, plan
from planners.visibility import tangent_path
from planners.world import Box, WorldMap

PAPER = PlannerParams(shortcut=False)
DEFAULT = PlannerParams()


@pytest.fixture(scope="module")
def clutter():
    return random_clutter(np.random.default_rng(1))


@pytest.fixture(scope="module")
def maze():
    return grid_maze(np.random.default_rng(0))


@pytest.fixture(scope="module")
def paper_plan(maze) -> Plan:
    return plan(maze.world, maze.start_xy, maze.goal_xy, PAPER, np.random.default_rng(0))


@pytest.fixture(scope="module")
def shortcut_plan(clutter) -> Plan:
    return plan(clutter.world, clutter.start_xy, clutter.goal_xy, DEFAULT, np.random.default_rng(0))


def _dense_clearance(world: WorldMap, spline) -> float:
    _, pts = dense_samples(spline, 0.001)
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= 0.001
    return float(world.clearance(pts).min())


@pytest.mark.parametrize("which", ["paper_plan", "shortcut_plan"])
def test_roadmap_nodes_edges_and_path_collision_free(which, request, clutter, maze):
    result: Plan = request.getfixturevalue(which)
    world = maze.world if which == "paper_plan" else clutter.world
    margin = result.params.margin_m
    assert world.clearance(result.nodes).min() >= margin
    assert len(result.edges) == result.graph.number_of_edges() > 0
    worst = np.inf
    for edge in result.edges:
        assert result.graph.has_edge(edge.u, edge.v)
        np.testing.assert_array_equal(edge.control_points[0], result.nodes[edge.u])
        np.testing.assert_array_equal(edge.control_points[-1], result.nodes[edge.v])
        spline = edge.spline()
        assert arc_length(spline) == pytest.approx(edge.length_m, rel=1e-9)
        _, pts = dense_samples(spline, 0.001)
        worst = min(worst, float(world.clearance(pts).min()))
    assert worst >= margin - 1e-9
    # The final path: dense check, and it joins start to goal.
    spline = result.spline()
    assert _dense_clearance(world, spline) >= margin - 1e-9
    assert result.min_clearance_m >= margin - 1e-9
    # The end control points are the start and goal exactly; scipy's de Boor evaluation of the
    # clamped end may round them by an ulp (see test_properties), hence the tolerance.
    np.testing.assert_array_equal(result.control_points[0], result.start_xy)
    np.testing.assert_allclose(spline(0.0), result.start_xy, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(spline(1.0), result.goal_xy, atol=1e-12)


def _roadmap_from_scratch(world: WorldMap, nodes: np.ndarray, params: PlannerParams) -> set:
    """Steps 2-4 on the final node set, spelled out: each node's k nearest (k = max(neighbour
    count, ceil(2 e ln K))), kept where the segment is free; start and goal each join their k
    nearest visible nodes."""
    margin = params.margin_m
    k_all = len(nodes)
    k = min(k_all - 1, max(params.neighbor_count, int(np.ceil(2.0 * np.e * np.log(k_all)))))
    _, nbr = cKDTree(nodes).query(nodes, k=k + 1)
    ends = (0, k_all - 1)
    pairs = set()
    for a in range(1, k_all - 1):
        for b in nbr[a, 1:].tolist():
            if b not in ends and a != b and world.segments_free(nodes[a], nodes[b], margin)[0]:
                pairs.add((min(a, b), b if a < b else a))
    for end in ends:
        others = [n for n in range(k_all) if n != end]
        others.sort(key=lambda n: np.hypot(*(nodes[n] - nodes[end])))
        visible = [n for n in others if world.segments_free(nodes[end], nodes[n], margin)[0]]
        pairs.update((min(end, n), max(end, n)) for n in visible[:k])
    return pairs


@pytest.mark.parametrize("params", [PAPER, DEFAULT], ids=["paper", "default"])
def test_roadmap_grown_over_rounds_equals_one_built_on_its_final_nodes(params, maze):
    # The node count is raised several times here; the segment tests of earlier rounds are
    # reused, and the result must be the roadmap of the final nodes built from scratch.
    result = plan(maze.world, maze.start_xy, maze.goal_xy, params, np.random.default_rng(5))
    assert len(result.nodes) - 2 >= 8 * params.node_count  # raised at least three times
    expected = _roadmap_from_scratch(maze.world, result.nodes, params)
    assert set(map(tuple, result.edge_pairs.tolist())) == expected
    assert {tuple(sorted(e)) for e in result.graph.edges} == expected
    assert list(map(tuple, result.edge_pairs.tolist())) == sorted(expected)


def test_default_route_defers_the_roadmap_to_its_first_use(maze):
    # The smoothed route does not use the roadmap: it is built on first access, from a copy
    # of the generator's state, so it is the roadmap built at once (the paper's route shows
    # it: the same random nodes), and the caller's generator is not drawn from.
    rng = np.random.default_rng(8)
    lazy = plan(maze.world, maze.start_xy, maze.goal_xy, DEFAULT, rng)
    assert lazy.method == "smoothed"
    assert any("not needed by this route" in n for n in lazy.notes)
    assert rng.bit_generator.state == np.random.default_rng(8).bit_generator.state
    rng = np.random.default_rng(8)
    eager = plan(maze.world, maze.start_xy, maze.goal_xy, PAPER, rng)
    assert rng.bit_generator.state != np.random.default_rng(8).bit_generator.state
    assert not any("not needed by this route" in n for n in eager.notes)
    assert lazy.nodes.tobytes() == eager.nodes.tobytes()
    assert lazy.edge_pairs.tobytes() == eager.edge_pairs.tobytes()
    assert lazy.edge_lengths_m.tobytes() == eager.edge_lengths_m.tobytes()
    assert lazy.route == eager.route and lazy.route
    assert not lazy.nodes.flags.writeable


def test_route_is_a_graph_path_from_start_to_goal(paper_plan):
    route = paper_plan.route
    assert route[0] == 0 and route[-1] == len(paper_plan.nodes) - 1
    for a, b in itertools.pairwise(route):
        assert paper_plan.graph.has_edge(a, b)
    # ... and a shortest one (networkx's Dijkstra on the same graph agrees).
    graph = paper_plan.graph
    length = sum(graph.edges[a, b]["weight"] for a, b in itertools.pairwise(route))
    best = nx.dijkstra_path_length(graph, route[0], route[-1])
    assert length == pytest.approx(best, rel=1e-12)
    assert tuple(nx.dijkstra_path(graph, route[0], route[-1])) == route


def test_paper_mode_stores_the_route_control_points(paper_plan):
    assert paper_plan.method == "paper"
    if not any("repaired" in n for n in paper_plan.notes):
        per_edge = paper_plan.params.edge_control_points
        assert len(paper_plan.control_points) == 1 + (len(paper_plan.route) - 1) * (per_edge - 1)
    # Every route node is one of the control points.
    for node in paper_plan.route:
        assert np.min(np.hypot(*(paper_plan.control_points - paper_plan.nodes[node]).T)) == 0.0


def test_node_count_raised_automatically_in_a_maze(paper_plan):
    assert len(paper_plan.nodes) - 2 > PAPER.node_count
    assert any("raised node count" in n for n in paper_plan.notes)


def test_lengths_and_ratio(paper_plan, shortcut_plan):
    for result in (paper_plan, shortcut_plan):
        assert result.length_m == pytest.approx(arc_length(result.spline()), rel=1e-12)
        assert result.length_m >= result.optimal_length_m
        assert result.ratio == pytest.approx(result.length_m / result.optimal_length_m)
        traj = result.trajectory(speed_mps=0.15)
        assert traj.length_m == pytest.approx(result.length_m, rel=1e-9)


@pytest.mark.parametrize(
    "case",
    [
        random_clutter(np.random.default_rng(0)),
        grid_maze(np.random.default_rng(0)),
        paper_like_maze(),
    ],
    ids=["clutter", "maze", "paper-like"],
)
def test_shortcut_meets_the_ratio_target(case):
    result = plan(case.world, case.start_xy, case.goal_xy, DEFAULT, np.random.default_rng(3))
    assert result.method == "smoothed"
    assert 1.0 <= result.ratio <= 1.05
    # At the clearance the route keeps (margin + the hug's slack): within 1 % of that optimum.
    optimum = tangent_path(case.world, case.start_xy, case.goal_xy, result.min_clearance_m)
    assert result.length_m <= 1.01 * optimum.length_m


def test_same_seed_same_plan_bit_for_bit(maze):
    for params in (PAPER, DEFAULT):
        a = plan(maze.world, maze.start_xy, maze.goal_xy, params, np.random.default_rng(42))
        b = plan(maze.world, maze.start_xy, maze.goal_xy, params, np.random.default_rng(42))
        assert a.control_points.tobytes() == b.control_points.tobytes()
        assert a.nodes.tobytes() == b.nodes.tobytes()
        assert a.route == b.route
        assert a.length_m == b.length_m
        assert a.notes == b.notes
    c = plan(maze.world, maze.start_xy, maze.goal_xy, PAPER, np.random.default_rng(43))
    assert c.nodes.shape != a.nodes.shape or not np.array_equal(c.nodes, a.nodes)


@pytest.mark.parametrize("params", [PAPER, DEFAULT], ids=["paper", "shortcut"])
def test_scaling_the_map_scales_the_length_linearly(params, clutter):
    factor = 0.5  # a power of two: the scaled computation is exact in floating point
    base = plan(clutter.world, clutter.start_xy, clutter.goal_xy, params, np.random.default_rng(5))
    small = plan(
        clutter.world.scaled(factor),
        np.multiply(clutter.start_xy, factor),
        np.multiply(clutter.goal_xy, factor),
        params.scaled(factor),
        np.random.default_rng(5),
    )
    assert small.length_m == pytest.approx(factor * base.length_m, rel=1e-9)
    assert small.optimal_length_m == pytest.approx(factor * base.optimal_length_m, rel=1e-9)


def test_endpoint_errors_name_the_point_and_the_obstacle():
    world = WorldMap(4.0, 4.0, (Box(1.0, 1.0, 2.0, 2.0, "crate"),))
    rng = np.random.default_rng(0)
    with pytest.raises(InvalidEndpointError, match=r"start \(1\.950, 1\.500\).*'crate'"):
        plan(world, (1.95, 1.5), (3.5, 3.5), DEFAULT, rng)
    # Outside the crate but within robot radius + clearance of it.
    with pytest.raises(InvalidEndpointError, match=r"goal \(2\.100, 1\.500\).*crate"):
        plan(world, (0.5, 0.5), (2.1, 1.5), DEFAULT, rng)
    with pytest.raises(InvalidEndpointError, match=r"goal \(4\.200, 1\.000\).*outside the arena"):
        plan(world, (0.5, 0.5), (4.2, 1.0), DEFAULT, rng)
    with pytest.raises(PlanningError, match="same point"):
        plan(world, (0.5, 0.5), (0.5, 0.5), DEFAULT, rng)


def test_no_path_error_says_what_to_change():
    # A divider with a 0.2 m gap: closed at margin 0.12 m, open at 0.07 m.
    world = WorldMap(4.0, 4.0, (Box(1.9, 0.0, 2.1, 3.8, "divider"),))
    with pytest.raises(NoPathError, match="clearance_m") as err:
        plan(world, (0.5, 0.5), (3.5, 0.5), DEFAULT, np.random.default_rng(0))
    assert isinstance(err.value, PlanningError)
    thin = PlannerParams(clearance_m=0.0)
    result = plan(world, (0.5, 0.5), (3.5, 0.5), thin, np.random.default_rng(0))
    assert result.min_clearance_m >= 0.07


def test_roadmap_bound_too_low(maze):
    tight = PlannerParams(shortcut=False, max_node_count=9)
    with pytest.raises(NoPathError, match="max_node_count"):
        plan(maze.world, maze.start_xy, maze.goal_xy, tight, np.random.default_rng(0))
    # With shortcutting the path does not depend on the roadmap (built on access, it leaves
    # start and goal disconnected).
    result = plan(maze.world, maze.start_xy, maze.goal_xy, PlannerParams(max_node_count=9),
                  np.random.default_rng(0))  # fmt: skip
    assert any("not needed by this route" in n for n in result.notes)
    assert result.route == ()
    assert result.ratio <= 1.05


def test_params_validation():
    for kwargs, name in [
        ({"node_count": 0}, "node_count"),
        ({"node_count": 2.5}, "node_count"),
        ({"robot_radius_m": 0.0}, "robot_radius_m"),
        ({"clearance_m": -0.01}, "clearance_m"),
        ({"max_node_count": 4}, "max_node_count"),
        ({"edge_control_points": 3}, "edge_control_points"),
        ({"check_step_m": 0.002}, "check_step_m"),
        ({"shortcut": 1}, "shortcut"),
        ({"hug_slack_m": 0.0}, "hug_slack_m"),
    ]:
        with pytest.raises(ValueError, match=name):
            PlannerParams(**kwargs)
    assert PlannerParams().margin_m == pytest.approx(0.12)
    with pytest.raises(ValueError, match="rng"):
        plan(WorldMap(1.0, 1.0), (0.3, 0.3), (0.7, 0.7), DEFAULT, 0)  # type: ignore[arg-type]
