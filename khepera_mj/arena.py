"""The maze arena, built in memory from a :class:`~khepera_mj.scenario.Scenario`.

A dm_control composer :class:`~dm_control.composer.Arena` with a floor, outer walls, the known
obstacles (purple, as in the paper's Fig. 1), the unexpected ones (green) and moving obstacles as
mocap bodies, plus a top-down camera that frames the whole arena. No XML file is written: the
model is assembled with :mod:`dm_control.mjcf` from plain data.

The base composer arena silently sets ``cone="elliptic"`` and ``noslip_iterations=5``; noslip
removes wheel slip (and costs 20-50 % more physics time), so this arena sets both back.
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when first imported: off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

import math
from functools import cached_property

from dm_control import composer

from khepera_mj.geometry import OBSTACLE_CONAFFINITY
from khepera_mj.props import MOVING_RGBA, ShuttleObstacle
from khepera_mj.scenario import Scenario
from khepera_mj.shapes import add_shape_geom, shape_centre, shape_shifted

__all__ = ["PHYSICS_TIMESTEP_S", "MazeArena", "shape_centre", "shape_shifted"]

KNOWN_RGBA = (0.55, 0.35, 0.75, 1.0)
UNEXPECTED_RGBA = (0.25, 0.7, 0.3, 1.0)
WALL_RGBA = (0.45, 0.45, 0.5, 1.0)

PHYSICS_TIMESTEP_S = 0.002


class MazeArena(composer.Arena):
    """The paper's partially-known maze as a composer arena.

    Attributes (after build):
        top_camera: The ``top_down`` camera looking straight down at the arena centre.
        top_camera_height_m: Its height above the floor (m).
        top_camera_fovy_deg: Its vertical field of view (deg).
        unexpected_geoms: One geom per scenario unexpected obstacle, in the scenario's order
            (a moving one's geom belongs to its prop).
        moving_obstacles: The :class:`~khepera_mj.props.ShuttleObstacle` props, in the
            scenario's order of its moving obstacles.
    """

    def _build(
        self,
        scenario: Scenario,
        name: str = "maze",
        obstacle_height_m: float = 0.12,
        wall_thickness_m: float = 0.05,
        quality: bool = False,
    ) -> None:
        """Builds the arena.

        Args:
            scenario: The scenario whose arena, known and unexpected obstacles are built.
            name: Model name.
            obstacle_height_m: Height of walls and obstacles (m); taller than the ultrasonic
                sensors (0.045 m) so every rangefinder sees them.
            wall_thickness_m: Thickness of the outer walls (m), placed outside the arena.
            quality: Shadows and a reflective floor (slower software rendering).
        """
        if obstacle_height_m <= 0.05:
            raise ValueError(f"obstacle_height_m: expected > 0.05 m, got {obstacle_height_m!r}")
        if wall_thickness_m <= 0:
            raise ValueError(f"wall_thickness_m: expected > 0, got {wall_thickness_m!r}")
        super()._build(name=name)
        self._scenario = scenario
        root = self.mjcf_model
        root.option.cone = "pyramidal"
        root.option.noslip_iterations = 0
        root.option.integrator = "implicitfast"
        root.option.timestep = PHYSICS_TIMESTEP_S
        root.visual.quality.shadowsize = 2048 if quality else 0
        root.visual.quality.offsamples = 4 if quality else 0
        root.visual.map.zfar = 50.0
        # The base arena's headlight plus the sun saturate the obstacles' colours from above.
        root.visual.headlight.diffuse = (0.3, 0.3, 0.3)
        root.visual.headlight.ambient = (0.25, 0.25, 0.25)

        width, height = scenario.arena_size_m
        root.asset.add(
            "texture",
            name="floor_texture",
            type="2d",
            builtin="checker",
            rgb1=(0.82, 0.82, 0.8),
            rgb2=(0.74, 0.74, 0.72),
            width=256,
            height=256,
        )
        root.asset.add(
            "material",
            name="floor_material",
            texture="floor_texture",
            texrepeat=(width / 0.5, height / 0.5),
            reflectance=0.2 if quality else 0.0,
        )
        root.default.geom.condim = 3
        self.floor = root.worldbody.add(
            "geom",
            name="floor",
            type="plane",
            size=(width / 2 + 0.3, height / 2 + 0.3, 0.05),
            pos=(width / 2, height / 2, 0.0),
            material="floor_material",
            friction=(scenario.physics.friction, 0.005, 0.0001),
        )
        root.worldbody.add(
            "light",
            name="sun",
            pos=(width / 2, height / 2, 6.0),
            dir=(0, 0, -1),
            directional=True,
            castshadow=quality,
            diffuse=(0.45, 0.45, 0.45),
        )
        half_h = obstacle_height_m / 2
        t = wall_thickness_m
        walls = {
            "wall_south": (width / 2, -t / 2, width / 2 + t, t / 2),
            "wall_north": (width / 2, height + t / 2, width / 2 + t, t / 2),
            "wall_west": (-t / 2, height / 2, t / 2, height / 2 + t),
            "wall_east": (width + t / 2, height / 2, t / 2, height / 2 + t),
        }
        self.walls = [
            root.worldbody.add(
                "geom",
                name=wall_name,
                type="box",
                pos=(cx, cy, half_h),
                size=(sx, sy, half_h),
                rgba=WALL_RGBA,
                conaffinity=OBSTACLE_CONAFFINITY,
            )
            for wall_name, (cx, cy, sx, sy) in walls.items()
        ]
        self.known_geoms = [
            self._add_shape(root.worldbody, f"known_{i}", shape, half_h, KNOWN_RGBA)
            for i, shape in enumerate(scenario.known)
        ]
        self.unexpected_geoms = []
        self.moving_obstacles: list[ShuttleObstacle] = []
        for i, item in enumerate(scenario.unexpected):
            if item.moving is None:
                geom = self._add_shape(
                    root.worldbody, f"unexpected_{i}", item.shape, half_h, UNEXPECTED_RGBA
                )
            else:
                prop = ShuttleObstacle(
                    item.shape,
                    item.moving.path_m,
                    item.moving.speed_mps,
                    height_m=obstacle_height_m,
                    name=f"moving_{i}",
                    rgba=MOVING_RGBA,
                    pause_s=item.moving.pause_s,
                )
                prop.attach_to(self)
                self.moving_obstacles.append(prop)
                geom = prop.geom
            self.unexpected_geoms.append(geom)

        self.top_camera_fovy_deg = 45.0
        half_extent = max(height / 2, width / 2 * 3 / 4) + 0.25
        self.top_camera_height_m = half_extent / math.tan(
            math.radians(self.top_camera_fovy_deg) / 2
        )
        self.top_camera = root.worldbody.add(
            "camera",
            name="top_down",
            pos=(width / 2, height / 2, self.top_camera_height_m),
            quat=(1, 0, 0, 0),
            fovy=self.top_camera_fovy_deg,
        )

    @staticmethod
    def _add_shape(parent, name, shape, half_h, rgba):
        return add_shape_geom(parent, name, shape, half_h, rgba, z_m=half_h)

    @property
    def scenario(self) -> Scenario:
        """The scenario this arena was built from."""
        return self._scenario

    @cached_property
    def obstacle_geoms(self) -> list:
        """Every geom a robot can collide with except the floor."""
        return self.walls + self.known_geoms + self.unexpected_geoms
