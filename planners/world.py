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
        horizontal, as a rangefinder's are; the map is 2-D.

        Args:
            origins_xy: Ray origins, shape (N, 2), world frame (m).
            directions_xy: Unit directions, shape (N, 2).

        Returns:
            Shape (N,): the distance to the first hit (``inf`` when nothing is hit, which only
            happens for a ray starting outside the arena and pointing away from it).
        """
        o = np.asarray(origins_xy, dtype=np.float64).reshape(-1, 2)
        d = np.asarray(directions_xy, dtype=np.float64).reshape(-1, 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            # The arena walls: the exit of the ray from [0, W] x [0, H].
            tx = np.where(
                d[:, 0] > 0,
                (self.width_m - o[:, 0]) * inv[:, 0],
                np.where(d[:, 0] < 0, -o[:, 0] * inv[:, 0], np.inf),
            )
            ty = np.where(
                d[:, 1] > 0,
                (self.height_m - o[:, 1]) * inv[:, 1],
                np.where(d[:, 1] < 0, -o[:, 1] * inv[:, 1], np.inf),
            )
            best = np.maximum(np.minimum(tx, ty), 0.0)
            if len(self._boxes):  # slab method
                b = self._boxes
                t1 = (b[None, :, 0] - o[:, None, 0]) * inv[:, None, 0]
                t2 = (b[None, :, 2] - o[:, None, 0]) * inv[:, None, 0]
                t3 = (b[None, :, 1] - o[:, None, 1]) * inv[:, None, 1]
                t4 = (b[None, :, 3] - o[:, None, 1]) * inv[:, None, 1]
                if not d.all():  # 0 * inf where a ray runs along a box side: inside the slab
                    t1, t2 = np.nan_to_num(t1, nan=-np.inf), np.nan_to_num(t2, nan=np.inf)
                    t3, t4 = np.nan_to_num(t3, nan=-np.inf), np.nan_to_num(t4, nan=np.inf)
                near = np.maximum(np.minimum(t1, t2), np.minimum(t3, t4))
                far = np.minimum(np.maximum(t1, t2), np.maximum(t3, t4))
                hit = far >= np.maximum(near, 0.0)
                t = np.where(hit, np.maximum(near, 0.0), np.inf)
                best = np.minimum(best, t.min(axis=1))
            if len(self._circles):
                c = self._circles
                rel = o[:, None, :] - c[None, :, :2]
                bq = (rel * d[:, None, :]).sum(axis=2)
                cq = (rel**2).sum(axis=2) - c[None, :, 2] ** 2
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

        Args:
            points_xy: array of shape (..., 2), world frame (m).

        Returns:
            Array of shape (...): positive in free space, negative inside an obstacle or
            outside the arena.
        """
        p = _as_points(points_xy)
        return np.minimum(self.wall_clearance(p), self.obstacle_clearance(p))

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
                d = _segment_box_distance(a[si], b[si], bx[bi])
                np.minimum.at(out, si, d)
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
                d = _point_segment_distance(c[ci, :2], a[si], b[si]) - c[ci, 2]
                np.minimum.at(out, si, d)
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
    dist = np.minimum(point_box(a), point_box(b))
    side_min = np.full(len(a), np.inf)
    side_max = np.full(len(a), -np.inf)
    for cx, cy in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
        corner = np.column_stack([cx, cy])
        dist = np.minimum(dist, _point_segment_distance(corner, a, b))
        side = d[:, 0] * (cy - a[:, 1]) - d[:, 1] * (cx - a[:, 0])
        side_min = np.minimum(side_min, side)
        side_max = np.maximum(side_max, side)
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
