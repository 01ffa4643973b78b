"""The known world: a rectangular arena with axis-aligned boxes and circles.

World frame: x right, y up, metres. The arena is ``[0, width_m] x [0, height_m]`` with walls on
its boundary. Every collision query takes a ``margin_m``: the robot radius plus the clearance
wanted, i.e. the obstacles (and the walls) are inflated by ``margin_m`` and the robot is a point.
A point is free when its signed clearance is at least ``margin_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from planners import validation
from planners.errors import InvalidEndpointError

__all__ = ["Box", "Circle", "Obstacle", "WorldMap", "distance_to_polyline", "require_free"]


def _check_name(name: object) -> None:
    if not isinstance(name, str):
        raise validation.expected("name", "a string", name)


@dataclass(frozen=True)
class Box:
    """An axis-aligned rectangular obstacle (m, world frame).

    Attributes:
        x_min_m, y_min_m, x_max_m, y_max_m: corners; ``x_max_m > x_min_m``, ``y_max_m > y_min_m``.
        name: optional label used in error messages.
    """

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float
    name: str = ""

    def __post_init__(self) -> None:
        for attr in ("x_min_m", "y_min_m", "x_max_m", "y_max_m"):
            object.__setattr__(self, attr, validation.finite(attr, getattr(self, attr), unit="m"))
        if not self.x_max_m > self.x_min_m:
            raise ValueError(f"x_max_m must be > x_min_m={self.x_min_m}, got {self.x_max_m}")
        if not self.y_max_m > self.y_min_m:
            raise ValueError(f"y_max_m must be > y_min_m={self.y_min_m}, got {self.y_max_m}")
        _check_name(self.name)

    def scaled(self, factor: float) -> Box:
        """This box with every coordinate multiplied by ``factor`` (> 0)."""
        f = float(factor)
        return Box(
            self.x_min_m * f, self.y_min_m * f, self.x_max_m * f, self.y_max_m * f, self.name
        )

    def label(self) -> str:
        """A short human-readable description for messages."""
        tag = f"'{self.name}' " if self.name else ""
        return (
            f"box {tag}[{self.x_min_m:.3f}, {self.x_max_m:.3f}] x "
            f"[{self.y_min_m:.3f}, {self.y_max_m:.3f}] m"
        )


@dataclass(frozen=True)
class Circle:
    """A circular obstacle: centre ``(x_m, y_m)`` and ``radius_m > 0`` (m, world frame).

    Attributes:
        x_m, y_m: centre.
        radius_m: radius, > 0.
        name: optional label used in error messages.
    """

    x_m: float
    y_m: float
    radius_m: float
    name: str = ""

    def __post_init__(self) -> None:
        for attr in ("x_m", "y_m", "radius_m"):
            object.__setattr__(self, attr, validation.finite(attr, getattr(self, attr), unit="m"))
        if not self.radius_m > 0.0:
            raise ValueError(f"radius_m must be > 0 m, got {self.radius_m}")
        _check_name(self.name)

    def scaled(self, factor: float) -> Circle:
        """This circle with centre and radius multiplied by ``factor`` (> 0)."""
        f = float(factor)
        return Circle(self.x_m * f, self.y_m * f, self.radius_m * f, self.name)

    def label(self) -> str:
        """A short human-readable description for messages."""
        tag = f"'{self.name}' " if self.name else ""
        return f"circle {tag}at ({self.x_m:.3f}, {self.y_m:.3f}) m, radius {self.radius_m:.3f} m"


Obstacle = Box | Circle


def _as_points(points_xy: ArrayLike) -> NDArray[np.float64]:
    pts = np.asarray(points_xy, dtype=np.float64)
    if pts.shape[-1:] != (2,):
        raise ValueError(f"points_xy must have shape (..., 2), got {pts.shape}")
    return pts


@dataclass(frozen=True)
class WorldMap:
    """The known map: arena ``[0, width_m] x [0, height_m]`` (walls on the boundary) + obstacles.

    Attributes:
        width_m, height_m: arena size (m), > 0.
        obstacles: the known obstacles (a list is converted to a tuple).
    """

    width_m: float
    height_m: float
    obstacles: tuple[Box | Circle, ...] = ()
    _boxes: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _box_ids: NDArray[np.intp] = field(init=False, repr=False, compare=False)
    _circles: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _circle_ids: NDArray[np.intp] = field(init=False, repr=False, compare=False)
    _cells: _CellIndex | None = field(init=False, repr=False, compare=False, default=None)
    _rays: _RayArrays | None = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        for attr in ("width_m", "height_m"):
            value = validation.finite(attr, getattr(self, attr), unit="m")
            if not value > 0.0:
                raise ValueError(f"{attr} must be > 0 m, got {value}")
            object.__setattr__(self, attr, value)
        obstacles = tuple(self.obstacles)
        for i, ob in enumerate(obstacles):
            if not isinstance(ob, (Box, Circle)):
                raise ValueError(f"obstacles[{i}] must be a Box or a Circle, got {ob!r}")
        object.__setattr__(self, "obstacles", obstacles)
        box_ids = [i for i, ob in enumerate(obstacles) if isinstance(ob, Box)]
        circle_ids = [i for i, ob in enumerate(obstacles) if isinstance(ob, Circle)]
        boxes = np.array(
            [
                [ob.x_min_m, ob.y_min_m, ob.x_max_m, ob.y_max_m]
                for ob in obstacles
                if isinstance(ob, Box)
            ],
            dtype=np.float64,
        ).reshape(-1, 4)
        circles = np.array(
            [[ob.x_m, ob.y_m, ob.radius_m] for ob in obstacles if isinstance(ob, Circle)],
            dtype=np.float64,
        ).reshape(-1, 3)
        for name, arr in (("_boxes", boxes), ("_circles", circles)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "_box_ids", np.array(box_ids, dtype=np.intp))
        object.__setattr__(self, "_circle_ids", np.array(circle_ids, dtype=np.intp))

    # ------------------------------------------------------------------ point queries
    def wall_clearance(self, points_xy: ArrayLike) -> NDArray[np.float64]:
        """Signed distance (m) from each point to the nearest arena wall (negative outside)."""
        p = _as_points(points_xy)
        x, y = p[..., 0], p[..., 1]
        return np.minimum(np.minimum(x, self.width_m - x), np.minimum(y, self.height_m - y))

    def _box_sdf(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        b = self._boxes
        x, y = p[..., 0, None], p[..., 1, None]
        dx = np.maximum(b[:, 0] - x, x - b[:, 2])
        dy = np.maximum(b[:, 1] - y, y - b[:, 3])
        outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
        inside = np.minimum(np.maximum(dx, dy), 0.0)
        return outside + inside

    def _circle_sdf(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        c = self._circles
        return np.hypot(p[..., 0, None] - c[:, 0], p[..., 1, None] - c[:, 1]) - c[:, 2]

    def obstacle_clearance(self, points_xy: ArrayLike) -> NDArray[np.float64]:
        """Signed distance (m) from each point to the nearest obstacle (inf if none)."""
        p = _as_points(points_xy)
        out = np.full(p.shape[:-1], np.inf)
        if len(self._boxes):
            out = np.minimum(out, self._box_sdf(p).min(axis=-1))
        if len(self._circles):
            out = np.minimum(out, self._circle_sdf(p).min(axis=-1))
        return out

    def raycast(self, origins_xy: ArrayLike, directions_xy: ArrayLike) -> NDArray[np.float64]:
        """Distance (m) along each ray to the first obstacle surface or arena wall.

        A ray starting inside an obstacle hits that obstacle at distance 0. Rays are
        horizontal, as a rangefinder's are; the map is 2-D. Up to ``_RayArrays.FEW_RAYS`` rays
        (a rangefinder ring's) are cast one at a time in plain floats, the same arithmetic as
        the array pass (so the same distances) without its per-call overhead; lists of
        ``(x, y)`` float pairs are then taken as they are.

        Args:
            origins_xy: Ray origins, shape (N, 2), world frame (m).
            directions_xy: Unit directions, shape (N, 2).

        Returns:
            Shape (N,): the distance to the first hit (``inf`` when nothing is hit, which only
            happens for a ray starting outside the arena and pointing away from it).
        """
        arrays = self._rays
        if arrays is None:
            arrays = _RayArrays(self)
            object.__setattr__(self, "_rays", arrays)
        few = _RayArrays.FEW_RAYS
        if (
            type(origins_xy) is list and type(directions_xy) is list
            and len(origins_xy) == len(directions_xy) <= few
            and _RayArrays.float_pairs(origins_xy) and _RayArrays.float_pairs(directions_xy)
        ):  # fmt: skip
            out = arrays.cast_few(origins_xy, directions_xy)  # a few rays as plain floats
            if out is not None:
                return np.array(out, dtype=np.float64)
        o = np.asarray(origins_xy, dtype=np.float64).reshape(-1, 2)
        d = np.asarray(directions_xy, dtype=np.float64).reshape(-1, 2)
        if len(o) <= few and len(o) == len(d):
            out = arrays.cast_few(o.tolist(), d.tolist())
            if out is not None:
                return np.array(out, dtype=np.float64)
        # Each array operation below is the one the textbook formulas spell, on all rays and
        # all obstacles (and, for the slabs, all four box sides) at once.
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            # The arena walls: the exit of the ray from [0, W] x [0, H], per axis.
            exits = np.where(d > 0, (arrays.size - o) * inv, np.where(d < 0, -o * inv, np.inf))
            best = np.maximum(np.minimum(exits[:, 0], exits[:, 1]), 0.0)
            if arrays.sides is not None:  # slab method
                # t of (x0, x1, y0, y1) per ray and box
                t = (arrays.sides[None, :, :] - o[:, None, _XXYY]) * inv[:, None, _XXYY]
                if not d.all():  # 0 * inf where a ray runs along a box side: inside the slab
                    t = np.where(np.isnan(t), _SLAB_NAN, t)
                near = np.maximum(
                    np.minimum(t[..., 0], t[..., 1]), np.minimum(t[..., 2], t[..., 3])
                )
                far = np.minimum(np.maximum(t[..., 0], t[..., 1]), np.maximum(t[..., 2], t[..., 3]))
                ahead = np.maximum(near, 0.0)
                t = np.where(far >= ahead, ahead, np.inf)
                best = np.minimum(best, t.min(axis=1))
            if arrays.centres is not None:
                rel = o[:, None, :] - arrays.centres
                bq = (rel * d[:, None, :]).sum(axis=2)
                cq = (rel**2).sum(axis=2) - arrays.radii_sq
                disc = bq**2 - cq
                root = np.sqrt(np.maximum(disc, 0.0))
                t_in = -bq - root
                t_out = -bq + root
                t = np.where(cq <= 0, 0.0, t_in)  # origin inside the circle: hit at once
                ok = (disc >= 0) & (t_out >= 0)
                best = np.minimum(best, np.where(ok, np.maximum(t, 0.0), np.inf).min(axis=1))
        return best

    def clearance(self, points_xy: ArrayLike) -> NDArray[np.float64]:
        """Signed distance (m) from each point to the nearest obstacle surface or arena wall.

        Points inside the arena are measured against the obstacles that can be nearest in their
        cell of a grid built on first use (:class:`_CellIndex`), with the same arithmetic: the
        same numbers as measuring every obstacle. A few points (a robot's position, a short
        predicted arc) take a plain-float loop (a fraction of the array calls); many points (a
        route's dense samples) one array pass over their cells' candidates only (about 1.3 of
        the 6-25 obstacles of the benchmark maps).

        Args:
            points_xy: array of shape (..., 2), world frame (m).

        Returns:
            Array of shape (...): positive in free space, negative inside an obstacle or
            outside the arena.
        """
        p = points_xy
        if not (type(p) is np.ndarray and p.dtype == np.float64 and p.shape[-1:] == (2,)):
            p = _as_points(points_xy)
        if not self.obstacles:
            return self.wall_clearance(p)
        count = p.size // 2
        if p.ndim == 2 and count <= _FEW_POINTS:
            out = self._cell_index().clearance(p.tolist())
            if out is not None:
                return np.array(out, dtype=np.float64)
        elif count * len(self.obstacles) >= _MANY_PAIRS:
            flat = p.reshape(-1, 2)
            out = self._cell_index().clearance_many(flat)
            if out is not None:
                return out.reshape(p.shape[:-1])
        return np.minimum(self.wall_clearance(p), self.obstacle_clearance(p))

    def _cell_index(self) -> _CellIndex:
        cells = self._cells
        if cells is None:
            cells = _CellIndex(self)
            object.__setattr__(self, "_cells", cells)
        return cells

    def first_blocking(
        self, point_xy: ArrayLike, margin_m: float
    ) -> Box | Circle | Literal["arena"] | None:
        """What keeps a point from being free at ``margin_m``.

        Returns:
            ``"arena"`` if the point is outside the arena; else the first obstacle (in the order
            of ``obstacles``) closer than ``margin_m``; else ``"arena"`` if a wall is closer than
            ``margin_m``; else None.
        """
        p = _as_points(point_xy).reshape(2)
        wall = float(self.wall_clearance(p))
        if wall < 0.0:
            return "arena"
        d = np.full(len(self.obstacles), np.inf)
        if len(self._boxes):
            d[self._box_ids] = self._box_sdf(p)
        if len(self._circles):
            d[self._circle_ids] = self._circle_sdf(p)
        hits = np.flatnonzero(d < margin_m)
        if len(hits):
            return self.obstacles[int(hits[0])]
        if wall < margin_m:
            return "arena"
        return None

    def point_free(self, xy: ArrayLike, margin_m: float) -> bool:
        """True if the point's clearance is at least ``margin_m`` (m)."""
        return bool(self.clearance(_as_points(xy).reshape(2)) >= margin_m)

    # ------------------------------------------------------------------ sampled curve queries
    @staticmethod
    def densify(points_xy: ArrayLike, step_m: float = 0.001) -> NDArray[np.float64]:
        """Insert points on a polyline (N, 2) so that no gap exceeds ``step_m`` (m)."""
        if not step_m > 0.0:
            raise ValueError(f"step_m must be > 0 m, got {step_m}")
        pts = _as_points(points_xy).reshape(-1, 2)
        if len(pts) < 2:
            return pts.copy()
        seg = np.diff(pts, axis=0)
        n = np.maximum(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step_m).astype(np.intp), 1)
        idx = np.repeat(np.arange(len(seg)), n)
        frac = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
        out = pts[idx] + seg[idx] * frac[:, None]
        return np.vstack([out, pts[-1:]])

    def segment_free(
        self, a_xy: ArrayLike, b_xy: ArrayLike, margin_m: float, step_m: float = 0.001
    ) -> bool:
        """True if every sample of segment a-b (spacing <= ``step_m``) has clearance >= margin."""
        pts = np.vstack([_as_points(a_xy).reshape(1, 2), _as_points(b_xy).reshape(1, 2)])
        return self.polyline_free(pts, margin_m, step_m)

    def polyline_free(self, points: ArrayLike, margin_m: float, step_m: float = 0.001) -> bool:
        """True if the polyline (N, 2), densified to gaps <= ``step_m``, is free at margin."""
        dense = self.densify(points, step_m)
        return bool(np.all(self.clearance(dense) >= margin_m))

    # ------------------------------------------------------------------ exact segment queries
    def segments_clearance(
        self, a_xy: ArrayLike, b_xy: ArrayLike, reach_m: float = math.inf
    ) -> NDArray[np.float64]:
        """Exact smallest clearance (m) along each segment a[i]-b[i] (shapes (S, 2)).

        Computed in closed form (segment-to-box and segment-to-circle distances), so it is exact
        rather than sampled. Values <= 0 mean the segment touches or enters something (inside a
        box the value is 0, not the penetration depth). Obstacles farther than ``reach_m`` from a
        segment's bounding box are skipped, so results above ``reach_m`` are only lower-bounded
        by ``reach_m``.
        """
        a = _as_points(a_xy).reshape(-1, 2)
        b = _as_points(b_xy).reshape(-1, 2)
        if a.shape != b.shape:
            raise ValueError(f"a_xy and b_xy must have the same shape, got {a.shape}, {b.shape}")
        # The free part of the arena is convex, so wall clearance along a segment is smallest
        # at an end point.
        out = np.minimum(self.wall_clearance(a), self.wall_clearance(b))
        lo = np.minimum(a, b) - reach_m
        hi = np.maximum(a, b) + reach_m
        if len(self._boxes):
            bx = self._boxes
            near = (
                (lo[:, None, 0] <= bx[:, 2])
                & (hi[:, None, 0] >= bx[:, 0])
                & (lo[:, None, 1] <= bx[:, 3])
                & (hi[:, None, 1] >= bx[:, 1])
            )
            si, bi = np.nonzero(near)
            if len(si):
                _min_into(out, si, _segment_box_distance(a[si], b[si], bx[bi]))
        if len(self._circles):
            c = self._circles
            near = (
                (lo[:, None, 0] <= c[:, 0] + c[:, 2])
                & (hi[:, None, 0] >= c[:, 0] - c[:, 2])
                & (lo[:, None, 1] <= c[:, 1] + c[:, 2])
                & (hi[:, None, 1] >= c[:, 1] - c[:, 2])
            )
            si, ci = np.nonzero(near)
            if len(si):
                _min_into(out, si, _point_segment_distance(c[ci, :2], a[si], b[si]) - c[ci, 2])
        return out

    def segments_free(
        self, a_xy: ArrayLike, b_xy: ArrayLike, margin_m: float, tol_m: float = 0.0
    ) -> NDArray[np.bool_]:
        """Exact test: is each segment a[i]-b[i] at least ``margin_m - tol_m`` from everything?"""
        return self.segments_clearance(a_xy, b_xy, reach_m=margin_m) >= margin_m - tol_m

    # ------------------------------------------------------------------ misc
    def scaled(self, factor: float) -> WorldMap:
        """This map with every length multiplied by ``factor`` (> 0)."""
        f = validation.finite("factor", factor)
        if not f > 0.0:
            raise ValueError(f"factor must be > 0, got {factor}")
        return WorldMap(
            self.width_m * f, self.height_m * f, tuple(ob.scaled(f) for ob in self.obstacles)
        )

    def describe(self, blocker: Box | Circle | Literal["arena"] | None) -> str:
        """A phrase for error messages describing what ``first_blocking`` returned."""
        if blocker is None:
            return "free"
        if blocker == "arena":
            return f"outside the arena [0, {self.width_m:.3f}] x [0, {self.height_m:.3f}] m"
        return f"inside {blocker.label()}"


#: Up to this many points, WorldMap.clearance measures each against its cell's candidates in
#: plain floats.
_FEW_POINTS = 8
#: From this many point-obstacle pairs, WorldMap.clearance measures the points against their
#: cells' candidates in one array pass (below it, against every obstacle: fewer array calls).
_MANY_PAIRS = 2048


#: Which coordinate of a ray's origin and inverse direction each box side (x0, x1, y0, y1) uses.
_XXYY = np.array([0, 0, 1, 1])
#: A slab's t that is 0 * inf (a ray along a side): entering at -inf, leaving at +inf.
_SLAB_NAN = np.array([-np.inf, np.inf, -np.inf, np.inf])


class _RayArrays:
    """The map's arrays in the shapes :meth:`WorldMap.raycast` broadcasts, made on first use,
    and the same map as plain floats for :meth:`cast_few`."""

    #: Up to this many rays, :meth:`WorldMap.raycast` casts each in plain floats.
    FEW_RAYS = 16

    def __init__(self, world: WorldMap) -> None:
        self.size = np.array([world.width_m, world.height_m])
        b, c = world._boxes, world._circles
        self.sides = b[:, [0, 2, 1, 3]].copy() if len(b) else None
        self.centres = c[None, :, :2].copy() if len(c) else None
        self.radii_sq = c[None, :, 2] ** 2 if len(c) else None
        self.width_m, self.height_m = float(world.width_m), float(world.height_m)
        self.box_sides = [tuple(row) for row in b[:, [0, 2, 1, 3]].tolist()]
        self.circle_rows = [(x, y, r * r) for x, y, r in c.tolist()]

    @staticmethod
    def float_pairs(items: list) -> bool:
        """Whether ``items`` are pairs (tuples or lists) of Python floats: rays that
        :meth:`cast_few` takes as they are (the array pass would read them the same)."""
        for item in items:
            if type(item) not in (tuple, list) or len(item) != 2:
                return False
            x, y = item
            if type(x) is not float or type(y) is not float:
                return False
        return True

    def cast_few(
        self, origins: list[list[float]], directions: list[list[float]]
    ) -> list[float] | None:
        """:meth:`WorldMap.raycast` of a few rays (lists of ``[x, y]``), one ray at a time in
        plain floats: the same operations on the same numbers as the array pass, so the same
        distances. ``None`` (the caller takes the array pass) when a ray has a zero or
        non-finite component, where the array pass's ``inf`` and ``nan`` rules apply.

        A box is skipped once the ray's entry into its x or y slab is no nearer than the best
        hit so far, or the ray leaves that slab behind its origin: either way the array pass's
        value for it (its entry, at least that far, or ``inf``) cannot lower the minimum.
        """
        width, height = self.width_m, self.height_m
        out = []
        for (ox, oy), (dx, dy) in zip(origins, directions, strict=True):
            if dx == 0.0 or dy == 0.0:
                return None
            ix = 1.0 / dx
            iy = 1.0 / dy
            check = ox + oy + ix + iy
            if check - check != 0.0:  # inf or nan somewhere
                return None
            # The arena walls: the exit of the ray from [0, W] x [0, H], per axis.
            ex = (width - ox) * ix if dx > 0.0 else -ox * ix
            ey = (height - oy) * iy if dy > 0.0 else -oy * iy
            best = ex if ex <= ey else ey
            if not best >= 0.0:
                best = 0.0
            for x0, x1, y0, y1 in self.box_sides:  # slab method
                t0 = (x0 - ox) * ix
                t1 = (x1 - ox) * ix
                if t0 <= t1:
                    lo_x, hi_x = t0, t1
                else:
                    lo_x, hi_x = t1, t0
                if lo_x >= best or hi_x < 0.0:
                    continue
                t2 = (y0 - oy) * iy
                t3 = (y1 - oy) * iy
                if t2 <= t3:
                    lo_y, hi_y = t2, t3
                else:
                    lo_y, hi_y = t3, t2
                near = lo_x if lo_x >= lo_y else lo_y
                far = hi_x if hi_x <= hi_y else hi_y
                ahead = near if near >= 0.0 else 0.0
                if far >= ahead and ahead < best:
                    best = ahead
            for cx, cy, radius_sq in self.circle_rows:
                rx = ox - cx
                ry = oy - cy
                bq = rx * dx + ry * dy
                cq = (rx * rx + ry * ry) - radius_sq
                disc = bq * bq - cq
                if disc >= 0.0:
                    root = math.sqrt(disc)
                    if -bq + root >= 0.0:
                        t = 0.0 if cq <= 0.0 else -bq - root
                        if not t >= 0.0:
                            t = 0.0
                        if t < best:
                            best = t
            out.append(best)
        return out


class _CellIndex:
    """Which obstacles can be nearest to a point, per cell of a square grid over the arena.

    A signed distance is 1-Lipschitz, so over a cell of half-diagonal ``R`` around centre
    ``c`` obstacle ``i``'s lies within ``sdf_i(c) +- R``; an obstacle whose lower bound exceeds
    the least upper bound (the walls' included) is never the nearest anywhere in the cell and
    is left out. A query then evaluates only the candidates, in plain floats with
    :meth:`WorldMap.obstacle_clearance`'s arithmetic (``np.hypot`` off a box's corner; beside
    a face the hypotenuse is the one positive offset exactly, so that offset is taken), so its
    minimum is the same number. Hand-written because no library answers exact nearest-box
    queries for a handful of points without array overhead that costs more than the query.
    """

    def __init__(self, world: WorldMap, cell_m: float = 0.1) -> None:
        self.width_m, self.height_m = world.width_m, world.height_m
        self.nx = max(1, math.ceil(world.width_m / cell_m))
        self.ny = max(1, math.ceil(world.height_m / cell_m))
        self.hx, self.hy = world.width_m / self.nx, world.height_m / self.ny
        gx = (np.arange(self.nx) + 0.5) * self.hx
        gy = (np.arange(self.ny) + 0.5) * self.hy
        centres = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
        reach = 0.5 * math.hypot(self.hx, self.hy) * (1 + 1e-9) + 1e-12
        boxes = world._box_sdf(centres) if len(world._boxes) else np.zeros((len(centres), 0))
        circles = world._circle_sdf(centres) if len(world._circles) else np.zeros((len(centres), 0))
        upper = world.wall_clearance(centres) + reach
        if boxes.shape[1]:
            upper = np.minimum(upper, boxes.min(axis=1) + reach)
        if circles.shape[1]:
            upper = np.minimum(upper, circles.min(axis=1) + reach)
        keep = np.hstack(((boxes - reach) <= upper[:, None], (circles - reach) <= upper[:, None]))
        # Neighbouring cells mostly share their candidates: one tuple per distinct set.
        if keep.shape[1] <= 62:  # each row's set as the bits of one integer: a quick sort
            bits = keep.astype(np.int64) @ (np.int64(1) << np.arange(keep.shape[1], dtype=np.int64))
            _, first, which = np.unique(bits, return_index=True, return_inverse=True)
            patterns = keep[first]
        else:
            patterns, which = np.unique(keep, axis=0, return_inverse=True)
        box_rows, circle_rows = world._boxes.tolist(), world._circles.tolist()
        nb = len(box_rows)
        sets = [
            (
                tuple(box_rows[j] for j in np.flatnonzero(row[:nb])),
                tuple(circle_rows[j] for j in np.flatnonzero(row[nb:])),
            )
            for row in patterns
        ]
        self.cells = [sets[k] for k in np.ravel(which).tolist()]
        # The same candidates as flat index lists per cell, for clearance_many: row r of
        # ``self.boxes`` / ``self.circles`` (the map's, plus one last row infinitely far away,
        # so that every cell has at least one candidate of each kind) for cell c at
        # ``flat[offset[c] : offset[c] + count[c]]``.
        far_box = np.array([[np.inf, np.inf, -np.inf, -np.inf]])
        far_circle = np.array([[np.inf, np.inf, 0.0]])
        self.boxes = np.vstack([world._boxes, far_box])
        self.circles = np.vstack([world._circles, far_circle])
        self.box_lists = _flat_lists(keep[:, :nb])
        self.circle_lists = _flat_lists(keep[:, nb:])

    def clearance_many(self, p: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Signed clearance of points (N, 2), or ``None`` if one lies outside the grid.

        Each point is measured against its cell's candidates with
        :meth:`WorldMap.obstacle_clearance`'s array arithmetic (the same operations on the
        same numbers), as one flat array of (point, candidate) pairs reduced per point.
        """
        x, y = p[:, 0], p[:, 1]
        if not (
            np.all(x >= 0.0) and np.all(x < self.width_m) and np.all(y >= 0.0)
            and np.all(y < self.height_m)
        ):  # fmt: skip
            return None
        i = np.minimum((x / self.hx).astype(np.intp), self.nx - 1)
        j = np.minimum((y / self.hy).astype(np.intp), self.ny - 1)
        cell = i * self.ny + j
        wall = np.minimum(np.minimum(x, self.width_m - x), np.minimum(y, self.height_m - y))
        best = wall
        for lists, table, kind in (
            (self.box_lists, self.boxes, "box"),
            (self.circle_lists, self.circles, "circle"),
        ):
            if lists is None:
                continue
            flat, offset, count = lists
            n = count[cell]
            ends = np.cumsum(n)
            firsts = ends - n
            owner = np.repeat(np.arange(len(p)), n)
            pos = np.arange(int(ends[-1])) - np.repeat(firsts - offset[cell], n)
            ob = table[flat[pos]]
            px, py = x[owner], y[owner]
            if kind == "box":
                dx = np.maximum(ob[:, 0] - px, px - ob[:, 2])
                dy = np.maximum(ob[:, 1] - py, py - ob[:, 3])
                outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
                inside = np.minimum(np.maximum(dx, dy), 0.0)
                d = outside + inside
            else:
                d = np.hypot(px - ob[:, 0], py - ob[:, 1]) - ob[:, 2]
            best = np.minimum(best, np.minimum.reduceat(d, firsts))
        return best

    def clearance(self, points: list[list[float]]) -> list[float] | None:
        """Signed clearance of each point, or ``None`` if one lies outside the grid."""
        out = []
        width, height, ny, hx, hy = self.width_m, self.height_m, self.ny, self.hx, self.hy
        last_i, last_j, cells = self.nx - 1, ny - 1, self.cells
        hypot = np.hypot
        # Conditional expressions in place of min(a, b) (which is ``b if b < a else a``).
        for x, y in points:
            if not (0.0 <= x < width and 0.0 <= y < height):
                return None
            i, j = int(x / hx), int(y / hy)
            boxes, circles = cells[
                (i if i < last_i else last_i) * ny + (j if j < last_j else last_j)
            ]
            best = math.inf
            for x0, y0, x1, y1 in boxes:
                dx = x0 - x if x0 - x >= x - x1 else x - x1
                dy = y0 - y if y0 - y >= y - y1 else y - y1
                if dx > 0.0 and dy > 0.0:
                    d = float(hypot(dx, dy)) + 0.0  # outside, off a corner: inside term 0
                else:
                    outside = (dx if dx > 0.0 else 0.0) + (dy if dy > 0.0 else 0.0)
                    inside = dx if dx >= dy else dy
                    d = outside + (inside if inside < 0.0 else 0.0)
                if d < best:
                    best = d
            for cx, cy, r in circles:
                d = float(hypot(x - cx, y - cy)) - r
                if d < best:
                    best = d
            across, up = width - x, height - y
            wall_x = across if across < x else x
            wall_y = up if up < y else y
            wall = wall_y if wall_y < wall_x else wall_x
            out.append(wall if wall < best else best)
        return out


def _flat_lists(
    keep: NDArray[np.bool_],
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]] | None:
    """Per row of ``keep`` (cells x obstacles of one kind) the columns it keeps, as one flat
    array with per-row offsets and counts; a row keeping none gets column ``keep.shape[1]``
    (the table's infinitely far row) instead. None when there are no obstacles of the kind."""
    if keep.shape[1] == 0:
        return None
    empty = ~keep.any(axis=1)
    padded = np.hstack([keep, empty[:, None]])
    rows, cols = np.nonzero(padded)  # column ``far`` == keep.shape[1]: the far row
    count = np.bincount(rows, minlength=len(keep)).astype(np.intp)
    offset = (np.cumsum(count) - count).astype(np.intp)
    return cols.astype(np.intp), offset, count


def _min_into(out: NDArray[np.float64], rows: NDArray[np.intp], values: NDArray) -> None:
    """``np.minimum.at(out, rows, values)`` for ``rows`` sorted (as ``np.nonzero`` gives
    them): one ``minimum.reduceat`` per run of equal rows."""
    firsts = np.flatnonzero(np.concatenate(([True], rows[1:] != rows[:-1])))
    at = rows[firsts]
    out[at] = np.minimum(out[at], np.minimum.reduceat(values, firsts))


def _point_segment_distance(
    p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance from points p[i] to segments a[i]-b[i] (all (S, 2))."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    t = np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0.0, dd, 1.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[:, None] * d - p
    return np.hypot(q[:, 0], q[:, 1])


# Below this many point-vertex pairs, measuring every segment is cheaper than a k-d tree.
_BRUTE_FORCE_PAIRS = 20_000


def distance_to_polyline(points_xy: ArrayLike, polyline_xy: ArrayLike) -> NDArray[np.float64]:
    """Exact distance (m) from each point to the nearest point of a polyline's segments.

    For many pairs a k-d tree of the vertices bounds the search: a segment nearer than the
    nearest vertex ``d_v`` has an end within ``d_v`` plus the longest segment, so only the
    segments at the vertices in that ball are measured.

    Args:
        points_xy: Query points, shape (N, 2) (m).
        polyline_xy: Polyline vertices, shape (M, 2), M >= 1 (m).

    Returns:
        Shape (N,).

    Raises:
        ValueError: If the polyline has no vertex.
    """
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    line = np.asarray(polyline_xy, dtype=np.float64).reshape(-1, 2)
    if len(line) == 0:
        raise ValueError("polyline_xy: expected at least one vertex, got none")
    if len(line) == 1:
        return np.hypot(*(p - line[0]).T)
    if len(p) * len(line) <= _BRUTE_FORCE_PAIRS:
        a, b = line[:-1], line[1:]
        n, m = len(p), len(a)
        gaps = _point_segment_distance(
            np.repeat(p, m, axis=0), np.tile(a, (n, 1)), np.tile(b, (n, 1))
        )
        return gaps.reshape(n, m).min(axis=1) if n else np.zeros(0)
    tree = cKDTree(line)
    nearest, _ = tree.query(p)
    longest = float(np.hypot(*np.diff(line, axis=0).T).max())
    balls = tree.query_ball_point(p, nearest + longest + 1e-12)
    counts = np.fromiter((len(b) for b in balls), dtype=np.intp, count=len(p))
    vertex = np.concatenate([np.asarray(b, dtype=np.intp) for b in balls])
    owner = np.repeat(np.arange(len(p)), counts)
    segment = np.concatenate((vertex - 1, vertex))  # the segments either side of each vertex
    owner = np.concatenate((owner, owner))
    valid = (segment >= 0) & (segment < len(line) - 1)
    segment, owner = segment[valid], owner[valid]
    gaps = _point_segment_distance(p[owner], line[segment], line[segment + 1])
    out = nearest.copy()
    np.minimum.at(out, owner, gaps)
    return out


_CORNER_X = np.array([0, 2, 2, 0])
_CORNER_Y = np.array([1, 1, 3, 3])


def _segment_box_distance(
    a: NDArray[np.float64], b: NDArray[np.float64], box: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance from segments a[i]-b[i] to boxes box[i] = (x0, y0, x1, y1); 0 if they meet."""
    x0, y0, x1, y1 = box[:, 0], box[:, 1], box[:, 2], box[:, 3]

    def point_box(p: NDArray[np.float64]) -> NDArray[np.float64]:
        dx = np.maximum(np.maximum(x0 - p[:, 0], p[:, 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - p[:, 1], p[:, 1] - y1), 0.0)
        return np.hypot(dx, dy)

    d = b - a
    d0, d1 = d[:, 0, None], d[:, 1, None]
    a0, a1 = a[:, 0, None], a[:, 1, None]
    # The four corners (x0, y0), (x1, y0), (x1, y1), (x0, y1) at once, with
    # _point_segment_distance's arithmetic (its two-term dot products spelled out: the same
    # numbers as einsum's).
    cx, cy = box[:, _CORNER_X], box[:, _CORNER_Y]
    dd = d0[:, 0] * d0[:, 0] + d1[:, 0] * d1[:, 0]
    dd = np.where(dd > 0.0, dd, 1.0)
    px, py = cx - a0, cy - a1
    t = np.clip((px * d0 + py * d1) / dd[:, None], 0.0, 1.0)
    corners = np.hypot(a0 + t * d0 - cx, a1 + t * d1 - cy).min(axis=1)
    dist = np.minimum(np.minimum(point_box(a), point_box(b)), corners)
    side = d0 * py - d1 * px
    side_min, side_max = side.min(axis=1), side.max(axis=1)
    overlap = (
        (np.minimum(a[:, 0], b[:, 0]) <= x1)
        & (np.maximum(a[:, 0], b[:, 0]) >= x0)
        & (np.minimum(a[:, 1], b[:, 1]) <= y1)
        & (np.maximum(a[:, 1], b[:, 1]) >= y0)
    )
    meets = overlap & (side_min <= 0.0) & (side_max >= 0.0)
    return np.where(meets, 0.0, dist)


def require_free(
    world: WorldMap, which: str, xy: ArrayLike, margin_m: float
) -> NDArray[np.float64]:
    """Return ``xy`` as a (2,) array, or raise if it is not free at ``margin_m``.

    Raises:
        InvalidEndpointError: naming ``which`` ("start" or "goal"), the coordinates and what the
            point is in: an obstacle, "outside the arena", or too close to the arena wall.
    """
    p = _as_points(xy).reshape(2)
    if not np.all(np.isfinite(p)):
        raise InvalidEndpointError(f"{which} ({p[0]}, {p[1]}) must have finite coordinates")
    blocker = world.first_blocking(p, margin_m)
    if blocker is None:
        return p
    where = world.describe(blocker)
    if blocker == "arena" and float(world.wall_clearance(p)) >= 0.0:
        where = f"closer than {margin_m:.3f} m to the arena wall"
    elif blocker != "arena":
        where += f" inflated by {margin_m:.3f} m (robot radius + clearance)"
    raise InvalidEndpointError(f"{which} ({p[0]:.3f}, {p[1]:.3f}) m is {where}")
