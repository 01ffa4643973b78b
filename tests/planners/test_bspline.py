"""Clamped cubic B-spline utilities: interpolation, continuity, curvature, length."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import PPoly

from planners.bspline import (
    arc_length,
    breakpoints,
    clamped_cubic,
    curvature,
    curvature_derivative,
    dense_samples,
    speed,
)


def _random_polygon(seed: int, n: int = 9) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-1.0, 1.0, size=(n, 2)) + np.array([1.0, 0.0]), axis=0)


def test_interpolates_first_and_last_control_points():
    cp = _random_polygon(0)
    spline = clamped_cubic(cp)
    np.testing.assert_allclose(spline(0.0), cp[0], atol=1e-14)
    np.testing.assert_allclose(spline(1.0), cp[-1], atol=1e-14)
    # Clamped: the end tangents point along the first and last control-polygon legs.
    d0, d1 = spline(0.0, nu=1), spline(1.0, nu=1)
    leg0, leg1 = cp[1] - cp[0], cp[-1] - cp[-2]
    assert abs(d0[0] * leg0[1] - d0[1] * leg0[0]) < 1e-9 * np.linalg.norm(d0) * np.linalg.norm(leg0)
    assert abs(d1[0] * leg1[1] - d1[1] * leg1[0]) < 1e-9 * np.linalg.norm(d1) * np.linalg.norm(leg1)


def test_uniform_interior_knots():
    spline = clamped_cubic(_random_polygon(1, n=8))
    np.testing.assert_allclose(breakpoints(spline), np.linspace(0.0, 1.0, 6), atol=1e-15)


@pytest.mark.parametrize("seed", range(4))
def test_first_and_second_derivatives_continuous_at_every_knot(seed):
    spline = clamped_cubic(_random_polygon(seed, n=12))
    br = breakpoints(spline)
    for dim in range(2):
        pp = PPoly.from_spline((spline.t, spline.c[:, dim], spline.k))
        # Each polynomial piece evaluated at its own ends: left and right limits at a knot.
        x = pp.x
        for i in range(1, len(x) - 1):
            if x[i] == x[i - 1] or x[i] == x[i + 1] or not (0.0 < x[i] < 1.0):
                continue
            h_left = x[i] - x[i - 1]
            for nu in (0, 1, 2):
                coeffs_l = pp.c[:, i - 1]
                coeffs_r = pp.c[:, i]
                poly_l = np.polyder(np.poly1d(coeffs_l), nu)
                poly_r = np.polyder(np.poly1d(coeffs_r), nu)
                left, right = poly_l(h_left), poly_r(0.0)
                scale = max(abs(left), abs(right), 1e-300)
                assert abs(left - right) <= 1e-9 * scale + 1e-12
        assert np.isin(br[1:-1], x).all()
    # The third derivative does jump somewhere (the test can fail: pieces differ).
    jumps = np.abs(spline(br[1:-1] + 1e-9, nu=3) - spline(br[1:-1] - 1e-9, nu=3))
    assert jumps.max() > 1e-6


def test_collinear_control_polygon_has_zero_curvature():
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0.0, 3.0, size=10))
    t[0], t[-1] = 0.0, 3.0
    direction = np.array([0.6, -0.8])
    cp = np.array([0.2, 1.0]) + t[:, None] * direction
    spline = clamped_cubic(cp)
    u = np.linspace(0.0, 1.0, 501)
    assert np.max(np.abs(curvature(spline, u))) < 1e-9
    assert np.max(np.abs(curvature_derivative(spline, u))) < 1e-6
    assert arc_length(spline) == pytest.approx(3.0, rel=1e-12)


def test_arc_length_matches_quadrature_and_scales_linearly():
    cp = _random_polygon(7)
    spline = clamped_cubic(cp)
    ref, _ = quad(lambda u: float(speed(spline, u)), 0.0, 1.0, points=breakpoints(spline)[1:-1],
                  limit=200, epsabs=1e-13, epsrel=1e-13)  # fmt: skip
    assert arc_length(spline) == pytest.approx(ref, rel=1e-10)
    assert arc_length(clamped_cubic(3.0 * cp)) == pytest.approx(3.0 * ref, rel=1e-10)


def test_curvature_of_a_circle_like_spline_sign_and_size():
    th = np.linspace(0.0, 1.5 * np.pi, 40)
    cp = 2.0 * np.column_stack([np.cos(th), np.sin(th)])
    spline = clamped_cubic(cp)
    k = curvature(spline, np.linspace(0.3, 0.7, 50))
    # Counter-clockwise turn: positive, close to 1 / 2 m away from the clamped ends; a cubic
    # B-spline of points on a circle runs slightly inside it, so a little above 0.5.
    assert np.all(k > 0.5)
    assert np.all(k < 0.5 * 1.005)
    k_cw = curvature(clamped_cubic(cp[::-1]), np.linspace(0.3, 0.7, 50))
    assert np.all(k_cw < 0.0)


def test_dense_samples_step_bound():
    spline = clamped_cubic(_random_polygon(2))
    u, pts = dense_samples(spline, 0.001)
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= 0.001
    assert u[0] == 0.0 and u[-1] == 1.0
    assert np.all(np.diff(u) > 0.0)


def test_validation():
    with pytest.raises(ValueError, match="N >= 4"):
        clamped_cubic(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="shape"):
        clamped_cubic(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="finite"):
        clamped_cubic(np.array([[0, 0], [1, 1], [np.nan, 2], [3, 3]]))
