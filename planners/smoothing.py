"""Curvature-continuous smoothing of a tangent path: clothoid transitions at every corner.

The shortest path at a clearance (:mod:`planners.visibility`) is made of straight segments
tangent to discs and arcs of those discs, so its curvature jumps from 0 to ``1/r`` wherever a
segment meets an arc. This module replaces each arc by a symmetric *clothoid - arc - clothoid*
corner (an Euler spiral's curvature is linear in arc length, so the curvature ramps from 0 to
``1/R_c`` and back at a bounded rate, the *sharpness* ``c`` in 1/m^2), the textbook road and
railway transition curve:

- a corner of turning angle ``|D|`` around a disc of radius ``r`` uses an inner radius
  ``R_c = max(r, 1/sqrt(c |D|))``: the clothoids turn ``1/(2 c R_c^2)`` each, and where that
  leaves no room for an arc the corner is a pure clothoid pair peaking at ``sqrt(c |D|)``;
- by the Tait-Kneser theorem a spiral arc of monotone curvature lies outside its last osculating
  circle, so the whole corner lies outside the circle ``(M, R_c)`` it ends on; that circle is
  placed so that it contains the disc (``M`` on the corner's bisector, ``R_c - r`` from the disc
  centre, towards the far side), which keeps the clearance by construction;
- the straight segments are re-tangented to the circles ``(M, R_c + p)`` (``p``, the clothoid's
  shift, is ``about L_c^2 / (24 R_c)``) and the construction iterated until the corners' turning
  angles settle (a few rounds; the lines move by the shifts, a millimetre or less by default).

Positions on a clothoid are Fresnel integrals (``scipy.special.fresnel``), so the route is
evaluated exactly at any arc length. Two corners turning the same way whose transitions would
overlap on the segment between them become one corner around the circle enclosing both discs.
Where the transitions of corners turning opposite ways overlap, or the start or goal lies inside
a transition, :func:`smooth_corners` returns None and the caller keeps its unsmoothed route.
:func:`fit_spline_control_points` turns the route into the control points of a clamped cubic
B-spline, the form every reference in this package is stored in.

World frame (x right, y up), metres, radians; curvature positive turning left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline
from scipy.linalg import solve_banded
from scipy.special import fresnel

from planners.visibility import TangentPath, tangent_chain

__all__ = [
    "CurvePiece",
    "SmoothRoute",
    "clothoid_corner_shape",
    "fit_spline_control_points",
    "smooth_corners",
]

_TWO_PI = 2.0 * math.pi
# Relative size below which a sharpness (1/m^2) counts as zero: the piece is an arc or a line.
_FLAT = 1e-12
# Piece kinds in SmoothRoute.sample (CurvePiece.evaluate's three branches).
_CLOTHOID, _ARC, _LINE = 0, 1, 2


@dataclass(frozen=True)
class CurvePiece:
    """A piece of curve whose curvature is linear in arc length (line, arc or clothoid).

    Attributes:
        x0_m, y0_m: start point (m).
        heading0_rad: start heading (rad, from +x, counter-clockwise).
        length_m: arc length (m), >= 0.
        curvature0_1pm, curvature1_1pm: signed curvature at the start and at the end (1/m).
    """

    x0_m: float
    y0_m: float
    heading0_rad: float
    length_m: float
    curvature0_1pm: float
    curvature1_1pm: float

    @property
    def sharpness_1pm2(self) -> float:
        """dcurvature/ds along the piece (1/m^2)."""
        if self.length_m <= 0.0:
            return 0.0
        return (self.curvature1_1pm - self.curvature0_1pm) / self.length_m

    def evaluate(
        self, s_m: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Points (..., 2) (m), headings (rad) and curvatures (1/m) at arc lengths ``s_m``
        from the piece's start (exact: Fresnel integrals on a clothoid)."""
        s = np.asarray(s_m, dtype=np.float64)
        k0 = self.curvature0_1pm
        c = self.sharpness_1pm2
        th0 = self.heading0_rad
        heading = th0 + k0 * s + 0.5 * c * s * s
        kappa = k0 + c * s
        if abs(c) * max(self.length_m, 1.0) ** 2 > _FLAT:
            a = abs(c)
            sgn = 1.0 if c > 0.0 else -1.0
            scale = math.sqrt(a / math.pi)
            u0 = k0 / c
            phi = th0 - k0 * k0 / (2.0 * c)
            s_t0, c_t0 = fresnel(u0 * scale)
            s_t1, c_t1 = fresnel((s + u0) * scale)
            re = (c_t1 - c_t0) / scale
            im = sgn * (s_t1 - s_t0) / scale
            x = self.x0_m + math.cos(phi) * re - math.sin(phi) * im
            y = self.y0_m + math.sin(phi) * re + math.cos(phi) * im
        elif abs(k0) > _FLAT:
            x = self.x0_m + (np.sin(heading) - math.sin(th0)) / k0
            y = self.y0_m - (np.cos(heading) - math.cos(th0)) / k0
        else:
            x = self.x0_m + s * math.cos(th0)
            y = self.y0_m + s * math.sin(th0)
        return np.stack([x, y], axis=-1), heading, kappa

    def end(self) -> tuple[float, float, float]:
        """End point (m) and heading (rad)."""
        p, th, _ = self.evaluate(self.length_m)
        return float(p[0]), float(p[1]), float(th)


@dataclass(frozen=True)
class SmoothRoute:
    """A curvature-continuous route as lines, arcs and clothoids, in travel order.

    Attributes:
        pieces: the pieces; each starts where the previous one ends.
        sharpness_1pm2: the bound on |dcurvature/ds| it was built for (1/m^2).
    """

    pieces: tuple[CurvePiece, ...]
    sharpness_1pm2: float

    @property
    def length_m(self) -> float:
        """Total arc length (m)."""
        return float(sum(p.length_m for p in self.pieces))

    def sample(
        self, s_m: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Points (M, 2) (m), headings (rad) and curvatures (1/m) at increasing arc lengths
        ``s_m`` (M,) from the route's start (clipped to [0, length])."""
        s = np.clip(np.asarray(s_m, dtype=np.float64).reshape(-1), 0.0, self.length_m)
        starts = np.concatenate([[0.0], np.cumsum([p.length_m for p in self.pieces])])
        which = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(self.pieces) - 1)
        # CurvePiece.evaluate on every piece at once: its per-piece constants gathered per
        # sample, then the same operations in the same order (the same numbers).
        t = self._constants
        s = s - starts[which]
        k0, c = t["k0"][which], t["c"][which]
        heading = t["th0"][which] + k0 * s + 0.5 * c * s * s
        kappa = k0 + c * s
        pts = np.empty((len(s), 2))
        kind = t["kind"][which]
        sel = np.flatnonzero(kind == _CLOTHOID)
        if len(sel):
            w, u = which[sel], s[sel]
            scale = t["scale"][w]
            s_t1, c_t1 = fresnel((u + t["u0"][w]) * scale)
            re = (c_t1 - t["c_t0"][w]) / scale
            im = t["sgn"][w] * (s_t1 - t["s_t0"][w]) / scale
            cos_phi, sin_phi = t["cos_phi"][w], t["sin_phi"][w]
            pts[sel, 0] = t["x0"][w] + cos_phi * re - sin_phi * im
            pts[sel, 1] = t["y0"][w] + sin_phi * re + cos_phi * im
        sel = np.flatnonzero(kind == _ARC)
        if len(sel):
            w, h = which[sel], heading[sel]
            pts[sel, 0] = t["x0"][w] + (np.sin(h) - t["sin_th0"][w]) / k0[sel]
            pts[sel, 1] = t["y0"][w] - (np.cos(h) - t["cos_th0"][w]) / k0[sel]
        sel = np.flatnonzero(kind == _LINE)
        if len(sel):
            w, u = which[sel], s[sel]
            pts[sel, 0] = t["x0"][w] + u * t["cos_th0"][w]
            pts[sel, 1] = t["y0"][w] + u * t["sin_th0"][w]
        return pts, heading, kappa

    @cached_property
    def _constants(self) -> dict[str, NDArray]:
        """Per piece, the constants :meth:`CurvePiece.evaluate` works out (same arithmetic)."""
        rows = []
        for p in self.pieces:
            k0, c, th0 = p.curvature0_1pm, p.sharpness_1pm2, p.heading0_rad
            row = {"x0": p.x0_m, "y0": p.y0_m, "th0": th0, "k0": k0, "c": c}
            row.update(dict.fromkeys(("scale", "u0", "sgn", "cos_phi", "sin_phi"), 0.0))
            row["sin_th0"], row["cos_th0"] = math.sin(th0), math.cos(th0)
            if abs(c) * max(p.length_m, 1.0) ** 2 > _FLAT:
                a = abs(c)
                phi = th0 - k0 * k0 / (2.0 * c)
                row.update(
                    kind=_CLOTHOID,
                    sgn=1.0 if c > 0.0 else -1.0,
                    scale=math.sqrt(a / math.pi),
                    u0=k0 / c,
                    cos_phi=math.cos(phi),
                    sin_phi=math.sin(phi),
                )
            else:
                row["kind"] = _ARC if abs(k0) > _FLAT else _LINE
            rows.append(row)
        out = {key: np.array([r[key] for r in rows]) for key in rows[0]}
        out["s_t0"], out["c_t0"] = fresnel(out["u0"] * out["scale"])
        return out

    def dense(self, step_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Arc lengths (M,) evenly spaced at most ``step_m`` apart, ends included, and the
        points (M, 2) there (m)."""
        n = max(1, math.ceil(self.length_m / step_m))
        s = np.linspace(0.0, self.length_m, n + 1)
        return s, self.sample(s)[0]


def clothoid_corner_shape(
    inner_radius_m: float, clothoid_length_m: float
) -> tuple[float, float, float]:
    """The classic transition-curve quantities of a clothoid from curvature 0 to
    ``1/inner_radius_m`` over ``clothoid_length_m``, starting at the origin heading +x.

    Returns:
        ``(x_M, p, tau)``: the abscissa of the end's osculating-circle centre (m, how far the
        clothoid starts before the foot of that centre on the line), the shift ``p`` (m, that
        centre's distance from the line minus the radius) and the turning angle ``tau`` (rad).
    """
    rc, lc = float(inner_radius_m), float(clothoid_length_m)
    tau = lc / (2.0 * rc)
    if lc <= 0.0:
        return 0.0, 0.0, 0.0
    scale = math.sqrt(1.0 / (rc * lc * math.pi))  # sqrt(c / pi) with c = 1 / (rc lc)
    s_t, c_t = fresnel(lc * scale)
    x_l, y_l = float(c_t) / scale, float(s_t) / scale
    x_m = x_l - rc * math.sin(tau)
    p = y_l + rc * math.cos(tau) - rc
    return x_m, p, tau


def _turn(d_in: NDArray, d_out: NDArray, sigma: float, hint: float) -> float:
    """Signed turning angle from d_in to d_out in the sense sigma, nearest to ``hint``."""
    base = math.atan2(d_in[0] * d_out[1] - d_in[1] * d_out[0], float(d_in @ d_out))
    base = sigma * (math.remainder(sigma * base, _TWO_PI) % _TWO_PI)
    # The wrap count comes from the unsmoothed arc (a path may wrap a circle past half a turn).
    k = round((hint - base) / (sigma * _TWO_PI))
    return base + sigma * _TWO_PI * k


def _corner(lines, i: int, sign: float, previous_turn: float):
    """The unit directions into and out of corner ``i`` of the tangent chain ``lines`` and its
    signed turn (rad); ``None`` where a tangent segment has shrunk to a point."""
    d_in = lines[i][1] - lines[i][0]
    d_out = lines[i + 1][1] - lines[i + 1][0]
    if np.hypot(*d_in) <= 1e-12 or np.hypot(*d_out) <= 1e-12:
        return None
    d_in, d_out = d_in / np.hypot(*d_in), d_out / np.hypot(*d_out)
    return d_in, d_out, _turn(d_in, d_out, sign, previous_turn)


def _corner_geometry(radius_m: float, turn_rad: float, sharpness: float):
    """Inner radius R_c, clothoid length L_c, x_M, shift p, tau for one corner."""
    rc = max(radius_m, 1.0 / math.sqrt(sharpness * abs(turn_rad)))
    lc = 1.0 / (sharpness * rc)
    x_m, p, tau = clothoid_corner_shape(rc, lc)
    return rc, lc, x_m, p, tau


def smooth_corners(
    path: TangentPath,
    sharpness_1pm2: float,
    safety_m: float = 0.0,
    max_rounds: int = 30,
) -> SmoothRoute | None:
    """Replace every arc of ``path`` by a clothoid - arc - clothoid corner of bounded sharpness.

    Where the transitions of two consecutive corners that turn the same way would overlap on
    the short segment between them (the two ends of a thin wall), the two discs are replaced by
    the smallest circle enclosing both and the corners become one.

    Args:
        path: segments tangent to discs and arcs of them (an exact shortest path).
        sharpness_1pm2: bound on |dcurvature/ds| (1/m^2), > 0.
        safety_m: each disc is grown by this much first (m, >= 0), so that a curve fitted to the
            result may deviate from it by that much without losing clearance.
        max_rounds: rounds of re-tangenting allowed for the corners' turning angles to settle.

    Returns:
        The smooth route, whose distance from every disc centre is at least the disc's radius
        plus ``safety_m``; None where the transitions do not fit (the clothoids of two corners
        turning opposite ways would overlap, the start or goal lies inside a transition, or the
        turning angles did not settle).
    """
    c = float(sharpness_1pm2)
    if not (math.isfinite(c) and c > 0.0):
        raise ValueError(f"sharpness_1pm2 must be finite and > 0 (1/m^2), got {sharpness_1pm2!r}")
    start, goal = np.asarray(path.start_xy, float), np.asarray(path.goal_xy, float)
    discs = [
        (np.asarray(p[1], float), float(p[2]) + safety_m, 1.0 if p[4] > 0 else -1.0, float(p[4]))
        for p in path.pieces
        if p[0] == "arc"
    ]
    while True:
        route, clash = _build(start, goal, discs, c, max_rounds)
        if route is not None or clash is None:
            return route
        (ca, ra, sa, ta), (cb, rb, sb, tb) = discs[clash - 1], discs[clash]
        if sa != sb:
            return None
        discs[clash - 1 : clash + 1] = [(*_enclosing(ca, ra, cb, rb), sa, ta + tb)]


def _enclosing(ca: NDArray, ra: float, cb: NDArray, rb: float) -> tuple[NDArray, float]:
    """The smallest circle containing the discs (ca, ra) and (cb, rb)."""
    d = float(np.hypot(*(cb - ca)))
    if d + rb <= ra:
        return ca, ra
    if d + ra <= rb:
        return cb, rb
    r = 0.5 * (d + ra + rb)
    return ca + (r - ra) * (cb - ca) / d, r


def _build(start, goal, discs, c, max_rounds):
    """One construction over fixed discs: (route, None), (None, i) when the transitions of
    corners i - 1 and i overlap, or (None, None) when it cannot be built at all."""
    if not discs:
        d = goal - start
        length = float(np.hypot(*d))
        line = CurvePiece(
            float(start[0]), float(start[1]), math.atan2(d[1], d[0]), length, 0.0, 0.0
        )
        return SmoothRoute((line,), c), None

    # Fixed point: circle i is (M_i, R_c,i + p_i); M_i sits R_c,i - r_i behind the disc centre
    # along the corner's bisector; turning angles from the re-tangented lines.
    turns = [dth for *_, dth in discs]
    centres = [cen.copy() for cen, *_ in discs]
    radii = [r for _, r, _, _ in discs]
    signs = [s for _, _, s, _ in discs]

    def chain():
        return tangent_chain(start, goal, [(m, s * r) for m, r, s in
                                            zip(centres, radii, signs, strict=True)])  # fmt: skip

    for _ in range(max_rounds):
        lines = chain()
        if lines is None:
            return None, None
        new_turns, new_centres, new_radii = [], [], []
        for i, (cen, r, s, hint) in enumerate(discs):
            corner = _corner(lines, i, s, turns[i])
            if corner is None:
                return None, None
            d_in, _, dth = corner
            if s * dth <= 0.0 or abs(dth - hint) > math.pi:
                return None, None  # the corner no longer wraps its disc
            rc, _, _, p, _ = _corner_geometry(r, dth, c)
            th_mid = math.atan2(d_in[1], d_in[0]) + 0.5 * dth
            outward = -s * np.array([-math.sin(th_mid), math.cos(th_mid)])
            new_turns.append(dth)
            new_centres.append(cen - (rc - r) * outward)
            new_radii.append(rc + p)
        moved = max(
            max(abs(a - b) for a, b in zip(new_radii, radii, strict=True)),
            max(float(np.hypot(*(a - b))) for a, b in zip(new_centres, centres, strict=True)),
        )
        turns, centres, radii = new_turns, new_centres, new_radii
        if moved <= 1e-13:
            break
    else:
        return None, None
    lines = chain()
    if lines is None:
        return None, None

    pieces: list[CurvePiece] = []
    cursor = start
    for i, (_, r, s, _) in enumerate(discs):
        corner = _corner(lines, i, s, turns[i])
        if corner is None:
            return None, None
        d_in, d_out, dth = corner
        if s * dth <= 0.0:
            return None, None
        rc, lc, x_m, _, tau = _corner_geometry(r, dth, c)
        begin = lines[i][1] - x_m * d_in
        straight = float((begin - cursor) @ d_in)
        if straight < -1e-9:
            # The transition starts before the previous corner ended (or before the start).
            return None, (i if i > 0 else None)
        heading = math.atan2(d_in[1], d_in[0])
        if straight > 0.0:
            pieces.append(
                CurvePiece(float(cursor[0]), float(cursor[1]), heading, straight, 0.0, 0.0)
            )
        k = s / rc
        spiral_in = CurvePiece(float(begin[0]), float(begin[1]), heading, lc, 0.0, k)
        x1, y1, h1 = spiral_in.end()
        arc = CurvePiece(x1, y1, h1, rc * max(abs(dth) - 2.0 * tau, 0.0), k, k)
        x2, y2, h2 = arc.end()
        spiral_out = CurvePiece(x2, y2, h2, lc, k, 0.0)
        x3, y3, _ = spiral_out.end()
        finish = lines[i + 1][0] + x_m * d_out
        if math.hypot(x3 - finish[0], y3 - finish[1]) > 1e-7:
            return None, None  # the corner did not close on its outgoing tangent
        pieces.extend(p for p in (spiral_in, arc, spiral_out) if p.length_m > 1e-12)
        cursor = finish
    d_last = lines[-1][1] - lines[-1][0]
    if np.hypot(*d_last) <= 1e-12:
        return None, None
    d_last = d_last / np.hypot(*d_last)
    tail = float((goal - cursor) @ d_last)
    if tail < -1e-9:
        return None, None
    if tail > 0.0:
        heading = math.atan2(d_last[1], d_last[0])
        pieces.append(CurvePiece(float(cursor[0]), float(cursor[1]), heading, tail, 0.0, 0.0))
    return SmoothRoute(tuple(pieces), c), None


def fit_spline_control_points(route: SmoothRoute, knot_spacing_m: float) -> NDArray[np.float64]:
    """Control points (N, 2) of the clamped uniform cubic B-spline that interpolates ``route``
    at its Greville abscissae, knots about ``knot_spacing_m`` of arc apart.

    The parameter u in [0, 1] is mapped to arc length ``u * length``, so the spline is close to
    arc-length parametrised and its first and last control points are the route's ends.
    Interpolating at the Greville abscissae gives a banded, totally positive system (solved with
    ``scipy.linalg.solve_banded``); its error on a curve this smooth is micrometres.
    """
    length = route.length_m
    n = max(4, math.ceil(length / knot_spacing_m) + 3)
    interior = np.arange(1, n - 3, dtype=np.float64) / (n - 3)
    knots = np.concatenate([np.zeros(4), interior, np.ones(4)])
    greville = (knots[1 : n + 1] + knots[2 : n + 2] + knots[3 : n + 3]) / 3.0
    greville[-1] = 1.0
    targets = route.sample(greville * length)[0]
    design = BSpline.design_matrix(greville, knots, 3).tocoo()
    banded = np.zeros((7, n))
    banded[3 + design.row - design.col, design.col] = design.data
    cp = solve_banded((3, 3), banded, targets)
    cp[0], cp[-1] = targets[0], targets[-1]
    return cp
