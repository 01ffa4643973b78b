"""Video: the package's render-and-encode pipeline against a bare Renderer + write_video.

A short ``paper-s1`` episode (``physics.time_limit`` cut to ``sim_s``) is run once headless and
its state (``qpos``) recorded after every control step. Both pipelines then replay the same
states, calling ``mujoco.mj_forward`` per control step, on the same top-down camera
(``top_down``) at the same size, with the same frame schedule (``speed`` simulated seconds per
video second at ``fps``, the CLI's defaults):

* package: :class:`khepera_mj.video.EpisodeVideo` driven as ``khepera_mj.cli.run_one`` drives
  it at the CLI's defaults (``maybe_capture`` after every control step; the arena-fitted top
  view, 480 x 480 of the 640 x 480 frame, with the overlay, rays and the information panel;
  streaming H.264 to imageio-ffmpeg's ffmpeg through :class:`khepera_mj.rendering.H264Writer`),
  from construction to ``close()``, which appends the closing card (1 video second of one
  frame: encoded, but not counted in ``frames``);
* bare: ``mujoco.Renderer`` (same model, the same scene option, i.e. rangefinder rays hidden)
  rendering into a list, then ``mediapy.write_video`` with imageio-ffmpeg's ffmpeg.

The runs alternate (bare, package, package, bare, ...) and the best of ``repeats`` is kept.

Run: ``python benchmarks/bench_video.py`` from the repository root. ``run()`` returns a dict.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import imageio_ffmpeg
import mediapy
import mujoco
import numpy as np

from khepera_mj.evaluation import evaluate, load
from khepera_mj.video import EpisodeVideo

SCENARIO = "paper-s1"


def _record(sim_s: float, seed: int) -> list[tuple[float, np.ndarray]]:
    """(time s, qpos) after every control step of a short headless episode."""
    states: list[tuple[float, np.ndarray]] = []

    def on_step(env, time_s: float) -> None:
        states.append((time_s, env.physics.data.qpos.copy()))

    evaluate(SCENARIO, seed=seed, overrides={"physics.time_limit": sim_s}, on_step=on_step)
    return states


def _package(env, states, path: Path, width: int, height: int, fps: int, speed: float):
    """Seconds and frames for EpisodeVideo over the recorded states."""
    physics = env.physics
    model, data = physics.model.ptr, physics.data.ptr
    t0 = time.perf_counter()
    video = EpisodeVideo(env, path, width=width, height=height, fps=fps, speed=speed)
    for time_s, qpos in states:
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        video.maybe_capture(time_s)
    video.close(keep=True)
    return time.perf_counter() - t0, video.frames


def _bare(env, states, path: Path, width: int, height: int, fps: int, speed: float):
    """Seconds and frames for a bare mujoco.Renderer loop and mediapy.write_video."""
    physics = env.physics
    model, data = physics.model.ptr, physics.data.ptr
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    option = mujoco.MjvOption()
    option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = False
    frame_dt, next_time = speed / fps, 0.0
    t0 = time.perf_counter()
    renderer = mujoco.Renderer(model, height, width)
    frames = []
    for time_s, qpos in states:
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        while time_s + 1e-9 >= next_time:
            renderer.update_scene(data, camera="top_down", scene_option=option)
            frames.append(renderer.render())
            next_time += frame_dt
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    mediapy.write_video(path, frames, fps=fps)
    renderer.close()
    return time.perf_counter() - t0, len(frames)


def run(
    sim_s: float = 10.0,
    repeats: int = 3,
    width: int = 640,
    height: int = 480,
    fps: int = 30,
    speed: float = 2.0,
    seed: int = 0,
) -> dict:
    """Frames per second of both pipelines on the same states.

    Returns keys: frames, width, height, package_fps, bare_fps, ratio (package / bare),
    package_s, bare_s (best wall seconds), load_before.
    """
    load_before = os.getloadavg()[0]
    states = _record(sim_s, seed)
    env = load(SCENARIO, seed=seed, overrides={"physics.time_limit": sim_s})
    env.reset()
    best = {"package": (np.inf, 0), "bare": (np.inf, 0)}
    order = ["bare", "package", "package", "bare"] * ((repeats + 1) // 2)
    with tempfile.TemporaryDirectory() as folder:
        for i, which in enumerate(order[: 2 * repeats]):
            fn = _package if which == "package" else _bare
            seconds, frames = fn(
                env, states, Path(folder) / f"{which}{i}.mp4", width, height, fps, speed
            )
            if seconds < best[which][0]:
                best[which] = (seconds, frames)
    (pkg_s, pkg_n), (bare_s, bare_n) = best["package"], best["bare"]
    if pkg_n != bare_n:
        raise RuntimeError(f"frame counts differ: package {pkg_n}, bare {bare_n}")
    return {
        "frames": pkg_n,
        "width": width,
        "height": height,
        "package_fps": pkg_n / pkg_s,
        "bare_fps": bare_n / bare_s,
        "ratio": (pkg_n / pkg_s) / (bare_n / bare_s),
        "package_s": pkg_s,
        "bare_s": bare_s,
        "load_before": load_before,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-s", type=float, default=10.0, help="simulated seconds replayed")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    r = run(sim_s=args.sim_s, repeats=args.repeats)
    print(f"{r['frames']} frames at {r['width']}x{r['height']} (top_down)")
    print(f"package (EpisodeVideo)       {r['package_fps']:6.1f} frames/s")
    print(f"bare Renderer + write_video  {r['bare_fps']:6.1f} frames/s")
    print(f"ratio {r['ratio']:.2f} (target >= 0.8); load before {r['load_before']:.1f}")


if __name__ == "__main__":
    main()
