"""Shared test helpers: analytic references, a delayed exact-unicycle loop, a kinematic world."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from controllers.kinematics import KHEPERA_BODY_RADIUS_M, KHEPERA_WHEEL_BASE_M, unicycle_step
from controllers.types import ObstacleView, WheelSpeeds


@dataclass(frozen=True)
class RefSample:
    """A reference sample with the ``ReferenceLike`` attributes."""

    x_m: float
    y_m: float
    heading_rad: float
    v_mps: float
    w_radps: float
    dv_mps2: float


def circle_reference(
    radius_m: float = 0.5, speed_mps: float = 0.15
) -> Callable[[float], RefSample]:
    """Counter-clockwise circle about the origin at constant speed, starting at (R, 0)."""
    rate = speed_mps / radius_m

    def ref(t: float) -> RefSample:
        th = rate * t
        return RefSample(
            radius_m * math.cos(th),
            radius_m * math.sin(th),
            th + math.pi / 2.0,
            speed_mps,
            rate,
            0.0,
        )

    return ref


def figure_eight_reference(
    half_width_m: float = 0.6, mean_speed_mps: float = 0.15
) -> Callable[[float], RefSample]:
    """Lemniscate of Gerono ``x = A sin(W t)``, ``y = (A / 2) sin(2 W t)``.

    Analytic heading (eq. 8 with atan2), v, w = (x' y'' - y' x'') / v^2 and
    dv = (x' x'' + y' y'') / v. W is chosen so that the mean speed over a period is
    ``mean_speed_mps`` (the speed varies between A W / sqrt(2) and A W sqrt(2)).
    """
    a = half_width_m
    s = np.linspace(0.0, 2.0 * np.pi, 20001)[:-1]
    # Mean of |(cos s, cos 2s)| over a period, so that A * W * mean = mean speed.
    mean_unit = float(np.mean(np.hypot(np.cos(s), np.cos(2.0 * s))))
    om = mean_speed_mps / (a * mean_unit)

    def ref(t: float) -> RefSample:
        p = om * t
        x, y = a * math.sin(p), 0.5 * a * math.sin(2.0 * p)
        dx, dy = a * om * math.cos(p), a * om * math.cos(2.0 * p)
        ddx, ddy = -a * om**2 * math.sin(p), -2.0 * a * om**2 * math.sin(2.0 * p)
        v = math.hypot(dx, dy)
        return RefSample(
            x,
            y,
            math.atan2(dy, dx),
            v,
            (dx * ddy - dy * ddx) / (v * v),
            (dx * ddx + dy * ddy) / v,
        )

    return ref


def offset_start(ref0: RefSample, ahead_m: float, left_m: float, rot_rad: float) -> np.ndarray:
    """A pose displaced from the reference pose in its own frame and rotated by ``rot_rad``."""
    c, s = math.cos(ref0.heading_rad), math.sin(ref0.heading_rad)
    return np.array(
        [
            ref0.x_m + c * ahead_m - s * left_m,
            ref0.y_m + s * ahead_m + c * left_m,
            ref0.heading_rad + rot_rad,
        ]
    )


@dataclass
class TrackingRun:
    """Samples of a tracking run, one per control period (before the step)."""

    t_s: np.ndarray
    pose: np.ndarray
    ref: list[RefSample]
    cmd: np.ndarray
    applied: np.ndarray
    pos_err_m: np.ndarray

    def rms_last(self, seconds: float) -> float:
        mask = self.t_s >= self.t_s[-1] - seconds
        return float(np.sqrt(np.mean(self.pos_err_m[mask] ** 2)))


def run_tracking(
    controller,
    reference: Callable[[float], RefSample],
    pose0: Sequence[float],
    duration_s: float,
    dt_s: float = 0.02,
    delay_steps: int = 1,
    wheel_limit_mps: float = 0.8,
    on_step: Callable[[object], None] | None = None,
) -> TrackingRun:
    """Exact unicycle loop: command computed at step k is applied from step k + delay_steps.

    Each wheel is clipped to ``wheel_limit_mps`` (the motors' limit) when applied.
    """
    n = round(duration_s / dt_s)
    pose = np.asarray(pose0, dtype=float)
    pending = [WheelSpeeds(0.0, 0.0)] * delay_steps
    ts, poses, refs, cmds, applied, errs = [], [], [], [], [], []
    for k in range(n):
        t = k * dt_s
        r = reference(t)
        cmd = controller(pose, r, dt_s)
        if on_step is not None:
            on_step(controller)
        pending.append(cmd)
        act = pending.pop(0)
        act = WheelSpeeds(
            float(np.clip(act.left_mps, -wheel_limit_mps, wheel_limit_mps)),
            float(np.clip(act.right_mps, -wheel_limit_mps, wheel_limit_mps)),
        )
        ts.append(t)
        poses.append(pose.copy())
        refs.append(r)
        cmds.append(cmd)
        applied.append(act)
        errs.append(math.hypot(pose[0] - r.x_m, pose[1] - r.y_m))
        pose = unicycle_step(pose, act, dt_s, KHEPERA_WHEEL_BASE_M)
    return TrackingRun(
        np.array(ts), np.array(poses), refs, np.array(cmds), np.array(applied), np.array(errs)
    )


# ----------------------------------------------------------------------------- kinematic world


def _ray_distances(
    origin: np.ndarray, directions: np.ndarray, segments: Sequence[tuple]
) -> np.ndarray:
    """Distance along each ray (rows of ``directions``) to the nearest segment, inf on a miss."""
    best = np.full(len(directions), np.inf)
    dx, dy = directions[:, 0], directions[:, 1]
    for (x1, y1), (x2, y2) in segments:
        ex, ey = x2 - x1, y2 - y1
        qx, qy = x1 - origin[0], y1 - origin[1]
        denom = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (qx * ey - qy * ex) / denom
            u = (qx * dy - qy * dx) / denom
        ok = (np.abs(denom) > 1e-12) & (t >= 0.0) & (u >= -1e-12) & (u <= 1.0 + 1e-12)
        best = np.where(ok, np.minimum(best, t), best)
    return best


def sector_view(
    pose: Sequence[float],
    segments: Sequence[tuple] = (),
    points: Sequence[tuple[float, float]] = (),
    sensing_range_m: float = 0.25,
    radius_m: float = KHEPERA_BODY_RADIUS_M,
    prefer_side: int = 0,
    n_rays: int = 72,
    bearings_deg: Sequence[float] | None = None,
    front_half_deg: float = 45.0,
) -> ObstacleView:
    """An idealised decision-module summary of walls (segments) and point obstacles.

    A fan of ``n_rays`` rays over the full circle (like a dense ring of rangefinders), or rays
    at ``bearings_deg`` only, measures the free distance from the body's edge; with
    ``h = front_half_deg``, ``d_front`` is the smallest over bearings within +-h, ``d_left``
    over h..180-h, ``d_right`` over -(180-h)..-h (sectors include their edges), inf beyond
    ``sensing_range_m``. Point obstacles are seen exactly (their distance and bearing).
    ``obstacle_xy_m`` is the nearest seen point (ray hit or point obstacle).
    """
    x, y, a = float(pose[0]), float(pose[1]), float(pose[2])
    origin = np.array([x, y])
    hits: list[tuple[float, float, np.ndarray]] = []  # (free distance, bearing, world point)
    if segments:
        if bearings_deg is None:
            bearings = np.linspace(-math.pi, math.pi, n_rays, endpoint=False)
        else:
            bearings = np.radians(np.asarray(bearings_deg, dtype=float))
        dirs = np.stack([np.cos(a + bearings), np.sin(a + bearings)], axis=1)
        ranges = _ray_distances(origin, dirs, segments)
        for bearing, d, r in zip(bearings, dirs, ranges, strict=True):
            if r - radius_m <= sensing_range_m:
                hits.append((r - radius_m, float(bearing), origin + r * d))
    for px, py in points:
        r = math.hypot(px - x, py - y)
        if r - radius_m <= sensing_range_m:
            bearing = math.atan2(py - y, px - x) - a
            bearing = math.atan2(math.sin(bearing), math.cos(bearing))
            hits.append((r - radius_m, bearing, np.array([px, py])))
    if not hits:
        return ObstacleView(prefer_side=prefer_side)

    def sector(lo: float, hi: float) -> float:
        vals = [max(h[0], 0.0) for h in hits if lo - 1e-9 <= h[1] <= hi + 1e-9]
        return min(vals) if vals else math.inf

    q = math.radians(front_half_deg)
    nearest = min(hits, key=lambda h: h[0])
    return ObstacleView(
        obstacle_xy_m=(float(nearest[2][0]), float(nearest[2][1])),
        d_front_m=sector(-q, q),
        d_left_m=sector(q, math.pi - q),
        d_right_m=sector(-math.pi + q, -q),
        prefer_side=prefer_side,
    )


def distance_to_segments(xy: Sequence[float], segments: Sequence[tuple]) -> float:
    """Euclidean distance from a point to the nearest segment."""
    p = np.asarray(xy, dtype=float)
    best = math.inf
    for a, b in segments:
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        e = b - a
        t = float(np.clip(np.dot(p - a, e) / np.dot(e, e), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(p - (a + t * e))))
    return best


def run_obstacle_controller(
    controller,
    pose0: Sequence[float],
    duration_s: float,
    view_fn: Callable[[np.ndarray], ObstacleView],
    dt_s: float = 0.02,
    delay_steps: int = 1,
) -> tuple[np.ndarray, list[ObstacleView], np.ndarray]:
    """Closed loop for the avoider/wall-follower: returns poses, views and applied commands."""
    n = round(duration_s / dt_s)
    pose = np.asarray(pose0, dtype=float)
    pending = [WheelSpeeds(0.0, 0.0)] * delay_steps
    poses, views, cmds = [], [], []
    for _ in range(n):
        view = view_fn(pose)
        cmd = controller(pose, view, dt_s)
        pending.append(cmd)
        act = pending.pop(0)
        poses.append(pose.copy())
        views.append(view)
        cmds.append(act)
        pose = unicycle_step(pose, act, dt_s, KHEPERA_WHEEL_BASE_M)
    poses.append(pose.copy())
    return np.array(poses), views, np.array(cmds)
