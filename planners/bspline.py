"""Clamped cubic B-splines in the plane (built on ``scipy.interpolate.BSpline``).

Why a B-spline and not the paper's eq. 4: eq. 4 is the cubic Bernstein (Bezier) basis, which
joins segments only C0 unless the control points are constrained; a clamped cubic B-spline is C2
everywhere by construction (continuous curvature, which the paper asks of "order three") with
local control, and it passes through its first and last control points.

Curves are parametrised by ``u`` in [0, 1] (dimensionless) with uniform interior knots; positions
are metres in the world frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline

__all__ = [
    "arc_length",
    "clamped_cubic",
    "curvature",
    "curvature_derivative",
    "dense_samples",
    "derivatives",
    "span_lengths",
    "speed",
]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)


def clamped_cubic(control_points: ArrayLike) -> BSpline:
    """A clamped cubic B-spline through the first and last of ``control_points``.

    Args:
        control_points: (N, 2) array, N >= 4, metres.

    Returns:
        ``scipy.interpolate.BSpline`` with knots ``[0]*4 + uniform interior + [1]*4`` on [0, 1].
    """
    cp = np.asarray(control_points, dtype=np.float64)
    if cp.ndim != 2 or cp.shape[1] != 2:
        raise ValueError(f"control_points must have shape (N, 2), got {cp.shape}")
    n = len(cp)
    if n < 4:
        raise ValueError(f"control_points needs N >= 4 points for a cubic, got {n}")
    if not np.all(np.isfinite(cp)):
        raise ValueError("control_points must be finite")
    interior = np.arange(1, n - 3, dtype=np.float64) / (n - 3)
    knots = np.concatenate([np.zeros(4), interior, np.ones(4)])
    return BSpline(knots, cp, 3, extrapolate=False)


def breakpoints(spline: BSpline) -> NDArray[np.float64]:
    """The distinct knots of ``spline`` (span boundaries), increasing."""
    k = spline.k
    return np.unique(spline.t[k : len(spline.t) - k])


def derivatives(spline: BSpline, u: ArrayLike, order: int = 2) -> list[NDArray[np.float64]]:
    """``[P(u), P'(u), ..., P^(order)(u)]``, each of shape (..., 2) (derivatives w.r.t. u)."""
    uu = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    return [spline(uu, nu=i) for i in range(order + 1)]


def speed(spline: BSpline, u: ArrayLike) -> NDArray[np.float64]:
    """Parametric speed ``|P'(u)|`` (m per unit of u)."""
    d1 = spline(np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0), nu=1)
    return np.hypot(d1[..., 0], d1[..., 1])


def curvature(spline: BSpline, u: ArrayLike) -> NDArray[np.float64]:
    """Signed curvature (1/m, positive turning left): ``(x'y'' - y'x'') / |P'|^3``."""
    _, d1, d2 = derivatives(spline, u, 2)
    num = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    return num / np.hypot(d1[..., 0], d1[..., 1]) ** 3


def curvature_derivative(spline: BSpline, u: ArrayLike) -> NDArray[np.float64]:
    """Derivative of the signed curvature with respect to arc length, dkappa/ds (1/m^2)."""
    uu = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    d1, d2, d3 = (spline(uu, nu=i) for i in (1, 2, 3))  # as derivatives() has them, without P
    sp2 = d1[..., 0] ** 2 + d1[..., 1] ** 2
    sp = np.sqrt(sp2)
    cross12 = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    cross13 = d1[..., 0] * d3[..., 1] - d1[..., 1] * d3[..., 0]
    dot12 = d1[..., 0] * d2[..., 0] + d1[..., 1] * d2[..., 1]
    dk_du = cross13 / sp**3 - 3.0 * cross12 * dot12 / sp**5
    return dk_du / sp


def interval_lengths(spline: BSpline, u: ArrayLike) -> NDArray[np.float64]:
    """Arc length (m) of the curve between consecutive parameters ``u[i]`` and ``u[i+1]``.

    12-point Gauss-Legendre on each interval; intervals should not straddle a knot for full
    accuracy (the integrand is smooth inside a span).
    """
    uu = np.asarray(u, dtype=np.float64)
    a, b = uu[:-1], uu[1:]
    half = 0.5 * (b - a)
    nodes = (0.5 * (a + b))[:, None] + half[:, None] * _GL_X[None, :]
    return half * (speed(spline, nodes) @ _GL_W)


def span_grid(breaks: ArrayLike, counts: ArrayLike) -> NDArray[np.float64]:
    """Span ``i`` of ``breaks`` cut into ``counts[i]`` equal pieces: the cut points, the last
    break included; the same values as concatenating ``np.linspace(b[i], b[i+1], n + 1)[:-1]``
    (computed the same way, ``k * step + start``), without a Python loop over the spans."""
    br = np.asarray(breaks, dtype=np.float64)
    n = np.asarray(counts, dtype=np.intp)
    step = (br[1:] - br[:-1]) / n
    k = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)).astype(np.float64)
    return np.concatenate([k * np.repeat(step, n) + np.repeat(br[:-1], n), br[-1:]])


def span_lengths(spline: BSpline, subdivisions: int = 4) -> NDArray[np.float64]:
    """Arc length (m) of each knot span, each span split into ``subdivisions`` pieces."""
    br = breakpoints(spline)
    grid = span_grid(br, np.full(len(br) - 1, subdivisions))
    pieces = interval_lengths(spline, grid)
    return pieces.reshape(len(br) - 1, subdivisions).sum(axis=1)


def arc_length(spline: BSpline) -> float:
    """Total arc length (m) of the curve over u in [0, 1]."""
    return float(span_lengths(spline).sum())


def dense_samples(
    spline: BSpline, step_m: float = 0.001
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Parameters and points along the curve with no chord longer than ``step_m`` (m).

    Returns:
        ``(u, points)`` with shapes (M,) and (M, 2); first and last points are the curve's ends.
    """
    if not step_m > 0.0:
        raise ValueError(f"step_m must be > 0 m, got {step_m}")
    br = breakpoints(spline)
    lengths = span_lengths(spline, subdivisions=2)
    factor = 1.25
    for _ in range(8):
        counts = np.maximum(np.ceil(factor * lengths / step_m).astype(np.intp), 1)
        u = span_grid(br, counts)
        pts = spline(u)
        chord = np.hypot(*np.diff(pts, axis=0).T)
        if chord.max(initial=0.0) <= step_m:
            return u, pts
        factor *= 2.0
    raise RuntimeError("could not sample the spline densely enough")  # pragma: no cover
