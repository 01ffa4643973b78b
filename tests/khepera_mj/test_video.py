"""The episode video: frame layout, overlay, closing card, files finished or removed."""

from __future__ import annotations

import imageio_ffmpeg
import numpy as np
import pytest

from khepera_mj.evaluation import load
from khepera_mj.video import GOAL_RGB, PANEL_RGB, REPLANNED_RGB, EpisodeVideo, FrameComposer
from planners.trajectory import ReferenceTrajectory

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def env():
    env = load("paper-s1")
    env.reset()
    for _ in range(25):
        env.step(np.zeros(2))
    return env


def _black_fraction(frame: np.ndarray) -> float:
    return float((frame.max(axis=2) < 8).mean())


@pytest.mark.parametrize(
    ("camera", "width", "height"),
    [
        ("top", 640, 480),
        ("top", 1280, 720),
        ("top", 320, 240),
        ("top", 480, 640),
        ("chase", 640, 480),
        ("split", 1280, 480),
    ],
)
def test_the_frame_is_views_and_panel_without_black_bars(env, camera, width, height):
    composer = FrameComposer(env, width, height, camera)
    try:
        frame = composer.compose(float(env.physics.data.time))
    finally:
        composer.close()
    assert frame.shape == (height, width, 3)
    assert _black_fraction(frame) < 0.01
    kinds = [kind for kind, _ in composer.views]
    assert kinds == {"top": ["top"], "chase": ["chase"], "split": ["top", "chase"]}[camera]
    # The views and the panel tile the frame (nothing outside them is left undrawn).
    covered = np.zeros((height, width), dtype=bool)
    for _, (x0, y0, w, h) in composer.views:
        assert not covered[y0 : y0 + h, x0 : x0 + w].any()
        covered[y0 : y0 + h, x0 : x0 + w] = True
    px0, py0, px1, py1 = composer.panel_box
    assert px1 - px0 >= height // 3 or py1 - py0 >= 0.3 * height
    panel = frame[py0:py1, px0:px1][~covered[py0:py1, px0:px1]]
    assert (panel == PANEL_RGB).all(axis=1).mean() > 0.6  # the panel's ground, with text on it


def test_the_top_view_fits_the_arena_and_marks_the_goal(env):
    composer = FrameComposer(env, 640, 480, "top")
    try:
        frame = composer.compose(float(env.physics.data.time)).copy()
        width_m, height_m = env.task.scenario.arena_size_m
        corners = composer.top_pixels(np.array([[0.0, 0.0], [width_m, height_m]]))
        (_, (x0, _, w, h)) = composer.views[0]
        # The arena spans more than 90 % of the view each way and lies inside it.
        assert (corners[1, 0] - corners[0, 0]) > 0.9 * w
        assert (corners[0, 1] - corners[1, 1]) > 0.9 * h
        assert x0 <= corners[:, 0].min() and corners[:, 0].max() < x0 + w
        goal = composer.top_pixels(np.asarray(env.task.scenario.goal_xy_m)[None])[0]
        patch = frame[goal[1] - 3 : goal[1] + 4, goal[0] - 3 : goal[0] + 4].reshape(-1, 3)
        assert (np.abs(patch.astype(int) - GOAL_RGB).sum(axis=1) < 60).any()
    finally:
        composer.close()


def test_a_replanned_route_joins_the_overlay(env):
    composer = FrameComposer(env, 320, 240, "top", rays=False)
    try:
        time_s = float(env.physics.data.time)
        before = composer.compose(time_s).copy()
        task = env.task
        shifted = task.trajectory.polyline(0.05) + np.array([0.0, 0.5])
        task.replanned_routes.append(ReferenceTrajectory.from_control_points(shifted, 0.15))
        after = composer.compose(time_s).copy()
    finally:
        task.replanned_routes.pop()
        composer.close()
    (_, (x0, y0, w, h)) = composer.views[0]
    changed = np.any(before != after, axis=2)[y0 : y0 + h, x0 : x0 + w]
    assert changed.sum() > 100
    pixels = after[y0 : y0 + h, x0 : x0 + w][changed].astype(int)
    # Magenta (red and blue over green, antialiased edges included), not the reference's red.
    assert REPLANNED_RGB[0] > REPLANNED_RGB[1] + 100 < REPLANNED_RGB[2]
    magenta = (pixels[:, 0] > pixels[:, 1] + 30) & (pixels[:, 2] > pixels[:, 1] + 30)
    assert magenta.mean() > 0.5


@pytest.mark.parametrize("keep", [True, False])
def test_close_keeps_the_finished_file_with_its_card_or_removes_the_partial(tmp_path, keep):
    env = load("paper-tracking")
    env.reset()
    video = EpisodeVideo(
        env, tmp_path / "v.mp4", width=320, height=240, fps=10, speed=1.0, final_card_s=0.5
    )
    for _ in range(10):
        env.step(np.zeros(2))
        video.maybe_capture(float(env.physics.data.time))
    assert video.frames == 3  # due at 0, 0.1 and 0.2 s
    assert not (tmp_path / "v.mp4").exists()  # nothing claims to be the video until closed
    path = video.close(keep=keep)
    assert not list(tmp_path.glob(".*partial*"))
    if keep:
        assert path == tmp_path / "v.mp4"
        reader = imageio_ffmpeg.read_frames(str(path))
        meta = next(reader)
        frames = [np.frombuffer(f, np.uint8).reshape(240, 320, 3) for f in reader]
        assert tuple(meta["size"]) == (320, 240)
        assert len(frames) == 3 + 5  # the episode's frames, then 0.5 s of the closing card
        assert frames[-1].mean() < frames[2].mean()  # the card dims the last frame
    else:
        assert path is None and not (tmp_path / "v.mp4").exists()
