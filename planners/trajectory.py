"""Reference trajectory from stored B-spline control points (the paper's off-line output).

The clamped cubic B-spline of the control points is re-parametrised by arc length ``s`` (m). A
speed profile ``v(s)`` starts at 0, rises to ``speed_mps`` with acceleration at most
``max_accel_mps2``, is lowered wherever ``|curvature| * v`` would exceed ``max_yaw_rate_radps``,
and comes back to 0 at the goal (forward and backward passes). With ``max_wheel_accel_mps2``
and ``wheel_base_m`` given, each wheel's acceleration ``dv/dt (1 -+ b kappa / 2) -+ (b / 2) v^2
dkappa/ds`` is bounded too: the speed is capped where the curvature changes fast (sharpness) and
the passes' acceleration is lowered where the curvature is high. Between grid points the
acceleration is constant, so ``v^2`` is linear in ``s`` and the time law ``t(s)`` is exact for
that profile. A sample gives the reference posture ``(x_r, y_r, a_r)`` with
``a_r = atan2(y', x')`` (eq. 8), ``v_r``, ``w_r = v_r * curvature`` (eq. 7) and the time
derivatives ``v_r'`` and ``w_r'`` the sliding-mode law needs. World frame, SI units.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline, CubicHermiteSpline

from planners import validation
from planners.bspline import (
    breakpoints,
    clamped_cubic,
    curvature_derivative,
    derivatives,
    interval_lengths,
    span_grid,
    speed,
)

__all__ = ["ReferenceTrajectory", "TrajectorySample"]


@dataclass(frozen=True)
class TrajectorySample:
    """The reference state at one instant (world frame, SI units).

    Attributes:
        t_s: time since the start (s).
        s_m: arc length from the start (m).
        x_m, y_m: position (m).
        heading_rad: tangent direction ``atan2(y', x')`` from +x, counter-clockwise (eq. 8).
        v_mps: linear speed (m/s).
        w_radps: angular speed ``v * curvature`` (rad/s, eq. 7).
        dv_mps2: dv/dt (m/s^2).
        dw_radps2: dw/dt (rad/s^2).
        curvature_1pm: signed curvature (1/m, positive turning left).
    """

    t_s: float
    s_m: float
    x_m: float
    y_m: float
    heading_rad: float
    v_mps: float
    w_radps: float
    dv_mps2: float
    dw_radps2: float
    curvature_1pm: float


def _positive(name: str, value: object, unit: str) -> float:
    return validation.finite(name, value, minimum=0, exclusive_minimum=True, unit=unit)


class _ScalarCubic:
    """A piecewise cubic evaluated one scalar at a time in plain Python.

    scipy's BSpline / PPoly calls cost some microseconds each for a single point, and the
    navigator samples the reference (7 evaluations) every control period; Horner's rule on
    the same piecewise-polynomial coefficients gives the same values (to rounding) far faster.
    """

    def __init__(self, curve, breaks: NDArray[np.float64]) -> None:
        """Takes the Taylor coefficients of ``curve`` (a scipy spline, called as
        ``curve(u, nu)``) at the left end of each interval between increasing ``breaks``."""
        x = np.asarray(breaks, dtype=np.float64)[:-1]
        taylor = [np.asarray(curve(x, nu=k)).reshape(len(x), -1) / math.factorial(k)
                  for k in range(3, -1, -1)]  # fmt: skip
        self._x = [float(v) for v in x]
        # Per interval: [(a, b, c, d) per output dimension] of a t^3 + b t^2 + c t + d.
        self._c = [
            [tuple(float(term[i, j]) for term in taylor) for j in range(taylor[0].shape[1])]
            for i in range(len(x))
        ]

    def _piece(self, u: float) -> tuple[list, float]:
        i = min(max(bisect.bisect_right(self._x, u) - 1, 0), len(self._x) - 1)
        return self._c[i], u - self._x[i]

    def value(self, u: float) -> list[float]:
        """The value in each output dimension at ``u``."""
        coeffs, t = self._piece(u)
        return [((a * t + b) * t + c) * t + d for a, b, c, d in coeffs]

    def scalar(self, u: float) -> float:
        """:meth:`value` of a one-dimensional curve, as a float (the same arithmetic)."""
        x = self._x
        i = min(max(bisect.bisect_right(x, u) - 1, 0), len(x) - 1)
        t = u - x[i]
        ((a, b, c, d),) = self._c[i]
        return ((a * t + b) * t + c) * t + d

    def point(self, u: float) -> tuple[float, float]:
        """:meth:`value` of a two-dimensional curve, as a pair (the same arithmetic)."""
        x = self._x
        i = min(max(bisect.bisect_right(x, u) - 1, 0), len(x) - 1)
        t = u - x[i]
        (a, b, c, d), (e, f, g, h) = self._c[i]
        return ((a * t + b) * t + c) * t + d, ((e * t + f) * t + g) * t + h

    def derivatives(self, u: float) -> list[tuple[float, float, float, float]]:
        """(value, first, second, third derivative) in each output dimension at ``u``."""
        coeffs, t = self._piece(u)
        return [
            (((a * t + b) * t + c) * t + d, (3.0 * a * t + 2.0 * b) * t + c, 6.0 * a * t + 2.0 * b,
             6.0 * a)
            for a, b, c, d in coeffs
        ]  # fmt: skip


@dataclass(frozen=True, eq=False)
class ReferenceTrajectory:
    """A time-parametrised reference along a clamped cubic B-spline.

    Build it with :meth:`from_control_points`. Attributes are validated on construction.

    Attributes:
        control_points: (N, 2) control points (m), N >= 4.
        speed_mps: cruise speed (m/s), > 0.
        max_accel_mps2: bound on |dv/dt| (m/s^2), > 0.
        max_yaw_rate_radps: bound on |w| = |v * curvature| (rad/s), > 0.
        samples_per_m: density of the arc-length and speed-profile tables (1/m), >= 10.
        max_wheel_accel_mps2: bound on each wheel's rim acceleration (m/s^2), > 0, or None
            (not bounded beyond ``max_accel_mps2``). Needs ``wheel_base_m``.
        wheel_base_m: distance between the wheels (m), > 0, or None.
    """

    control_points: NDArray[np.float64]
    speed_mps: float
    max_accel_mps2: float = 0.5
    max_yaw_rate_radps: float = 3.0
    samples_per_m: int = 200
    max_wheel_accel_mps2: float | None = None
    wheel_base_m: float | None = None
    _spline: BSpline = field(init=False, repr=False)
    _u_of_s: CubicHermiteSpline = field(init=False, repr=False)
    _s: NDArray[np.float64] = field(init=False, repr=False)
    _v: NDArray[np.float64] = field(init=False, repr=False)
    _a: NDArray[np.float64] = field(init=False, repr=False)
    _t: NDArray[np.float64] = field(init=False, repr=False)
    _xy: NDArray[np.float64] = field(init=False, repr=False)
    _fast_u: _ScalarCubic = field(init=False, repr=False)
    _fast_p: _ScalarCubic = field(init=False, repr=False)
    _tables: tuple[list[float], list[float], list[float], list[float], float] = field(
        init=False, repr=False
    )  # _s, _v, _a, _t as lists and the end of u(s)'s domain: the scalar paths' lookups

    @classmethod
    def from_control_points(
        cls,
        control_points: ArrayLike,
        speed_mps: float,
        max_accel_mps2: float = 0.5,
        max_yaw_rate_radps: float = 3.0,
        samples_per_m: int = 200,
        max_wheel_accel_mps2: float | None = None,
        wheel_base_m: float | None = None,
    ) -> ReferenceTrajectory:
        """Build the trajectory of the clamped cubic B-spline of ``control_points``.

        Args:
            control_points: (N, 2) array (m), N >= 4.
            speed_mps: cruise speed v_r (m/s).
            max_accel_mps2: acceleration bound (m/s^2).
            max_yaw_rate_radps: turning-rate bound (rad/s).
            samples_per_m: table density (samples per metre of path), >= 10.
            max_wheel_accel_mps2: bound on each wheel's acceleration (m/s^2), or None.
            wheel_base_m: distance between the wheels (m); needed with the wheel bound.

        Raises:
            ValueError: a parameter is out of range, or the curve has a zero-speed point (cusp).
        """
        return cls(
            np.asarray(control_points, dtype=np.float64),
            speed_mps,
            max_accel_mps2,
            max_yaw_rate_radps,
            samples_per_m,
            max_wheel_accel_mps2,
            wheel_base_m,
        )

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "speed_mps", _positive("speed_mps", self.speed_mps, "m/s"))
        set_(self, "max_accel_mps2", _positive("max_accel_mps2", self.max_accel_mps2, "m/s^2"))
        set_(
            self,
            "max_yaw_rate_radps",
            _positive("max_yaw_rate_radps", self.max_yaw_rate_radps, "rad/s"),
        )
        if (self.max_wheel_accel_mps2 is None) != (self.wheel_base_m is None):
            raise ValueError(
                "max_wheel_accel_mps2 and wheel_base_m must be given together (m/s^2, m), got "
                f"{self.max_wheel_accel_mps2!r} and {self.wheel_base_m!r}"
            )
        if self.max_wheel_accel_mps2 is not None:
            set_(
                self,
                "max_wheel_accel_mps2",
                _positive("max_wheel_accel_mps2", self.max_wheel_accel_mps2, "m/s^2"),
            )
            set_(self, "wheel_base_m", _positive("wheel_base_m", self.wheel_base_m, "m"))
        spm = self.samples_per_m
        if isinstance(spm, bool) or not isinstance(spm, (int, np.integer)) or spm < 10:
            raise ValueError(f"samples_per_m must be an int >= 10 (1/m), got {spm!r}")
        cp = np.array(self.control_points, dtype=np.float64)
        spline = clamped_cubic(cp)  # validates shape and finiteness
        cp.setflags(write=False)
        set_(self, "control_points", cp)
        set_(self, "_spline", spline)

        # Arc length table s(u): Gauss-Legendre on sub-intervals of each knot span.
        br = breakpoints(spline)
        coarse = interval_lengths(spline, br)
        u_tab = span_grid(br, np.maximum(4, np.ceil(coarse * spm).astype(np.intp)))
        s_tab = np.concatenate([[0.0], np.cumsum(interval_lengths(spline, u_tab))])
        sp = speed(spline, u_tab)
        length = float(s_tab[-1])
        if not length > 0.0:
            raise ValueError("control_points give a curve of zero length")
        if sp.min() <= 1e-9 * length:
            raise ValueError(
                "control_points give a curve with a zero-speed point (a cusp): "
                "remove repeated or back-tracking control points"
            )
        # u(s) as a cubic Hermite interpolant with the exact slope du/ds = 1/|P'(u)|.
        set_(self, "_u_of_s", CubicHermiteSpline(s_tab, u_tab, 1.0 / sp, extrapolate=True))
        set_(self, "_fast_u", _ScalarCubic(self._u_of_s, s_tab))
        set_(self, "_fast_p", _ScalarCubic(spline, br))

        # Speed profile on a uniform arc-length grid.
        m = max(2, math.ceil(length * spm))
        s = np.linspace(0.0, length, m + 1)
        geometry = self._geometry(s)
        kappa = np.abs(geometry[3])
        with np.errstate(divide="ignore"):
            lim = np.minimum(self.speed_mps, self.max_yaw_rate_radps / kappa)
        ds = length / m
        if self.max_wheel_accel_mps2 is None:
            # Each node's cap also covers its two neighbours, so v stays under the limit
            # between grid points (v is monotone on each interval).
            cap = np.minimum(lim, np.minimum(np.r_[lim[0], lim[:-1]], np.r_[lim[1:], lim[-1]]))
            w = _passes_constant(cap, self.max_accel_mps2, ds)
        else:
            w = self._passes_wheels(s, lim, ds)
        v = np.sqrt(w)
        a = np.diff(w) / (2.0 * ds)
        vsum = v[:-1] + v[1:]
        dt = np.where(vsum > 0.0, 2.0 * ds / np.where(vsum > 0.0, vsum, 1.0), 0.0)
        t = np.concatenate([[0.0], np.cumsum(dt)])
        for name, arr in (("_s", s), ("_v", v), ("_a", a), ("_t", t)):
            arr.setflags(write=False)
            set_(self, name, arr)
        ends = float(self._u_of_s.x[-1])
        set_(self, "_tables", (s.tolist(), v.tolist(), a.tolist(), t.tolist(), ends))
        xy = spline(np.clip(self._u_of_s(s), 0.0, 1.0))
        xy.setflags(write=False)
        set_(self, "_xy", xy)

    def _passes_wheels(
        self, s: NDArray[np.float64], lim: NDArray[np.float64], ds: float
    ) -> NDArray[np.float64]:
        """v^2 on the grid ``s`` with the wheel-acceleration bound (forward, backward pass).

        On each interval the acceleration is constant; the bound is taken with the interval's
        largest |curvature| and |dcurvature/ds| (from four sub-samples) and its larger end
        speed, so each wheel's acceleration ``|a| (1 + b K / 2) + (b / 2) v^2 K'`` stays under
        ``max_wheel_accel_mps2`` everywhere, not only at grid points.
        """
        m = len(s) - 1
        fine = np.linspace(0.0, float(s[-1]), 4 * m + 1)
        _, _, _, k_f, dk_f = self._geometry(fine)
        k_int = np.abs(k_f[:-1]).reshape(m, 4).max(axis=1)
        k_int = np.maximum(k_int, np.abs(k_f[4::4]))
        dk_int = np.abs(dk_f[:-1]).reshape(m, 4).max(axis=1)
        dk_int = np.maximum(dk_int, np.abs(dk_f[4::4]))
        half = 0.5 * float(self.wheel_base_m)
        wheel = float(self.max_wheel_accel_mps2)
        with np.errstate(divide="ignore"):
            w_int = np.minimum((self.max_yaw_rate_radps / k_int) ** 2, wheel / (half * dk_int))
        w_cap = np.minimum(lim**2, np.minimum(np.r_[w_int[0], w_int], np.r_[w_int, w_int[-1]]))
        cap = w_cap.tolist()
        hk = (half * dk_int).tolist()
        # a <= (A - h w K') / (1 + h K + 2 ds h K') from |a| (1 + h K) + h (w + 2 ds a) K' <= A.
        den = (1.0 + half * k_int + 2.0 * ds * half * dk_int).tolist()
        lin = self.max_accel_mps2
        w = [0.0] * (m + 1)
        for k in range(m):
            a = min(lin, max((wheel - hk[k] * w[k]) / den[k], 0.0))
            w[k + 1] = min(cap[k + 1], w[k] + 2.0 * ds * a)
        w[m] = 0.0
        for k in range(m - 1, -1, -1):
            b = min(lin, max((wheel - hk[k] * w[k + 1]) / den[k], 0.0))
            w[k] = min(w[k], w[k + 1] + 2.0 * ds * b)
        w[0] = 0.0
        return np.array(w)

    # ------------------------------------------------------------------ properties
    @property
    def length_m(self) -> float:
        """Arc length of the path (m)."""
        return float(self._s[-1])

    @property
    def duration_s(self) -> float:
        """Time from start to goal along the speed profile (s)."""
        return float(self._t[-1])

    @property
    def spline(self) -> BSpline:
        """The clamped cubic B-spline, parametrised by u in [0, 1]."""
        return self._spline

    def speed_profile(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Grid arc lengths (m) and the speed v(s) there (m/s)."""
        return self._s.copy(), self._v.copy()

    # ------------------------------------------------------------------ geometry
    def parameter_at_arclength(self, s_m: ArrayLike) -> NDArray[np.float64]:
        """Spline parameter u (in [0, 1]) at arc length ``s_m`` (clipped to [0, length])."""
        s = np.clip(np.asarray(s_m, dtype=np.float64), 0.0, self._u_of_s.x[-1])
        return np.clip(self._u_of_s(s), 0.0, 1.0)

    def positions_at_arclength(self, s_m: ArrayLike) -> NDArray[np.float64]:
        """Positions (..., 2) (m) at arc lengths ``s_m``."""
        if np.ndim(s_m) == 0:
            return np.array(self._position_scalar(float(s_m)))
        return self._spline(self.parameter_at_arclength(s_m))

    def _geometry(self, s_m: ArrayLike):
        """x, y, heading, curvature, dcurvature/ds at arc lengths ``s_m`` (arrays)."""
        u = self.parameter_at_arclength(s_m)
        p, d1, d2 = derivatives(self._spline, u, 2)
        sp = np.hypot(d1[..., 0], d1[..., 1])
        kappa = (d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) / sp**3
        heading = np.arctan2(d1[..., 1], d1[..., 0])  # eq. 8
        dkappa = curvature_derivative(self._spline, u)
        return p[..., 0], p[..., 1], heading, kappa, dkappa

    def polyline(self, step_m: float = 0.01) -> NDArray[np.float64]:
        """Points (M, 2) evenly spaced in arc length, at most ``step_m`` apart, ends included."""
        step = _positive("step_m", step_m, "m")
        n = max(1, math.ceil(self.length_m / step))
        return self.positions_at_arclength(np.linspace(0.0, self.length_m, n + 1))

    # ------------------------------------------------------------------ time law
    def _speed_time(self, s: float) -> tuple[float, float, float]:
        """(v, dv/dt, t) at arc length s in [0, length]."""
        s_tab, v_tab, a_tab, t_tab, _ = self._tables
        k = int(min(max(math.floor(s / s_tab[1]), 0), len(a_tab) - 1))
        vk, ak, sk = v_tab[k], a_tab[k], s_tab[k]
        v = math.sqrt(max(vk * vk + 2.0 * ak * (s - sk), 0.0))
        t = t_tab[k] + (2.0 * (s - sk) / (vk + v) if vk + v > 0.0 else 0.0)
        return v, ak, t

    def time_at_arclength(self, s_m: float) -> float:
        """Time (s) at which the reference reaches arc length ``s_m`` (clipped to the path)."""
        s = min(max(float(s_m), 0.0), self.length_m)
        return self._speed_time(s)[2]

    def _parameter_scalar(self, s: float) -> float:
        """:meth:`parameter_at_arclength` for one arc length, in plain floats."""
        s = min(max(s, 0.0), self._tables[4])
        return min(max(self._fast_u.scalar(s), 0.0), 1.0)

    def _position_scalar(self, s: float) -> tuple[float, float]:
        """:meth:`positions_at_arclength` for one arc length, in plain floats."""
        return self._fast_p.point(self._parameter_scalar(s))

    def _geometry_scalar(self, s: float) -> tuple[float, float, float, float, float]:
        """:meth:`_geometry` for one arc length, in plain floats."""
        u = self._parameter_scalar(s)
        (x, dx, ddx, dddx), (y, dy, ddy, dddy) = self._fast_p.derivatives(u)
        sp2 = dx * dx + dy * dy
        sp = math.sqrt(sp2)
        cross12 = dx * ddy - dy * ddx
        cross13 = dx * dddy - dy * dddx
        dot12 = dx * ddx + dy * ddy
        kappa = cross12 / (sp2 * sp)
        dkappa = (cross13 / (sp2 * sp) - 3.0 * cross12 * dot12 / (sp2 * sp2 * sp)) / sp
        return x, y, math.atan2(dy, dx), kappa, dkappa  # eq. 8 for the heading

    def _make(self, t: float, s: float, v: float, dv: float) -> TrajectorySample:
        x, y, heading, kappa, dkappa = self._geometry_scalar(s)
        w = v * kappa  # eq. 7
        dw = dv * kappa + v * v * dkappa
        return TrajectorySample(t, s, x, y, heading, v, w, dv, dw, kappa)

    def sample(self, t_s: float) -> TrajectorySample:
        """Reference state at time ``t_s`` (s).

        Before 0 it is the start at rest; after ``duration_s`` the goal at rest (all speeds and
        their derivatives zero).
        """
        t = float(t_s)
        if not math.isfinite(t):
            raise ValueError(f"t_s must be finite (s), got {t_s!r}")
        if t < 0.0:
            return self._make(t, 0.0, 0.0, 0.0)
        if t > self.duration_s:
            return self._make(t, self.length_m, 0.0, 0.0)
        s_tab, v_tab, a_tab, t_tab, _ = self._tables
        k = min(max(bisect.bisect_right(t_tab, t) - 1, 0), len(a_tab) - 1)
        tau = t - t_tab[k]
        vk, ak = v_tab[k], a_tab[k]
        s = s_tab[k] + vk * tau + 0.5 * ak * tau * tau
        s = min(max(s, s_tab[k]), s_tab[k + 1])
        v = max(vk + ak * tau, 0.0)
        return self._make(t, s, v, ak)

    def sample_at_arclength(self, s_m: float) -> TrajectorySample:
        """Reference state when the reference point is at arc length ``s_m`` (clipped)."""
        s = min(max(float(s_m), 0.0), self.length_m)
        v, dv, t = self._speed_time(s)
        return self._make(t, s, v, dv)

    def nearest_arclength(
        self, xy: ArrayLike, s_from_m: float = 0.0, window_m: float | None = None
    ) -> float:
        """Arc length (m) of the path point closest to ``xy``, searched at or after ``s_from_m``.

        Args:
            xy: query position (m).
            s_from_m: smallest arc length considered (m).
            window_m: if given, only ``[s_from_m, s_from_m + window_m]`` is searched (m, >= 0).
        """
        q = np.asarray(xy, dtype=np.float64).reshape(2)
        lo = min(max(float(s_from_m), 0.0), self.length_m)
        if window_m is None:
            hi = self.length_m
        else:
            if not (math.isfinite(window_m) and window_m >= 0.0):
                raise ValueError(f"window_m must be finite and >= 0 (m), got {window_m!r}")
            hi = min(self.length_m, lo + float(window_m))
        if hi <= lo:
            return lo
        ds = float(self._s[1])
        k0 = math.ceil(lo / ds)
        k1 = math.floor(hi / ds)
        cand_s = np.concatenate([[lo], self._s[k0 : k1 + 1], [hi]])
        cand_xy = np.vstack(
            [self._position_scalar(lo), self._xy[k0 : k1 + 1], self._position_scalar(hi)]
        )  # fmt: skip
        d2 = np.sum((cand_xy - q) ** 2, axis=1)
        best = int(np.argmin(d2))
        s_best, d_best = float(cand_s[best]), float(d2[best])
        a, b = max(lo, s_best - ds), min(hi, s_best + ds)
        if b > a:
            qx, qy = float(q[0]), float(q[1])
            position = self._position_scalar

            def squared_distance(s: float) -> float:
                x, y = position(s)
                return (x - qx) ** 2 + (y - qy) ** 2

            s_min, d_min = _bounded_minimum(squared_distance, a, b, 1e-9)
            if d_min < d_best:
                s_best = s_min
        return s_best


_SQRT_EPS = math.sqrt(2.2e-16)
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))


def _bounded_minimum(
    f: Callable[[float], float], a: float, b: float, xatol: float, maxfun: int = 500
) -> tuple[float, float]:
    """Brent's bounded minimisation of ``f`` on ``[a, b]``: ``(x, f(x))`` at the minimum.

    A plain-float transcription of ``scipy.optimize.minimize_scalar(method="bounded")``
    (scipy's ``_minimize_scalar_bounded``): the same iterates and the same result, bit for
    bit, without its per-call wrapper and numpy scalars, which cost more than the ten or so
    evaluations of a path point's distance it needs.
    """
    fulc = a + _GOLDEN * (b - a)
    nfc = xf = fulc
    rat = e = 0.0
    x = xf
    fx = f(x)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # try a parabolic fit
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat
            if abs(p) < abs(0.5 * q * r) and p > q * (a - xf) and p < q * (b - xf):
                rat = (p + 0.0) / q
                x = xf + rat
                if (x - a) < tol2 or (b - x) < tol2:
                    rat = tol1 * (_sign(xm - xf) + (xm - xf == 0))
            else:
                golden = True
        if golden:  # a golden-section step
            e = a - xf if xf >= xm else b - xf
            rat = _GOLDEN * e
        x = xf + (_sign(rat) + (rat == 0)) * max(abs(rat), tol1)
        fu = f(x)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if fu <= fnfc or nfc == xf:
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif fu <= ffulc or fulc in (xf, nfc):
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxfun:
            break
    return xf, fx


def _sign(x: float) -> float:
    """``numpy.sign`` of a float: -1.0, 0.0 or 1.0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _passes_constant(cap: NDArray[np.float64], accel: float, ds: float) -> NDArray[np.float64]:
    """v^2 on a uniform grid (step ``ds``) under the speed caps ``cap`` with |dv/dt| <= accel,
    from rest to rest."""
    m = len(cap) - 1
    step = 2.0 * accel * ds
    k = np.arange(m + 1, dtype=np.float64)
    # Forward pass v_k^2 = min(cap_k^2, v_{k-1}^2 + 2 a ds) with v_0 = 0, written as a
    # running minimum; backward pass likewise with v_m = 0.
    b = cap**2 - step * k
    b[0] = 0.0
    w_fwd = step * k + np.minimum.accumulate(b)
    f = w_fwd + step * k
    f[-1] = step * k[-1]
    w = np.minimum(w_fwd, np.minimum.accumulate(f[::-1])[::-1] - step * k)
    w = np.clip(w, 0.0, None)
    w[0] = 0.0
    w[-1] = 0.0
    return w
