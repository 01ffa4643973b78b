"""An interactive window on a running episode (``khepera-mj view``), through dm_control's viewer.

dm_control's viewer rather than ``mujoco.viewer``: it is built for composer environments (the
navigator drives through its policy callback, exactly as in ``khepera-mj run``; Backspace
restarts the episode, Space pauses), it takes a scene callback that draws the route and the
driven trace as visual-only geoms (the rangefinders never see them) and text panels for the
mode, and it renders under a virtual X server with Mesa. (``mujoco.viewer`` from mujoco 4.0.1
drew nothing under Xvfb here: its window's GLX swaps failed with GLXBadDrawable.)

A window needs a display and an on-screen OpenGL backend: ``view`` selects ``MUJOCO_GL=glfw``
before MuJoCo is imported (the rest of the package defaults to off-screen ``egl``).
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from khepera_mj.errors import UserInputError

#: Wheel-speed step (m/s) of one key press in manual mode.
MANUAL_SPEED_STEP_MPS = 0.05
#: Route and trace geoms are placed this far (m) apart.
_SEGMENT_M = 0.03
_ROUTE_RGBA = (0.86, 0.16, 0.16, 1.0)
_REPLANNED_RGBA = (0.96, 0.59, 0.12, 1.0)
_TRACE_RGBA = {0: (0.12, 0.63, 0.24, 1.0), 1: (0.16, 0.35, 0.9, 1.0)}


class ViewerError(UserInputError):
    """The viewer cannot open (no display, no OpenGL window)."""


def check_display() -> None:
    """Raises :class:`ViewerError` in one line when no display is reachable."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ViewerError(
            "view: no display (DISPLAY is not set); run it on a desktop, over ssh -X, or under "
            "a virtual X server: xvfb-run -s '-screen 0 1280x1024x24' khepera-mj view ..."
        )


class ManualDrive:
    """Keyboard driving for ``--manual``: I/K add/subtract speed, J/L turn, O stops.

    Each press changes the wheel speeds by ``MANUAL_SPEED_STEP_MPS`` (both wheels for I/K, the
    right wheel up and the left down for J, the reverse for L), within +-``max_speed_mps``.
    (The arrow keys and Space are the viewer's own: step, pause.)
    """

    def __init__(self, max_speed_mps: float) -> None:
        self.max_speed_mps = float(max_speed_mps)
        self.wheels_mps = np.zeros(2)

    def press(self, key: str) -> None:
        """Applies one key press (``"i"``, ``"k"``, ``"j"``, ``"l"`` or ``"o"``)."""
        step = MANUAL_SPEED_STEP_MPS
        change = {"i": (step, step), "k": (-step, -step), "j": (-step, step), "l": (step, -step)}
        if key == "o":
            self.wheels_mps = np.zeros(2)
        else:
            self.wheels_mps = np.clip(
                self.wheels_mps + change[key], -self.max_speed_mps, self.max_speed_mps
            )


class _Driver:
    """The viewer's policy: zeros for the navigator (or the keyboard's wheel speeds), and the
    driven trace for the scene callback."""

    def __init__(self, env, manual: ManualDrive | None) -> None:
        self._env = env
        self.manual = manual
        self.trace: list[tuple[float, float, int]] = []

    def reset(self) -> None:
        self.trace = []
        if self.manual is not None:
            self.manual.wheels_mps = np.zeros(2)

    def __call__(self, timestep) -> np.ndarray:
        task = self._env.task
        x, y, _ = task.robot.get_pose(self._env.physics)
        if not self.trace or math.hypot(x - self.trace[-1][0], y - self.trace[-1][1]) >= _SEGMENT_M:
            self.trace.append((float(x), float(y), task.navigator_mode))
        return np.zeros(2) if self.manual is None else self.manual.wheels_mps.copy()


class _Status:
    """The top-left panel: episode time, mode, contacts, goal distance (and manual speeds)."""

    def __init__(self, env, driver: _Driver, mode_enum) -> None:
        self._env, self._driver, self._mode = env, driver, mode_enum

    def get_columns(self):
        task, physics = self._env.task, self._env.physics
        mode = task.navigator_mode
        name = "manual" if mode < 0 else self._mode(mode).name.lower()
        pose = task.robot.get_pose(physics)
        goal = float(np.hypot(*(pose[:2] - np.asarray(task.scenario.goal_xy_m))))
        rows = [
            ["Scenario", task.scenario.name],
            ["Mode", "goal reached" if task.goal_reached(physics) else name],
            ["Time", f"{physics.data.time:.1f} s"],
            ["Goal", f"{goal:.2f} m away"],
            ["Contacts", str(task.contact_events)],
        ]
        if self._driver.manual is not None:
            left, right = self._driver.manual.wheels_mps
            rows.append(["Wheels", f"{left:+.2f} {right:+.2f} m/s (I J K L, O stops)"])
        return rows


def view(
    scenario,
    tracker: str | None = None,
    avoider: str | None = None,
    autopilot: bool = True,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    duration_s: float | None = None,
    width: int = 1024,
    height: int = 768,
) -> dict[str, Any]:
    """Opens a window on one episode (running, not paused) until the window is closed.

    Args:
        scenario: A :class:`~khepera_mj.Scenario`, a built-in name or a TOML path.
        tracker: Tracker name (default: the scenario's).
        avoider: Avoider name (default: the scenario's).
        autopilot: The navigator drives (``True``) or the keyboard does (see
            :class:`ManualDrive`).
        seed: Seed of the episode's randomisation.
        overrides: Scenario overrides, as for :func:`khepera_mj.load`.
        duration_s: Close the window this many seconds (wall time) after the first step
            (``None``: when the user closes it). After the episode ends the window stays open
            on its last state.
        width: Window width (px).
        height: Window height (px).

    Returns:
        ``{"time_s": episode time (s), "reached_goal": bool}`` when the window closes.

    Raises:
        ViewerError: No display, or no OpenGL window could be opened.
    """
    check_display()
    if "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = "glfw"  # an on-screen context; egl has no window
    from dm_control.viewer import application, user_input, views

    from khepera_mj.evaluation import load
    from khepera_mj.navigation import Mode

    env = load(scenario, tracker=tracker, avoider=avoider, seed=seed, autopilot=autopilot,
               overrides=overrides)  # fmt: skip
    task = env.task
    driver = _Driver(env, None if autopilot else ManualDrive(task.robot.max_wheel_speed_mps))

    def draw(model, data, scene) -> None:
        _add_polyline(scene, task.trajectory.polyline(step_m=_SEGMENT_M), _ROUTE_RGBA, 2.0)
        for route in task.replanned_routes:
            _add_polyline(scene, route.polyline(step_m=_SEGMENT_M), _REPLANNED_RGBA, 2.0)
        trace = driver.trace
        for (x0, y0, _), (x1, y1, mode) in itertools.pairwise(trace):
            # Coloured by the paper's three modes (Mode.family: yielding drawn as avoiding).
            family = int(Mode(mode).family) if mode >= 0 else mode
            rgba = _TRACE_RGBA.get(family, _TRACE_RGBA[0])
            _add_polyline(scene, np.array([[x0, y0], [x1, y1]]), rgba, 4.0)

    try:
        app = application.Application(title=f"khepera-mj: {task.scenario.name}", width=width,
                                      height=height)  # fmt: skip
    except Exception as exc:  # GLFW raises several types when no window can be made
        raise ViewerError(f"view: cannot open a window ({exc})") from exc
    # dm_control's Application takes no scene callback or panels of its own; its Viewer builds
    # a SceneCamera with this callback at every (re)load, and the layout draws extra panels.
    app._viewer._scene_callback = draw
    app._viewer_layout.add(
        views.ColumnTextView(_Status(env, driver, Mode)), views.PanelLocation.TOP_LEFT
    )
    app._pause_subject.value = False  # start running
    if driver.manual is not None:
        for key in "ijklo":
            app._input_map.bind(
                lambda k=key: driver.manual.press(k), getattr(user_input, f"KEY_{key.upper()}")
            )
    import glfw

    def request_close(*_) -> None:
        glfw.set_window_should_close(app._window._context.window, True)

    # SIGTERM and Ctrl-C close the window as its close button does: the episode's summary is
    # printed and the command exits 0.
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, request_close)
    if duration_s is not None:
        tick = app._tick
        deadline = []  # counted from the first step, so a slow start does not eat it

        def tick_until_deadline() -> None:
            tick()
            if not deadline:
                if env.physics.data.time > 0:  # the episode has started: frames are drawn
                    deadline.append(time.perf_counter() + duration_s)
            elif time.perf_counter() >= deadline[0]:
                request_close()

        app._tick = tick_until_deadline
    app.launch(env, policy=driver)
    return {"time_s": float(env.physics.data.time), "reached_goal": task.goal_reached(env.physics)}


def _add_polyline(scene, points: np.ndarray, rgba, width_px: float) -> None:
    """Appends line segments through ``points`` (world x, y; drawn 2 mm above the floor)."""
    import mujoco

    points = np.asarray(points, dtype=float)
    for p0, p1 in itertools.pairwise(points):
        if scene.ngeom >= scene.maxgeom:
            return
        scene.ngeom += 1  # first: ``scene.geoms`` lists the first ``ngeom`` geoms only
        geom = scene.geoms[scene.ngeom - 1]
        mujoco.mjv_initGeom(
            geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.zeros(9),
            np.asarray(rgba, dtype=np.float32),
        )  # fmt: skip
        mujoco.mjv_connector(
            geom, mujoco.mjtGeom.mjGEOM_LINE, width_px,
            np.array([p0[0], p0[1], 0.002]), np.array([p1[0], p1[1], 0.002]),
        )  # fmt: skip


def screenshot_xwd(path: str | Path) -> np.ndarray:
    """Reads an X screen dumped by ``Xvfb -fbdir`` (XWD format) as (height, width, 3) uint8.

    Used by the tests, which run the viewer under Xvfb; handles the 24/32-bit TrueColor
    layout Xvfb writes (``-screen 0 WxHx24``).
    """
    raw = Path(path).read_bytes()
    header = np.frombuffer(raw[:100], dtype=">u4")
    header_size, width, height = int(header[0]), int(header[4]), int(header[5])
    bits_per_pixel, bytes_per_line, ncolors = int(header[11]), int(header[12]), int(header[19])
    byte_order = int(header[7])
    if bits_per_pixel != 32:
        raise ValueError(f"{path}: expected a 32-bit XWD dump, got {bits_per_pixel} bits per pixel")
    offset = header_size + 12 * ncolors
    pixels = np.frombuffer(raw[offset : offset + bytes_per_line * height], dtype=np.uint8)
    pixels = pixels.reshape(height, bytes_per_line)[:, : 4 * width].reshape(height, width, 4)
    # LSBFirst (0): bytes B, G, R, x; MSBFirst: x, R, G, B.
    rgb = pixels[..., [2, 1, 0]] if byte_order == 0 else pixels[..., [1, 2, 3]]
    return np.ascontiguousarray(rgb)
