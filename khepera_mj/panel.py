"""The video's information panel (status lines and colour key) and its closing card.

The panel shows time, mode, speed, wheel speeds, contacts and distance to the goal above a
colour key; the video ends on a card saying whether the goal was reached. Its text and layout
scale with the frame; :mod:`khepera_mj.video` places it beside or below the camera views.
"""

from __future__ import annotations

import cv2
import numpy as np

from khepera_mj.navigation import Mode
from khepera_mj.overlay import (
    DIM_TEXT_RGB,
    FONT,
    GOAL_RGB,
    KNOWN_RGB,
    MOVING_RGB,
    PANEL_RGB,
    RAY_KNOWN_RGB,
    RAY_UNEXPECTED_RGB,
    REFERENCE_RGB,
    REPLANNED_RGB,
    START_RGB,
    TEXT_RGB,
    TRAIL_RGB,
    UNEXPECTED_RGB,
    pose_estimate,
)

# The panel names every mode (yielding, crossing, aligning too); trails and the key use the
# paper's three (Mode.family: yielding is drawn as avoiding, crossing and aligning as tracking).
_MODE_NAMES = {mode: mode.name.lower() for mode in Mode}


class Panel:
    """The panel of a frame ``width`` x ``height`` (px) of a running navigation task.

    Its text sizes are known on construction (the frame layout needs them); its box is set
    with :meth:`place` before anything is drawn.

    Args:
        env: The composer environment (after ``reset``).
        width: Frame width (px).
        height: Frame height (px).
        rays: The views draw the rangefinder rays (the key then names their colours).
    """

    STATUS_LABELS = ("time", "mode", "speed", "left", "right", "contacts", "to goal")
    """The panel's fixed status labels, drawn once; a ``replans`` line follows when > 0."""

    def __init__(self, env, width: int, height: int, rays: bool) -> None:
        self._env = env
        self._task = env.task
        self.width, self.height = width, height
        self.rays = rays
        # Text no smaller than Hershey simplex at 0.33 (about 7 px capitals): below that it
        # blurs in H.264; the panel's layout scales with the text (``tpx``).
        self.font_scale = max(0.33, 0.45 * min(height, 0.75 * width) / 480)
        self._text_ratio = self.font_scale / 0.45
        self.thick = 1 if height < 600 else 2
        self.line_px = round(21 * self._text_ratio)
        self.box = (0, 0, 0, 0)
        self.below = False
        self._show_names = False
        self._static = None

    def tpx(self, n: float) -> int:
        """``n`` pixels of the panel's layout at 480 px, scaled with the text size."""
        return max(1, round(n * self._text_ratio))

    def place(self, box: tuple[int, int, int, int], below: bool) -> None:
        """Sets the panel's box (x0, y0, x1, y1) in the frame; ``below`` the views or beside."""
        self.box, self.below = box, below

    def text(self, img, text: str, org: tuple[int, int], colour=TEXT_RGB, scale=1.0) -> None:
        cv2.putText(img, text, org, FONT, self.font_scale * scale, colour, self.thick, cv2.LINE_AA)

    def _key_entries(self) -> list[tuple[str, tuple[int, int, int], str]]:
        scenario = self._task.scenario
        entries = [
            ("line", REFERENCE_RGB, "reference"),
            ("line", TRAIL_RGB[Mode.TRACKING], "tracking"),
            ("line", TRAIL_RGB[Mode.AVOIDING], "avoiding/yielding"),
            ("box", KNOWN_RGB, "known obstacle"),
            ("ring", START_RGB, "start"),
            ("ring", GOAL_RGB, "goal"),
        ]
        if scenario.navigator.replan:
            entries.insert(1, ("line", REPLANNED_RGB, "replanned"))
        if any(item.moving is None for item in scenario.unexpected):
            entries.insert(-2, ("box", UNEXPECTED_RGB, "unexpected"))
        if any(item.moving is not None for item in scenario.unexpected):
            entries.insert(-2, ("box", MOVING_RGB, "moving"))
        if self.rays:
            entries += [
                ("ray", RAY_KNOWN_RGB, "ray: on map"),
                ("ray", RAY_UNEXPECTED_RGB, "ray: unexpected"),
            ]
        return entries

    def draw_static(self) -> None:
        """The panel's colour key and labels, drawn once (the live values go beside them)."""
        x0, y0, x1, y1 = self.box
        panel = np.empty((y1 - y0, x1 - x0, 3), dtype=np.uint8)
        panel[:] = PANEL_RGB
        lh, pad = self.line_px, self.tpx(10)
        below = self.below
        entries = self._key_entries()
        if below:  # status columns first (see draw), then the key in columns
            rows = self._below_rows()
            status_cols = -(-8 // rows)
            top_y, col_w = -lh + self.tpx(6), self.tpx(150)
            x_key = pad + status_cols * self.tpx(175)
        else:
            top_y = pad + 8 * lh + lh // 2  # below at most 8 status lines
            # Rows left for the key: all of them if the name lines still fit below it, else
            # the names go, and then the last entries, in a frame too small for all.
            fit = (y1 - y0 - pad - top_y) // lh - 1
            self._show_names = fit >= len(entries) + 2
            entries = entries[: max(0, fit)]
            x_key, rows, col_w = pad, max(1, len(entries)), 0
            self.text(panel, "key", (x_key, top_y + lh - self.tpx(6)), DIM_TEXT_RGB)
        sw = self.tpx(22)
        for k, (kind, colour, label) in enumerate(entries):
            col, row = divmod(k, rows) if below else (0, k)
            x = x_key + col * col_w
            y = top_y + (row + 2) * lh - self.tpx(6)
            mid = y - self.tpx(5)
            if kind == "line":
                cv2.line(panel, (x, mid), (x + sw, mid), colour, self.tpx(3), cv2.LINE_AA)
            elif kind == "ray":
                cv2.line(panel, (x, mid), (x + sw, mid), colour, 1, cv2.LINE_AA)
                cv2.circle(panel, (x + sw, mid), self.tpx(3), colour, -1, cv2.LINE_AA)
            elif kind == "box":
                cv2.rectangle(
                    panel,
                    (x + self.tpx(3), mid - self.tpx(6)),
                    (x + sw - self.tpx(3), mid + self.tpx(6)),
                    colour,
                    -1,
                )
            else:
                cv2.circle(panel, (x + sw // 2, mid), self.tpx(6), colour, self.tpx(2), cv2.LINE_AA)
            self.text(panel, label, (x + sw + self.tpx(8), y))
        self._draw_static_labels(panel)
        self._static = panel

    def _status_lines(self, time_s: float) -> list[tuple[str, str]]:
        task = self._task
        physics = self._env.physics
        pose = task.robot.get_pose(physics)
        goal = float(np.hypot(*(pose[:2] - np.asarray(task.scenario.goal_xy_m))))
        wheels = task.records[-1].wheel_speed_mps if task.records else np.zeros(2)
        speed = float(np.mean(wheels))
        navigator = task.navigator
        mode = _MODE_NAMES.get(Mode(int(navigator.mode)), "?") if navigator is not None else "-"
        lines = [
            ("time", f"{time_s:.1f} s"),
            ("mode", mode),
            ("speed", f"{speed:.3f} m/s"),
            ("left", f"{wheels[0]:.3f} m/s"),
            ("right", f"{wheels[1]:.3f} m/s"),
            ("contacts", f"{task.contact_events}"),
            ("to goal", f"{goal:.2f} m"),
        ]
        replans = len(task.replanned_routes)
        if replans:
            lines.append(("replans", f"{replans}"))
        return lines

    def _below_rows(self) -> int:
        """Text rows that fit in a panel below the view."""
        _, y0, _, y1 = self.box
        return max(1, (y1 - y0 - self.tpx(6)) // self.line_px)

    def _status_org(self, k: int) -> tuple[int, int]:
        """Frame position (px) of status line ``k``'s label."""
        x0, y0, _, _ = self.box
        lh, pad = self.line_px, self.tpx(10)
        if self.below:
            col, row = divmod(k, self._below_rows())
            return x0 + pad + col * self.tpx(175), y0 + (row + 1) * lh + self.tpx(2)
        return x0 + pad, y0 + pad + (k + 1) * lh - self.tpx(6)

    def _draw_static_labels(self, panel: np.ndarray) -> None:
        x0, y0, _, y1 = self.box
        for k, label in enumerate(self.STATUS_LABELS):
            x, y = self._status_org(k)
            self.text(panel, label, (x - x0, y - y0), DIM_TEXT_RGB)
        if not self.below and self._show_names:
            task, pad, lh = self._task, self.tpx(10), self.line_px
            self.text(panel, task.scenario.name, (pad, y1 - y0 - pad - lh), DIM_TEXT_RGB)
            pair = f"{task.tracker_name} + {task.avoider_name}"
            self.text(panel, pair, (pad, y1 - y0 - pad), DIM_TEXT_RGB)

    def draw(self, frame: np.ndarray, time_s: float) -> None:
        """Draws the panel, with the live values at ``time_s``, into ``frame``."""
        x0, y0, x1, y1 = self.box
        frame[y0:y1, x0:x1] = self._static
        value_dx = self.tpx(78)
        for k, (label, value) in enumerate(self._status_lines(time_s)):
            x, y = self._status_org(k)
            if k >= len(self.STATUS_LABELS):
                self.text(frame, label, (x, y), DIM_TEXT_RGB)
            self.text(frame, value, (x + value_dx, y))

    def final_card(self, frame: np.ndarray) -> np.ndarray:
        """The last frame dimmed, with a card: reached in N s or missed, and the contacts."""
        task = self._task
        physics = self._env.physics
        card = (frame.astype(np.uint16) * 2 // 5).astype(np.uint8)
        time_s = float(physics.data.time)
        pose = task.robot.get_pose(physics)
        goal = float(np.hypot(*(pose[:2] - np.asarray(task.scenario.goal_xy_m))))
        reached = task.goal_reached(physics)
        contacts = task.contact_events
        if reached:
            head, colour = f"reached the goal in {time_s:.1f} s", (120, 230, 120)
        else:
            head, colour = "did not reach the goal", (255, 120, 110)
        lines = [(head, colour, 1.5)]
        if not reached:
            lines.append((f"{goal:.2f} m away after {time_s:.1f} s", TEXT_RGB, 1.1))
            estimate = pose_estimate(task, physics)
            believed = float(np.hypot(*(estimate[:2] - np.asarray(task.scenario.goal_xy_m))))
            if task.scenario.navigator.localization != "ground-truth" and believed <= max(
                task.scenario.goal_tolerance_m, 0.05
            ):
                lines.append(("it stopped where its odometry put the goal", TEXT_RGB, 1.1))
        lines.append((f"contacts: {contacts}", TEXT_RGB, 1.1))
        name = f"{task.scenario.name}: {task.tracker_name} + {task.avoider_name}"
        lines.append((name, DIM_TEXT_RGB, 1.0))
        # Shrink the text until the widest line fits in 90 % of the frame.
        scale = 1.0
        widest = max(
            cv2.getTextSize(t, FONT, self.font_scale * s, self.thick)[0][0] for t, _, s in lines
        )
        if widest > 0.9 * self.width:
            scale = 0.9 * self.width / widest
        lh = int(self.line_px * 1.5 * scale)
        total = lh * len(lines)
        y = (self.height - total) // 2 + lh
        box_w = int(widest * scale) + 2 * self.tpx(20)
        bx0 = max(0, (self.width - box_w) // 2)
        cv2.rectangle(
            card,
            (bx0, y - lh - self.tpx(6)),
            (min(self.width - 1, bx0 + box_w), y + total - lh + self.tpx(14)),
            PANEL_RGB,
            -1,
        )
        for text, col, s in lines:
            size = cv2.getTextSize(text, FONT, self.font_scale * s * scale, self.thick)[0]
            org = ((self.width - size[0]) // 2, y)
            cv2.putText(
                card,
                text,
                org,
                FONT,
                self.font_scale * s * scale,
                col,
                self.thick + (1 if s > 1.3 else 0),
                cv2.LINE_AA,
            )
            y += lh
        return card
