"""Reference trajectory: arc-length parametrisation, speed profile, time law, queries."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from planners.bspline import breakpoints, curvature, curvature_derivative, speed
from planners.trajectory import ReferenceTrajectory, TrajectorySample

# An S-shaped path with tight and gentle bends (m).
S_CURVE = np.array(
    [[0.2, 0.2], [0.8, 0.2], [1.2, 0.3], [1.4, 0.7], [1.2, 1.1], [0.8, 1.3], [0.8, 1.7],
     [1.3, 1.9], [2.0, 1.9], [2.6, 1.6]]
)  # fmt: skip


@pytest.fixture(scope="module")
def traj() -> ReferenceTrajectory:
    return ReferenceTrajectory.from_control_points(S_CURVE, speed_mps=0.3, max_accel_mps2=0.4,
                                                   max_yaw_rate_radps=1.0)  # fmt: skip


def test_sample_fields_are_exactly_the_documented_ones():
    names = [f.name for f in dataclasses.fields(TrajectorySample)]
    assert names == ["t_s", "s_m", "x_m", "y_m", "heading_rad", "v_mps", "w_radps", "dv_mps2",
                     "dw_radps2", "curvature_1pm"]  # fmt: skip


def _arc_between(spline, u0: float, u1: float) -> float:
    knots = breakpoints(spline)
    inner = knots[(knots > u0) & (knots < u1)]
    val, _ = quad(lambda u: float(speed(spline, u)), u0, u1, points=inner if len(inner) else None,
                  epsabs=1e-14, epsrel=1e-13, limit=200)  # fmt: skip
    return val


def test_arc_length_sampling_has_uniform_spacing(traj):
    s = np.linspace(0.0, traj.length_m, 41)
    u = traj.parameter_at_arclength(s)
    gaps = [_arc_between(traj.spline, u[i], u[i + 1]) for i in range(len(u) - 1)]
    np.testing.assert_allclose(gaps, s[1] - s[0], rtol=1e-6)
    assert sum(gaps) == pytest.approx(traj.length_m, rel=1e-9)


def test_polyline_evenly_spaced_with_ends(traj):
    poly = traj.polyline(0.01)
    np.testing.assert_allclose(poly[0], S_CURVE[0], atol=1e-12)
    np.testing.assert_allclose(poly[-1], S_CURVE[-1], atol=1e-9)
    gaps = np.hypot(*np.diff(poly, axis=0).T)
    assert gaps.max() <= 0.01
    assert gaps.min() >= 0.0099


def test_speed_profile_starts_and_ends_at_rest_and_respects_bounds(traj):
    assert traj.sample(0.0).v_mps == 0.0
    assert traj.sample(traj.duration_s).v_mps == pytest.approx(0.0, abs=1e-9)
    t = np.linspace(0.0, traj.duration_s, 4001)
    samples = [traj.sample(x) for x in t]
    v = np.array([p.v_mps for p in samples])
    w = np.array([p.w_radps for p in samples])
    dv = np.array([p.dv_mps2 for p in samples])
    assert v.max() <= 0.3 + 1e-12
    assert v.max() > 0.29  # it does reach cruise speed somewhere
    assert np.abs(dv).max() <= 0.4 + 1e-9
    assert np.abs(np.diff(v) / np.diff(t)).max() <= 0.4 * (1.0 + 1e-6)
    # The turning-rate limit is active on this path and is respected.
    kappa = np.array([abs(p.curvature_1pm) for p in samples])
    assert (0.3 * kappa).max() > 1.05
    assert np.abs(w).max() <= 1.0 * (1.0 + 2e-3)


def test_posture_and_rates_follow_the_spline(traj):
    for s in (0.0, 0.37, 1.1, traj.length_m * 0.8):
        p = traj.sample_at_arclength(s)
        u = traj.parameter_at_arclength(s)
        d1 = traj.spline(u, nu=1)
        np.testing.assert_allclose([p.x_m, p.y_m], traj.spline(u), atol=1e-12)
        assert p.heading_rad == pytest.approx(math.atan2(d1[1], d1[0]), abs=1e-12)  # eq. 8
        assert p.w_radps == pytest.approx(p.v_mps * p.curvature_1pm, abs=1e-12)  # eq. 7
        assert p.s_m == pytest.approx(s)


def test_scalar_samples_agree_with_the_vectorised_spline_everywhere(traj):
    # Samples are evaluated one at a time by a plain-Python path; it must agree with scipy's
    # vectorised spline at random arc lengths, at every knot span boundary and at both ends.
    knots_s = [float(traj.nearest_arclength(traj.spline(u))) for u in breakpoints(traj.spline)]
    rng = np.random.default_rng(7)
    for s in [0.0, traj.length_m, *knots_s, *rng.uniform(0.0, traj.length_m, 200)]:
        p = traj.sample_at_arclength(s)
        u = traj.parameter_at_arclength(np.array([s]))
        np.testing.assert_allclose([p.x_m, p.y_m], traj.spline(u)[0], atol=1e-12)
        np.testing.assert_allclose(traj.positions_at_arclength(s), traj.spline(u)[0], atol=1e-12)
        assert p.curvature_1pm == pytest.approx(curvature(traj.spline, u)[0], abs=1e-9)
        dkappa = curvature_derivative(traj.spline, u)[0]
        assert p.dw_radps2 == pytest.approx(p.dv_mps2 * p.curvature_1pm + p.v_mps**2 * dkappa,
                                            abs=1e-9)  # fmt: skip


def test_time_derivatives_match_finite_differences(traj):
    h = 1e-5
    rng = np.random.default_rng(0)
    for t in rng.uniform(0.5, traj.duration_s - 0.5, size=30):
        a, m, b = traj.sample(t - h), traj.sample(t), traj.sample(t + h)
        dv_fd = (b.v_mps - a.v_mps) / (2 * h)
        dw_fd = (b.w_radps - a.w_radps) / (2 * h)
        if abs(b.dv_mps2 - a.dv_mps2) > 1e-12:
            continue  # straddles a change of the piecewise-constant acceleration
        assert m.dv_mps2 == pytest.approx(dv_fd, abs=1e-6)
        assert m.dw_radps2 == pytest.approx(dw_fd, rel=1e-4, abs=1e-5)
        ds_fd = (b.s_m - a.s_m) / (2 * h)
        assert m.v_mps == pytest.approx(ds_fd, rel=1e-6, abs=1e-9)


def test_time_law_is_consistent_both_ways(traj):
    for t in np.linspace(0.0, traj.duration_s, 17):
        p = traj.sample(t)
        assert traj.time_at_arclength(p.s_m) == pytest.approx(t, abs=1e-7)
        q = traj.sample_at_arclength(p.s_m)
        assert q.v_mps == pytest.approx(p.v_mps, abs=1e-9)
        assert q.t_s == pytest.approx(t, abs=1e-7)


def test_before_start_and_after_goal(traj):
    before = traj.sample(-1.0)
    assert (before.x_m, before.y_m) == pytest.approx(tuple(S_CURVE[0]), abs=1e-12)
    assert before.v_mps == before.w_radps == before.dv_mps2 == before.dw_radps2 == 0.0
    after = traj.sample(traj.duration_s + 5.0)
    assert (after.x_m, after.y_m) == pytest.approx(tuple(S_CURVE[-1]), abs=1e-9)
    assert after.v_mps == after.w_radps == after.dv_mps2 == after.dw_radps2 == 0.0
    assert after.s_m == traj.length_m


def test_straight_line_trapezoid_duration():
    cp = np.column_stack([np.linspace(0.0, 2.0, 6), np.zeros(6)])
    traj = ReferenceTrajectory.from_control_points(cp, speed_mps=0.2, max_accel_mps2=0.5)
    assert traj.length_m == pytest.approx(2.0, rel=1e-12)
    # Ramp up and down at 0.5 m/s^2 (0.04 m each), cruise at 0.2 m/s in between.
    assert traj.duration_s == pytest.approx(2.0 / 0.2 + 0.2 / 0.5, rel=1e-9)
    assert traj.sample(traj.duration_s / 2).v_mps == pytest.approx(0.2)


def test_nearest_arclength(traj):
    for s in (0.0, 0.3, 1.0, 1.7, traj.length_m):
        p = traj.sample_at_arclength(s)
        assert traj.nearest_arclength((p.x_m, p.y_m)) == pytest.approx(s, abs=1e-6)
    # Off the path, along the normal: still the foot point.
    s0 = 0.9
    p = traj.sample_at_arclength(s0)
    normal = np.array([-math.sin(p.heading_rad), math.cos(p.heading_rad)])
    q = np.array([p.x_m, p.y_m]) + 0.01 * normal
    assert traj.nearest_arclength(q) == pytest.approx(s0, abs=1e-5)
    # Searching forward only: the point at s=0.3 queried from 0.5 gives 0.5 or later.
    p03 = traj.sample_at_arclength(0.3)
    s_fwd = traj.nearest_arclength((p03.x_m, p03.y_m), s_from_m=0.5)
    assert s_fwd >= 0.5
    # A window bounds the search.
    end = traj.sample_at_arclength(traj.length_m)
    assert traj.nearest_arclength((end.x_m, end.y_m), s_from_m=0.2, window_m=0.4) <= 0.6 + 1e-12


def test_validation():
    with pytest.raises(ValueError, match="speed_mps"):
        ReferenceTrajectory.from_control_points(S_CURVE, speed_mps=0.0)
    with pytest.raises(ValueError, match="max_accel_mps2"):
        ReferenceTrajectory.from_control_points(S_CURVE, 0.1, max_accel_mps2=-1.0)
    with pytest.raises(ValueError, match="max_yaw_rate_radps"):
        ReferenceTrajectory.from_control_points(S_CURVE, 0.1, max_yaw_rate_radps=math.inf)
    with pytest.raises(ValueError, match="samples_per_m"):
        ReferenceTrajectory.from_control_points(S_CURVE, 0.1, samples_per_m=2)
    with pytest.raises(ValueError, match="N >= 4"):
        ReferenceTrajectory.from_control_points(S_CURVE[:3], 0.1)
    with pytest.raises(ValueError, match="cusp"):
        ReferenceTrajectory.from_control_points([[0, 0], [0, 0], [1, 0], [2, 0]], 0.1)


HALF_TRACK = 0.0527  # m, half the Khepera IV wheel base used below


def _wheel_accelerations(tr: ReferenceTrajectory, dt: float = 0.001) -> np.ndarray:
    """Finite-difference accelerations (m/s^2) of the two wheel speeds v -+ (b/2) w."""
    t = np.arange(0.0, tr.duration_s, dt)
    samples = [tr.sample(float(x)) for x in t]
    wheels = np.array([(s.v_mps - HALF_TRACK * s.w_radps, s.v_mps + HALF_TRACK * s.w_radps)
                       for s in samples])  # fmt: skip
    return np.diff(wheels, axis=0) / dt


@pytest.mark.parametrize("bound", [0.25, 0.1])
def test_wheel_acceleration_bound_holds_along_the_whole_reference(bound):
    # The S-curve's curvature changes fast enough that at 0.3 m/s the wheel bound binds.
    kw = dict(speed_mps=0.3, max_accel_mps2=0.4, max_yaw_rate_radps=3.0)
    free = ReferenceTrajectory.from_control_points(S_CURVE, **kw)
    tied = ReferenceTrajectory.from_control_points(
        S_CURVE, **kw, max_wheel_accel_mps2=bound, wheel_base_m=2 * HALF_TRACK
    )
    assert np.abs(_wheel_accelerations(free)).max() > 1.5 * bound  # the bound does something
    acc = np.abs(_wheel_accelerations(tied))
    assert acc.max() <= bound * 1.02  # finite differences over 1 ms
    assert tied.duration_s > free.duration_s
    assert tied.length_m == free.length_m


def test_wheel_bound_needs_the_wheel_base():
    with pytest.raises(ValueError, match="given together"):
        ReferenceTrajectory.from_control_points(S_CURVE, 0.2, max_wheel_accel_mps2=0.3)
    with pytest.raises(ValueError, match="max_wheel_accel_mps2"):
        ReferenceTrajectory.from_control_points(
            S_CURVE, 0.2, max_wheel_accel_mps2=-1.0, wheel_base_m=0.1
        )


def test_nearest_arclength_is_the_closest_point_to_a_micrometre(traj):
    """Anywhere in the arena, the answer is at least as close as every point of a 0.1 mm
    sampling of the path (to 1e-12 m^2), and a step of 1 um either way gets no closer: the
    bounded refinement after the table search converges on the minimum."""
    rng = np.random.default_rng(7)
    fine = np.linspace(0.0, traj.length_m, int(traj.length_m / 1e-4) + 1)
    dense = traj.positions_at_arclength(fine)
    for _ in range(100):
        q = rng.uniform((0.0, 0.0), (2.8, 2.1))
        s = traj.nearest_arclength(q)

        def d2(u, q=q):
            return float(((traj.positions_at_arclength(np.array([u]))[0] - q) ** 2).sum())

        assert d2(s) <= float(((dense - q) ** 2).sum(axis=1).min()) + 1e-12
        for u in (s - 1e-6, s + 1e-6):
            if 0.0 <= u <= traj.length_m:
                assert d2(s) <= d2(u) + 1e-15
