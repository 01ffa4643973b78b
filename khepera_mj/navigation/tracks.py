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

import dataclasses
import enum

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
    if len(points) <= 1:
        return [np.zeros(1, dtype=np.intp)] if len(points) else []
    gaps = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    # The transitive closure of the link relation by repeated squaring (a few small matrix
    # products): at a few dozen points a period this is several times cheaper than
    # scipy.sparse.csgraph.connected_components, whose input validation dominates its cost.
    reach = (gaps <= link_m).astype(np.float64)
    while True:
        wider = ((reach @ reach) > 0.0).astype(np.float64)
        if np.array_equal(wider, reach):
            break
        reach = wider
    first = reach.argmax(axis=1)  # each point's cluster, named by its first point
    return [np.flatnonzero(first == i) for i in np.unique(first)]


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

    def predict(self, time_s: float, accel: float) -> None:
        dt = time_s - self.time_s
        if dt <= 0:
            return
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        # G G^T of the acceleration noise's G = [[h, 0], [0, h], [dt, 0], [0, dt]] (h = dt^2 / 2):
        # each entry is one product, so written out it is the same numbers as the matrix product.
        h = 0.5 * dt * dt
        hh, hd, dd = h * h, h * dt, dt * dt
        noise = np.array(
            [[hh, 0.0, hd, 0.0], [0.0, hh, 0.0, hd], [hd, 0.0, dd, 0.0], [0.0, hd, 0.0, dd]]
        )
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + accel**2 * noise
        self.time_s = time_s

    def correct(self, centre: np.ndarray, radius: float, time_s: float, p) -> None:
        # The measurement is the position (H = [I 0]): H P H^T, P H^T and H x are slices of
        # P and x, K H is K beside zeros (the same numbers as the products with H).
        S = self.P[:2, :2] + np.eye(2) * p.measurement_m**2
        K = self.P[:, :2] @ np.linalg.inv(S)
        self.x = self.x + K @ (centre - self.x[:2])
        gain = np.eye(4)
        gain[:, :2] -= K
        self.P = gain @ self.P
        self.radius = max(radius, (1.0 - p.extent_gain) * self.radius + p.extent_gain * radius)
        self.hits += 1
        self.last_seen_s = time_s
        if self.hits >= p.confirm_hits:
            self.confirmed = True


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
        intruded = (
            np.zeros(len(points), dtype=bool)
            if intrusions is None
            else np.asarray(intrusions, dtype=bool).reshape(-1)
        )
        self._time_s = float(time_s)
        for f in self._filters:
            f.predict(time_s, p.accel_mps2)
        clusters = cluster_points(points, p.cluster_m)
        members = [points[c] for c in clusters]
        centres = np.array([m.mean(axis=0) for m in members]).reshape(-1, 2)
        spread = zip(members, centres, strict=True)
        radii = np.array([float(np.hypot(*(m - centre).T).max()) for m, centre in spread])
        assigned_clusters: set[int] = set()
        self._seen_ids = set()
        if self._filters and len(clusters):
            predicted = np.array([f.x[:2] for f in self._filters])
            cost = np.hypot(*(predicted[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
            gate = p.gate_m + np.array([f.radius for f in self._filters])[:, None]
            big = 1e6
            if cost.shape == (1, 1):  # one track, one cluster: the only assignment
                rows, cols = (0,), (0,)
            else:
                rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, big))
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] <= gate[r, 0]:
                    self._filters[r].correct(centres[c], radii[c], time_s, p)
                    if intruded[clusters[c]].any():
                        self._filters[r].intruded_s = float(time_s)
                    assigned_clusters.add(int(c))
                    self._seen_ids.add(self._filters[r].track_id)
        kept = []
        for f in self._filters:
            unseen = time_s - f.last_seen_s
            limit = p.coast_s if f.confirmed else p.tentative_coast_s
            if unseen <= limit:
                kept.append(f)
        self._filters = kept
        for c in range(len(clusters)):
            if c not in assigned_clusters:
                f = _Filter(self._next_id, centres[c], radii[c], time_s, p)
                if intruded[clusters[c]].any():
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
        velocity = f.x[2:].copy()
        speed = float(np.hypot(*velocity))
        sigma = float(np.sqrt(max(np.trace(f.P[2:, 2:]) / 2.0, 0.0)))
        moving = (
            f.confirmed
            and speed > p.moving_mps
            and speed > p.moving_sigmas * sigma
            and self._time_s - f.intruded_s <= p.evidence_s
        )
        return Track(
            track_id=f.track_id,
            state=state,
            position_m=f.x[:2].copy(),
            velocity_mps=velocity,
            covariance=f.P.copy(),
            radius_m=float(f.radius),
            hits=f.hits,
            last_seen_s=f.last_seen_s,
            moving=bool(moving),
        )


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
        # Rows of rays in no particular order (the test is any ray's): a new period's rays
        # take the rows of expired ones (time -inf: unused), so the arrays stop growing.
        self._times = np.zeros(0)
        self._origins = np.zeros((0, 2))
        self._directions = np.zeros((0, 2))
        self._reach = np.zeros(0)

    def add(self, origins: np.ndarray, directions: np.ndarray, reach_m: np.ndarray, time_s: float):
        """Keeps this period's rays: origins (K, 2), unit directions (K, 2), reach (K,) m."""
        k = len(reach_m)
        free = np.flatnonzero(self._times < time_s - self.window_s)
        if len(free) < k:
            more = k - len(free)
            self._times = np.concatenate((self._times, np.full(more, -np.inf)))
            self._origins = np.vstack((self._origins, np.zeros((more, 2))))
            self._directions = np.vstack((self._directions, np.zeros((more, 2))))
            self._reach = np.concatenate((self._reach, np.zeros(more)))
            free = np.concatenate((free, np.arange(len(self._times) - more, len(self._times))))
        rows = free[:k]
        self._times[rows] = float(time_s)
        self._origins[rows] = origins
        self._directions[rows] = directions
        self._reach[rows] = reach_m

    def intrusions(self, points: np.ndarray, time_s: float) -> np.ndarray:
        """Which of the points (N, 2) lie where a kept ray saw through (bool, N)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(points) == 0:
            return np.zeros(0, dtype=bool)
        old = (self._times <= time_s - self.min_age_s) & (self._times >= time_s - self.window_s)
        if not old.any():
            return np.zeros(len(points), dtype=bool)
        o, d, reach = self._origins[old], self._directions[old], self._reach[old]
        rel = points[None, :, :] - o[:, None, :]
        along = (rel * d[:, None, :]).sum(axis=2)
        across = np.abs(rel[..., 0] * d[:, None, 1] - rel[..., 1] * d[:, None, 0])
        inside = (along > 0.0) & (along < reach[:, None] - self.short_m)
        return ((across < self.across_m) & inside).any(axis=0)
