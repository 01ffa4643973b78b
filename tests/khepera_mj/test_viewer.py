"""``khepera-mj view`` opens a window that draws the arena and the route, and closes cleanly.

Runs the command under a virtual X server (Debian's ``xvfb``; ``.ci/run`` installs it), reads
the screen through Xvfb's ``-fbdir`` dump (no screenshot tool needed) and saves it as a PNG.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from khepera_mj.viewer import screenshot_xwd

# The viewer on a loaded 2-core machine renders with Mesa's software rasteriser at about one
# frame per second, and loading and planning come first: be patient.
STARTUP_TIMEOUT_S = 240.0

SCENARIO = """
name = "viewer-probe"
description = "A short route past one box."
[arena]
size = [2.0, 1.2]
[[known]]
box = [0.9, 0.0, 1.0, 0.55]
[start]
pose = [0.3, 0.3, 1.57]
[goal]
position = [1.75, 0.3]
"""


@pytest.fixture
def xvfb(tmp_path):
    """A private Xvfb display; yields (DISPLAY, path of the screen dump)."""
    if shutil.which("Xvfb") is None:
        pytest.skip("no X server: Xvfb is not installed (Debian: apt-get install xvfb)")
    number = next(
        n for n in range(99, 400) if not Path(f"/tmp/.X{n}-lock").exists()
        and not Path(f"/tmp/.X11-unix/X{n}").exists()
    )  # fmt: skip
    fbdir = tmp_path / "fb"
    fbdir.mkdir()
    server = subprocess.Popen(
        ["Xvfb", f":{number}", "-screen", "0", "1280x1024x24", "-fbdir", str(fbdir),
         "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )  # fmt: skip
    dump = fbdir / "Xvfb_screen0"
    deadline = time.monotonic() + 30
    while not (dump.exists() and Path(f"/tmp/.X11-unix/X{number}").exists()):
        if server.poll() is not None or time.monotonic() > deadline:
            server.kill()
            pytest.skip(f"no X server: Xvfb did not start ({server.stderr.read()[-300:]!r})")
        time.sleep(0.1)
    yield f":{number}", dump
    server.terminate()
    server.wait(timeout=10)


def test_view_draws_the_arena_and_route_under_xvfb(xvfb, tmp_path):
    display, dump = xvfb
    scenario = tmp_path / "viewer-probe.toml"
    scenario.write_text(SCENARIO, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env["DISPLAY"] = display
    proc = subprocess.Popen(
        [sys.executable, "-m", "khepera_mj.cli", "view", str(scenario)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    shot, floor, route, image = None, 0.0, 0, None
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
            image = screenshot_xwd(dump)
            # The arena's floor is a light grey checker; the planned route is drawn in red.
            grey = (np.ptp(image, axis=2) < 16) & (image.min(axis=2) > 140)
            red = (image[..., 0] > 150) & (image[..., 1] < 90) & (image[..., 2] < 90)
            if grey.mean() > 0.03 and red.sum() > 50:
                shot, floor, route = image, float(grey.mean()), int(red.sum())
                break
        # Close it as a window manager or a user's kill would: SIGTERM closes the window.
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    import cv2

    saved = tmp_path / "viewer.png"
    if image is not None:
        cv2.imwrite(str(saved), (shot if shot is not None else image)[..., ::-1])
    assert shot is not None, f"the viewer never drew the arena and the route ({saved}): {err}"
    print(f"viewer screenshot: {saved} (floor {floor:.0%} of the screen, {route} route pixels)")
    assert proc.returncode == 0, err[-2000:]
    assert "Traceback" not in err
    assert "window closed" in out


def test_view_without_a_display_is_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run(
        [sys.executable, "-m", "khepera_mj.cli", "view", "paper-s1"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0], proc.stderr


def test_manual_drive_keys_change_the_wheel_speeds_within_the_limit():
    from khepera_mj.viewer import MANUAL_SPEED_STEP_MPS, ManualDrive

    drive = ManualDrive(max_speed_mps=0.1)
    drive.press("i")
    np.testing.assert_allclose(drive.wheels_mps, [MANUAL_SPEED_STEP_MPS] * 2)
    drive.press("j")  # turn left: the right wheel faster
    assert drive.wheels_mps[1] > drive.wheels_mps[0]
    for _ in range(10):
        drive.press("i")
    assert drive.wheels_mps.max() <= 0.1
    drive.press("o")
    np.testing.assert_array_equal(drive.wheels_mps, [0.0, 0.0])
