"""The wall-follower's departures from Table II, in a kinematic world with the Khepera's IR ring.

The world: exact unicycle, 20 ms period, one period of command delay, eight IR rays 45 deg apart
(range 0.25 m from the rim). ``_NavigatorView`` builds the ``ObstacleView`` the way
``khepera_mj.navigation`` does: sector minima over the current rays and, as ``obstacle_xy_m``,
the nearest hit remembered over the last 2 s. ``_run`` adds the safety shield's rule in its
simplest form: the forward speed is zeroed when the next 0.4 s on the commanded arc would bring
the body within 12 mm of an obstacle (turning in place is always let through).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from controllers.kinematics import (
    KHEPERA_BODY_RADIUS_M,
    KHEPERA_WHEEL_BASE_M,
    unicycle_from_wheel_speeds,
    unicycle_step,
    wheel_speeds_from_unicycle,
)
from controllers.types import ObstacleView
from controllers.wall_follower import FuzzyWallFollower, WallFollowerParams
from tests.controllers._helpers import _ray_distances, distance_to_segments

R = KHEPERA_BODY_RADIUS_M
DT = 0.02
IR_DEG = (0, 45, 90, 135, 180, -135, -90, -45)
STOP_M = 0.012


def _box(x0, y0, x1, y1):
    return [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]


def _circle(cx, cy, r, n=24):
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    # Circumscribed polygon: its edges touch the circle, so it is never smaller.
    rc = r / math.cos(math.pi / n)
    pts = [(cx + rc * math.cos(t), cy + rc * math.sin(t)) for t in a]
    return list(itertools.pairwise(pts))


class _NavigatorView:
    """IR rays, sector minima and a 2 s memory of hits, as the navigator builds its view."""

    def __init__(self, segments, prefer_side=0, memory_s=2.0, range_m=0.25):
        self.segments = segments
        self.prefer_side = prefer_side
        self.memory_s = memory_s
        self.range_m = range_m
        self.bearings = np.radians(np.asarray(IR_DEG, dtype=float))
        self.points = np.zeros((0, 2))
        self.seen_s = np.zeros(0)
        self.time_s = 0.0

    def __call__(self, pose) -> ObstacleView:
        x, y, a = (float(v) for v in pose)
        self.time_s += DT
        dirs = np.column_stack((np.cos(a + self.bearings), np.sin(a + self.bearings)))
        reach = _ray_distances(np.array([x, y]), dirs, self.segments)
        free = reach - R
        hit = free <= self.range_m
        new = np.array([x, y]) + reach[hit, None] * dirs[hit]
        keep = self.time_s - self.seen_s <= self.memory_s
        self.points = np.vstack((self.points[keep], new))
        self.seen_s = np.concatenate((self.seen_s[keep], np.full(len(new), self.time_s)))
        if len(self.points) == 0:
            return ObstacleView(prefer_side=self.prefer_side)
        nearest = self.points[int(np.argmin(np.hypot(*(self.points - [x, y]).T)))]
        deg = np.asarray(IR_DEG, dtype=float)
        dist = np.where(hit, np.maximum(free, 0.0), np.inf)

        def sector(lo, hi):
            inside = (deg >= lo) & (deg <= hi)
            return float(dist[inside].min())

        return ObstacleView(
            obstacle_xy_m=(float(nearest[0]), float(nearest[1])),
            d_front_m=sector(-45, 45),
            d_left_m=sector(45, 150),
            d_right_m=sector(-150, -45),
            prefer_side=self.prefer_side,
        )


def _run(segments, pose0, duration_s, prefer_side=0, params=None, view=None):
    """Closed loop with the shield's rule; returns poses, commanded (v, w), gaps and diagnostics."""
    follower = FuzzyWallFollower(params)
    view = view or _NavigatorView(segments, prefer_side)
    pose = np.asarray(pose0, dtype=float)
    pending = (0.0, 0.0)
    poses, commands, diags = [pose.copy()], [], []
    for _ in range(round(duration_s / DT)):
        v, w = unicycle_from_wheel_speeds(follower(pose, view(pose), DT), KHEPERA_WHEEL_BASE_M)
        commands.append((v, w))
        diags.append(follower.last)
        applied, pending = pending, (v, w)
        v_a, w_a = applied
        if v_a != 0.0:
            ahead = unicycle_step(pose, wheel_speeds_from_unicycle(v_a, w_a), 0.4)
            if distance_to_segments(ahead[:2], segments) - R < STOP_M:
                v_a = 0.0
        pose = unicycle_step(pose, wheel_speeds_from_unicycle(v_a, w_a), DT)
        poses.append(pose.copy())
    poses = np.array(poses)
    gaps = np.array([distance_to_segments(p[:2], segments) for p in poses]) - R
    return follower, poses, np.array(commands), gaps, diags


def _sign_changes(w, eps=1e-6):
    s = np.sign(w[np.abs(w) > eps])
    return int(np.count_nonzero(s[1:] != s[:-1]))


# --------------------------------------------------------------------- blocked front: the latch


@pytest.mark.parametrize("prefer_side", [1, -1])
def test_head_on_box_at_one_centimetre_turns_one_way_and_frees_itself(prefer_side):
    # A 0.6 m face square across the heading, 1 cm from the rim.
    box = _box(R + 0.01, -0.3, R + 0.5, 0.3)
    follower, poses, cmds, gaps, diags = _run(box, (0.0, 0.0, 0.0), 12.0, prefer_side)
    turn = prefer_side  # +1 keeps the box on the right: turn left
    assert follower.side == -prefer_side
    heading = np.unwrap(poses[:, 2])
    # While the front is blocked the turn never reverses, and it is at least min_turn_radps.
    blocked = np.array([d.blocked for d in diags])
    assert blocked[:5].all()
    assert np.all(turn * cmds[blocked, 1] >= WallFollowerParams().min_turn_radps - 1e-9)
    # The heading goes one way until the face is abeam (monotone within the command delay).
    k90 = int(np.argmax(turn * heading >= math.radians(80.0)))
    assert k90 > 0
    assert np.all(turn * np.diff(heading[: k90 + 1]) >= -1e-9)
    # Then it drives off along the face and round its end, never touching it.
    assert gaps.min() > 0.0
    assert turn * poses[-1, 1] > 0.3 + R
    assert np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)) > 0.6


def _bottle():
    # paper-s3's "bottle" (r = 4 cm) just right of the heading: the front ray grazes its edge
    # while the robot, told to keep it on its left (prefer_side = -1), turns right round it.
    return _circle(0.25, -0.035, 0.04)


def _path_length(poses):
    return float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))


def test_small_round_obstacle_at_the_edge_of_a_ray_does_not_make_it_chatter():
    follower, poses, cmds, gaps, diags = _run(_bottle(), (0.0, 0.0, 0.0), 12.0, prefer_side=-1)
    assert follower.side == 1
    blocked = np.array([d.blocked for d in diags])
    assert blocked.sum() > 25  # a real blocked phase (> 0.5 s)
    assert np.all(cmds[blocked, 1] < 0.0)  # turning right, away from the followed side
    last = int(np.flatnonzero(blocked)[-1])
    assert _sign_changes(cmds[: last + 1, 1]) == 0
    assert gaps.min() > 0.02
    assert _path_length(poses[-round(5.0 / DT) :]) > 0.4  # free, and going round it


def test_the_printed_table_chatters_at_the_same_obstacle():
    # Why the latch and the point fusion exist: with the paper's raw inputs the front ray
    # grazes the bottle, dF jumps between Near and inf, and the turn flips sign every few
    # periods while the shield holds the forward speed near 0 (as in paper-s3 in MuJoCo).
    _, poses, cmds, _, _ = _run(
        _bottle(), (0.0, 0.0, 0.0), 12.0, prefer_side=-1, params=WallFollowerParams.paper()
    )
    assert _sign_changes(cmds[-round(5.0 / DT) :, 1]) >= 20
    assert _path_length(poses[-round(5.0 / DT) :]) < 0.05  # stuck


def test_latch_holds_the_turn_until_the_front_clears():
    f = FuzzyWallFollower()
    p = f.params
    f.side = -1  # follow the right side: away is a left turn (w > 0)
    pose = (0.0, 0.0, 0.0)
    f(pose, ObstacleView(d_front_m=0.03), DT)
    assert f.last.blocked and f.last.w == pytest.approx(p.big_w_radps)
    # The ray loses the obstacle (dF inf): the table alone would turn right at B_w (Far, Far).
    f(pose, ObstacleView(d_front_m=math.inf, d_right_m=0.2), DT)
    assert not f.last.blocked  # inf >= release
    f(pose, ObstacleView(d_front_m=0.05), DT)
    for d_front in (0.07, 0.09, 0.105):  # inside the hysteresis band: still latched
        f(pose, ObstacleView(d_front_m=d_front, d_right_m=0.2), DT)
        assert f.last.blocked
        assert f.last.w >= p.min_turn_radps
    f(pose, ObstacleView(d_front_m=p.release_front_m, d_right_m=0.2), DT)
    assert not f.last.blocked
    # Without the latch the same reading turns towards the followed side (w < 0).
    g = FuzzyWallFollower(WallFollowerParams(commit_turn=False))
    g.side = -1
    g(pose, ObstacleView(d_front_m=0.09, d_right_m=0.06), DT)  # (Far, Medium) = B_w weighs in
    assert g.last.w < 0.0
    f(pose, ObstacleView(d_front_m=0.05), DT)
    f(pose, ObstacleView(d_front_m=0.09, d_right_m=0.06), DT)
    assert f.last.blocked and f.last.w >= p.min_turn_radps


# ------------------------------------------------------------------- contact: approach and loss


def test_no_turn_towards_the_followed_side_before_it_has_seen_the_obstacle():
    p = WallFollowerParams()
    view = ObstacleView(d_front_m=0.18)  # first seen ahead, nothing beside
    f = FuzzyWallFollower()
    f.side = 1
    f((0.0, 0.0, 0.0), view, DT)
    assert f.last.w == 0.0 and f.last.v == pytest.approx(p.big_v_mps)
    assert not f.last.contact
    # The printed table turns towards the followed side (cell Far/Far = B_w).
    g = FuzzyWallFollower(WallFollowerParams(turn_before_contact=True))
    g.side = 1
    g((0.0, 0.0, 0.0), view, DT)
    assert g.last.w == pytest.approx(p.big_w_radps)
    # Once the side has seen it (within contact_range_m), the corner turn is allowed.
    f((0.0, 0.0, 0.0), ObstacleView(d_left_m=0.1), DT)
    assert f.last.contact
    f((0.0, 0.0, 0.0), ObstacleView(), DT)
    assert f.last.w == pytest.approx(p.big_w_radps)


def test_a_lost_obstacle_is_not_circled_for_ever():
    # Follow a wall on the left, then the wall is gone (a moving obstacle that drove off).
    wall = [((-1.0, 0.12 + R), (4.0, 0.12 + R))]
    limit = WallFollowerParams().corner_turn_limit_rad

    def run(params):
        view = _NavigatorView(wall, memory_s=0.0)
        steps = [0]

        def gone_after_3_s(pose):
            steps[0] += 1
            return view(pose) if steps[0] * DT < 3.0 else ObstacleView()

        _, poses, _, _, _ = _run(wall, (0.0, 0.0, 0.0), 15.0, params=params, view=gone_after_3_s)
        return np.unwrap(poses[:, 2]), poses

    heading, poses = run(None)
    k = round(3.0 / DT)
    assert heading[k:].max() - heading[k] <= limit + 0.05
    assert np.ptp(heading[-100:]) < 1e-9  # then straight on
    assert np.hypot(*(poses[-1, :2] - poses[k, :2])) > 0.8
    paper_heading, _ = run(WallFollowerParams.paper())
    assert paper_heading[-1] - paper_heading[k] > 3.0 * math.pi  # circles at B_v / B_w


# -------------------------------------------------------------------- the obstacle-point fusion


def test_obstacle_point_feeds_the_lateral_and_front_distances():
    p = WallFollowerParams()
    f = FuzzyWallFollower()
    f.side = 1
    gap = 0.03
    # A point 45 deg to the left: lateral gap, and the tangent line ahead at gap / cos 45.
    a = math.radians(45.0)
    point = ((R + gap) * math.cos(a), (R + gap) * math.sin(a))
    d_front, d_lat = f.table_inputs((0.0, 0.0, 0.0), ObstacleView(obstacle_xy_m=point))
    assert d_lat == pytest.approx(gap)
    assert d_front == pytest.approx(min(gap / math.cos(a), p.lateral_block_ratio * gap))
    # The same point in a world rotated by 1 rad, robot heading 1 rad: the same inputs.
    c, s = math.cos(1.0), math.sin(1.0)
    rotated = (c * point[0] - s * point[1], s * point[0] + c * point[1])
    assert f.table_inputs((0.0, 0.0, 1.0), ObstacleView(obstacle_xy_m=rotated)) == pytest.approx(
        (d_front, d_lat)
    )
    # Abeam-and-behind (120 deg): the body no longer closes on it, no front block at all.
    b = math.radians(120.0)
    behind = ((R + gap) * math.cos(b), (R + gap) * math.sin(b))
    d_front, d_lat = f.table_inputs((0.0, 0.0, 0.0), ObstacleView(obstacle_xy_m=behind))
    assert d_lat == pytest.approx(gap) and d_front == math.inf
    # Without a point the colleague's lateral block applies: dF = ratio * dL.
    d_front, _ = f.table_inputs((0.0, 0.0, 0.0), ObstacleView(d_left_m=gap))
    assert d_front == pytest.approx(p.lateral_block_ratio * gap)
    # The point on the other side does not count as the followed side's distance.
    mirrored = (point[0], -point[1])
    _, d_lat = f.table_inputs((0.0, 0.0, 0.0), ObstacleView(obstacle_xy_m=mirrored))
    assert d_lat == math.inf


@pytest.mark.parametrize(
    ("name", "segments", "pose0", "duration_s"),
    [
        ("straight wall", [((-1.0, 0.2), (4.0, 0.2))], (0.0, 0.0, 0.0), 25.0),
        ("0.3 m box", _box(0.0, 0.15, 0.3, 0.45), (0.1, 0.0, 0.0), 40.0),
        ("can", _circle(0.45, 0.0, 0.06), (0.0, 0.0, 0.0), 30.0),
        ("inner corner", [((-1.0, 0.2), (1.0, 0.2)), ((1.0, 0.2), (1.0, -2.0))], (0, 0, 0), 25.0),
    ],
)
def test_contour_following_with_the_navigator_view(name, segments, pose0, duration_s):
    p = WallFollowerParams()
    _, poses, _, gaps, _ = _run(segments, pose0, duration_s, prefer_side=-1)
    assert gaps.min() > 0.01, name
    path = np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T))
    assert path > 0.05 * duration_s, name  # it keeps moving (>= 5 cm/s on average)
    settled = gaps[round(8.0 / DT) :]
    assert settled.max() < p.dl_max_m + 0.05, name  # it stays on the contour


def test_params_validation_and_the_paper_preset():
    paper = WallFollowerParams.paper()
    assert paper.lateral_block_ratio == math.inf and not paper.use_obstacle_point
    assert not paper.commit_turn and paper.corner_turn_limit_rad == math.inf
    assert paper.turn_before_contact
    assert WallFollowerParams.paper(big_w_radps=2.0).big_w_radps == 2.0
    with pytest.raises(ValueError, match="release_front_m"):
        WallFollowerParams(release_front_m=0.05)
    with pytest.raises(ValueError, match="min_turn_radps"):
        WallFollowerParams(min_turn_radps=-0.1)
    with pytest.raises(ValueError, match="corner_turn_limit_rad"):
        WallFollowerParams(corner_turn_limit_rad=-1.0)
    with pytest.raises(ValueError, match="abeam_bearing_rad"):
        WallFollowerParams(abeam_bearing_rad=0.5)
    with pytest.raises(ValueError, match="contact_range_m"):
        WallFollowerParams(contact_range_m=0.0)
