"""Clothoid corner smoothing: exact corners and S-bends, clearance, the planner's smoothed route."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.bspline import curvature, curvature_derivative, dense_samples
from planners.maps import grid_maze, paper_like_maze, random_clutter
from planners.roadmap import PlannerParams, plan
from planners.smoothing import (
    CurvePiece,
    clothoid_corner_shape,
    fit_spline_control_points,
    smooth_corners,
)
from planners.visibility import TangentPath, tangent_path
from planners.world import Box, WorldMap

SHARPNESS = 100.0  # 1/m^2
RADIUS = 0.2  # m
DEFAULT_MARGIN = PlannerParams().margin_m


def _path(start, goal, arcs) -> TangentPath:
    """A TangentPath whose arcs are (centre, radius, turn); smoothing reads only the arcs."""
    pieces = []
    for centre, radius, turn in arcs:
        pieces.append(("arc", np.asarray(centre, float), radius, 0.0, turn))
    return TangentPath(0.0, tuple(pieces), np.asarray(start, float), np.asarray(goal, float))


def _profile(route, s):
    return route.sample(np.atleast_1d(s))[2]


def test_clothoid_shape_matches_the_series_of_the_transition_curve():
    rc, lc = 0.2, 0.05
    x_m, p, tau = clothoid_corner_shape(rc, lc)
    # Textbook series of the clothoid transition (e.g. railway design tables).
    assert tau == pytest.approx(lc / (2 * rc), rel=1e-15)
    assert x_m == pytest.approx(lc / 2 - lc**3 / (240 * rc**2) + lc**5 / (34560 * rc**4), abs=1e-11)
    assert p == pytest.approx(
        lc**2 / (24 * rc) - lc**4 / (2688 * rc**3) + lc**6 / (506880 * rc**5), abs=1e-11
    )


def test_a_piece_ends_where_its_heading_integral_says():
    piece = CurvePiece(0.3, -0.1, 0.4, 0.5, -2.0, 3.0)  # a clothoid through an inflection
    s = np.linspace(0.0, 0.5, 200001)
    heading = 0.4 - 2.0 * s + 0.5 * 10.0 * s**2
    x = 0.3 + np.trapezoid(np.cos(heading), s)
    y = -0.1 + np.trapezoid(np.sin(heading), s)
    end = piece.end()
    assert end[0] == pytest.approx(x, abs=1e-10)
    assert end[1] == pytest.approx(y, abs=1e-10)
    assert end[2] == pytest.approx(heading[-1], abs=1e-14)


def test_right_angle_corner_has_the_known_length_and_curvature_profile():
    lc = 1.0 / (SHARPNESS * RADIUS)
    x_m, p, tau = clothoid_corner_shape(RADIUS, lc)
    grown = RADIUS + p
    # Start and goal on the tangents of the grown circle, so both lines stay axis-aligned.
    start, goal = (-1.0, -grown), (grown, 1.0)
    route = smooth_corners(_path(start, goal, [((0.0, 0.0), RADIUS, math.pi / 2)]), SHARPNESS)
    assert route is not None
    expected = 2.0 * (1.0 - x_m) + lc + RADIUS * math.pi / 2
    assert route.length_m == pytest.approx(expected, abs=1e-12)
    kinds = [(round(pc.curvature0_1pm, 9), round(pc.curvature1_1pm, 9)) for pc in route.pieces]
    k = 1.0 / RADIUS
    assert kinds == [(0.0, 0.0), (0.0, k), (k, k), (k, 0.0), (0.0, 0.0)]
    lengths = [pc.length_m for pc in route.pieces]
    np.testing.assert_allclose(
        lengths, [1.0 - x_m, lc, RADIUS * (math.pi / 2 - 2 * tau), lc, 1.0 - x_m], atol=1e-12
    )
    # Curvature: 0, a linear ramp of slope SHARPNESS, 1/R, the ramp down, 0.
    s0 = 1.0 - x_m
    np.testing.assert_allclose(_profile(route, [0.5, s0 + lc / 2, s0 + lc + 0.05]),
                               [0.0, 0.5 * k, k], atol=1e-12)  # fmt: skip
    end_pts, end_heading, _ = route.sample([route.length_m])
    np.testing.assert_allclose(end_pts[0], goal, atol=1e-12)
    assert end_heading[0] == pytest.approx(math.pi / 2, abs=1e-12)
    # Clearance: never inside the disc (Tait-Kneser), touching it along the arc.
    _, pts = route.dense(0.0005)
    dist = np.hypot(pts[:, 0], pts[:, 1])
    assert dist.min() >= RADIUS - 1e-12
    assert dist.min() == pytest.approx(RADIUS, abs=1e-9)
    # Continuous curvature: no jump bigger than the sharpness allows on 1 mm samples.
    s = np.linspace(0.0, route.length_m, math.ceil(route.length_m / 0.001) + 1)
    jumps = np.abs(np.diff(_profile(route, s)))
    assert jumps.max() <= SHARPNESS * (s[1] - s[0]) * (1 + 1e-9)


def test_s_bend_between_two_circles_has_the_known_length_and_curvature_profile():
    lc = 1.0 / (SHARPNESS * RADIUS)
    x_m, p, _ = clothoid_corner_shape(RADIUS, lc)
    rho, phi, half = RADIUS + p, math.pi / 3, 0.3
    # Left turn by phi around A, the inner tangent (2 * half long, through Q), right turn by
    # phi around B; the configuration is point-symmetric about Q.
    a = np.array([0.0, rho])
    q = (
        a
        + half * np.array([math.cos(phi), math.sin(phi)])
        - rho * np.array([-math.sin(phi), math.cos(phi)])
    )
    b = 2 * q - a
    start, goal = (-1.0, 0.0), (2 * q[0] + 1.0, 2 * q[1])
    route = smooth_corners(_path(start, goal, [(a, RADIUS, phi), (b, RADIUS, -phi)]), SHARPNESS)
    assert route is not None
    expected = 2.0 + 2 * half - 4 * x_m + 2 * lc + 2 * RADIUS * phi
    assert route.length_m == pytest.approx(expected, abs=1e-12)
    k = 1.0 / RADIUS
    signs = [(round(pc.curvature0_1pm, 9), round(pc.curvature1_1pm, 9)) for pc in route.pieces]
    assert signs == [(0, 0), (0, k), (k, k), (k, 0), (0, 0), (0, -k), (-k, -k), (-k, 0), (0, 0)]
    # The inflection point is Q, the straight between the corners is 2 (half - x_M) long.
    assert route.pieces[4].length_m == pytest.approx(2 * (half - x_m), abs=1e-12)
    mid = route.pieces[4].evaluate(route.pieces[4].length_m / 2)[0]
    np.testing.assert_allclose(mid, q, atol=1e-12)
    end_pts, end_heading, _ = route.sample([route.length_m])
    np.testing.assert_allclose(end_pts[0], goal, atol=1e-12)
    assert end_heading[0] == pytest.approx(0.0, abs=1e-12)
    _, pts = route.dense(0.0005)
    for centre in (a, b):
        assert np.hypot(*(pts - centre).T).min() >= RADIUS - 1e-12


def test_route_samples_are_each_pieces_own_evaluation_bit_for_bit():
    # SmoothRoute.sample evaluates all pieces in one array pass; it must give the numbers each
    # piece's evaluate gives (lines, arcs, clothoids both ways, every piece boundary).
    case = grid_maze(np.random.default_rng(0))
    optimum = tangent_path(case.world, case.start_xy, case.goal_xy, DEFAULT_MARGIN)
    route = smooth_corners(optimum, 187.5, 0.01)
    assert route is not None
    kinds = {(p.sharpness_1pm2 != 0.0, p.curvature0_1pm != 0.0) for p in route.pieces}
    assert kinds >= {(False, False), (False, True), (True, False), (True, True)}
    starts = np.concatenate([[0.0], np.cumsum([p.length_m for p in route.pieces])])
    s = np.sort(np.concatenate([np.linspace(0.0, route.length_m, 5001), starts]))
    pts, heading, kappa = route.sample(s)
    which = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(route.pieces) - 1)
    for i, piece in enumerate(route.pieces):
        sel = which == i
        own = piece.evaluate(s[sel] - starts[i])
        for got, expected in zip((pts[sel], heading[sel], kappa[sel]), own, strict=True):
            np.testing.assert_array_equal(got, expected)


def test_a_small_turn_becomes_a_clothoid_pair_peaking_at_sqrt_c_turn():
    turn = 0.1  # rad: too little for two clothoids up to 1/R and an arc
    # A left turn under a disc on the left: the line from start to goal cuts the disc a little.
    route = smooth_corners(_path((-1.0, -0.15), (1.0, -0.15), [((0.0, 0.0), RADIUS, turn)]), 100.0)
    assert route is not None
    turned = float(route.sample([route.length_m])[1][0] - route.sample([0.0])[1][0])
    kappa = _profile(route, np.linspace(0.0, route.length_m, 20001))
    assert np.abs(kappa).max() == pytest.approx(math.sqrt(100.0 * turned), rel=1e-3)
    assert 1.0 / np.abs(kappa).max() > RADIUS
    assert not any(pc.length_m > 0 and pc.sharpness_1pm2 == 0 and pc.curvature0_1pm != 0
                   for pc in route.pieces)  # fmt: skip
    _, pts = route.dense(0.0005)
    assert np.hypot(*pts.T).min() >= RADIUS - 1e-12


def test_same_way_corners_too_close_merge_into_one_around_both_discs():
    # Up around the two top corners of a thin wall (0.1 m apart, right turns): transitions of
    # 0.28 m each (sharpness 30 1/m^2 up to 1/0.12 m) cannot fit on the 0.1 m between.
    discs = [((0.0, 0.0), 0.12, -math.pi / 2), ((0.1, 0.0), 0.12, -math.pi / 2)]
    route = smooth_corners(_path((-0.5, -0.6), (0.6, -0.6), discs), 30.0)
    assert route is not None
    _, pts = route.dense(0.0005)
    for centre, radius, _ in discs:
        assert np.hypot(*(pts - centre).T).min() >= radius - 1e-12
    ramps = [pc.sharpness_1pm2 for pc in route.pieces if pc.sharpness_1pm2]
    assert len(ramps) == 2 and max(abs(r) for r in ramps) == pytest.approx(30.0)


def test_sharpness_must_be_positive():
    with pytest.raises(ValueError, match="sharpness_1pm2"):
        smooth_corners(_path((0, 0), (1, 0), []), 0.0)


def test_fitted_spline_follows_the_route_to_micrometres():
    lc = 1.0 / (SHARPNESS * RADIUS)
    _, p, _ = clothoid_corner_shape(RADIUS, lc)
    route = smooth_corners(
        _path((-1.0, -RADIUS - p), (RADIUS + p, 1.0), [((0.0, 0.0), RADIUS, math.pi / 2)]),
        SHARPNESS,
    )
    cp = fit_spline_control_points(route, 0.01)
    np.testing.assert_array_equal(cp[0], route.sample([0.0])[0][0])
    from planners.bspline import clamped_cubic

    spline = clamped_cubic(cp)
    u = np.linspace(0.0, 1.0, 4001)
    err = np.hypot(*(spline(u) - route.sample(u * route.length_m)[0]).T)
    assert err.max() < 5e-6


MAPS = [random_clutter(np.random.default_rng(1)), grid_maze(np.random.default_rng(0)),
        paper_like_maze()]  # fmt: skip


@pytest.mark.parametrize("case", MAPS, ids=["clutter", "maze", "paper-like"])
def test_default_route_is_smooth_short_and_clear(case):
    params = PlannerParams()
    result = plan(case.world, case.start_xy, case.goal_xy, params, np.random.default_rng(0))
    assert result.method == "smoothed"
    spline = result.spline()
    u, pts = dense_samples(spline, 0.001)
    clearance = case.world.clearance(pts).min()
    assert clearance >= params.margin_m - 1e-9
    # Within 1 % of the shortest path at the clearance the route keeps (the margin plus the
    # hug's slack, as for the unsmoothed route), and within 5 % of the one at the bare margin.
    assert result.ratio <= 1.05
    assert result.length_m <= 1.01 * _optimum_at(case, clearance)
    sharp = np.abs(curvature_derivative(spline, u))
    assert sharp.max() <= params.sharpness_1pm2
    assert result.max_sharpness_1pm2 == pytest.approx(sharp.max())
    # No curvature jump above the bound's worth over 1 mm of arc (samples at most 1 mm apart).
    kappa = curvature(spline, u)
    steps = np.hypot(*np.diff(pts, axis=0).T)
    assert np.all(np.abs(np.diff(kappa)) <= params.sharpness_1pm2 * steps * 1.05 + 1e-9)


def _optimum_at(case, clearance_m: float) -> float:
    return tangent_path(case.world, case.start_xy, case.goal_xy, clearance_m).length_m


def test_the_smoothed_route_keeps_the_clearance_of_the_unsmoothed_one():
    # Switching smoothing on changes the curvature, not the clearance: both routes keep the
    # margin plus (up to the hug spline's cut) the same slack, and nearly the same length.
    case = MAPS[1]
    smooth = plan(case.world, case.start_xy, case.goal_xy, PlannerParams(),
                  np.random.default_rng(0))  # fmt: skip
    rough = plan(case.world, case.start_xy, case.goal_xy, PlannerParams(sharpness_1pm2=None),
                 np.random.default_rng(0))  # fmt: skip
    slack = PlannerParams().hug_slack_m
    margin = PlannerParams().margin_m
    assert smooth.method == "smoothed" and rough.method == "visibility"
    assert smooth.min_clearance_m >= rough.min_clearance_m - 1e-9
    assert smooth.min_clearance_m == pytest.approx(margin + slack, abs=1e-4)
    assert smooth.length_m == pytest.approx(rough.length_m, rel=2e-3)


def test_the_paper_route_and_the_unsmoothed_option_are_what_they_were():
    case = MAPS[1]
    paper = plan(case.world, case.start_xy, case.goal_xy, PlannerParams(shortcut=False),
                 np.random.default_rng(0))  # fmt: skip
    rough = plan(case.world, case.start_xy, case.goal_xy, PlannerParams(sharpness_1pm2=None),
                 np.random.default_rng(0))  # fmt: skip
    assert paper.method == "paper"
    assert rough.method == "visibility"
    # Without smoothing the hug's curvature ramps within a few centimetres: sharper by far.
    assert rough.max_sharpness_1pm2 > 3 * PlannerParams().sharpness_1pm2


def test_sharpness_option_is_validated():
    for bad in (0.0, -1.0, math.inf, "150", True):
        with pytest.raises(ValueError, match="sharpness_1pm2"):
            PlannerParams(sharpness_1pm2=bad)


def test_a_wall_end_route_is_smoothed_at_the_default_sharpness():
    # A 0.1 m thick wall whose end the route wraps (two corners 0.1 m apart, same way).
    world = WorldMap(3.0, 3.0, (Box(1.0, 0.0, 1.1, 2.0, "wall"),))
    result = plan(world, (0.5, 0.5), (1.6, 0.5), PlannerParams(), np.random.default_rng(0))
    assert result.method == "smoothed"
    optimum = tangent_path(world, (0.5, 0.5), (1.6, 0.5), result.min_clearance_m).length_m
    assert result.length_m <= 1.01 * optimum
    assert result.max_sharpness_1pm2 <= PlannerParams().sharpness_1pm2
