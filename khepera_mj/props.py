"""Obstacles that move on their own, as dm_control composer props that own their step hooks.

A :class:`ShuttleObstacle` is a mocap body that travels back and forth along a polyline at a
constant speed (a scenario's ``moving = { path = ..., speed = ... }`` obstacle). It moves
itself: :meth:`ShuttleObstacle.initialize_episode` puts it at the path's first waypoint and
:meth:`ShuttleObstacle.before_substep` to where the path puts it at the physics time, before
every physics step, the way ``dm_control.locomotion.props`` own their hooks. A task only reads
where it is (:meth:`ShuttleObstacle.get_position_xy`).

Frames: world x right, y up, metres, seconds.
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when first imported: off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

import bisect
import math

import numpy as np
from dm_control import composer, mjcf

from khepera_mj.shapes import add_shape_geom, footprint_radius, shape_centre, shape_recentred
from planners.world import Box, Circle

MOVING_RGBA = (0.9, 0.55, 0.15, 1.0)


class ShuttlePath:
    """A polyline travelled back and forth at constant speed, starting at its first waypoint.

    Args:
        path_m: Waypoints (N, 2) in the world frame (m), N >= 2 (N = 1 or a path of zero
            length stands still).
        speed_mps: Speed along the path (m/s), >= 0.
        pause_s: Time (s) it stands still at either end before setting off, >= 0: at the
            first waypoint from time 0, then at the last, and so on (a stop-and-go mover).

    Raises:
        ValueError: If the path is not an (N, 2) array of finite numbers or the speed or the
            pause is negative or not finite.
    """

    def __init__(self, path_m, speed_mps: float, pause_s: float = 0.0) -> None:
        path = np.asarray(path_m, dtype=float)
        if path.ndim != 2 or path.shape[0] < 1 or path.shape[1] != 2 or not np.isfinite(path).all():
            raise ValueError(f"path_m: expected (N, 2) finite waypoints (m), got {path_m!r}")
        speed = float(speed_mps)
        if not (math.isfinite(speed) and speed >= 0.0):
            raise ValueError(f"speed_mps: expected a finite number >= 0, got {speed_mps!r}")
        pause = float(pause_s)
        if not (math.isfinite(pause) and pause >= 0.0):
            raise ValueError(f"pause_s: expected a finite number >= 0, got {pause_s!r}")
        self.path_m = path
        self.speed_mps = speed
        self.pause_s = pause
        # Segment lengths once here, and the per-call search and interpolation on Python
        # floats (bisect, not numpy on scalars): it runs before every physics step, and gives
        # the same IEEE results as the numpy form it replaced.
        segments = np.diff(path, axis=0)
        lengths = np.hypot(segments[:, 0], segments[:, 1])
        self.length_m = float(lengths.sum())
        self._points = path.tolist()
        self._segments = segments.tolist()
        self._lengths = lengths.tolist()
        self._cumulative = np.concatenate(([0.0], np.cumsum(lengths))).tolist()

    def position_at(self, time_s: float) -> tuple[float, float]:
        """The ``(x, y)`` position (m) at ``time_s`` (s) after the start."""
        total = self.length_m
        if total <= 0.0:
            x, y = self._points[0]
            return float(x), float(y)
        if self.pause_s > 0.0:
            s = self._arclength_with_pauses(time_s, total)
        else:
            s = (self.speed_mps * time_s) % (2 * total)
            if s > total:
                s = 2 * total - s
        cumulative, lengths = self._cumulative, self._lengths
        i = min(max(bisect.bisect_right(cumulative, s) - 1, 0), len(lengths) - 1)
        frac = (s - cumulative[i]) / lengths[i] if lengths[i] > 0 else 0.0
        (x, y), (dx, dy) = self._points[i], self._segments[i]
        return x + frac * dx, y + frac * dy

    def _arclength_with_pauses(self, time_s: float, total: float) -> float:
        """Where along the path (m) a mover that waits ``pause_s`` at either end is."""
        if self.speed_mps <= 0.0:
            return 0.0
        leg = total / self.speed_mps
        t = time_s % (2.0 * (self.pause_s + leg))
        if t < self.pause_s:
            return 0.0
        t -= self.pause_s
        if t < leg:
            return self.speed_mps * t
        t -= leg
        if t < self.pause_s:
            return total
        return total - self.speed_mps * (t - self.pause_s)


def position_on_shuttle(path_m: np.ndarray, speed_mps: float, time_s: float) -> tuple[float, float]:
    """Position (m) on a polyline travelled back and forth at constant speed.

    Args:
        path_m: Waypoints (N, 2) in the world frame (m).
        speed_mps: Speed along the path (m/s).
        time_s: Time since the episode start (s); at 0 the obstacle is at the first waypoint.

    Returns:
        The ``(x, y)`` position (m); see :class:`ShuttlePath`, which precomputes the path.
    """
    return ShuttlePath(path_m, speed_mps).position_at(time_s)


class ShuttleObstacle(composer.Entity):
    """An unexpected obstacle that shuttles along a polyline (a mocap body, so it is not pushed).

    Attach it with :meth:`attach_to`, which makes the attachment frame the mocap body; the
    obstacle then moves itself before every physics step.

    Construction arguments (passed to ``_build``):
        shape: Its footprint in the world frame as the scenario places it (m); the body's
            origin is the footprint's centre, where the compiled model puts it before the
            first episode.
        path_m: Waypoints (N, 2) of the shuttle in the world frame (m).
        speed_mps: Speed along the path (m/s).
        height_m: Height of the obstacle (m); it stands on the floor.
        pause_s: Time it stands still at either end of the path (s).
        name: Model name, also the prefix of its elements once attached.
        rgba: Colour.

    Raises:
        ValueError: naming the construction argument that is not valid.
    """

    #: Its substep hook writes the mocap position and reads no sensor, so the environment
    #: may skip computing sensors on the substeps nothing else reads
    #: (see :mod:`khepera_mj.environment`).
    substep_hooks_read_sensors = False

    def _build(
        self,
        shape: Box | Circle,
        path_m,
        speed_mps: float,
        height_m: float,
        name: str = "shuttle",
        rgba: tuple[float, float, float, float] = MOVING_RGBA,
        pause_s: float = 0.0,
    ) -> None:
        if not isinstance(shape, Box | Circle):
            raise ValueError(f"shape: expected a Box or a Circle, got {shape!r}")
        height = float(height_m)
        if not (math.isfinite(height) and height > 0.0):
            raise ValueError(f"height_m: expected a finite number > 0, got {height_m!r}")
        self.shuttle = ShuttlePath(path_m, speed_mps, pause_s)
        self.shape = shape
        self.footprint_radius_m = footprint_radius(shape)
        self.height_m = height
        self._mjcf_root = mjcf.RootElement(model=name)
        self.geom = add_shape_geom(
            self._mjcf_root.worldbody, "obstacle", shape_recentred(shape), height / 2.0, rgba, 0.0
        )
        self._mocap_cache: tuple[object, object, np.ndarray] | None = None

    @property
    def mjcf_model(self):
        return self._mjcf_root

    def attach_to(self, parent: composer.Entity):
        """Attaches the obstacle to ``parent`` (an arena) as a mocap body.

        Returns:
            The attachment frame: a mocap body at the footprint's centre, half the obstacle's
            height above the floor.
        """
        frame = parent.attach(self)
        frame.mocap = "true"
        cx, cy = shape_centre(self.shape)
        frame.pos = (cx, cy, self.height_m / 2.0)
        return frame

    def _mocap_row(self, physics) -> np.ndarray:
        """The body's row of ``mocap_pos``: a view into MuJoCo's data, found once per model
        and data (the substep hook writes it 10 times a control step)."""
        cached = self._mocap_cache
        if cached is not None and cached[0] is physics.model.ptr and cached[1] is physics.data.ptr:
            return cached[2]
        frame = mjcf.get_attachment_frame(self._mjcf_root)
        if frame is None or frame.mocap != "true":
            raise RuntimeError("ShuttleObstacle: not attached as a mocap body; use attach_to()")
        mocap_id = int(physics.bind(frame).mocapid)  # a mocap body's binding has no element_id
        row = physics.data.mocap_pos[mocap_id]
        self._mocap_cache = (physics.model.ptr, physics.data.ptr, row)
        return row

    def get_position_xy(self, physics) -> np.ndarray:
        """The obstacle's centre (x, y) in the world frame (m)."""
        return self._mocap_row(physics)[:2]

    def set_position_xy(self, physics, x_m: float, y_m: float) -> None:
        """Moves the obstacle's centre to (x_m, y_m) (m); it takes effect at the next step."""
        row = self._mocap_row(physics)
        row[0] = x_m
        row[1] = y_m

    def initialize_episode(self, physics, random_state) -> None:
        """Puts the obstacle where its path starts (the physics time is 0 after a reset)."""
        del random_state
        self.set_position_xy(physics, *self.shuttle.position_at(float(physics.data.time)))

    def before_substep(self, physics, random_state) -> None:
        """Moves the obstacle to where its path puts it at the current physics time.

        Every physics step, not every control step: the obstacle's path is continuous in the
        physics the robot collides with and its rangefinders see.
        """
        del random_state
        self.set_position_xy(physics, *self.shuttle.position_at(float(physics.data.time)))
