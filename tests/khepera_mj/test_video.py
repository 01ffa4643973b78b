"""The episode video: overlays composited onto the rendered frames, files finished or removed."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_mj.evaluation import load
from khepera_mj.video import EpisodeVideo
from planners.trajectory import ReferenceTrajectory

pytestmark = pytest.mark.sim


@pytest.fixture
def video(tmp_path):
    env = load("paper-tracking")
    env.reset()
    video = EpisodeVideo(env, tmp_path / "v.mp4", width=320, height=240, fps=10, speed=1.0)
    frames = []
    original = video._writer.add_image

    def keep(frame):
        frames.append(frame.copy())
        original(frame)

    video._writer.add_image = keep
    yield env, video, frames
    video.close(keep=False)


def test_overlays_are_composited_exactly_where_drawn(video):
    env, video, frames = video
    for _ in range(30):  # 0.6 s: the trace grows; frames due at 0, 0.1, ..., 0.6 s
        env.step(np.zeros(2))
        video.maybe_capture(float(env.physics.data.time))
    assert len(frames) == video.frames == 7
    drawn = video._mask.astype(bool)
    assert drawn.sum() > 300  # the planned path (and the short trace) are on the canvas
    last = frames[-1]
    np.testing.assert_array_equal(last[drawn], video._canvas[drawn])
    # Elsewhere the rendered scene shows through (the floor is not the overlay's black).
    assert last[~drawn].mean() > 20


@pytest.mark.parametrize("keep", [True, False])
def test_close_keeps_the_finished_file_or_removes_the_partial(tmp_path, keep):
    env = load("paper-tracking")
    env.reset()
    video = EpisodeVideo(env, tmp_path / "v.mp4", width=320, height=240)
    video.maybe_capture(0.0)
    assert not (tmp_path / "v.mp4").exists()  # nothing claims to be the video until closed
    path = video.close(keep=keep)
    assert not list(tmp_path.glob(".*partial*"))
    if keep:
        assert path == tmp_path / "v.mp4" and path.stat().st_size > 0
    else:
        assert path is None and not (tmp_path / "v.mp4").exists()


def test_a_replanned_route_joins_the_overlay(video):
    env, video, frames = video
    env.step(np.zeros(2))
    video.maybe_capture(float(env.physics.data.time))
    before = video._mask.astype(bool).copy()
    # A route the navigator planned anew (here: the planned one, shifted 0.5 m up).
    task = env.task
    shifted = task.trajectory.polyline(0.05) + np.array([0.0, 0.5])
    task.replanned_routes.append(ReferenceTrajectory.from_control_points(shifted, 0.15))
    env.step(np.zeros(2))
    video.maybe_capture(float(env.physics.data.time) + 0.1)
    after = video._mask.astype(bool)
    new = after & ~before
    assert new.sum() > 300
    orange = video._canvas[new]
    assert (orange[:, 0] > orange[:, 2]).mean() > 0.9  # drawn in orange (RGB), not red or trace
    after[:30] = False  # the time and mode are written over the top rows
    np.testing.assert_array_equal(frames[-1][after], video._canvas[after])
