"""Off-screen rendering and MP4 writing.

MuJoCo renders through EGL (`MUJOCO_GL=egl`; Mesa's software renderer on a CPU-only machine).
MP4s are H.264, written by mediapy through the ffmpeg binary that imageio-ffmpeg ships (no
system ffmpeg needed).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Iterable
from pathlib import Path

import numpy as np

EGL_HINT = (
    "off-screen rendering needs EGL: on Debian/Ubuntu install libegl1 and libgl1-mesa-dri "
    "(Mesa's EGL, libegl-mesa0, comes with them), and leave MUJOCO_GL=egl"
)


class RenderingError(RuntimeError):
    """Off-screen rendering or video encoding is not available."""


def ensure_egl() -> str:
    """Selects EGL for MuJoCo unless the user chose a backend; returns the MUJOCO_GL value.

    Only effective before `mujoco` is first imported.
    """
    return os.environ.setdefault("MUJOCO_GL", "egl")


def make_renderer(model, height: int, width: int):
    """Creates a `mujoco.Renderer`, growing the model's off-screen buffer if needed.

    Args:
        model: A `mujoco.MjModel`.
        height: Image height (px).
        width: Image width (px).

    Raises:
        RenderingError: If no OpenGL context can be made (EGL missing); says what to install.
    """
    ensure_egl()
    import mujoco

    model.vis.global_.offwidth = max(model.vis.global_.offwidth, int(width))
    model.vis.global_.offheight = max(model.vis.global_.offheight, int(height))
    try:
        return mujoco.Renderer(model, int(height), int(width))
    except Exception as exc:  # the GL backends raise several unrelated types
        backend = os.environ.get("MUJOCO_GL", "")
        raise RenderingError(
            f"cannot render with MUJOCO_GL={backend!r} ({exc}); {EGL_HINT}"
        ) from exc


def _use_bundled_ffmpeg() -> None:
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


def _check_frame_size(height: int, width: int) -> None:
    if height < 2 or width < 2 or height % 2 or width % 2:
        raise ValueError(
            f"frame size: expected even height and width >= 2 (H.264, yuv420p), "
            f"got {height}x{width}"
        )


def open_video_writer(path: str | Path, shape: tuple[int, int], fps: float = 30):
    """Opens a streaming H.264 writer (a `mediapy.VideoWriter`; use it as a context manager).

    Args:
        path: Output file (.mp4); its folder is created.
        shape: (height, width) of every frame, in pixels (even numbers).
        fps: Frames per second.

    Raises:
        ValueError: On an odd or tiny frame size, or fps <= 0.
    """
    import mediapy

    height, width = (int(v) for v in shape)
    _check_frame_size(height, width)
    if not fps > 0:
        raise ValueError(f"fps: expected > 0, got {fps!r}")
    _use_bundled_ffmpeg()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return mediapy.VideoWriter(path, shape=(height, width), fps=fps, codec="h264")


def write_mp4(frames: Iterable[np.ndarray], path: str | Path, fps: float = 30) -> Path:
    """Writes frames (H x W x 3 uint8, all the same size) to an H.264 MP4, streaming.

    Args:
        frames: Any iterable of RGB frames; a generator is consumed one frame at a time.
        path: Output file; its folder is created.
        fps: Frames per second.

    Returns:
        The path written.

    Raises:
        ValueError: If there are no frames, or a frame has the wrong shape or dtype.
    """
    path = Path(path)
    iterator = iter(frames)
    first = next(iterator, None)
    if first is None:
        raise ValueError("frames: expected at least one frame, got none")
    first = np.asarray(first)
    if first.ndim != 3 or first.shape[2] != 3 or first.dtype != np.uint8:
        raise ValueError(
            f"frames: expected H x W x 3 uint8 images, got {first.shape} {first.dtype}"
        )
    shape = first.shape
    with open_video_writer(path, shape[:2], fps) as writer:
        writer.add_image(first)
        for index, frame in enumerate(iterator, start=1):
            frame = np.asarray(frame)
            if frame.shape != shape or frame.dtype != np.uint8:
                raise ValueError(
                    f"frames[{index}]: expected {shape} uint8 like the first, "
                    f"got {frame.shape} {frame.dtype}"
                )
            writer.add_image(frame)
    return path
