"""Off-screen video of an episode: MuJoCo frames with cv2 overlays, streamed to an H.264 MP4.

Frames come from :class:`mujoco.Renderer` (EGL; Mesa on a CPU-only machine) and go straight to
the encoder (imageio-ffmpeg's ffmpeg through mediapy), so a long episode never holds its frames
in memory.

A frame is one or two camera views and an information panel (:class:`FrameComposer`):

- ``top``: a camera straight above the arena, framed so that the arena and its walls fill the
  view; the width the arena does not need holds the panel (no black bars);
- ``chase``: a camera behind and above the robot, turning with it;
- ``split``: both side by side.

Every view carries the same overlay, projected with the view's own camera: the planned path
(red; routes planned anew after a stall in magenta), start and goal markers, the driven trail
coloured by the navigator's mode, the robot's footprint and heading, and the rangefinder rays
(a hit the known map explains in grey, one it does not in red). The panel shows time, mode,
speed, wheel speeds, contacts and distance to the goal above a colour key; the video ends on a
card saying whether the goal was reached.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from khepera_mj.navigation import Mode
from khepera_mj.rendering import make_renderer, open_video_writer

CAMERAS = ("top", "chase", "split")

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
MIN_PANEL_WIDTH_FRAC = 1 / 3  # of the frame height: narrower than this the panel goes below

# The panel names every mode (yielding, crossing, aligning too); trails and the key use the
# paper's three (Mode.family: yielding is drawn as avoiding, crossing and aligning as tracking).
_MODE_NAMES = {mode: mode.name.lower() for mode in Mode}


def _even(value: float) -> int:
    return max(2, int(value) // 2 * 2)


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


class _View:
    """One camera view of the frame: a renderer, its camera and where it sits in the frame."""

    def __init__(self, kind: str, model, x0: int, y0: int, width: int, height: int) -> None:
        import mujoco

        self.kind, self.x0, self.y0, self.width, self.height = kind, x0, y0, width, height
        self.renderer = make_renderer(model, height, width)
        self.free = mujoco.MjvCamera()
        self.free.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera = _Camera(width, height, float(model.vis.global_.fovy))


class FrameComposer:
    """Composes annotated frames of a running :class:`~khepera_mj.task.NavigationTask`.

    The frame layout: the camera view(s) sized to what they show, and the panel in the rest of
    the frame (to the right, or below when the view is wide).

    Args:
        env: The composer environment (after ``reset``).
        width: Frame width (px), even.
        height: Frame height (px), even.
        camera: ``top``, ``chase`` or ``split`` (top and chase side by side).
        overlays: Draw the overlay and the panel; without it the view(s) fill the frame.
        rays: Draw the rangefinder rays.
    """

    def __init__(
        self,
        env,
        width: int = 640,
        height: int = 480,
        camera: str = "top",
        overlays: bool = True,
        rays: bool = True,
    ) -> None:
        if camera not in CAMERAS:
            raise ValueError(f"camera: expected one of {', '.join(CAMERAS)}, got {camera!r}")
        if width < 16 or height < 16 or width % 2 or height % 2:
            raise ValueError(
                f"video size: expected even width and height >= 16, got {width}x{height}"
            )
        import mujoco

        self._mujoco = mujoco
        self._env = env
        self._task = env.task
        physics = env.physics
        self._model, self._data = physics.model.ptr, physics.data.ptr
        self.width, self.height = width, height
        self.overlays = overlays
        self.rays = rays and overlays
        self._options = mujoco.MjvOption()
        self._options.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = False  # drawn by us
        scenario = self._task.scenario
        self._arena_m = np.asarray(scenario.arena_size_m, dtype=float)
        # Text no smaller than Hershey simplex at 0.33 (about 7 px capitals): below that it
        # blurs in H.264; the panel's layout scales with the text (``_tpx``).
        self._font_scale = max(0.33, 0.45 * min(height, 0.75 * width) / 480)
        self._text_ratio = self._font_scale / 0.45
        self._thick = 1 if height < 600 else 2
        self._line_px = round(21 * self._text_ratio)
        self._views = self._layout(camera)
        self._frame = np.empty((height, width, 3), dtype=np.uint8)
        self._frame[:] = PANEL_RGB
        self._panel = self._panel_box()
        self._trail: list[tuple[float, float, int]] = []
        self._show_names = False
        ring = np.linspace(0, 2 * math.pi, 25)
        self._ring = np.column_stack((np.cos(ring), np.sin(ring)))
        self._chase_heading = None
        robot = self._task.robot
        self._body_radius_m = float(robot.body_radius_m)
        self._layout_rays = None
        navigator = self._task.navigator
        if navigator is not None:
            self._layout_rays = navigator.layout
        top = next((v for v in self._views if v.kind == "top"), None)
        self._top = top
        if top is not None:
            self._point_top_camera(top)
            # The static and accumulated overlay of the fixed top view lives on a canvas that
            # is composited through a mask (cv2.copyTo): only new trail segments are drawn.
            self._canvas = np.zeros((top.height, top.width, 3), dtype=np.uint8)
            self._mask = np.zeros((top.height, top.width), dtype=np.uint8)
            if overlays:
                self._draw_static(self._canvas, top.camera)
                self._mask[:] = self._canvas.any(axis=2)
            self._drawn = 0
            self._routes_drawn = 0
        if overlays:
            self._static_panel = self._draw_static_panel()

    # Layout.

    def _top_extent_m(self) -> np.ndarray:
        """Width and height (m) the top view must show: the arena, its walls and a margin."""
        wall = 0.05
        return self._arena_m + 2 * (wall + 0.005)

    def _layout(self, camera: str) -> list[_View]:
        w, h = self.width, self.height
        model = self._model
        if not self.overlays:
            if camera == "split":
                half = _even(w / 2)
                return [
                    _View("top", model, 0, 0, half, h),
                    _View("chase", model, half, 0, w - half, h),
                ]
            return [_View(camera, model, 0, 0, w, h)]
        min_panel = max(_even(MIN_PANEL_WIDTH_FRAC * h), 116)
        ext_w, ext_h = self._top_extent_m()
        aspect = ext_w / ext_h
        if camera == "chase":
            return [_View("chase", model, 0, 0, _even(min(w - min_panel, 1.34 * h)), h)]
        if camera == "split":
            room = w - min_panel
            top_w = _even(min(h * aspect, room / 2))
            top_h = _even(min(h, top_w / aspect))
            chase_w = _even(min(room - top_w, 1.34 * h))
            return [
                _View("top", model, 0, (h - top_h) // 2, top_w, top_h),
                _View("chase", model, top_w, 0, chase_w, h),
            ]
        # The top view: beside the panel if the arena leaves room at the side, else above it.
        side_w = _even(min(h * aspect, w - min_panel))
        side_h = _even(min(h, side_w / aspect))
        below_h = _even(min(w / aspect, h - (8 * self._line_px + self._tpx(20))))
        below_w = _even(min(w, below_h * aspect))
        if side_w * side_h >= below_w * below_h:
            return [_View("top", model, 0, (h - side_h) // 2, side_w, side_h)]
        self._panel_below = True
        return [_View("top", model, (w - below_w) // 2, 0, below_w, below_h)]

    def _panel_box(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) of the panel: the frame right of (or below) the views."""
        right = max(v.x0 + v.width for v in self._views)
        bottom = max(v.y0 + v.height for v in self._views)
        if getattr(self, "_panel_below", False):
            return (0, bottom, self.width, self.height)
        return (right, 0, self.width, self.height)

    def _point_top_camera(self, view: _View) -> None:
        ext_w, ext_h = self._top_extent_m()
        fovy = math.radians(float(self._model.vis.global_.fovy))
        half = max(ext_h / 2, ext_w / 2 * view.height / view.width)
        # The camera sees the floor at ``distance``; walls and obstacles stand 0.12 m nearer.
        distance = half / math.tan(fovy / 2) + 0.12
        free = view.free
        free.lookat[:] = (*(self._arena_m / 2), 0.0)
        free.distance = distance
        free.azimuth = 90.0
        free.elevation = -90.0
        view.renderer.update_scene(self._data, camera=free, scene_option=self._options)
        self._sync_camera(view)

    def _point_chase_camera(self, view: _View) -> None:
        pose = self._task.robot.get_pose(self._env.physics)
        heading = math.degrees(pose[2])
        if self._chase_heading is None:
            self._chase_heading = heading
        else:  # follow the heading smoothly: a turn in place would spin the picture
            delta = (heading - self._chase_heading + 180.0) % 360.0 - 180.0
            self._chase_heading += 0.25 * delta
        free = view.free
        ahead = 0.25
        free.lookat[:] = (
            pose[0] + ahead * math.cos(pose[2]),
            pose[1] + ahead * math.sin(pose[2]),
            0.0,
        )
        free.distance = 1.1
        free.azimuth = self._chase_heading
        free.elevation = -48.0

    def _sync_camera(self, view: _View) -> None:
        gl = view.renderer.scene.camera[0]
        forward, up = np.array(gl.forward, float), np.array(gl.up, float)
        if view.kind == "top":  # one eye; scene.camera[0] is the left eye of two
            gl1 = view.renderer.scene.camera[1]
            pos = (np.array(gl.pos, float) + np.array(gl1.pos, float)) / 2
        else:
            pos = np.array(gl.pos, float)
        view.camera.set_pose(pos, forward, up)

    # Drawing.

    def _px(self, n: float) -> int:
        """``n`` pixels of a 480-pixel-high frame, scaled to this frame's height."""
        return max(1, round(n * self.height / 480))

    def _tpx(self, n: float) -> int:
        """``n`` pixels of the panel's layout at 480 px, scaled with the text size."""
        return max(1, round(n * self._text_ratio))

    def _draw_static(self, img: np.ndarray, cam: _Camera) -> None:
        """Reference path, start and goal markers."""
        task = self._task
        path = task.trajectory.polyline(step_m=0.02)
        px, front = cam.project(path)
        _polylines(img, px, front, REFERENCE_RGB, self._px(2))
        self._draw_markers(img, cam)

    def _draw_markers(self, img: np.ndarray, cam: _Camera) -> None:
        scenario = self._task.scenario
        sx, sy, sa = scenario.start_pose
        scale = cam.scale_px_per_m(np.array([sx, sy]))
        (s_px,), (s_front,) = cam.project(np.array([[sx, sy]]))
        radius = max(5, round(0.09 * scale))
        if s_front:
            cv2.circle(
                img, tuple(int(c) for c in s_px), radius, START_RGB, self._px(2), cv2.LINE_AA
            )
            tip, _ = cam.project(np.array([[sx + 0.12 * math.cos(sa), sy + 0.12 * math.sin(sa)]]))
            cv2.line(
                img,
                tuple(int(c) for c in s_px),
                tuple(int(c) for c in tip[0]),
                START_RGB,
                self._px(2),
                cv2.LINE_AA,
            )
        gxy = np.asarray(scenario.goal_xy_m, dtype=float)
        (g_px,), (g_front,) = cam.project(gxy[None])
        if g_front:
            g = tuple(int(c) for c in g_px)
            scale = cam.scale_px_per_m(gxy)
            r = max(6, round(0.1 * scale))
            cv2.circle(img, g, r, GOAL_RGB, self._px(2), cv2.LINE_AA)
            cv2.circle(img, g, max(2, r // 2), GOAL_RGB, self._px(2), cv2.LINE_AA)
            cv2.circle(img, g, max(1, r // 6), GOAL_RGB, -1, cv2.LINE_AA)

    def _draw_trail_segments(self, img, cam: _Camera, points: np.ndarray, modes: np.ndarray):
        """Trail polylines, one per run of equal mode."""
        px, front = cam.project(points)
        thickness = self._px(3)
        edges = np.flatnonzero(np.diff(modes)) + 1
        starts = np.concatenate(([0], edges))
        ends = np.concatenate((edges, [len(points)]))
        for s, e in zip(starts, ends, strict=True):
            run = slice(max(s - 1, 0), e)
            colour = TRAIL_RGB[Mode(int(modes[s])).family]
            _polylines(img, px[run], front[run], colour, thickness)

    def _draw_robot(self, img: np.ndarray, cam: _Camera) -> None:
        pose = self._task.robot.get_pose(self._env.physics)
        x, y, a = (float(v) for v in pose)
        if self.rays:
            self._draw_rays(img, cam, pose)
        r = self._body_radius_m
        px, front = cam.project(self._ring * r + (x, y), z=0.06)
        if front.all():
            cv2.polylines(img, [px], True, (0, 0, 0), self._px(4), cv2.LINE_AA)
            cv2.polylines(img, [px], True, ROBOT_RGB, self._px(2), cv2.LINE_AA)
        arrow = np.array([[x, y], [x + 2.1 * r * math.cos(a), y + 2.1 * r * math.sin(a)]])
        apx, afront = cam.project(arrow, z=0.06)
        if afront.all():
            p0, p1 = tuple(int(c) for c in apx[0]), tuple(int(c) for c in apx[1])
            cv2.arrowedLine(img, p0, p1, (0, 0, 0), self._px(4), cv2.LINE_AA, tipLength=0.35)
            cv2.arrowedLine(img, p0, p1, ROBOT_RGB, self._px(2), cv2.LINE_AA, tipLength=0.35)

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
        unexpected = navigator.unexpected_mask(self._task_pose_estimate(), ranges)
        x, y, a = (float(v) for v in pose)
        bearing = a + layout.angles_rad
        rim = layout.rim_radius_m
        start = np.column_stack((x + rim * np.cos(bearing), y + rim * np.sin(bearing)))
        reach = rim + np.where(usable, ranges, 0.0)
        end = np.column_stack((x + reach * np.cos(bearing), y + reach * np.sin(bearing)))
        s_px, s_front = cam.project(start, z=0.04)
        e_px, e_front = cam.project(end, z=0.04)
        dot = self._px(3)
        for i in np.flatnonzero(usable & s_front & e_front):
            colour = RAY_UNEXPECTED_RGB if unexpected[i] else RAY_KNOWN_RGB
            p0, p1 = tuple(int(c) for c in s_px[i]), tuple(int(c) for c in e_px[i])
            cv2.line(img, p0, p1, colour, self._px(1.2), cv2.LINE_AA)
            cv2.circle(img, p1, dot, colour, -1, cv2.LINE_AA)

    def _read_ranges(self) -> np.ndarray:
        robot, physics = self._task.robot, self._env.physics
        return np.concatenate((robot.read_ir(physics), robot.read_ultrasonic(physics)))

    def _task_pose_estimate(self) -> np.ndarray:
        records = self._task.records
        if records:
            return records[-1].pose_estimate
        return self._task.robot.get_pose(self._env.physics)

    def _text(self, img, text: str, org: tuple[int, int], colour=TEXT_RGB, scale=1.0) -> None:
        cv2.putText(
            img, text, org, FONT, self._font_scale * scale, colour, self._thick, cv2.LINE_AA
        )

    def _draw_static_panel(self) -> np.ndarray:
        """The panel's colour key, drawn once (the live values go above it)."""
        x0, y0, x1, y1 = self._panel
        panel = np.empty((y1 - y0, x1 - x0, 3), dtype=np.uint8)
        panel[:] = PANEL_RGB
        lh, pad = self._line_px, self._tpx(10)
        below = getattr(self, "_panel_below", False)
        scenario = self._task.scenario
        entries = [
            ("line", REFERENCE_RGB, "reference"),
            ("line", TRAIL_RGB[Mode.TRACKING], "tracking"),
            ("line", TRAIL_RGB[Mode.AVOIDING], "avoiding/yielding"),
            ("box", KNOWN_RGB, "known obstacle"),
            ("ring", START_RGB, "start"),
            ("ring", GOAL_RGB, "goal"),
        ]
        if scenario.navigator.replan:
            entries.insert(1, ("line", REPLANNED_RGB, "replanned"))
        if any(item.moving is None for item in scenario.unexpected):
            entries.insert(-2, ("box", UNEXPECTED_RGB, "unexpected"))
        if any(item.moving is not None for item in scenario.unexpected):
            entries.insert(-2, ("box", MOVING_RGB, "moving"))
        if self.rays:
            entries += [
                ("ray", RAY_KNOWN_RGB, "ray: on map"),
                ("ray", RAY_UNEXPECTED_RGB, "ray: unexpected"),
            ]
        if below:  # status columns first (see _draw_panel), then the key in columns
            rows = self._below_rows()
            status_cols = -(-8 // rows)
            top_y, col_w = -lh + self._tpx(6), self._tpx(150)
            x_key = pad + status_cols * self._tpx(175)
        else:
            top_y = pad + 8 * lh + lh // 2  # below at most 8 status lines
            # Rows left for the key: all of them if the name lines still fit below it, else
            # the names go, and then the last entries, in a frame too small for all.
            fit = (y1 - y0 - pad - top_y) // lh - 1
            self._show_names = fit >= len(entries) + 2
            entries = entries[: max(0, fit)]
            x_key, rows, col_w = pad, max(1, len(entries)), 0
            self._text(panel, "key", (x_key, top_y + lh - self._tpx(6)), DIM_TEXT_RGB)
        sw = self._tpx(22)
        for k, (kind, colour, label) in enumerate(entries):
            col, row = divmod(k, rows) if below else (0, k)
            x = x_key + col * col_w
            y = top_y + (row + 2) * lh - self._tpx(6)
            mid = y - self._tpx(5)
            if kind == "line":
                cv2.line(panel, (x, mid), (x + sw, mid), colour, self._tpx(3), cv2.LINE_AA)
            elif kind == "ray":
                cv2.line(panel, (x, mid), (x + sw, mid), colour, 1, cv2.LINE_AA)
                cv2.circle(panel, (x + sw, mid), self._tpx(3), colour, -1, cv2.LINE_AA)
            elif kind == "box":
                cv2.rectangle(
                    panel,
                    (x + self._tpx(3), mid - self._tpx(6)),
                    (x + sw - self._tpx(3), mid + self._tpx(6)),
                    colour,
                    -1,
                )
            else:
                cv2.circle(
                    panel, (x + sw // 2, mid), self._tpx(6), colour, self._tpx(2), cv2.LINE_AA
                )
            self._text(panel, label, (x + sw + self._tpx(8), y))
        self._draw_static_labels(panel)
        return panel

    def _status_lines(self, time_s: float) -> list[tuple[str, str]]:
        task = self._task
        physics = self._env.physics
        pose = task.robot.get_pose(physics)
        goal = float(np.hypot(*(pose[:2] - np.asarray(task.scenario.goal_xy_m))))
        wheels = task.records[-1].wheel_speed_mps if task.records else np.zeros(2)
        speed = float(np.mean(wheels))
        navigator = task.navigator
        mode = _MODE_NAMES.get(Mode(int(navigator.mode)), "?") if navigator is not None else "-"
        lines = [
            ("time", f"{time_s:.1f} s"),
            ("mode", mode),
            ("speed", f"{speed:.3f} m/s"),
            ("left", f"{wheels[0]:.3f} m/s"),
            ("right", f"{wheels[1]:.3f} m/s"),
            ("contacts", f"{task.contact_events}"),
            ("to goal", f"{goal:.2f} m"),
        ]
        if navigator is not None and navigator.replans:
            lines.append(("replans", f"{navigator.replans}"))
        return lines

    def _below_rows(self) -> int:
        """Text rows that fit in a panel below the view."""
        _, y0, _, y1 = self._panel
        return max(1, (y1 - y0 - self._tpx(6)) // self._line_px)

    STATUS_LABELS = ("time", "mode", "speed", "left", "right", "contacts", "to goal")
    """The panel's fixed status labels, drawn once; a ``replans`` line follows when > 0."""

    def _status_org(self, k: int) -> tuple[int, int]:
        """Frame position (px) of status line ``k``'s label."""
        x0, y0, _, _ = self._panel
        lh, pad = self._line_px, self._tpx(10)
        if getattr(self, "_panel_below", False):
            col, row = divmod(k, self._below_rows())
            return x0 + pad + col * self._tpx(175), y0 + (row + 1) * lh + self._tpx(2)
        return x0 + pad, y0 + pad + (k + 1) * lh - self._tpx(6)

    def _draw_static_labels(self, panel: np.ndarray) -> None:
        x0, y0, _, y1 = self._panel
        for k, label in enumerate(self.STATUS_LABELS):
            x, y = self._status_org(k)
            self._text(panel, label, (x - x0, y - y0), DIM_TEXT_RGB)
        if not getattr(self, "_panel_below", False) and self._show_names:
            task, pad, lh = self._task, self._tpx(10), self._line_px
            self._text(panel, task.scenario.name, (pad, y1 - y0 - pad - lh), DIM_TEXT_RGB)
            pair = f"{task.tracker_name} + {task.avoider_name}"
            self._text(panel, pair, (pad, y1 - y0 - pad), DIM_TEXT_RGB)

    def _draw_panel(self, time_s: float) -> None:
        x0, y0, x1, y1 = self._panel
        frame = self._frame
        frame[y0:y1, x0:x1] = self._static_panel
        value_dx = self._tpx(78)
        for k, (label, value) in enumerate(self._status_lines(time_s)):
            x, y = self._status_org(k)
            if k >= len(self.STATUS_LABELS):
                self._text(frame, label, (x, y), DIM_TEXT_RGB)
            self._text(frame, value, (x + value_dx, y))

    def _render_view(self, view: _View) -> np.ndarray:
        if view.kind == "chase":
            self._point_chase_camera(view)
        view.renderer.update_scene(self._data, camera=view.free, scene_option=self._options)
        if view.kind == "chase":
            self._sync_camera(view)
        return view.renderer.render()

    @property
    def views(self) -> list[tuple[str, tuple[int, int, int, int]]]:
        """Each camera view's kind and its box (x0, y0, width, height) in the frame (px)."""
        return [(v.kind, (v.x0, v.y0, v.width, v.height)) for v in self._views]

    @property
    def panel_box(self) -> tuple[int, int, int, int]:
        """The information panel's box (x0, y0, x1, y1) in the frame (px)."""
        return self._panel

    def top_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Frame pixels (N, 2: column, row) of world points (x, y) on the floor, top view.

        Raises:
            ValueError: If the frame has no top view (``camera="chase"``).
        """
        if self._top is None:
            raise ValueError("top_pixels: this frame has no top view")
        px, _ = self._top.camera.project(xy)
        return px + np.array([self._top.x0, self._top.y0], dtype=np.int32)

    def record_step(self) -> None:
        """Adds the robot's current position to the trail (call after every control step)."""
        pose = self._task.robot.get_pose(self._env.physics)
        navigator = self._task.navigator
        mode = int(navigator.mode) if navigator is not None else 0
        self._trail.append((float(pose[0]), float(pose[1]), mode))

    def compose(self, time_s: float) -> np.ndarray:
        """The annotated frame now (H x W x 3 uint8; the array is reused: copy to keep it)."""
        frame = self._frame
        for view in self._views:
            img = self._render_view(view)
            if self.overlays:
                if view.kind == "top":
                    self._draw_new_routes(view.camera)
                    self._draw_new_trail(view.camera)
                    cv2.copyTo(self._canvas, self._mask, img)  # in place; 50x np.copyto(where=)
                else:
                    self._draw_static(img, view.camera)
                    for route in self._task.replanned_routes:
                        px, front = view.camera.project(route.polyline(step_m=0.02))
                        _polylines(img, px, front, REPLANNED_RGB, self._px(2))
                    if len(self._trail) > 1:
                        trail = np.asarray(self._trail)
                        self._draw_trail_segments(
                            img, view.camera, trail[:, :2], trail[:, 2].astype(int)
                        )
                self._draw_robot(img, view.camera)
            frame[view.y0 : view.y0 + view.height, view.x0 : view.x0 + view.width] = img
        if self.overlays:
            self._draw_panel(time_s)
        return frame

    def _draw_new_routes(self, cam: _Camera) -> None:
        """Draws the routes planned anew after a stall since the last frame."""
        routes = self._task.replanned_routes
        if len(routes) <= self._routes_drawn:
            return
        for route in routes[self._routes_drawn :]:
            px, front = cam.project(route.polyline(step_m=0.02))
            _polylines(self._canvas, px, front, REPLANNED_RGB, self._px(2))
        self._draw_markers(self._canvas, cam)
        self._mask[:] = self._canvas.any(axis=2)
        self._routes_drawn = len(routes)

    def _draw_new_trail(self, cam: _Camera) -> None:
        """Draws the trail segments added since the last frame onto the persistent canvas."""
        trail = self._trail
        start = max(self._drawn, 1)
        if start >= len(trail):
            return
        new = np.asarray(trail[start - 1 :])
        self._draw_trail_segments(self._canvas, cam, new[:, :2], new[:, 2].astype(int))
        # Only the box around the new segments can have changed.
        px, _ = cam.project(new[:, :2])
        margin = self._px(3) + 2
        (u_lo, v_lo), (u_hi, v_hi) = px.min(axis=0) - margin, px.max(axis=0) + margin + 1
        rows = slice(max(v_lo, 0), max(v_hi, 0))
        cols = slice(max(u_lo, 0), max(u_hi, 0))
        self._mask[rows, cols] = self._canvas[rows, cols].any(axis=2)
        self._drawn = len(trail)

    def final_card(self, frame: np.ndarray) -> np.ndarray:
        """The last frame dimmed, with a card: reached in N s or missed, and the contacts."""
        task = self._task
        physics = self._env.physics
        card = (frame.astype(np.uint16) * 2 // 5).astype(np.uint8)
        time_s = float(physics.data.time)
        pose = task.robot.get_pose(physics)
        goal = float(np.hypot(*(pose[:2] - np.asarray(task.scenario.goal_xy_m))))
        reached = task.goal_reached(physics)
        contacts = task.contact_events
        if reached:
            head, colour = f"reached the goal in {time_s:.1f} s", (120, 230, 120)
        else:
            head, colour = "did not reach the goal", (255, 120, 110)
        lines = [(head, colour, 1.5)]
        if not reached:
            lines.append((f"{goal:.2f} m away after {time_s:.1f} s", TEXT_RGB, 1.1))
            estimate = self._task_pose_estimate()
            believed = float(np.hypot(*(estimate[:2] - np.asarray(task.scenario.goal_xy_m))))
            if task.scenario.navigator.localization != "ground-truth" and believed <= max(
                task.scenario.goal_tolerance_m, 0.05
            ):
                lines.append(("it stopped where its odometry put the goal", TEXT_RGB, 1.1))
        lines.append((f"contacts: {contacts}", TEXT_RGB, 1.1))
        name = f"{task.scenario.name}: {task.tracker_name} + {task.avoider_name}"
        lines.append((name, DIM_TEXT_RGB, 1.0))
        # Shrink the text until the widest line fits in 90 % of the frame.
        scale = 1.0
        widest = max(
            cv2.getTextSize(t, FONT, self._font_scale * s, self._thick)[0][0] for t, _, s in lines
        )
        if widest > 0.9 * self.width:
            scale = 0.9 * self.width / widest
        lh = int(self._line_px * 1.5 * scale)
        total = lh * len(lines)
        y = (self.height - total) // 2 + lh
        box_w = int(widest * scale) + 2 * self._tpx(20)
        bx0 = max(0, (self.width - box_w) // 2)
        cv2.rectangle(
            card,
            (bx0, y - lh - self._tpx(6)),
            (min(self.width - 1, bx0 + box_w), y + total - lh + self._tpx(14)),
            PANEL_RGB,
            -1,
        )
        for text, col, s in lines:
            size = cv2.getTextSize(text, FONT, self._font_scale * s * scale, self._thick)[0]
            org = ((self.width - size[0]) // 2, y)
            cv2.putText(
                card,
                text,
                org,
                FONT,
                self._font_scale * s * scale,
                col,
                self._thick + (1 if s > 1.3 else 0),
                cv2.LINE_AA,
            )
            y += lh
        return card

    def close(self) -> None:
        for view in self._views:
            view.renderer.close()


class EpisodeVideo:
    """Records frames of a running :class:`~khepera_mj.task.NavigationTask` environment.

    Args:
        env: The composer environment (after ``reset``).
        path: Output MP4 path; written to a ``.partial`` file and renamed when closed cleanly.
        width: Frame width (px).
        height: Frame height (px).
        fps: Frames per second of the video.
        speed: Simulated seconds per video second (2.0 plays twice as fast as real time).
        camera: ``top`` (above the arena), ``chase`` (follows the robot) or ``split`` (both).
        overlays: Draw the path, trail, robot, rays, panel and key.
        rays: Draw the rangefinder rays (with ``overlays``).
        final_card_s: Video seconds of the closing card (reached / missed, contacts); 0: none.
    """

    def __init__(
        self,
        env,
        path: str | Path,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        speed: float = 1.0,
        camera: str = "top",
        overlays: bool = True,
        rays: bool = True,
        final_card_s: float = 1.0,
    ) -> None:
        if fps <= 0 or speed <= 0:
            raise ValueError(f"fps and speed: expected > 0, got fps={fps!r}, speed={speed!r}")
        if final_card_s < 0:
            raise ValueError(f"final_card_s: expected >= 0, got {final_card_s!r}")
        self._composer = FrameComposer(env, width, height, camera, overlays, rays)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self._fps = fps
        self._frame_dt = speed / fps
        self._next_time = 0.0
        self._card_frames = round(final_card_s * fps) if overlays else 0
        self._writer = open_video_writer(self._partial, (height, width), fps)
        self._writer.__enter__()
        self.frames = 0
        """Frames rendered from the simulation (the closing card's frames not counted)."""
        self._last = None

    def maybe_capture(self, time_s: float) -> None:
        """Renders a frame if the video clock is due (call after every control step)."""
        self._composer.record_step()
        while time_s + 1e-9 >= self._next_time:
            self._last = self._composer.compose(time_s)
            self._writer.add_image(self._last)
            self.frames += 1
            self._next_time += self._frame_dt

    def close(self, keep: bool = True) -> Path | None:
        """Finishes the file; with ``keep`` it is renamed to its final path, else deleted.

        With ``keep`` the video ends on the closing card (the episode's outcome)."""
        try:
            if keep and self._card_frames and self._last is not None:
                card = self._composer.final_card(self._last)
                for _ in range(self._card_frames):
                    self._writer.add_image(card)
        finally:
            self._writer.__exit__(None, None, None)
            self._composer.close()
        if keep:
            self._partial.replace(self.path)
            return self.path
        self._partial.unlink(missing_ok=True)
        return None
