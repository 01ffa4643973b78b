"""The video's world overlay: colours, camera projection and what is drawn on a camera view.

:class:`Overlay` draws, projected with a view's :class:`_Camera`, the planned path (red; routes
planned anew after a stall in magenta), start and goal markers, the driven trail coloured by the
navigator's mode, the robot's footprint and heading, and the rangefinder rays (a hit the known
map explains in grey, one it does not in red). :mod:`khepera_mj.video` composes the frames.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from khepera_mj.navigation import Mode

# Overlay colours (RGB, as MuJoCo renders). The obstacles' own colours come from the arena.
REFERENCE_RGB = (210, 30, 30)
REPLANNED_RGB = (230, 60, 220)
TRAIL_RGB = {
    Mode.TRACKING: (255, 210, 0),
    Mode.AVOIDING: (0, 190, 255),
    Mode.ARRIVED: (255, 255, 255),
}
ROBOT_RGB = (255, 255, 255)
START_RGB = (40, 120, 255)
GOAL_RGB = (235, 30, 30)
RAY_KNOWN_RGB = (200, 200, 200)
RAY_UNEXPECTED_RGB = (255, 40, 40)
PANEL_RGB = (32, 34, 40)
TEXT_RGB = (235, 235, 235)
DIM_TEXT_RGB = (150, 155, 165)
KNOWN_RGB = (140, 90, 190)
UNEXPECTED_RGB = (64, 178, 77)
MOVING_RGB = (230, 140, 38)

FONT = cv2.FONT_HERSHEY_SIMPLEX


class _Camera:
    """A pinhole camera for projecting world points onto a view (px).

    Built from MuJoCo's OpenGL camera of the last ``update_scene`` (position, forward and up
    vectors in the world frame) and the vertical field of view.
    """

    def __init__(self, width: int, height: int, fovy_deg: float) -> None:
        self.width, self.height = width, height
        self.focal_px = (height / 2) / math.tan(math.radians(fovy_deg) / 2)
        self.pos = np.zeros(3)
        self.rot = np.eye(3)  # rows: right, up, forward

    def set_pose(self, pos: np.ndarray, forward: np.ndarray, up: np.ndarray) -> None:
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, up)
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        self.pos = np.asarray(pos, dtype=float)
        self.rot = np.vstack((right, up, forward))

    def project(self, xy: np.ndarray, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) at height ``z`` to pixels (N, 2) int32 and a mask of points in front."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        cam = xy @ self.rot[:, :2].T + (z * self.rot[:, 2] - self.rot @ self.pos)
        depth = cam[:, 2]
        front = depth > 0.05
        scale = self.focal_px / np.where(front, depth, 1.0)
        px = np.empty((len(xy), 2))
        px[:, 0] = self.width / 2 + cam[:, 0] * scale
        px[:, 1] = self.height / 2 - cam[:, 1] * scale
        np.clip(px, -30000, 30000, out=px)
        return np.rint(px).astype(np.int32), front

    def scale_px_per_m(self, xy: np.ndarray) -> float:
        """Pixels per metre on the floor around ``xy`` (for sizing markers)."""
        depth = (np.append(np.asarray(xy, float), 0.0) - self.pos) @ self.rot[2]
        return self.focal_px / max(float(depth), 0.05)


def _polylines(img, px: np.ndarray, front: np.ndarray, colour, thickness: int) -> None:
    """Draws the runs of consecutive in-front points as polylines."""
    if len(px) < 2:
        return
    if front.all():
        cv2.polylines(img, [px], False, colour, thickness, cv2.LINE_AA)
        return
    edges = np.flatnonzero(np.diff(front.astype(np.int8))) + 1
    for run in np.split(np.arange(len(px)), edges):
        if len(run) > 1 and front[run[0]]:
            cv2.polylines(img, [px[run]], False, colour, thickness, cv2.LINE_AA)


def pose_estimate(task, physics) -> np.ndarray:
    """The navigator's latest pose estimate (the true pose before the first control step)."""
    records = task.records
    if records:
        return records[-1].pose_estimate
    return task.robot.get_pose(physics)


class Overlay:
    """Draws the overlay of a running :class:`~khepera_mj.task.NavigationTask` on a view.

    Args:
        env: The composer environment (after ``reset``).
        height: Frame height (px): line widths scale with it.
        rays: Draw the rangefinder rays.
    """

    def __init__(self, env, height: int, rays: bool) -> None:
        self._env = env
        self._task = env.task
        self.height = height
        self.rays = rays
        ring = np.linspace(0, 2 * math.pi, 25)
        self._ring = np.column_stack((np.cos(ring), np.sin(ring)))
        self._body_radius_m = float(self._task.robot.body_radius_m)
        navigator = self._task.navigator
        self._layout_rays = navigator.geometry.sensors if navigator is not None else None

    def px(self, n: float) -> int:
        """``n`` pixels of a 480-pixel-high frame, scaled to this frame's height."""
        return max(1, round(n * self.height / 480))

    def draw_static(self, img: np.ndarray, cam: _Camera) -> None:
        """Reference path, start and goal markers."""
        path = self._task.trajectory.polyline(step_m=0.02)
        px, front = cam.project(path)
        _polylines(img, px, front, REFERENCE_RGB, self.px(2))
        self.draw_markers(img, cam)

    def draw_routes(self, img: np.ndarray, cam: _Camera, routes) -> None:
        """Routes planned anew after a stall."""
        for route in routes:
            px, front = cam.project(route.polyline(step_m=0.02))
            _polylines(img, px, front, REPLANNED_RGB, self.px(2))

    def draw_markers(self, img: np.ndarray, cam: _Camera) -> None:
        scenario = self._task.scenario
        sx, sy, sa = scenario.start_pose
        scale = cam.scale_px_per_m(np.array([sx, sy]))
        (s_px,), (s_front,) = cam.project(np.array([[sx, sy]]))
        radius = max(5, round(0.09 * scale))
        if s_front:
            cv2.circle(img, tuple(int(c) for c in s_px), radius, START_RGB, self.px(2), cv2.LINE_AA)
            tip, _ = cam.project(np.array([[sx + 0.12 * math.cos(sa), sy + 0.12 * math.sin(sa)]]))
            cv2.line(
                img,
                tuple(int(c) for c in s_px),
                tuple(int(c) for c in tip[0]),
                START_RGB,
                self.px(2),
                cv2.LINE_AA,
            )
        gxy = np.asarray(scenario.goal_xy_m, dtype=float)
        (g_px,), (g_front,) = cam.project(gxy[None])
        if g_front:
            g = tuple(int(c) for c in g_px)
            scale = cam.scale_px_per_m(gxy)
            r = max(6, round(0.1 * scale))
            cv2.circle(img, g, r, GOAL_RGB, self.px(2), cv2.LINE_AA)
            cv2.circle(img, g, max(2, r // 2), GOAL_RGB, self.px(2), cv2.LINE_AA)
            cv2.circle(img, g, max(1, r // 6), GOAL_RGB, -1, cv2.LINE_AA)

    def draw_trail_segments(self, img, cam: _Camera, points: np.ndarray, modes: np.ndarray):
        """Trail polylines, one per run of equal mode."""
        px, front = cam.project(points)
        thickness = self.px(3)
        edges = np.flatnonzero(np.diff(modes)) + 1
        starts = np.concatenate(([0], edges))
        ends = np.concatenate((edges, [len(points)]))
        for s, e in zip(starts, ends, strict=True):
            run = slice(max(s - 1, 0), e)
            colour = TRAIL_RGB[Mode(int(modes[s])).family]
            _polylines(img, px[run], front[run], colour, thickness)

    def draw_robot(self, img: np.ndarray, cam: _Camera) -> None:
        pose = self._task.robot.get_pose(self._env.physics)
        x, y, a = (float(v) for v in pose)
        if self.rays:
            self._draw_rays(img, cam, pose)
        r = self._body_radius_m
        px, front = cam.project(self._ring * r + (x, y), z=0.06)
        if front.all():
            cv2.polylines(img, [px], True, (0, 0, 0), self.px(4), cv2.LINE_AA)
            cv2.polylines(img, [px], True, ROBOT_RGB, self.px(2), cv2.LINE_AA)
        arrow = np.array([[x, y], [x + 2.1 * r * math.cos(a), y + 2.1 * r * math.sin(a)]])
        apx, afront = cam.project(arrow, z=0.06)
        if afront.all():
            p0, p1 = tuple(int(c) for c in apx[0]), tuple(int(c) for c in apx[1])
            cv2.arrowedLine(img, p0, p1, (0, 0, 0), self.px(4), cv2.LINE_AA, tipLength=0.35)
            cv2.arrowedLine(img, p0, p1, ROBOT_RGB, self.px(2), cv2.LINE_AA, tipLength=0.35)

    def _draw_rays(self, img: np.ndarray, cam: _Camera, pose: np.ndarray) -> None:
        navigator = self._task.navigator
        layout = self._layout_rays
        if navigator is None or layout is None:
            return
        ranges = getattr(self._task, "last_ranges_m", None)
        ranges = np.asarray(self._read_ranges() if ranges is None else ranges, dtype=float)
        usable = np.isfinite(ranges) & (ranges > 0) & (ranges < layout.max_ranges_m)
        if not usable.any():
            return
        estimate = pose_estimate(self._task, self._env.physics)
        unexpected = navigator.perception.unexpected_mask(estimate, ranges)
        x, y, a = (float(v) for v in pose)
        bearing = a + layout.angles_rad
        rim = layout.rim_radius_m
        start = np.column_stack((x + rim * np.cos(bearing), y + rim * np.sin(bearing)))
        reach = rim + np.where(usable, ranges, 0.0)
        end = np.column_stack((x + reach * np.cos(bearing), y + reach * np.sin(bearing)))
        s_px, s_front = cam.project(start, z=0.04)
        e_px, e_front = cam.project(end, z=0.04)
        dot = self.px(3)
        for i in np.flatnonzero(usable & s_front & e_front):
            colour = RAY_UNEXPECTED_RGB if unexpected[i] else RAY_KNOWN_RGB
            p0, p1 = tuple(int(c) for c in s_px[i]), tuple(int(c) for c in e_px[i])
            cv2.line(img, p0, p1, colour, self.px(1.2), cv2.LINE_AA)
            cv2.circle(img, p1, dot, colour, -1, cv2.LINE_AA)

    def _read_ranges(self) -> np.ndarray:
        robot, physics = self._task.robot, self._env.physics
        return np.concatenate((robot.read_ir(physics), robot.read_ultrasonic(physics)))
