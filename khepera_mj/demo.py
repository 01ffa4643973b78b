"""A short demo: the Khepera IV drives a commanded arc in `models/scene.xml`, filmed to an MP4."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math
import time
from pathlib import Path

import mujoco
import numpy as np

from controllers.kinematics import unicycle_step
from controllers.types import WheelSpeeds
from khepera_mj.assets import scene_xml_path
from khepera_mj.rendering import make_renderer, write_mp4


def eq1_pose(
    pose: tuple[float, float, float],
    v_left_mps: float,
    v_right_mps: float,
    wheel_base_m: float,
    duration_s: float,
) -> np.ndarray:
    """Integrates the paper's eq. (1) in closed form for constant wheel speeds.

    Args:
        pose: Start (x m, y m, heading rad), world frame.
        v_left_mps: Left wheel speed V_L (m/s).
        v_right_mps: Right wheel speed V_R (m/s).
        wheel_base_m: L (m).
        duration_s: Time (s).

    Returns:
        Final (x m, y m, heading rad); the heading is not wrapped.
    """
    end = unicycle_step(pose, WheelSpeeds(v_left_mps, v_right_mps), duration_s, wheel_base_m)
    turned = (v_right_mps - v_left_mps) / wheel_base_m * duration_s
    return np.array([end[0], end[1], pose[2] + turned])


def run_demo(
    video_path: str | Path = "videos/demo_arc.mp4",
    duration_s: float = 6.0,
    v_left_mps: float = 0.10,
    v_right_mps: float = 0.15,
    width: int = 640,
    height: int = 480,
    fps: int = 30,
    camera: str = "top_camera",
) -> dict:
    """Drives a constant-wheel-speed arc from the origin (heading +x) and writes an MP4.

    Args:
        video_path: Output MP4 (its folder is created).
        duration_s: Simulated time (s).
        v_left_mps: Left wheel command (m/s), clipped to the motor's top speed.
        v_right_mps: Right wheel command (m/s).
        width: Frame width (px, even).
        height: Frame height (px, even).
        fps: Video frame rate; the video plays in real time.
        camera: A camera of scene.xml: `top_camera` (fixed, looking down), or the robot's
            `chase_camera` or `overhead_camera`.

    Returns:
        A dict: `video_path` (str), `frames`, `duration_s`, `final_pose` (x m, y m, heading
        rad, wrapped), `eq1_pose` (eq. 1 from the start pose, same layout), `distance_m`
        (path length of the base), `wall_time_s`.

    Raises:
        ValueError: On a non-positive duration or fps, or an unknown camera.
        khepera_mj.rendering.RenderingError: If off-screen rendering is unavailable.
    """
    if not duration_s > 0:
        raise ValueError(f"duration_s: expected > 0, got {duration_s!r}")
    if not (isinstance(fps, int) and fps > 0):
        raise ValueError(f"fps: expected a positive int, got {fps!r}")
    started = time.perf_counter()
    model = mujoco.MjModel.from_xml_path(str(scene_xml_path()))
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        raise ValueError(f"camera: expected a camera of scene.xml, got {camera!r}")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # before the first render, or the image is black

    wheel_radius_m = float(model.geom("left_wheel_collision").size[0])
    wheel_base_m = 2.0 * float(model.body("left_wheel").pos[1])
    for name, v in (("left_wheel_motor", v_left_mps), ("right_wheel_motor", v_right_mps)):
        low, high = model.actuator(name).ctrlrange
        data.actuator(name).ctrl = np.clip(v / wheel_radius_m, low, high)
    base = model.body("base").id
    start = (float(data.xpos[base][0]), float(data.xpos[base][1]), 0.0)

    frames = round(duration_s * fps)
    half_step = 0.5 * model.opt.timestep
    travelled = [0.0]

    renderer = make_renderer(model, height, width)
    options = mujoco.MjvOption()
    options.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = False  # no yellow sensor rays

    def render_and_step():
        for frame in range(frames):
            renderer.update_scene(data, camera=camera, scene_option=options)
            yield renderer.render()
            while data.time < (frame + 1) / fps - half_step:
                before = data.xpos[base][:2].copy()
                mujoco.mj_step(model, data)
                travelled[0] += float(np.hypot(*(data.xpos[base][:2] - before)))

    try:
        path = write_mp4(render_and_step(), video_path, fps=fps)
    finally:
        renderer.close()

    xmat = data.xmat[base]
    final = (float(data.xpos[base][0]), float(data.xpos[base][1]), math.atan2(xmat[3], xmat[0]))
    expected = eq1_pose(start, v_left_mps, v_right_mps, wheel_base_m, float(data.time))
    expected[2] = math.atan2(math.sin(expected[2]), math.cos(expected[2]))
    return {
        "video_path": str(path),
        "frames": frames,
        "duration_s": float(data.time),
        "final_pose": final,
        "eq1_pose": tuple(float(v) for v in expected),
        "distance_m": travelled[0],
        "wall_time_s": time.perf_counter() - started,
    }
