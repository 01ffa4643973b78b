"""Obstacle tracks: the unexpected points of each period as objects with a velocity.

Each control period :meth:`ObstacleTracker.update`

1. clusters the period's unexpected points (single linkage: points within ``cluster_m`` of
   one another belong to one obstacle),
2. predicts every track to now with a constant-velocity model,
3. associates clusters with tracks (optimal assignment on the distance between a cluster's
   centre and a track's predicted centre, gated at ``gate_m`` plus the track's extent),
4. corrects each associated track with a Kalman filter on its position (the state is
   ``x, y, vx, vy``; the measurement is the cluster's centre) and its extent (how far the
   cluster's points reach from its centre, smoothed),
5. starts a tentative track on every cluster left over, confirms a track after
   ``confirm_hits`` updates, lets an unseen confirmed track coast for ``coast_s`` and drops
   it after that (an unseen tentative track goes after ``tentative_coast_s``).

Static and moving obstacles go through the same path: a static one is a track whose velocity
stays near zero. The centre of the seen surface also slides while the robot drives or turns past
a static obstacle (its rays sweep along the surface), so a velocity alone does not prove motion:
a track counts as *moving* when its speed is above ``moving_mps`` and ``moving_sigmas`` standard
deviations of its estimate **and** some of its points, within the last ``evidence_s``, lay where
a ray had recently seen through (:class:`RayHistory`): something came into space seen free.
The filter is a few lines of numpy (no well-kept 2-D constant-velocity tracker fits a 13-ray
robot better); the assignment is ``scipy.optimize.linear_sum_assignment``.

Pure numpy/scipy, world frame (x, y in m, t in s).
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from khepera_mj.navigation.params import TrackParams


class TrackState(enum.Enum):
    """Where a track is in its life."""

    TENTATIVE = "tentative"  # seen fewer than confirm_hits times
    CONFIRMED = "confirmed"  # seen this period
    COASTING = "coasting"  # confirmed, not seen this period: predicted on
    DEAD = "dead"  # unseen too long (never returned by the tracker)


@dataclasses.dataclass(frozen=True)
class Track:
    """One obstacle as the tracker estimates it now (world frame).

    Attributes:
        track_id: A number that stays with the obstacle while it is tracked.
        state: Its :class:`TrackState`.
        position_m: The centre of its seen surface (2,), m.
        velocity_mps: Its velocity (2,), m/s.
        covariance: The filter's state covariance (4, 4): x, y (m), vx, vy (m/s).
        radius_m: How far its seen points reach from the centre (m): its extent.
        hits: How many periods it was seen in.
        last_seen_s: When it was last seen (s).
        moving: Whether its velocity is significant (see the module docstring).
    """

    track_id: int
    state: TrackState
    position_m: np.ndarray
    velocity_mps: np.ndarray
    covariance: np.ndarray
    radius_m: float
    hits: int
    last_seen_s: float
    moving: bool

    @property
    def speed_mps(self) -> float:
        return float(np.hypot(*self.velocity_mps))

    def predict(self, times_s: np.ndarray) -> np.ndarray:
        """Predicted centres (K, 2) at ``times_s`` (K,) seconds from now (constant velocity)."""
        t = np.asarray(times_s, dtype=float).reshape(-1, 1)
        return self.position_m[None, :] + t * self.velocity_mps[None, :]


def cluster_points(points: np.ndarray, link_m: float) -> list[np.ndarray]:
    """Groups points (N, 2) whose single-linkage chains have links of at most ``link_m``.

    Returns:
        The index arrays of the clusters, in the order of their first point.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    return [np.array(c, dtype=np.intp) for c in _clusters(points, link_m)]


def _clusters(points: np.ndarray, link_m: float) -> list[list[int]]:
    """:func:`cluster_points` as index lists: the connected components of the link relation
    (one ``np.hypot`` of all pairs), each in increasing order, by their first point. At a few
    points a period a plain search is several times cheaper than a graph library's input
    validation, or than the transitive closure by matrix products."""
    n = len(points)
    if n <= 1:
        return [[0]] if n else []
    gaps = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    linked = (gaps <= link_m).tolist()
    label = [-1] * n
    clusters = []
    for i in range(n):
        if label[i] >= 0:
            continue
        label[i] = i
        members, frontier = [i], [i]
        while frontier:
            row = linked[frontier.pop()]
            for j in range(i + 1, n):
                if row[j] and label[j] < 0:
                    label[j] = i
                    members.append(j)
                    frontier.append(j)
        clusters.append(sorted(members))
    return clusters


class _Filter:
    """One track's constant-velocity Kalman filter and bookkeeping (mutable, internal)."""

    def __init__(self, track_id: int, centre: np.ndarray, radius: float, time_s: float, p):
        self.track_id = track_id
        self.x = np.array([centre[0], centre[1], 0.0, 0.0])
        self.P = np.diag([p.measurement_m**2] * 2 + [p.initial_speed_mps**2] * 2)
        self.radius = radius
        self.hits = 1
        self.time_s = time_s  # the time the state refers to
        self.last_seen_s = time_s
        self.confirmed = False
        self.intruded_s = -np.inf  # when its points last lay in space recently seen free

    def predict(self, time_s: float, model: _Model) -> None:
        dt = time_s - self.time_s
        if dt <= 0:
            return
        F, F_T, noise = model.transition(dt)
        self.x = F @ self.x
        self.P = F @ self.P @ F_T + noise
        self.time_s = time_s

    def correct(
        self, centre: tuple[float, float], radius: float, time_s: float, model: _Model
    ) -> None:
        # The measurement is the position (H = [I 0]): H P H^T, P H^T and H x are slices of
        # P and x, K H is K beside zeros (the same numbers as the products with H).
        p = model.params
        P = self.P
        K = P[:, :2] @ model.inverse(P[:2, :2].tolist())
        x = self.x
        x0, x1 = x[:2].tolist()
        self.x = x + K @ np.array((centre[0] - x0, centre[1] - x1))
        gain = model.eye4.copy()
        gain[:, :2] -= K
        self.P = gain @ P
        self.radius = max(radius, (1.0 - p.extent_gain) * self.radius + p.extent_gain * radius)
        self.hits += 1
        self.last_seen_s = time_s
        if self.hits >= p.confirm_hits:
            self.confirmed = True


class _Model:
    """The constant-velocity model's matrices (internal): the transition and the noise of a
    period's ``dt``, made once for every track of the period (they all refer to the last
    update's time), and the constant ones."""

    def __init__(self, params: TrackParams) -> None:
        self.params = params
        self._measurement = (np.eye(2) * params.measurement_m**2).tolist()
        self.eye4 = np.eye(4)
        self._dt: float | None = None
        self._made: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def inverse(self, block: list[list[float]]) -> np.ndarray:
        """``inv(S)`` of the innovation covariance ``S = P_xy + R`` of a position block
        ``P_xy`` (2 x 2, as lists).

        The x and y axes never mix (the model, its noise and the measurement treat them
        alike and apart), so ``S`` is diagonal: its inverse by LU (what ``np.linalg.inv``
        does) is then exactly ``diag(1 / a, 1 / d)`` with zeros of sign ``+``, taken without
        the solver's call overhead; any other ``S`` goes to the solver.
        """
        (p00, p01), (p10, p11) = block
        (m00, m01), (m10, m11) = self._measurement
        a, b, c, d = p00 + m00, p01 + m01, p10 + m10, p11 + m11
        if b == 0.0 and c == 0.0 and 0.0 < a < math.inf and 0.0 < d < math.inf:
            return np.array((1.0 / a, 0.0, 0.0, 1.0 / d)).reshape(2, 2)
        return np.linalg.inv(np.array(((a, b), (c, d))))

    def transition(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``F``, its transpose (a view, as ``F.T``) and the acceleration noise ``Q`` of a
        ``dt`` (s) step; never written to."""
        if dt != self._dt or self._made is None:
            F = np.eye(4)
            F[0, 2] = F[1, 3] = dt
            # G G^T of the acceleration noise's G = [[h, 0], [0, h], [dt, 0], [0, dt]]
            # (h = dt^2 / 2): each entry is one product, so written out it is the same
            # numbers as the matrix product.
            h = 0.5 * dt * dt
            hh, hd, dd = h * h, h * dt, dt * dt
            noise = np.array(
                [[hh, 0.0, hd, 0.0], [0.0, hh, 0.0, hd], [hd, 0.0, dd, 0.0], [0.0, hd, 0.0, dd]]
            )
            self._dt, self._made = dt, (F, F.T, self.params.accel_mps2**2 * noise)
        return self._made


class ObstacleTracker:
    """Tracks of the unexpected obstacles, one :meth:`update` per control period.

    Args:
        params: The ``tracks`` settings.
    """

    def __init__(self, params: TrackParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """No tracks."""
        self._filters: list[_Filter] = []
        self._next_id = 0
        self._time_s = -np.inf
        self._seen_ids: set[int] = set()
        self._model = _Model(self.params)

    @property
    def tracks(self) -> list[Track]:
        """The live tracks (tentative, confirmed and coasting), as of the last update."""
        return [self._snapshot(f) for f in self._filters]

    def confirmed(self) -> list[Track]:
        """The confirmed tracks, seen this period or coasting."""
        return [t for t in self.tracks if t.state is not TrackState.TENTATIVE]

    def moving(self) -> list[Track]:
        """The confirmed tracks whose velocity is significant."""
        return [t for t in self.confirmed() if t.moving]

    def update(
        self, points: np.ndarray, time_s: float, intrusions: np.ndarray | None = None
    ) -> list[Track]:
        """Clusters this period's unexpected points (N, 2), associates and filters.

        Args:
            points: The period's unexpected points, world frame (m).
            time_s: Episode time (s), not decreasing.
            intrusions: Which of the points lie where a ray recently saw through (bool, N),
                the evidence of motion (see :class:`RayHistory`); ``None``: none does.

        Returns:
            The live tracks after the update (see :attr:`tracks`).
        """
        p = self.params
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if intrusions is None:
            intruded = [False] * len(points)
        else:
            intruded = np.asarray(intrusions, dtype=bool).reshape(-1).tolist()
        self._time_s = float(time_s)
        filters = self._filters
        for f in filters:
            f.predict(time_s, self._model)
        clusters = _clusters(points, p.cluster_m)
        centres, radii = _centres(points, clusters)
        assigned_clusters: set[int] = set()
        self._seen_ids = set()
        if filters and clusters:
            predicted = [f.x[:2].tolist() for f in filters]
            dx = [px - cx for px, _ in predicted for cx, _ in centres]
            dy = [py - cy for _, py in predicted for _, cy in centres]
            flat = np.hypot(dx, dy).tolist()
            k = len(centres)
            cost = [flat[r * k : (r + 1) * k] for r in range(len(filters))]
            gate = [p.gate_m + f.radius for f in filters]
            for r, c in _assign(cost, gate):
                f = filters[r]
                f.correct(centres[c], radii[c], time_s, self._model)
                if any(intruded[i] for i in clusters[c]):
                    f.intruded_s = float(time_s)
                assigned_clusters.add(c)
                self._seen_ids.add(f.track_id)
        kept = []
        for f in filters:
            unseen = time_s - f.last_seen_s
            limit = p.coast_s if f.confirmed else p.tentative_coast_s
            if unseen <= limit:
                kept.append(f)
        self._filters = kept
        for c in range(len(clusters)):
            if c not in assigned_clusters:
                f = _Filter(self._next_id, centres[c], radii[c], time_s, p)
                if any(intruded[i] for i in clusters[c]):
                    f.intruded_s = float(time_s)
                self._next_id += 1
                self._filters.append(f)
                self._seen_ids.add(f.track_id)
        return self.tracks

    def _snapshot(self, f: _Filter) -> Track:
        p = self.params
        if not f.confirmed:
            state = TrackState.TENTATIVE
        elif f.track_id in self._seen_ids:
            state = TrackState.CONFIRMED
        else:
            state = TrackState.COASTING
        x = f.x
        moving = False
        if f.confirmed:  # the speed and its deviation only matter then
            speed = float(np.hypot(x[2], x[3]))
            if speed > p.moving_mps:
                # The trace of the velocity block: its two (positive) variances added.
                variance = (float(f.P[2, 2]) + float(f.P[3, 3])) / 2.0
                sigma = math.sqrt(max(variance, 0.0))
                moving = speed > p.moving_sigmas * sigma and (
                    self._time_s - f.intruded_s <= p.evidence_s
                )
        return Track(
            f.track_id, state, x[:2].copy(), x[2:].copy(), f.P.copy(), float(f.radius),
            f.hits, f.last_seen_s, bool(moving),
        )  # fmt: skip


def _centres(
    points: np.ndarray, clusters: list[list[int]]
) -> tuple[list[tuple[float, float]], list[float]]:
    """Each cluster's centre (the mean of its points: their sum in order over their count,
    as ``mean(axis=0)`` adds them) and radius (the farthest point's ``np.hypot`` from it)."""
    rows = points.tolist()
    centres, radii = [], []
    for members in clusters:
        if len(members) == 1:
            x, y = rows[members[0]]
            centres.append((x / 1, y / 1))
            # Its offset from its own centre is 0 (for a finite point): no hypot to take.
            radii.append(0.0 if x - x == 0.0 and y - y == 0.0 else float(np.hypot(x - x, y - y)))
            continue
        x, y = rows[members[0]]
        for i in members[1:]:
            x += rows[i][0]
            y += rows[i][1]
        n = len(members)
        cx, cy = x / n, y / n
        centres.append((cx, cy))
        dx = [rows[i][0] - cx for i in members]
        dy = [rows[i][1] - cy for i in members]
        radii.append(float(np.hypot(dx, dy).max()))
    return centres, radii


def _assign(cost: list[list[float]], gate: list[float]) -> list[tuple[int, int]]:
    """The (track, cluster) pairs of the optimal assignment on ``cost`` (tracks x clusters)
    with the pairs beyond a track's ``gate`` left out (``linear_sum_assignment`` on the cost
    with those pairs at a prohibitive 1e6; its pairs beyond the gate dropped).

    With one track or one cluster the optimum is the least cost within the gate, taken
    directly when it is unique (the assignment then has no other optimum); otherwise, and
    with several of each, the solver decides.
    """
    big = 1e6
    n_rows, n_cols = len(cost), len(cost[0])
    if n_rows == 1 or n_cols == 1:
        within = [
            (v, r, c) for r, row in enumerate(cost) for c, v in enumerate(row) if v <= gate[r]
        ]
        if not within:
            return []
        least = min(v for v, _, _ in within)
        best = [(r, c) for v, r, c in within if v == least]
        if len(best) == 1 and least < big:
            return best
    matrix = np.array(cost)
    limit = np.array(gate)[:, None]
    rows, cols = linear_sum_assignment(np.where(matrix <= limit, matrix, big))
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if cost[r][c] <= gate[r]]


class RayHistory:
    """The rays of the last ``window_s``: which new points lie where a ray saw through.

    A point that lies within ``across_m`` of an earlier ray, more than ``short_m`` short of
    where that ray ended (its hit, or its range when it saw nothing), and was seen at least
    ``min_age_s`` after it, is in space that ray saw free: whatever is there now came in.

    Args:
        window_s: How long rays are kept (s).
        min_age_s: How old a ray must be to count (s): a ray of the same period proves nothing.
        across_m: Distance (m) from the ray's line within which a point lies on it...
        short_m: ...and how far short of the ray's end it must be (m): range noise.
    """

    def __init__(
        self, window_s: float, min_age_s: float = 0.1, across_m: float = 0.015,
        short_m: float = 0.03,
    ) -> None:  # fmt: skip
        self.window_s, self.min_age_s = float(window_s), float(min_age_s)
        self.across_m, self.short_m = float(across_m), float(short_m)
        self.clear()

    def clear(self) -> None:
        """No rays."""
        # The rays in the order they were added (time not decreasing), one column each:
        # origin x, y, direction x, y and reach less short_m, in columns [_start, _end) of one
        # buffer; _periods holds (time, first column, end column) of each add, oldest first.
        # The rays a test takes are then one run of columns (slices: no masks, no gathering).
        self._buffer = np.zeros((5, 0))
        self._start = self._end = 0
        self._periods: collections.deque[tuple[float, int, int]] = collections.deque()

    def add(self, origins: np.ndarray, directions: np.ndarray, reach_m: np.ndarray, time_s: float):
        """Keeps this period's rays: origins (K, 2), unit directions (K, 2), reach (K,) m.

        ``time_s`` is not earlier than that of the rays kept before; rays older than
        ``window_s`` are forgotten.
        """
        time_s = float(time_s)
        periods = self._periods
        while periods and periods[0][0] < time_s - self.window_s:
            self._start = periods.popleft()[2]
        if not periods:
            self._start = self._end = 0
        k = len(reach_m)
        if k == 0:
            return
        if self._end + k > self._buffer.shape[1]:  # move the kept rays to the front (or grow)
            kept = self._end - self._start
            buffer = np.zeros((5, max(2 * (kept + k), 64)))
            buffer[:, :kept] = self._buffer[:, self._start : self._end]
            shift = self._start
            self._periods = periods = collections.deque(
                (t, a - shift, b - shift) for t, a, b in periods
            )
            self._buffer, self._start, self._end = buffer, 0, kept
        columns = self._buffer[:, self._end : self._end + k]
        columns[0:2] = np.asarray(origins, dtype=float).reshape(-1, 2).T
        columns[2:4] = np.asarray(directions, dtype=float).reshape(-1, 2).T
        columns[4] = reach_m
        columns[4] -= self.short_m
        periods.append((time_s, self._end, self._end + k))
        self._end += k

    def intrusions(self, points: np.ndarray, time_s: float) -> np.ndarray:
        """Which of the points (N, 2) lie where a kept ray saw through (bool, N)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        n = len(points)
        if n == 0:
            return np.zeros(0, dtype=bool)
        # The rays of the periods in [time_s - window_s, time_s - min_age_s]: one run.
        first = last = None
        for t, a, b in self._periods:
            if t > time_s - self.min_age_s:
                break
            if t >= time_s - self.window_s:
                if first is None:
                    first = a
                last = b
        if first is None or first == last:
            return np.zeros(n, dtype=bool)
        o_x, o_y, d_x, d_y, limit = self._buffer[:, first:last]
        if n == 1:  # one point: the rays as rows, the point as two floats
            x, y = points[0].tolist()
            rel_x, rel_y = x - o_x, y - o_y
        else:  # rays x points
            o_x, o_y, d_x, d_y = o_x[:, None], o_y[:, None], d_x[:, None], d_y[:, None]
            limit = limit[:, None]
            rel_x, rel_y = points[None, :, 0] - o_x, points[None, :, 1] - o_y
        along = rel_x * d_x + rel_y * d_y
        across = np.abs(rel_x * d_y - rel_y * d_x)
        hits = (across < self.across_m) & (along > 0.0) & (along < limit)
        if n == 1:
            return np.array([np.count_nonzero(hits) > 0])
        return hits.any(axis=0)
