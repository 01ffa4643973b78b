"""Perception: rangefinder readings to unexpected obstacle points, and their short memory.

Each control period :meth:`Perception.perceive`

1. turns every finite rangefinder reading into a point in the world frame,
2. drops the points that lie on the known map (the robot knows its map, so a wall it planned
   around is no surprise), keeping the rest as *unexpected* points,
3. forgets remembered points that a ray now sees through while something moves (see
   :class:`~khepera_mj.navigation.moving.MovingObstacles`): the trail a moving obstacle leaves
   in the memory is not there any more, and, while yielding is on, that trail is its sweep,
4. remembers the unexpected points for ``memory_s``, so that an obstacle that slips out of the
   sensors' cones is not forgotten at once,

and returns it all as one :class:`Percept`. Numpy, and plain floats where a step's handful of
readings makes array calls cost more than the arithmetic (the same operations in the same
order, so the same numbers).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from khepera_mj.geometry import SensorLayout
from khepera_mj.navigation.moving import MovingObstacles, pairwise
from khepera_mj.navigation.params import PerceptionParams
from khepera_mj.navigation.tracks import ObstacleTracker, RayHistory, Track
from planners.world import WorldMap

#: A new hit this close (m) to a remembered point refreshes it instead of piling up.
MERGE_M = 0.02


@dataclasses.dataclass(frozen=True)
class Percept:
    """What the sensors said in one control period (world frame, m).

    Attributes:
        ranges_m: The readings, in the order of :attr:`SensorLayout.angles_rad`.
        unexpected: Which readings the known map does not explain (bool per sensor).
        seen: Points (N, 2) of this period's unexpected readings.
        memory: The remembered unexpected points (M, 2) that are the avoider's business (those
            on a moving obstacle's sweep left out).
        cone_points: Points (3 N, 2) at each unexpected reading's range on its sensor's axis
            and both edge rays (the reading may come from anywhere in the cone).
        moving_points: The cluster of this period's hits seen moving, or ``None``.
        moving_velocity_mps: Its estimated velocity (2,), or ``None``.
        tracks: The obstacle tracks after this period's update (static and moving, see
            :mod:`~khepera_mj.navigation.tracks`); empty without a tracker.
    """

    ranges_m: np.ndarray
    unexpected: np.ndarray
    seen: np.ndarray
    memory: np.ndarray
    cone_points: np.ndarray
    moving_points: np.ndarray | None
    moving_velocity_mps: np.ndarray | None
    tracks: tuple[Track, ...] = ()

    @property
    def moving_tracks(self) -> tuple[Track, ...]:
        """The confirmed tracks whose velocity is significant."""
        return tuple(t for t in self.tracks if t.moving)


class ObstacleMemory:
    """Unexpected points seen recently, each with when it was last seen, the direction of the
    ray that hit it and for how many periods in a row a ray has proved it gone.

    Args:
        params: Perception settings (``memory_s`` and the ``proof_*`` fields).
        layout: Rangefinder placement (the carving rays).
    """

    def __init__(self, params: PerceptionParams, layout: SensorLayout) -> None:
        self.params = params
        self.layout = layout
        self._angles = layout.angles_rad
        self._max_ranges = layout.max_ranges_m
        self.clear()

    def clear(self) -> None:
        """Forgets every point."""
        self._points = np.zeros((0, 2))  # replaced on change, never written to
        self._view: np.ndarray | None = None  # its read-only view, made once per change
        self._ray = np.zeros((0, 2))  # the direction of the ray that hit each point
        # The same points as lists (for the plain-float merge test), and, as lists, when each
        # was last seen and for how many periods in a row it was proved gone: those change
        # most periods, the points and rays seldom (a new hit mostly refreshes one).
        self._rows: list[list[float]] = []
        self._seen_s: list[float] = []
        self._proved: list[int] = []

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def points(self) -> np.ndarray:
        """The remembered points (M, 2), world frame (m); read-only."""
        view = self._view
        if view is None or view.base is not self._points:  # the points were replaced
            view = self._points.view()
            view.flags.writeable = False
            self._view = view
        return view

    @property
    def proved_periods(self) -> np.ndarray:
        """For each remembered point, for how many periods in a row a ray proved it gone."""
        return np.array(self._proved, dtype=int)

    def _keep(self, keep: list[bool] | np.ndarray) -> None:
        """Keeps the points marked in ``keep`` (bool per point), forgets the others."""
        index = np.flatnonzero(keep)
        self._points, self._ray = self._points[index], self._ray[index]
        rows = index.tolist()
        self._rows = [self._rows[i] for i in rows]
        self._seen_s = [self._seen_s[i] for i in rows]
        self._proved = [self._proved[i] for i in rows]

    def remember(self, points: np.ndarray, time_s: float, xy: np.ndarray) -> None:
        """Forgets the points older than ``memory_s``, then adds ``points`` (N, 2), seen at
        ``time_s`` from the robot at ``xy``; a new point within ``MERGE_M`` of a remembered one
        refreshes it instead."""
        memory_s = self.params.memory_s
        keep = [time_s - s <= memory_s for s in self._seen_s]
        if not all(keep):
            self._keep(keep)
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if not len(points):
            return
        new = points.tolist()
        rows = self._rows
        if rows:
            # pairwise(memory, points) < MERGE_M, one np.hypot of every pair
            dx = [mx - px for mx, _ in rows for px, _ in new]
            dy = [my - py for _, my in rows for _, py in new]
            near = (np.hypot(dx, dy) < MERGE_M).tolist()
            n = len(new)
            seen, proved = self._seen_s, self._proved
            if n == 1:  # one new hit (the common case): near is one flag per remembered point
                merged = False
                for i, hit in enumerate(near):
                    if hit:  # refreshed
                        seen[i] = time_s
                        proved[i] = 0
                        merged = True
                if merged:
                    return
            else:
                merged_any = [False] * n
                for i in range(len(rows)):
                    pairs = near[i * n : (i + 1) * n]
                    if any(pairs):  # refreshed
                        seen[i] = time_s
                        proved[i] = 0
                        for j, hit in enumerate(pairs):
                            merged_any[j] = merged_any[j] or hit
                new = [p for p, m in zip(new, merged_any, strict=True) if not m]
                if not new:
                    return
        x, y = np.asarray(xy, dtype=float).tolist()
        away_x = [px - x for px, _ in new]
        away_y = [py - y for _, py in new]
        norms = np.maximum(np.hypot(away_x, away_y), 1e-9).tolist()
        rays = [(ax / d, ay / d) for ax, ay, d in zip(away_x, away_y, norms, strict=True)]
        self._points = np.vstack((self._points, new))
        self._ray = np.vstack((self._ray, rays))
        self._rows = rows + new
        self._seen_s = self._seen_s + [time_s] * len(new)
        self._proved = self._proved + [0] * len(new)

    def carve(
        self,
        pose: np.ndarray,
        ranges_m: np.ndarray,
        forget: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        rays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Forgets remembered points that a ray now sees through (the obstacle has moved).

        A remembered point within 1.5 cm of a ray, and more than 3 cm short of where that ray
        now ends (its hit, or its maximum range when it saw nothing), is no longer there.

        Args:
            pose: ``(x_m, y_m, heading_rad)``.
            ranges_m: This period's readings.
            forget: ``None`` to drop every point seen through; or a function called with the
                points seen through (K, 2) and whether each is proved gone (K,) (see
                ``PerceptionParams.proof_ray_m``), that says which to drop (not called when
                no point is seen through).
            rays: :func:`sensor_rays` of ``pose`` and ``ranges_m`` when the caller has them.
        """
        if not self._rows:
            return
        if rays is None:
            rays = sensor_rays(
                np.asarray(pose, dtype=float),
                np.asarray(ranges_m, dtype=float),
                self._angles,
                self._max_ranges,
                self.layout.rim_radius_m,
            )
        origin, direction, reach = rays
        points = self._points
        rel_x = points[None, :, 0] - origin[:, 0:1]
        rel_y = points[None, :, 1] - origin[:, 1:2]
        dx, dy = direction[:, 0:1], direction[:, 1:2]
        along = rel_x * dx + rel_y * dy
        signed = rel_x * dy - rel_y * dx
        across = np.abs(signed)
        short = (along > 0.0) & (along < reach[:, None] - 0.03)
        seen_through = (across < 0.015) & short
        if not np.count_nonzero(seen_through):  # nothing seen through: nothing proved gone
            if forget is not None:
                self._proved = [0] * len(self._proved)
            return
        keep = ~seen_through.any(axis=0)
        carved = points[~keep]
        if forget is not None:
            # A ray that sees through a remembered point proves it gone if it runs along the
            # ray that hit it (the same line of sight now reaches farther), or crosses a
            # surface of remembered points (some of them, short of its end, on either side of
            # it). One that only skims a surface (along a face, past a corner) has them all on
            # one side and proves nothing about them. A lost or noisy reading may reach too far
            # once: it takes ``proof_periods`` periods in a row.
            p = self.params
            ray_ids, columns = np.nonzero(seen_through[:, ~keep])
            cosine = (direction[ray_ids] * self._ray[~keep][columns]).sum(axis=1)
            aligned = (cosine >= math.cos(p.proof_ray_rad)) & (
                across[:, ~keep][ray_ids, columns] < p.proof_ray_m
            )
            crossed = np.zeros(len(carved), dtype=bool)
            crossed[columns[aligned]] = True
            near = pairwise(carved, points) <= p.proof_surface_m
            for ray, k in zip(ray_ids, columns, strict=True):
                if not crossed[k]:
                    side = signed[ray, near[k] & short[ray]]
                    crossed[k] = (side > p.proof_ray_m).any() and (side < -p.proof_ray_m).any()
            now = np.zeros(len(keep), dtype=bool)
            now[~keep] = crossed
            proved_now = np.where(now, np.array(self._proved, dtype=int) + 1, 0)
            self._proved = proved_now.tolist()
            proved = proved_now[~keep] >= p.proof_periods
            keep[~keep] = ~np.asarray(forget(carved, proved), dtype=bool)
        self._keep(keep)


class Perception:
    """Readings to points, the known-map filter and the obstacle memory.

    Args:
        known_map: The map the robot was given (the planner's map).
        layout: Rangefinder placement.
        params: Perception settings.
        moving: The moving-obstacle tracker whose motion and sweep the memory is carved by.
        tracker: The obstacle tracker fed with each period's unexpected points (``None``:
            no tracks).
    """

    def __init__(
        self,
        known_map: WorldMap,
        layout: SensorLayout,
        params: PerceptionParams,
        moving: MovingObstacles,
        tracker: ObstacleTracker | None = None,
    ) -> None:
        self.tracker = tracker
        self.rays = RayHistory(tracker.params.ray_window_s) if tracker is not None else None
        self.known_map = known_map
        self.layout = layout
        self.params = params
        self.moving = moving
        self.memory = ObstacleMemory(params, layout)
        self._angles = layout.angles_rad
        self._max_ranges = layout.max_ranges_m
        self._fans = layout.beam_half_angles_rad
        self._has_fans = bool(self._fans.any())
        self._rim = float(layout.rim_radius_m)
        self._max_list = self._max_ranges.tolist()

    def reset(self) -> None:
        """Nothing remembered, no tracks (the moving-obstacle tracker is reset by its owner)."""
        self.memory.clear()
        if self.tracker is not None:
            self.tracker.reset()
            self.rays.clear()

    def _bearings(self, heading: float) -> tuple[list[float], list[float], tuple | None]:
        """Cosine and sine of each sensor's axis (world frame) at ``heading``, and for sensors
        with a cone those of its edge rays (``None`` when every sensor is a single ray).

        One ``np.cos`` / ``np.sin`` of all the sensors: element by element the same numbers
        as of any subset of them.
        """
        axis = heading + self._angles
        cos, sin = np.cos(axis).tolist(), np.sin(axis).tolist()
        if not self._has_fans:
            return cos, sin, None
        # The edge rays axis + fan * (1, -1): the same sums as axis + fan and axis - fan.
        left, right = axis + self._fans, axis - self._fans
        edges = (
            np.cos(left).tolist(), np.sin(left).tolist(),
            np.cos(right).tolist(), np.sin(right).tolist(),
        )  # fmt: skip
        return cos, sin, edges

    def _unexpected(
        self, x: float, y: float, ranges: list[float], cos: list[float], sin: list[float],
        edges: tuple | None,
    ) -> list[bool]:  # fmt: skip
        """:meth:`unexpected_mask` on plain floats (the same operations, one sensor at a time
        but for one :meth:`WorldMap.raycast` of all their rays)."""
        ok = [i for i, r in enumerate(ranges) if 0.0 < r < math.inf]  # usable()
        mask = [False] * len(ranges)
        if not ok:
            return mask
        rim = self._rim
        origins, directions = [], []
        for i in ok:
            c, s = cos[i], sin[i]
            origin = (c * rim + x, s * rim + y)
            if edges is None:
                origins.append(origin)
                directions.append((c, s))
            else:
                origins += (origin, origin, origin)
                directions += ((c, s), (edges[0][i], edges[1][i]), (edges[2][i], edges[3][i]))
        expected = self.known_map.raycast(origins, directions).tolist()
        if edges is not None:
            expected = [min(expected[k : k + 3]) for k in range(0, len(expected), 3)]
        tolerance = self.params.known_tolerance_m
        for i, e in zip(ok, expected, strict=True):
            mask[i] = ranges[i] < e - tolerance
        return mask

    def hit_points(self, pose: Sequence[float], ranges_m: np.ndarray) -> np.ndarray:
        """World-frame points (N, 2) of the finite readings (IR first, then ultrasonic)."""
        x, y, a = (float(v) for v in pose)
        ranges = np.asarray(ranges_m, dtype=float).tolist()
        cos, sin, _ = self._bearings(a)
        use = [0.0 < r < math.inf for r in ranges]  # usable()
        return self._hits(x, y, ranges, use, cos, sin)

    def _hits(
        self, x: float, y: float, ranges: list[float], which: list[bool], cos: list[float],
        sin: list[float],
    ) -> np.ndarray:  # fmt: skip
        """The points (N, 2) of the readings marked in ``which`` (usable ones)."""
        rim = self._rim
        points = []
        for r, w, c, s in zip(ranges, which, cos, sin, strict=True):
            if w:
                reach = rim + r
                points += (x + reach * c, y + reach * s)
        return np.array(points, dtype=float).reshape(-1, 2)  # from a flat list: cheaper

    def unexpected_mask(self, pose: Sequence[float], ranges_m: np.ndarray) -> np.ndarray:
        """Which readings the known map does not explain (bool per sensor).

        Each sensor sees a cone (its axis and +-half-angle rays), so a reading says how far
        the nearest echo is, not exactly where. The map explains a reading when the nearest
        known surface along the sensor's rays is no farther than the reading plus
        ``known_tolerance_m``; anything nearer is unexpected, and is placed on the axis.
        """
        x, y, a = (float(v) for v in pose)
        ranges = np.asarray(ranges_m, dtype=float).tolist()
        cos, sin, edges = self._bearings(a)
        return np.array(self._unexpected(x, y, ranges, cos, sin, edges), dtype=bool)

    def unexpected_points(self, pose: Sequence[float], ranges_m: np.ndarray) -> np.ndarray:
        """World-frame points (N, 2) of the readings the known map does not explain."""
        x, y, a = (float(v) for v in pose)
        ranges = np.asarray(ranges_m, dtype=float).tolist()
        cos, sin, edges = self._bearings(a)
        unexpected = self._unexpected(x, y, ranges, cos, sin, edges)
        return self._hits(x, y, ranges, unexpected, cos, sin)

    def cone_points(
        self, pose: np.ndarray, ranges_m: np.ndarray, unexpected: np.ndarray
    ) -> np.ndarray:
        """Points at the reading's range on the axis and both edge rays of each unexpected
        reading's cone (3 N, 2)."""
        x, y, a = (float(v) for v in pose)
        ranges = np.asarray(ranges_m, dtype=float).tolist()
        cos, sin, edges = self._bearings(a)
        return self._cones(x, y, ranges, np.asarray(unexpected).tolist(), cos, sin, edges)

    def _cones(
        self, x: float, y: float, ranges: list[float], unexpected: list[bool],
        cos: list[float], sin: list[float], edges: tuple | None,
    ) -> np.ndarray:  # fmt: skip
        """:meth:`cone_points` on plain floats."""
        rim = self._rim
        points = []
        for i, u in enumerate(unexpected):
            if u:
                r, c, s = ranges[i], cos[i], sin[i]
                ox, oy = x + c * rim, y + s * rim
                if edges is None:  # every ray of the cone is its axis
                    px, py = ox + r * c, oy + r * s
                    points += (px, py, px, py, px, py)
                else:
                    points += (
                        ox + r * c, oy + r * s,
                        ox + r * edges[0][i], oy + r * edges[1][i],
                        ox + r * edges[2][i], oy + r * edges[3][i],
                    )  # fmt: skip
        return np.array(points, dtype=float).reshape(-1, 2)

    def _rays(
        self, x: float, y: float, ranges: list[float], cos: list[float], sin: list[float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`sensor_rays` on plain floats (one array of all of it, and views of that)."""
        rim = self._rim
        rows = []
        for r, limit, c, s in zip(ranges, self._max_list, cos, sin, strict=True):
            reach = r if r - r == 0.0 else limit  # finite, or the maximum range
            if reach > 0.0:
                rows += (x + rim * c, y + rim * s, c, s, reach)
        table = np.array(rows, dtype=float).reshape(-1, 5)
        return table[:, 0:2], table[:, 2:4], table[:, 4]

    def _track(
        self, rays: tuple[np.ndarray, np.ndarray, np.ndarray], seen: np.ndarray, time_s: float
    ) -> tuple[Track, ...]:
        """Updates the obstacle tracks with this period's unexpected points, each marked when
        it lies where an earlier ray saw through; then keeps this period's rays (axes)."""
        intrusions = self.rays.intrusions(seen, time_s)
        tracks = tuple(self.tracker.update(seen, time_s, intrusions))
        self.rays.add(*rays, time_s)
        return tracks

    def perceive(self, pose: np.ndarray, ranges_m: np.ndarray, time_s: float) -> Percept:
        """This period's unexpected points, the memory updated with them.

        Args:
            pose: Estimated ``(x_m, y_m, heading_rad)``, world frame.
            ranges_m: Rangefinder distances from the rim (m), ``inf`` for no echo.
            time_s: Episode time (s).
        """
        pose = np.asarray(pose, dtype=float)
        xy = pose[:2]
        ranges_m = np.asarray(ranges_m, dtype=float)
        x, y, a = pose.tolist()
        ranges = ranges_m.tolist()
        cos, sin, edges = self._bearings(a)
        unexpected_list = self._unexpected(x, y, ranges, cos, sin, edges)
        unexpected = np.array(unexpected_list, dtype=bool)
        seen = self._hits(x, y, ranges, unexpected_list, cos, sin)
        moving = self.moving
        moving_points, moving_velocity = moving.update(time_s, seen, xy)
        tracing = moving.tracing(time_s)
        sweep = moving.sweep
        carving = (moving_points is not None or tracing) and len(self.memory)
        rays = None
        if carving or self.tracker is not None:
            rays = self._rays(x, y, ranges, cos, sin)
        if carving:
            # Something moves: the trail it leaves in the memory is not there any more, and
            # (while yielding is on) that trail is where it sweeps.

            def swept(carved: np.ndarray, crossed: np.ndarray) -> np.ndarray:
                if moving_points is not None:
                    return np.ones(len(carved), dtype=bool)
                # A point on a known surface (a corner seen at a grazing angle) never moved.
                off_map = self.known_map.clearance(carved) > self.params.known_tolerance_m
                sweep.add(carved[off_map & crossed], time_s)
                return sweep.contains(carved)

            self.memory.carve(pose, ranges_m, forget=swept if tracing else None, rays=rays)
        sweep.forget(time_s)
        tracks = () if self.tracker is None else self._track(rays, seen, time_s)
        self.memory.remember(seen, time_s, xy)
        memory = self.memory.points
        if len(sweep):
            # What lies on the sweep is the moving obstacle's business: the yield's.
            memory = memory[~sweep.contains(memory)]
        return Percept(
            ranges_m=ranges_m,
            unexpected=unexpected,
            seen=seen,
            memory=memory,
            cone_points=self._cones(x, y, ranges, unexpected_list, cos, sin, edges),
            moving_points=moving_points,
            moving_velocity_mps=moving_velocity,
            tracks=tracks,
        )


def sensor_rays(
    pose: np.ndarray,
    ranges_m: np.ndarray,
    angles_rad: np.ndarray,
    max_ranges_m: np.ndarray,
    rim_radius_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rays of a period's readings, from the rim along each sensor's axis.

    Args:
        pose: ``(x_m, y_m, heading_rad)``, world frame.
        ranges_m: The readings (``inf``: no echo).
        angles_rad: Each sensor's bearing on the body (see :class:`SensorLayout`)...
        max_ranges_m: ...its maximum range (m)...
        rim_radius_m: ...and the radius (m) of the rim the sensors sit on.

    Returns:
        Origins (K, 2) and unit directions (K, 2), world frame, and how far each ray reached
        (K,) m: its reading, or the maximum range when it saw nothing. A reading of 0 (the
        ultrasonic "too near to measure") has no ray.
    """
    reach = np.where(np.isfinite(ranges_m), ranges_m, max_ranges_m)
    valid = reach > 0.0
    bearing = pose[2] + angles_rad[valid]
    directions = _columns((np.cos(bearing), np.sin(bearing)))
    origins = pose[:2] + rim_radius_m * directions
    return origins, directions, reach[valid]


def _columns(pair: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """``np.column_stack`` of two 1-D arrays of one length (the same array, cheaper)."""
    a, b = pair
    out = np.empty((len(a), 2))
    out[:, 0] = a
    out[:, 1] = b
    return out


def usable(ranges: np.ndarray) -> np.ndarray:
    """Readings that place a point: finite and positive (the ultrasonic driver reports 0 for
    "something nearer than 0.25 m", which says nothing about where; the IR sensors cover it)."""
    return np.isfinite(ranges) & (ranges > 0.0)
