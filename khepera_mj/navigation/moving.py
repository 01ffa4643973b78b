"""Moving obstacles: telling them from static ones, tracing where they sweep, and the yield.

:class:`MotionEstimate` finds a cluster of unexpected hits that moves; :class:`SweptRegion`
keeps the points that something moved through (a shuttle going back and forth leaves its
line); :class:`MovingObstacles` owns both for the navigator. :class:`YieldDecision` is the
yield's small state machine: ``NONE`` (nothing to yield to), ``HOLD`` (the reference waits
short of where the path crosses the sweep) and ``CROSS`` (across it in a hurry, behind the
obstacle that has just gone by). Pure numpy.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np
from scipy.sparse.csgraph import connected_components

from khepera_mj.navigation.params import YieldParams

#: A swept point this close (m) to a kept one refreshes it instead of piling up.
SWEEP_MERGE_M = 0.02


class MotionEstimate:
    """Tells a moving unexpected obstacle from a static one, and estimates its velocity.

    The nearest unexpected hit within ``range_m`` and the hits within ``cluster_m`` of it form
    a cluster; its centroid is tracked over ``window_s`` and its velocity is the least-squares
    slope. A jump of more than ``jump_m`` (another obstacle) restarts the track. Hits on a
    static obstacle slide over its surface as the robot drives by, at most about the robot's
    own speed, so only a velocity above ``moving_mps`` counts as motion.
    """

    def __init__(
        self,
        range_m: float = 0.8,
        cluster_m: float = 0.12,
        window_s: float = 0.4,
        min_span_s: float = 0.15,
        jump_m: float = 0.2,
        moving_mps: float = 0.2,
    ) -> None:
        self.range_m, self.cluster_m = range_m, cluster_m
        self.window_s, self.min_span_s = window_s, min_span_s
        self.jump_m, self.moving_mps = jump_m, moving_mps
        self.reset()

    def reset(self) -> None:
        """Forgets the track."""
        self._times: list[float] = []
        self._centres: list[np.ndarray] = []

    def update(
        self, time_s: float, points: np.ndarray, xy: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Adds this period's unexpected hits; returns (cluster points, velocity) if moving."""
        if len(points) == 0:
            self._times, self._centres = [], []
            return None, None
        rows = np.asarray(points, dtype=float).reshape(-1, 2).tolist()
        x, y = np.asarray(xy, dtype=float).tolist()
        distance = np.hypot([px - x for px, _ in rows], [py - y for _, py in rows]).tolist()
        near = [(d, row) for d, row in zip(distance, rows, strict=True) if d <= self.range_m]
        if not near:
            self._times, self._centres = [], []
            return None, None
        least = near[0][0]
        nearest = near[0][1]
        for d, row in near[1:]:  # the first of the nearest, as argmin takes it
            if d < least:
                least, nearest = d, row
        if len(near) == 1:
            cluster = [nearest]  # 0 m from itself
        else:
            nx, ny = nearest
            gaps = np.hypot([r[0] - nx for _, r in near], [r[1] - ny for _, r in near]).tolist()
            cluster = [r for (_, r), g in zip(near, gaps, strict=True) if g <= self.cluster_m]
        # The mean, as mean(axis=0) takes it: the points added in order, over their count.
        cx, cy = cluster[0]
        for r in cluster[1:]:
            cx += r[0]
            cy += r[1]
        centre = (cx / len(cluster), cy / len(cluster))
        if self._centres:
            last = self._centres[-1]
            if np.hypot(centre[0] - last[0], centre[1] - last[1]) > self.jump_m:
                self._times, self._centres = [], []
        self._times.append(time_s)
        self._centres.append(centre)
        while self._times[0] < time_s - self.window_s:
            self._times.pop(0)
            self._centres.pop(0)
        if self._times[-1] - self._times[0] < self.min_span_s:
            return None, None
        if _surely_slower(self._times, self._centres, self.moving_mps):
            return None, None  # what the fit below would conclude, without it
        t = np.asarray(self._times) - self._times[0]
        c = np.asarray(self._centres)
        velocity = np.polyfit(t, c, 1)[0]
        if np.hypot(*velocity) < self.moving_mps:
            return None, None
        return np.array(cluster, dtype=float), velocity


def _surely_slower(
    times: list[float], centres: list[tuple[float, float]], speed_mps: float
) -> bool:
    """Whether the least-squares velocity of ``centres`` over ``times`` is certainly below
    ``speed_mps``, judged by the closed-form slope in plain floats.

    ``np.polyfit`` (an SVD least-squares solve) and the closed form solve the same
    well-conditioned problem (at least ``min_span_s`` of samples), both backward stable: their
    speeds differ by about ``1e-14 (1 + max |c|)`` m/s at most (1.2e-14 over 2e4 random
    windows of 8-40 samples, positions up to 100 m). A closed-form speed more than
    ``1e-9 (1 + max |c|)`` m/s below the threshold is therefore below it for the fit as well,
    and the fit, which then says "not moving", is not needed. Anywhere near the threshold, or
    above it, the caller fits as before: what it returns is unchanged.
    """
    n = len(times)
    t0 = times[0]
    ts = [t - t0 for t in times]
    xs = [c[0] for c in centres]
    ys = [c[1] for c in centres]
    t_mean, x_mean, y_mean = sum(ts) / n, sum(xs) / n, sum(ys) / n
    dts = [t - t_mean for t in ts]
    stt = sum([d * d for d in dts])
    sxt = sum([d * (x - x_mean) for d, x in zip(dts, xs, strict=True)])
    syt = sum([d * (y - y_mean) for d, y in zip(dts, ys, strict=True)])
    scale = max(1.0, max(map(abs, xs)), max(map(abs, ys)))
    if not stt > 0.0 or not math.isfinite(sxt + syt + scale):
        return False
    speed = math.hypot(sxt / stt, syt / stt)
    return speed < speed_mps - 1e-9 * (1.0 + scale)


def has_gone_by(
    times_s: np.ndarray, offsets_m: np.ndarray, now_s: float, pass_m: float, pass_s: float
) -> bool:
    """Whether an obstacle watched where it crosses the path has gone by.

    The rule of the yield: it has gone by when its latest sighting, no older than ``pass_s``,
    lies at least ``pass_m`` to one side of the path and at least ``pass_m / 2`` farther to that
    side than an earlier sighting of the last ``pass_s`` (it is moving away from the path, not
    towards it).

    Args:
        times_s: Times of the sightings (s), increasing.
        offsets_m: Signed distance of each sighting to the side of the path (m).
        now_s: The present (s).
        pass_m: How far to the side counts as gone by (m).
        pass_s: How old a sighting may be (s).
    """
    t = np.asarray(times_s, dtype=float)
    q = np.asarray(offsets_m, dtype=float)
    recent = t >= now_s - pass_s
    t, q = t[recent], q[recent]
    if len(q) < 2 or abs(q[-1]) < pass_m:
        return False
    away = (q[-1] - q[:-1]) * np.sign(q[-1])
    return bool((away >= pass_m / 2).any())


class SweptRegion:
    """Where obstacles seen moving have been: the points that something moved through.

    A remembered unexpected point that a later ray sees through was occupied for a while only;
    kept for ``memory_s``, such points trace the region an obstacle sweeps (a shuttle going
    back and forth along a line leaves that line).

    Args:
        memory_s: How long a point is kept after it was last added (s).
        link_m: Points this close together belong to one trace (m)...
        min_points: ...which counts once it has this many points...
        min_span_m: ...spread over at least this length (m).
        member_m: A point this close to a counting trace belongs to it (see :meth:`contains`).
    """

    def __init__(
        self,
        memory_s: float,
        link_m: float = 0.3,
        min_points: int = 5,
        min_span_m: float = 0.3,
        member_m: float = 0.1,
    ) -> None:
        self.memory_s = float(memory_s)
        self.link_m, self.min_points, self.min_span_m = link_m, min_points, min_span_m
        self.member_m = member_m
        self.points = np.zeros((0, 2))
        self.times_s = np.zeros(0)
        self._active = np.zeros((0, 2))

    def __len__(self) -> int:
        """How many points make up traces long enough to count (see :attr:`active`)."""
        return len(self._active)

    @property
    def active(self) -> np.ndarray:
        """The points (K, 2) of the traces that count: groups of points chained by links of at
        most ``link_m``, with at least ``min_points`` points spread over ``min_span_m``."""
        return self._active

    def _update(self) -> None:
        n = len(self.points)
        if n < self.min_points:
            self._active = np.zeros((0, 2))
            return
        _, labels = connected_components(pairwise(self.points, self.points) <= self.link_m)
        keep = np.zeros(n, dtype=bool)
        for label in np.unique(labels):
            group = labels == label
            if group.sum() >= self.min_points:
                keep |= group & (
                    pairwise(self.points[group], self.points[group]).max() >= self.min_span_m
                )
        self._active = self.points[keep]

    def add(self, points: np.ndarray, time_s: float) -> None:
        """Adds points (N, 2), world frame (m); one within 2 cm of a kept one refreshes it."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(points) == 0:
            return
        if len(self.points):
            near = pairwise(self.points, points) < SWEEP_MERGE_M
            self.times_s = np.where(near.any(axis=1), float(time_s), self.times_s)
            points = points[~near.any(axis=0)]
        self.points = np.vstack((self.points, points))
        self.times_s = np.concatenate((self.times_s, np.full(len(points), float(time_s))))
        self._update()

    def clear(self) -> None:
        """Forgets every point."""
        self.points, self.times_s = np.zeros((0, 2)), np.zeros(0)
        self._update()

    def forget(self, time_s: float) -> None:
        """Drops the points older than ``memory_s``."""
        if not len(self.times_s):
            return
        keep = time_s - self.times_s <= self.memory_s
        if not keep.all():
            self.points, self.times_s = self.points[keep], self.times_s[keep]
            self._update()

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) from each of the points (N, 2) to the nearest point of a trace that
        counts (inf if none)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(self._active) == 0:
            return np.full(len(xy), np.inf)
        return pairwise(xy, self._active).min(axis=1, initial=np.inf)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Which of the points (N, 2) lie within ``member_m`` of a trace that counts: they
        belong to the moving obstacle (bool, N)."""
        return self.distance(xy) <= self.member_m


class MovingObstacles:
    """The motion estimate, the sweep and when motion was last seen.

    Args:
        params: The ``yield`` settings (``enabled``, ``motion_*``, ``sweep_*``).
    """

    def __init__(self, params: YieldParams) -> None:
        self.params = params
        p = params
        self.motion = MotionEstimate(
            p.motion_range_m,
            p.motion_cluster_m,
            p.motion_window_s,
            p.motion_min_span_s,
            p.motion_jump_m,
            p.motion_min_mps,
        )
        self.reset()

    def reset(self) -> None:
        """Nothing seen moving, an empty sweep."""
        p = self.params
        self.motion.reset()
        self.sweep = SweptRegion(
            p.sweep_memory_s, p.sweep_link_m, p.sweep_min_points, p.sweep_min_span_m,
            p.sweep_member_m,
        )  # fmt: skip
        self.last_motion_s = -np.inf

    def update(
        self, time_s: float, seen: np.ndarray, xy: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """This period's unexpected hits: the cluster seen moving and its velocity, if any."""
        points, velocity = self.motion.update(time_s, seen, xy)
        if points is not None:
            self.last_motion_s = time_s
        return points, velocity

    def tracing(self, time_s: float) -> bool:
        """Whether what is seen through is traced into the sweep: yielding is on and motion
        was seen within ``sweep_memory_s``."""
        return self.params.enabled and time_s - self.last_motion_s <= self.params.sweep_memory_s

    def seen_moving(self, time_s: float, within_s: float) -> bool:
        """Whether motion was seen within ``within_s`` before ``time_s``."""
        return time_s - self.last_motion_s <= within_s


@dataclasses.dataclass(frozen=True)
class Crossing:
    """Where the reference ahead crosses a sweep.

    Attributes:
        s_enter_m: Arc length where the path comes within ``distance_m`` of the sweep...
        s_exit_m: ...and where it leaves that neighbourhood.
        centre_xy_m: The path point nearest the sweep in between (2,).
        normal: The path's left unit normal there (2,).
    """

    s_enter_m: float
    s_exit_m: float
    centre_xy_m: np.ndarray
    normal: np.ndarray


class YieldState(enum.Enum):
    """The yield's state."""

    NONE = "none"
    HOLD = "hold"
    CROSS = "cross"


class YieldDecision:
    """The yield to an obstacle seen moving, as a state machine.

    ``NONE -> HOLD`` when tracking reaches where the path meets the sweep while the obstacle
    has not gone by (:meth:`approach`); ``NONE -> CROSS`` when it has, or the reference is
    already in the sweep; ``HOLD -> CROSS`` once it has gone by (:meth:`update_hold`);
    ``HOLD -> NONE`` once the sweep is gone or nothing has moved for ``patience_s``;
    ``CROSS -> NONE`` beyond the sweep (:meth:`update_cross`). The navigator drops the yield
    (:meth:`release`) when it avoids, arrives or replans.

    Args:
        params: The ``yield`` settings (``distance_m``, ``lookahead_m``, ``search_m``,
            ``watch_m``, ``pass_*``, ``speed_factor``, ``patience_s``).
    """

    def __init__(self, params: YieldParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Nothing to yield to, nothing watched."""
        self.state = YieldState.NONE
        self._cross_until_s = 0.0
        self._watch_times_s = np.zeros(0)
        self._watch_points = np.zeros((0, 2))

    @property
    def holding(self) -> bool:
        return self.state is YieldState.HOLD

    @property
    def crossing_now(self) -> bool:
        return self.state is YieldState.CROSS

    @property
    def speed_factor(self) -> float:
        """How many times faster the reference runs while crossing."""
        return self.params.speed_factor

    def release(self) -> None:
        """Back to ``NONE`` (the watched sightings are kept)."""
        self.state = YieldState.NONE

    def watch(self, seen: np.ndarray, time_s: float) -> None:
        """Keeps this period's unexpected hits (N, 2) for the last ``pass_s``."""
        keep = self._watch_times_s >= time_s - self.params.pass_s
        self._watch_times_s = np.concatenate(
            (self._watch_times_s[keep], np.full(len(seen), time_s))
        )
        self._watch_points = np.vstack((self._watch_points[keep], seen))

    def crossing(
        self, path: np.ndarray, path_s: np.ndarray, s_now: float, sweep: SweptRegion
    ) -> Crossing | None:
        """Where the reference ahead first comes within ``distance_m`` of the sweep.

        Args:
            path: The reference's polyline (P, 2)...
            path_s: ...and the arc length of each of its points (P,).
            s_now: The reference point's arc length.
            sweep: The sweep.

        Returns:
            The crossing, or ``None`` when the sweep is not within ``lookahead_m`` ahead.
        """
        p = self.params
        i0, i1, i2 = np.searchsorted(path_s, (s_now, s_now + p.lookahead_m, s_now + p.search_m))
        path = path[i0 : max(i2, i0 + 1)]
        if len(path) < 2:
            return None
        distance = sweep.distance(path)
        inside = distance < p.distance_m
        if not inside[: max(i1 - i0, 1)].any():
            return None
        k_in = int(np.argmax(inside))
        outside = np.flatnonzero(~inside[k_in:])
        k_out = k_in + int(outside[0]) if len(outside) else len(path) - 1
        k_mid = k_in + int(np.argmin(distance[k_in : max(k_out, k_in + 1)]))
        tangent = path[min(k_mid + 1, len(path) - 1)] - path[max(k_mid - 1, 0)]
        tangent = tangent / max(float(np.hypot(*tangent)), 1e-9)
        normal = np.array([-tangent[1], tangent[0]])
        s = path_s[i0 : i0 + len(path)]
        return Crossing(float(s[k_in]), float(s[k_out]), path[k_mid], normal)

    def gone_by(self, crossing: Crossing, time_s: float) -> bool:
        """Whether the obstacle watched near the crossing has gone by (see
        :func:`has_gone_by`); per period, the hit nearest the path is the one that counts."""
        p = self.params
        rel = self._watch_points - crossing.centre_xy_m
        near = np.hypot(*rel.T) <= p.watch_m if len(rel) else np.zeros(0, bool)
        if not near.any():
            return False
        times, offsets = self._watch_times_s[near], rel[near] @ crossing.normal
        unique = np.unique(times)
        nearest = [offsets[times == t][int(np.argmin(np.abs(offsets[times == t])))] for t in unique]
        return has_gone_by(unique, np.asarray(nearest), time_s, p.pass_m, p.pass_s)

    def update_cross(self, crossing: Crossing | None, s_now: float) -> None:
        """``CROSS -> NONE`` once the reference is beyond the sweep (or it is gone)."""
        if self.state is YieldState.CROSS and (crossing is None or s_now >= self._cross_until_s):
            self.state = YieldState.NONE

    def update_hold(
        self, crossing: Crossing | None, time_s: float, moving: MovingObstacles
    ) -> bool:
        """While holding: drops the sweep after ``patience_s`` without motion; ends the hold
        when there is no crossing any more (``NONE``) or the obstacle has gone by (``CROSS``).

        Returns:
            Whether the hold ended.
        """
        if not moving.seen_moving(time_s, self.params.patience_s):
            moving.sweep.clear()  # nothing moves there after all
            crossing = None
        if crossing is None:  # the sweep is forgotten: nothing has moved for a long time
            self.state = YieldState.NONE
            return True
        if self.gone_by(crossing, time_s):
            self._start_cross(crossing)
            return True
        return False

    def approach(self, crossing: Crossing, s_now: float, step_m: float, time_s: float) -> bool:
        """Tracking towards the sweep: cross it if the obstacle has just gone by (or the
        reference is already in it), else hold where the path meets it.

        Args:
            crossing: The crossing ahead.
            s_now: The reference point's arc length.
            step_m: How far the reference moves this period.
            time_s: Episode time (s).

        Returns:
            Whether to hold (the reference then waits at ``crossing.s_enter_m``).
        """
        if s_now + step_m < crossing.s_enter_m:
            return False
        if s_now >= crossing.s_enter_m or self.gone_by(crossing, time_s):
            self._start_cross(crossing)
            return False
        self.state = YieldState.HOLD
        return True

    def _start_cross(self, crossing: Crossing) -> None:
        self.state = YieldState.CROSS
        self._cross_until_s = crossing.s_exit_m + 0.5 * self.params.distance_m


def pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (N, M) between points a (N, 2) and b (M, 2)."""
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
