"""Off-screen rendering and MP4 writing.

MuJoCo renders through EGL (`MUJOCO_GL=egl`; Mesa's software renderer on a CPU-only machine).
MP4s are H.264, written through the ffmpeg binary that imageio-ffmpeg ships (no system ffmpeg
needed), to a partial file renamed when complete.
"""

from __future__ import annotations

import contextlib
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from khepera_mj.errors import EncoderError, UserInputError
from khepera_mj.output import atomic_output
from planners import validation

EGL_HINT = (
    "off-screen rendering needs EGL: on Debian/Ubuntu install libegl1 and libgl1-mesa-dri "
    "(Mesa's EGL, libegl-mesa0, comes with them), and leave MUJOCO_GL=egl"
)


GL_BACKENDS = ("egl", "osmesa", "glfw")


class RenderingError(UserInputError, RuntimeError):
    """Off-screen rendering is not available (a user error: the set-up, not the run)."""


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


def check_rendering(width: int = 64, height: int = 64) -> None:
    """Makes (and closes) an off-screen context of the given size: a rendering back-end that is
    not there fails here, before any simulation, not at the first video frame.

    Raises:
        RenderingError: No OpenGL context could be made; says what to install.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    make_renderer(model, height, width).close()


MAX_FRAME_SIDE_PX = 4096
"""Largest frame width or height (px): 4K video, the most H.264 level 5.2 players decode, and an
off-screen buffer of 64 MiB; MuJoCo's software EGL fails on much larger buffers with an
allocation error that reads like a missing EGL."""


def check_video_options(width: int, height: int, fps: float, speed: float | None = None) -> None:
    """Checks video settings before anything renders (the encoder's constraints, stated).

    Args:
        width: Frame width (px): even (H.264 with yuv420p halves it), 16 to
            :data:`MAX_FRAME_SIDE_PX`.
        height: Frame height (px), likewise.
        fps: Frames per second, > 0 and <= 240.
        speed: Simulated seconds per video second, > 0 (None: not checked).

    Raises:
        ValueError: ``width: expected an even integer in [16, 4096] (px; H.264 yuv420p), got
            641`` and the like.
    """
    for name, value in (("width", width), ("height", height)):
        side = validation.integer(name, value, minimum=16, maximum=MAX_FRAME_SIDE_PX, reason="px")
        if side % 2:
            raise validation.expected(
                name,
                f"an even number of pixels (H.264 with yuv420p), 16 to {MAX_FRAME_SIDE_PX}",
                value,
            )
    validation.finite("fps", fps, minimum=0, maximum=240, exclusive_minimum=True, unit="1/s")
    if speed is not None:
        validation.finite(
            "speed", speed, minimum=0, exclusive_minimum=True, unit="simulated s per video s"
        )


class H264Writer:
    """Streams RGB frames to ffmpeg (imageio-ffmpeg's bundled binary), which writes an H.264 MP4.

    Hand-written over ``subprocess`` because neither library writer can be stopped safely:
    mediapy's ffmpeg shares the terminal's process group (Ctrl-C kills it mid-file) and
    imageio-ffmpeg's does not report ffmpeg's exit status. Here ffmpeg runs in its own session,
    so only this writer stops it; its messages are kept (not shown) for the error.

    Args:
        path: The file ffmpeg writes (the caller renames it when complete).
        shape: (height, width) of every frame (px, even).
        fps: Frames per second.
        label: The file as messages name it (default ``path``; the final name of a partial file).

    Raises:
        ValueError: A bad frame size or fps (see :func:`check_video_options`).
        EncoderError: ffmpeg stopped or reported an error (:meth:`add_image`, :meth:`close`).
    """

    def __init__(
        self, path: str | Path, shape: tuple[int, int], fps: float = 30, label: str | None = None
    ) -> None:
        import subprocess
        import tempfile

        import imageio_ffmpeg

        height, width = (int(v) for v in shape)
        check_video_options(width, height, fps)
        self.path = Path(path)
        self._label = label or str(self.path)
        self._shape = (height, width, 3)
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (closed in close() and abort())
        command = [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-nostdin",
            "-v",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{width}x{height}",
            "-r",
            f"{fps}",
            "-i",
            "-",
            "-an",
            "-vcodec",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-y",
            str(self.path),
        ]
        try:
            self._proc = subprocess.Popen(
                command,
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=self._log,
                start_new_session=True,
            )
        except OSError as err:
            self._log.close()
            raise EncoderError(f"{self._label}: cannot start ffmpeg ({err})") from err

    def add_image(self, frame: np.ndarray) -> None:
        """Writes one H x W x 3 uint8 frame."""
        if frame.shape != self._shape or frame.dtype != np.uint8:
            raise ValueError(
                f"frame: expected {self._shape} uint8, got {frame.shape} {frame.dtype}"
            )
        try:
            self._proc.stdin.write(np.ascontiguousarray(frame).data)
        except (BrokenPipeError, OSError, ValueError):
            self._proc.wait()
            raise self._failure("stopped while frames were written") from None

    def _failure(self, what: str) -> EncoderError:
        self._log.seek(0)
        lines = [line.strip() for line in self._log.read().decode("utf-8", "replace").splitlines()]
        said = next((line for line in reversed(lines) if line), "")
        status = self._proc.returncode
        text = f"ffmpeg {what} (exit status {status}" + (f": {said}" if said else "") + ")"
        return EncoderError(f"{self._label}: {text}")

    def close(self) -> None:
        """Ends the stream and waits for ffmpeg to finish the file.

        Raises:
            EncoderError: ffmpeg exited with an error (a full disk, a bad path).
        """
        try:
            with contextlib.suppress(OSError):
                self._proc.stdin.close()
            if self._proc.wait() != 0:
                raise self._failure("failed")
        finally:
            self._log.close()

    def abort(self) -> None:
        """Stops ffmpeg at once (the file it leaves is incomplete: delete it)."""
        with contextlib.suppress(OSError):
            self._proc.kill()
        with contextlib.suppress(OSError):
            self._proc.stdin.close()
        self._proc.wait()
        self._log.close()

    def __enter__(self) -> H264Writer:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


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
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp, H264Writer(tmp, shape[:2], fps, label=str(path)) as writer:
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
