"""Off-screen video of an episode: MuJoCo frames with cv2 overlays, streamed to an H.264 MP4.

Frames come from :class:`mujoco.Renderer` (EGL; Mesa on a CPU-only machine) and go straight to
the encoder (imageio-ffmpeg's ffmpeg, in its own process session), so a long episode never holds
its frames in memory.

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
card saying whether the goal was reached. The overlay is drawn by :mod:`khepera_mj.overlay`,
the panel and the card by :mod:`khepera_mj.panel`.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from khepera_mj.output import partial_path
from khepera_mj.overlay import (
    DIM_TEXT_RGB,
    FONT,
    GOAL_RGB,
    KNOWN_RGB,
    MOVING_RGB,
    PANEL_RGB,
    RAY_KNOWN_RGB,
    RAY_UNEXPECTED_RGB,
    REFERENCE_RGB,
    REPLANNED_RGB,
    ROBOT_RGB,
    START_RGB,
    TEXT_RGB,
    TRAIL_RGB,
    UNEXPECTED_RGB,
    Overlay,
    _Camera,
)
from khepera_mj.panel import Panel
from khepera_mj.rendering import H264Writer, check_video_options, make_renderer
from planners import validation

# The overlay's colours and drawing helpers live in khepera_mj.overlay, the panel's in
# khepera_mj.panel; they stay importable from here.
__all__ = [
    "CAMERAS",
    "DIM_TEXT_RGB",
    "FONT",
    "GOAL_RGB",
    "KNOWN_RGB",
    "MIN_PANEL_WIDTH_FRAC",
    "MOVING_RGB",
    "PANEL_RGB",
    "RAY_KNOWN_RGB",
    "RAY_UNEXPECTED_RGB",
    "REFERENCE_RGB",
    "REPLANNED_RGB",
    "ROBOT_RGB",
    "START_RGB",
    "TEXT_RGB",
    "TRAIL_RGB",
    "UNEXPECTED_RGB",
    "EpisodeVideo",
    "FrameComposer",
]

CAMERAS = ("top", "chase", "split")

MIN_PANEL_WIDTH_FRAC = 1 / 3  # of the frame height: narrower than this the panel goes below


def _even(value: float) -> int:
    return max(2, int(value) // 2 * 2)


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
    the frame (to the right, or below when the view is wide). The overlay is drawn by
    :class:`~khepera_mj.overlay.Overlay`, the panel and closing card by
    :class:`~khepera_mj.panel.Panel`.

    Args:
        env: The composer environment (after ``reset``).
        width: Frame width (px), even.
        height: Frame height (px), even.
        camera: ``top``, ``chase`` or ``split`` (top and chase side by side).
        overlays: Draw the overlay and the panel; without it the view(s) fill the frame.
        rays: Draw the rangefinder rays.
    """

    STATUS_LABELS = Panel.STATUS_LABELS
    """The panel's fixed status labels, drawn once; a ``replans`` line follows when > 0."""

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
        self._arena_m = np.asarray(self._task.scenario.arena_size_m, dtype=float)
        self._overlay = Overlay(env, height, self.rays)
        self._panel_art = Panel(env, width, height, self.rays)
        self._panel_below = False
        self._views = self._layout(camera)
        self._frame = np.empty((height, width, 3), dtype=np.uint8)
        self._frame[:] = PANEL_RGB
        self._panel = self._panel_box()
        self._panel_art.place(self._panel, self._panel_below)
        self._trail: list[tuple[float, float, int]] = []
        self._chase_heading = None
        top = next((v for v in self._views if v.kind == "top"), None)
        self._top = top
        if top is not None:
            self._point_top_camera(top)
            # The static and accumulated overlay of the fixed top view lives on a canvas that
            # is composited through a mask (cv2.copyTo): only new trail segments are drawn.
            self._canvas = np.zeros((top.height, top.width, 3), dtype=np.uint8)
            self._mask = np.zeros((top.height, top.width), dtype=np.uint8)
            if overlays:
                self._overlay.draw_static(self._canvas, top.camera)
                self._mask[:] = self._canvas.any(axis=2)
            self._drawn = 0
            self._routes_drawn = 0
        if overlays:
            self._panel_art.draw_static()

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
        text = self._panel_art
        below_h = _even(min(w / aspect, h - (8 * text.line_px + text.tpx(20))))
        below_w = _even(min(w, below_h * aspect))
        if side_w * side_h >= below_w * below_h:
            return [_View("top", model, 0, (h - side_h) // 2, side_w, side_h)]
        self._panel_below = True
        return [_View("top", model, (w - below_w) // 2, 0, below_w, below_h)]

    def _panel_box(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) of the panel: the frame right of (or below) the views."""
        right = max(v.x0 + v.width for v in self._views)
        bottom = max(v.y0 + v.height for v in self._views)
        if self._panel_below:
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

    # Frames.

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
        overlay = self._overlay
        for view in self._views:
            img = self._render_view(view)
            if self.overlays:
                if view.kind == "top":
                    self._draw_new_routes(view.camera)
                    self._draw_new_trail(view.camera)
                    cv2.copyTo(self._canvas, self._mask, img)  # in place; 50x np.copyto(where=)
                else:
                    overlay.draw_static(img, view.camera)
                    overlay.draw_routes(img, view.camera, self._task.replanned_routes)
                    if len(self._trail) > 1:
                        trail = np.asarray(self._trail)
                        overlay.draw_trail_segments(
                            img, view.camera, trail[:, :2], trail[:, 2].astype(int)
                        )
                overlay.draw_robot(img, view.camera)
            frame[view.y0 : view.y0 + view.height, view.x0 : view.x0 + view.width] = img
        if self.overlays:
            self._panel_art.draw(frame, time_s)
        return frame

    def _draw_new_routes(self, cam: _Camera) -> None:
        """Draws the routes planned anew after a stall since the last frame."""
        routes = self._task.replanned_routes
        if len(routes) <= self._routes_drawn:
            return
        self._overlay.draw_routes(self._canvas, cam, routes[self._routes_drawn :])
        self._overlay.draw_markers(self._canvas, cam)
        self._mask[:] = self._canvas.any(axis=2)
        self._routes_drawn = len(routes)

    def _draw_new_trail(self, cam: _Camera) -> None:
        """Draws the trail segments added since the last frame onto the persistent canvas."""
        trail = self._trail
        start = max(self._drawn, 1)
        if start >= len(trail):
            return
        new = np.asarray(trail[start - 1 :])
        self._overlay.draw_trail_segments(self._canvas, cam, new[:, :2], new[:, 2].astype(int))
        # Only the box around the new segments can have changed.
        px, _ = cam.project(new[:, :2])
        margin = self._overlay.px(3) + 2
        (u_lo, v_lo), (u_hi, v_hi) = px.min(axis=0) - margin, px.max(axis=0) + margin + 1
        rows = slice(max(v_lo, 0), max(v_hi, 0))
        cols = slice(max(u_lo, 0), max(u_hi, 0))
        self._mask[rows, cols] = self._canvas[rows, cols].any(axis=2)
        self._drawn = len(trail)

    def final_card(self, frame: np.ndarray) -> np.ndarray:
        """The last frame dimmed, with a card: reached in N s or missed, and the contacts."""
        return self._panel_art.final_card(frame)

    def close(self) -> None:
        for view in self._views:
            view.renderer.close()


class EpisodeVideo:
    """Records frames of a running :class:`~khepera_mj.task.NavigationTask` environment.

    Args:
        env: The composer environment (after ``reset``).
        path: Output MP4 path; written to a ``.partial`` file and renamed when closed cleanly.
            ``None`` writes no file: :meth:`frame` then renders frames on demand (what the
            Gymnasium environment's ``render()`` returns).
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
        path: str | Path | None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        speed: float = 1.0,
        camera: str = "top",
        overlays: bool = True,
        rays: bool = True,
        final_card_s: float = 1.0,
    ) -> None:
        validation.choice("camera", camera, CAMERAS)
        check_video_options(width, height, fps, speed)
        validation.finite("final_card_s", final_card_s, minimum=0, unit="s")
        self._composer = FrameComposer(env, width, height, camera, overlays, rays)
        self.path = None if path is None else Path(path)
        self._fps = fps
        self._frame_dt = speed / fps
        self._next_time = 0.0
        self._card_frames = round(final_card_s * fps) if overlays else 0
        self._writer: H264Writer | None = None
        self._closed = False
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._partial = partial_path(self.path)
            try:
                self._writer = H264Writer(self._partial, (height, width), fps, label=str(self.path))
            except BaseException:
                self._composer.close()
                raise
        self.frames = 0
        """Frames rendered from the simulation (the closing card's frames not counted)."""
        self._last = None

    def maybe_capture(self, time_s: float) -> None:
        """Renders a frame if the video clock is due (call after every control step)."""
        if self._writer is None:
            raise RuntimeError("maybe_capture: this video writes no file (path=None); use frame()")
        self.add_trace_point()
        while time_s + 1e-9 >= self._next_time:
            self._last = self._composer.compose(time_s)
            self._writer.add_image(self._last)
            self.frames += 1
            self._next_time += self._frame_dt

    def add_trace_point(self) -> None:
        """Extends the driven trail to the robot's current position (once per control step)."""
        self._composer.record_step()

    def frame(self, time_s: float) -> np.ndarray:
        """The current annotated frame, (height, width, 3) uint8, at episode time ``time_s``.

        A new array each call (the composer reuses its own), for ``render()``'s rgb_array.
        """
        return self._composer.compose(time_s).copy()

    def close(self, keep: bool = True) -> Path | None:
        """Finishes the file; with ``keep`` it is renamed to its final path, else deleted.

        With ``keep`` the video ends on the closing card (the episode's outcome). The partial
        file never outlives this call: it is deleted when ``keep`` is false and when finishing it
        fails (then the error goes on). Closing twice does nothing.

        Raises:
            EncoderError: ffmpeg failed to finish the file (a full disk).
        """
        if self._closed:
            return None
        self._closed = True
        if self._writer is None:  # frames on demand only: no file
            self._composer.close()
            return None
        try:
            try:
                if keep and self._card_frames and self._last is not None:
                    card = self._composer.final_card(self._last)
                    for _ in range(self._card_frames):
                        self._writer.add_image(card)
            finally:
                self._composer.close()
            if not keep:
                self._writer.abort()
                return None
            self._writer.close()
            self._partial.replace(self.path)
            return self.path
        finally:
            self._partial.unlink(missing_ok=True)
