"""Off-screen video of an episode: MuJoCo frames with cv2 overlays, streamed to an H.264 MP4.

Frames come from :class:`mujoco.Renderer` (EGL; Mesa on a CPU-only machine) and go straight to
the encoder (imageio-ffmpeg's ffmpeg through mediapy), so a long episode never holds its frames
in memory. Overlays on the top-down view: the planned path (red; routes planned anew after a
stall in orange), the driven trace (green while tracking, blue while avoiding), the navigator's
mode and the episode time.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from khepera_mj.navigation import Mode
from khepera_mj.rendering import make_renderer, open_video_writer

CAMERAS = ("top", "chase")


class EpisodeVideo:
    """Records frames of a running :class:`~khepera_mj.task.NavigationTask` environment.

    Args:
        env: The composer environment (after ``reset``).
        path: Output MP4 path; written to a ``.partial`` file and renamed when closed cleanly.
        width: Frame width (px).
        height: Frame height (px).
        fps: Frames per second of the video.
        speed: Simulated seconds per video second (2.0 plays twice as fast as real time).
        camera: ``top`` (fixed, looking down on the whole arena) or ``chase`` (follows the robot).
        overlays: Draw the path, trace, mode and time.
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
    ) -> None:
        if camera not in CAMERAS:
            raise ValueError(f"camera: expected one of {', '.join(CAMERAS)}, got {camera!r}")
        if width < 16 or height < 16 or width % 2 or height % 2:
            raise ValueError(
                f"video size: expected even width and height >= 16, got {width}x{height}"
            )
        if fps <= 0 or speed <= 0:
            raise ValueError(f"fps and speed: expected > 0, got fps={fps!r}, speed={speed!r}")
        import mujoco

        self._env = env
        self._task = env.task
        physics = env.physics
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self._renderer = make_renderer(physics.model.ptr, height, width)
        self._options = mujoco.MjvOption()
        self._options.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = False  # no sensor rays
        self._data = physics.data.ptr
        self._camera = (
            "top_down"
            if camera == "top"
            else self._task.robot.mjcf_model.find("camera", "chase_camera").full_identifier
        )
        self._overlays = overlays and camera == "top"
        self._width, self._height = width, height
        self._frame_dt = speed / fps
        self._next_time = 0.0
        self._trace: list[tuple[int, int, int]] = []
        self._writer = open_video_writer(self._partial, (height, width), fps)
        self._writer.__enter__()
        self.frames = 0
        arena = self._task.arena
        width_m, height_m = self._task.scenario.arena_size_m
        self._cam_xy = np.array([width_m / 2, height_m / 2])
        self._cam_z = arena.top_camera_height_m
        self._focal_px = (height / 2) / math.tan(math.radians(arena.top_camera_fovy_deg) / 2)
        self._canvas = np.zeros((height, width, 3), dtype=np.uint8)
        path_px = self._to_px(self._task.trajectory.polyline(step_m=0.02))
        cv2.polylines(self._canvas, [path_px], False, (220, 40, 40), 1, cv2.LINE_AA)
        self._mask = self._canvas.any(axis=2).astype(np.uint8)  # cv2.copyTo's mask type
        self._drawn = 0
        self._routes_drawn = 0

    def _to_px(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) on the floor to pixel (u, v) of the top-down pinhole camera."""
        rel = (np.atleast_2d(xy) - self._cam_xy) * (self._focal_px / self._cam_z)
        u = self._width / 2 + rel[:, 0]
        v = self._height / 2 - rel[:, 1]
        return np.round(np.column_stack((u, v))).astype(np.int32)

    def maybe_capture(self, time_s: float) -> None:
        """Renders a frame if the video clock is due (call after every control step)."""
        pose = self._task.robot.get_pose(self._env.physics)
        u, v = self._to_px(pose[:2])[0]
        self._trace.append((int(u), int(v), int(self._task_mode())))
        while time_s + 1e-9 >= self._next_time:
            self._capture(time_s)
            self._next_time += self._frame_dt

    def _task_mode(self) -> int:
        navigator = self._task.navigator
        return int(navigator.mode) if navigator is not None else 0

    def _capture(self, time_s: float) -> None:
        self._renderer.update_scene(self._data, camera=self._camera, scene_option=self._options)
        frame = self._renderer.render()
        if self._overlays:
            self._draw_new_routes()
            self._draw_new_trace()
            cv2.copyTo(self._canvas, self._mask, frame)  # in place; 50x np.copyto(where=)
            text = f"t = {time_s:5.1f} s   {Mode(self._task_mode()).name.lower()}"
            for colour, thickness in (((0, 0, 0), 3), ((255, 255, 255), 1)):
                cv2.putText(
                    frame,
                    text,
                    (10, 22),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.6,
                    colour,
                    thickness,
                    cv2.LINE_AA,
                )
        self._writer.add_image(frame)
        self.frames += 1

    def _draw_new_routes(self) -> None:
        """Draws the routes planned anew after a stall (orange) since the last frame."""
        routes = self._task.replanned_routes
        if len(routes) <= self._routes_drawn:
            return
        for route in routes[self._routes_drawn :]:
            route_px = self._to_px(route.polyline(step_m=0.02))
            cv2.polylines(self._canvas, [route_px], False, (245, 150, 30), 1, cv2.LINE_AA)
        self._mask[:] = self._canvas.any(axis=2)
        self._routes_drawn = len(routes)

    def _draw_new_trace(self) -> None:
        """Draws the trace segments added since the last frame onto the persistent canvas."""
        trace = self._trace
        start = max(self._drawn, 1)
        if start >= len(trace):
            return
        for i in range(start, len(trace)):
            (u0, v0, _), (u1, v1, mode) = trace[i - 1], trace[i]
            avoiding = Mode(mode).family is Mode.AVOIDING  # avoiding or yielding
            colour = (40, 90, 230) if avoiding else (30, 160, 60)
            cv2.line(self._canvas, (u0, v0), (u1, v1), colour, 2, cv2.LINE_AA)
        # Only the box around the new segments can have changed.
        new = np.asarray(trace[start - 1 :])[:, :2]
        (u_lo, v_lo), (u_hi, v_hi) = new.min(axis=0) - 3, new.max(axis=0) + 4
        rows = slice(max(v_lo, 0), max(v_hi, 0))
        cols = slice(max(u_lo, 0), max(u_hi, 0))
        self._mask[rows, cols] = self._canvas[rows, cols].any(axis=2)
        self._drawn = len(trace)

    def close(self, keep: bool = True) -> Path | None:
        """Finishes the file; with ``keep`` it is renamed to its final path, else deleted."""
        self._writer.__exit__(None, None, None)
        self._renderer.close()
        if keep:
            self._partial.replace(self.path)
            return self.path
        self._partial.unlink(missing_ok=True)
        return None
