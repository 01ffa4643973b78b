"""When an avoidance starts and when the way is clear again, and what the avoider is shown.

An avoidance starts when an unexpected point lies on the reference path just ahead (or very
close in front of the robot); the way is clear again once no remembered point is near in the
exit cone. What happens then depends on the avoider's exit rule (:data:`EXIT_RULES`): a
reactive avoider that deflects the robot (``clear-ahead``) hands back at once, a contour
follower (``path-regained``, as in Bug2) only once back on the path beyond the obstacle. Pure
numpy.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.kinematics import wrap_angle
from controllers.types import ObstacleView
from khepera_mj.navigation.params import AvoidanceParams
from khepera_mj.navigation.reference import ReferenceFollower, blocked

#: The exit rules an avoider may declare as its ``exit_rule`` attribute.
EXIT_RULES = ("clear-ahead", "path-regained")


def exit_rule_of(avoider: object) -> str:
    """The avoider's ``exit_rule`` attribute (``clear-ahead`` when it has none).

    Raises:
        ValueError: The attribute is not one of :data:`EXIT_RULES`.
    """
    rule = getattr(avoider, "exit_rule", "clear-ahead")
    if rule not in EXIT_RULES:
        raise ValueError(f"avoider.exit_rule: expected one of {EXIT_RULES}, got {rule!r}")
    return rule


class AvoidanceTrigger:
    """The avoidance's entry and exit tests on the remembered unexpected points.

    Args:
        params: Avoidance settings.
        body_radius_m: The robot's body radius (m): ranges are measured from the rim.
    """

    def __init__(self, params: AvoidanceParams, body_radius_m: float) -> None:
        self.params = params
        self.body_radius_m = float(body_radius_m)
        self._sector_cache: tuple[np.ndarray, tuple[np.ndarray, ...]] | None = None

    def polar(self, pose: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance from the rim (m) and bearing from the heading (rad) of each point."""
        rel = points - pose[:2]
        rim = np.hypot(rel[:, 0], rel[:, 1]) - self.body_radius_m
        bearing = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2])
        return rim, np.asarray(bearing).reshape(-1)

    def threat(
        self,
        points: np.ndarray,
        rim_distance: np.ndarray,
        bearing: np.ndarray,
        ahead: np.ndarray,
    ) -> bool:
        """True when an unexpected point blocks the path ``ahead`` (the polyline from the
        reference point over ``lookahead_m``), or is close in front."""
        p = self.params
        if len(points) == 0:
            return False
        front = np.abs(bearing) < p.front_half_angle_rad
        if (front & (rim_distance < p.close_range_m)).any():
            return True
        candidates = points[front & (rim_distance < p.enter_range_m)]
        return blocked(ahead, candidates, self.body_radius_m + p.path_margin_m)

    def in_the_way(self, rim_distance: np.ndarray, bearing: np.ndarray) -> bool:
        """Whether a remembered point is still within ``exit_range_m`` in the exit cone."""
        p = self.params
        in_way = (rim_distance < p.exit_range_m) & (np.abs(bearing) < p.exit_half_angle_rad)
        return bool(in_way.any())

    def may_exit(self, since_s: float, time_s: float, n_points: int) -> bool:
        """Whether the avoidance begun at ``since_s`` may end now: after ``min_avoid_s``, or
        at once when nothing is remembered."""
        return time_s - since_s >= self.params.min_avoid_s or n_points == 0

    def exit_point(
        self,
        exit_rule: str,
        xy: np.ndarray,
        s_wait: float,
        memory: np.ndarray,
        rim_distance: np.ndarray,
        bearing: np.ndarray,
        reference: ReferenceFollower,
    ) -> tuple[float, bool] | None:
        """Where to resume tracking, or ``None`` to keep avoiding.

        With the ``clear-ahead`` rule (for a reactive avoider that deflects the robot) the
        avoidance ends as soon as no remembered point is in the way, and the tracker resumes
        at the nearest path point (waiting for a clear connector beyond the obstacle only lets
        it drive farther away: measured, slower runs and missed goals); with
        ``path-regained`` (for a contour follower, as in Bug2) the robot must also be back on
        the reference beyond where it left it, with the reference ahead clear (see
        :meth:`ReferenceFollower.regained`), and then needs a clear connector to the path
        (:meth:`ReferenceFollower.join_point`).

        Args:
            exit_rule: The avoider's exit rule (one of :data:`EXIT_RULES`).
            xy: The robot's position (m).
            s_wait: Arc length where the reference waits (m).
            memory: The remembered unexpected points (M, 2) and their...
            rim_distance: ...distances from the rim (M,) and...
            bearing: ...bearings from the heading (M,).
            reference: The reference being followed.

        Returns:
            ``(s_m, connect)``: the arc length to resume at, and whether to reach it through a
            connector (``False`` for ``clear-ahead``, and for ``path-regained`` when nothing
            unexpected is remembered and no connector is clear).
        """
        s_near = reference.nearest_ahead(xy, s_wait)
        in_way = self.in_the_way(rim_distance, bearing)
        if exit_rule == "clear-ahead":
            return None if len(memory) and in_way else (s_near, False)
        if len(memory) == 0:
            s_join = reference.join_point(xy, s_near, s_wait, memory)
            return (s_near, False) if s_join is None else (s_join, True)
        if in_way or not reference.regained(xy, s_near, s_wait, memory):
            return None
        s_join = reference.join_point(xy, s_near, s_wait, memory)
        return None if s_join is None else (s_join, True)

    def _sectors(self, angles_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Which sensors look front (-45..45 deg), left (45..150) and right (-150..-45): the
        edges included, so the 45 deg sensors count both as front and as side. Kept for the
        last layout asked about (a robot's sensors do not move)."""
        cached = self._sector_cache
        if cached is not None and np.array_equal(cached[0], angles_rad):
            return cached[1]
        angles = wrap_angle(np.asarray(angles_rad, dtype=float))

        def inside(lo: float, hi: float) -> np.ndarray:
            return (angles >= math.radians(lo) - 1e-9) & (angles <= math.radians(hi) + 1e-9)

        masks = (inside(-45.0, 45.0), inside(45.0, 150.0), inside(-150.0, -45.0))
        self._sector_cache = (np.array(angles_rad, dtype=float), masks)
        return masks

    def view(
        self,
        pose: np.ndarray,
        angles_rad: np.ndarray,
        ranges_m: np.ndarray,
        unexpected: np.ndarray,
        obstacle: np.ndarray,
        reference: ReferenceFollower,
        s_now: float,
    ) -> ObstacleView:
        """The avoider's summary: nearest unexpected point, sector distances, preferred side."""
        front, left, right = self._sectors(angles_rad)
        distances = np.where(unexpected, ranges_m, np.inf)

        def sector(inside: np.ndarray) -> float:
            return float(distances[inside].min()) if inside.any() else math.inf

        # The side to pass on: towards where the reference continues beyond the obstacle.
        trajectory = reference.trajectory
        s_ahead = min(s_now + self.params.pass_side_ahead_m, trajectory.length_m)
        ahead = trajectory.sample_at_arclength(s_ahead)
        to_obstacle = obstacle - pose[:2]
        to_path = np.array([ahead.x_m, ahead.y_m]) - pose[:2]
        cross = to_obstacle[0] * to_path[1] - to_obstacle[1] * to_path[0]
        prefer = 1 if cross > 1e-9 else (-1 if cross < -1e-9 else 0)
        return ObstacleView(
            obstacle_xy_m=(float(obstacle[0]), float(obstacle[1])),
            d_front_m=sector(front),
            d_left_m=sector(left),
            d_right_m=sector(right),
            prefer_side=prefer,
        )
