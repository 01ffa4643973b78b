"""Fuzzy avoider and wall-follower in a kinematic world (exact unicycle, 20 ms, one delay)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.avoider import FuzzyAvoider, FuzzyAvoiderParams
from controllers.kinematics import KHEPERA_BODY_RADIUS_M
from controllers.types import ObstacleView, WheelSpeeds
from controllers.wall_follower import FuzzyWallFollower, WallFollowerParams
from tests.controllers._helpers import distance_to_segments, run_obstacle_controller, sector_view

R = KHEPERA_BODY_RADIUS_M


def _avoid(obstacle, prefer_side=0, duration_s=8.0):
    avoider = FuzzyAvoider()
    poses, views, cmds = run_obstacle_controller(
        avoider,
        (0.0, 0.0, 0.0),
        duration_s,
        lambda p: sector_view(p, points=[obstacle], prefer_side=prefer_side),
    )
    d = np.hypot(poses[:, 0] - obstacle[0], poses[:, 1] - obstacle[1])
    k = int(np.argmin(d))
    a = poses[k, 2]
    dx, dy = obstacle[0] - poses[k, 0], obstacle[1] - poses[k, 1]
    obstacle_left = -math.sin(a) * dx + math.cos(a) * dy > 0.0  # robot frame at closest approach
    return poses, views, cmds, d, obstacle_left


@pytest.mark.parametrize("y_obstacle", [0.12, 0.06])
def test_avoider_turns_away_from_an_obstacle_on_the_left(y_obstacle):
    poses, views, _, d, obstacle_left = _avoid((0.45, y_obstacle))
    assert any(v.obstacle_xy_m is not None for v in views)
    assert d.min() > R
    assert obstacle_left  # passed with the obstacle on its left
    assert poses[-1, 2] < -math.radians(30.0)  # turned right
    assert poses[-1, 1] < 0.0


@pytest.mark.parametrize("y_obstacle", [-0.12, -0.06])
def test_avoider_turns_away_from_an_obstacle_on_the_right(y_obstacle):
    poses, _, _, d, obstacle_left = _avoid((0.45, y_obstacle))
    assert d.min() > R
    assert not obstacle_left
    assert poses[-1, 2] > math.radians(30.0)  # turned left
    assert poses[-1, 1] > 0.0


@pytest.mark.parametrize(("prefer_side", "expect_left_turn"), [(1, True), (-1, False), (0, True)])
@pytest.mark.parametrize("y_obstacle", [0.0, 0.03, -0.03])
def test_avoider_dead_ahead_uses_the_tie_break(prefer_side, expect_left_turn, y_obstacle):
    poses, _, _, d, obstacle_left = _avoid((0.5, y_obstacle), prefer_side=prefer_side)
    assert d.min() > R
    if prefer_side == 0 and y_obstacle != 0.0:
        expect_left_turn = y_obstacle < 0.0  # no hint: away from the obstacle's side
    # A left turn keeps the obstacle on the robot's right, and conversely.
    assert obstacle_left != expect_left_turn
    assert (poses[-1, 2] > math.radians(30.0)) == expect_left_turn
    assert (poses[-1, 2] < -math.radians(30.0)) == (not expect_left_turn)


def test_without_the_tie_break_the_tables_stop_in_front_of_the_obstacle():
    # Seen first 0.2 m ahead (rows S/M, where Tables III/IV are symmetric at EZ).
    obstacle = (0.5, 0.0)
    start = (0.3, 0.0, 0.0)
    plain = FuzzyAvoider(FuzzyAvoiderParams(tie_break_rad=0.0))
    poses, _, _ = run_obstacle_controller(
        plain, start, 15.0, lambda p: sector_view(p, points=[obstacle])
    )
    # Straight at the obstacle, slowing down and stopping at VS: no side is ever chosen.
    assert np.allclose(poses[:, 1:], 0.0)
    assert 0.5 - poses[-1, 0] == pytest.approx(FuzzyAvoiderParams().distance_peaks_m[0], abs=0.01)
    # With the tie-break it turns away (left, the default side) from the same start.
    poses, _, _ = run_obstacle_controller(
        FuzzyAvoider(), start, 15.0, lambda p: sector_view(p, points=[obstacle])
    )
    d = np.hypot(poses[:, 0] - obstacle[0], poses[:, 1] - obstacle[1])
    assert d.min() > R
    assert poses[-1, 2] > math.radians(30.0)


def test_avoider_cruises_without_an_obstacle_and_reset_forgets_the_side():
    avoider = FuzzyAvoider()
    p = FuzzyAvoiderParams()
    assert avoider((0, 0, 0), ObstacleView(), 0.02) == WheelSpeeds(p.cruise_mps, p.cruise_mps)
    view = ObstacleView(obstacle_xy_m=(0.2, 0.0), prefer_side=-1)
    ws = avoider((0, 0, 0), view, 0.02)
    assert avoider.last.side == -1 and ws.left_mps > ws.right_mps
    # The committed side is kept even if the hint changes...
    avoider((0, 0, 0), ObstacleView(obstacle_xy_m=(0.2, 0.0), prefer_side=1), 0.02)
    assert avoider.last.side == -1
    # ...until reset() (or losing the obstacle).
    avoider.reset()
    avoider((0, 0, 0), ObstacleView(obstacle_xy_m=(0.2, 0.0), prefer_side=1), 0.02)
    assert avoider.last.side == 1
    with pytest.raises(ValueError, match="distance_peaks_m"):
        FuzzyAvoiderParams(distance_peaks_m=(0.1, 0.2, 0.2, 0.3, 0.4))


# ------------------------------------------------------------------------------ wall-follower


def _box(x0, y0, x1, y1):
    return [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]


# The Khepera IV's eight IR bearings (deg), for a sparse-ring variant of the world.
KHEPERA_IR_DEG = (0, 45, 90, 135, 180, -135, -90, -45)


def _follow(segments, pose0, duration_s, prefer_side=0, params=None, bearings_deg=None):
    follower = FuzzyWallFollower(params)
    poses, _, _ = run_obstacle_controller(
        follower,
        pose0,
        duration_s,
        lambda p: sector_view(
            p, segments=segments, prefer_side=prefer_side, bearings_deg=bearings_deg
        ),
    )
    gap = np.array([distance_to_segments(p[:2], segments) for p in poses]) - R
    return follower, poses, gap


@pytest.mark.parametrize(("wall_y", "side"), [(0.2, 1), (-0.2, -1)])
@pytest.mark.parametrize("heading_deg", [0.0, 25.0, -25.0])
def test_wall_follower_holds_its_band_along_a_straight_wall(wall_y, side, heading_deg):
    p = WallFollowerParams()
    wall = [((-1.0, wall_y), (4.0, wall_y))]
    follower, poses, gap = _follow(wall, (0.0, 0.0, math.radians(heading_deg)), 25.0)
    assert follower.side == side
    t = np.arange(len(gap)) * 0.02
    assert gap.min() > 0.02
    settled = gap[t > 8.0]
    assert settled.min() >= p.dl_min_m and settled.max() <= p.dl_max_m
    assert poses[-1, 0] - poses[0, 0] > 1.0  # it makes progress along the wall


@pytest.mark.parametrize("side", [1, -1])
def test_wall_follower_goes_round_an_outer_corner(side):
    p = WallFollowerParams()
    # A 0.7 m square beside the robot's start, on the followed side.
    box = _box(0.0, 0.15, 0.7, 0.85) if side > 0 else _box(0.0, -0.85, 0.7, -0.15)
    follower, poses, gap = _follow(box, (0.1, 0.0, 0.0), 20.0)
    assert follower.side == side
    # Round the first corner (0.7, +-0.15) and along its second face, 0.45 m past the corner.
    past = np.flatnonzero(side * poses[:, 1] > 0.6)
    assert past.size > 0
    k = int(past[0])
    assert poses[k, 0] > 0.7 + R
    assert side * math.degrees(poses[k, 2]) == pytest.approx(90.0, abs=15.0)
    # No contact; the corner is cut by at most a few centimetres.
    assert gap[:k].min() > 0.015
    assert gap[:k].max() < p.dl_max_m + 0.03
    # Back inside the band on the second face.
    on_second_face = (side * poses[:k, 1] > 0.4) & (poses[:k, 0] > 0.7)
    assert on_second_face.sum() > 50
    band = gap[:k][on_second_face]
    assert band.min() >= p.dl_min_m and band.max() <= p.dl_max_m


def test_wall_follower_turns_at_an_inner_corner():
    wall = [((-1.0, 0.2), (1.0, 0.2)), ((1.0, 0.2), (1.0, -2.0))]
    follower, poses, gap = _follow(wall, (0.0, 0.0, 0.0), 25.0)
    assert follower.side == 1
    assert gap.min() > 0.02
    assert math.degrees(poses[-1, 2]) == pytest.approx(-90.0, abs=10.0)
    assert poses[-1, 1] < -0.4


def test_wall_follower_side_convention():
    p = WallFollowerParams()
    # prefer_side = +1 keeps the obstacle on the right: the right side is followed.
    f = FuzzyWallFollower()
    f((0, 0, 0), ObstacleView(obstacle_xy_m=(0.0, 0.1), d_left_m=0.03, prefer_side=1), 0.02)
    assert f.side == -1
    # No hint: the side of the obstacle point.
    f.reset()
    f((0, 0, 0), ObstacleView(obstacle_xy_m=(0.1, -0.1), d_right_m=0.05), 0.02)
    assert f.side == -1
    # Table II as printed (raw d_front): front clear, followed wall Medium -> +B_w, i.e. towards
    # the followed side (here the right, w < 0).
    mid = 0.5 * (p.dl_min_m + p.dl_max_m)
    literal = FuzzyWallFollower(WallFollowerParams(lateral_block_ratio=math.inf))
    literal.side = -1
    ws = literal((0, 0, 0), ObstacleView(d_right_m=mid), 0.02)
    assert ws.left_mps > ws.right_mps
    assert literal.last.w == pytest.approx(-p.big_w_radps)
    # The default also counts the side wall as blocking the way at 2 dL (here dF = 0.12 m:
    # Near 0.4 -> Z_w, Far 0.6 -> B_w).
    f((0, 0, 0), ObstacleView(d_right_m=mid), 0.02)
    assert f.last.d_front_m == pytest.approx(2.0 * mid)
    mu_far = (2.0 * mid - p.df_min_m) / (p.df_max_m - p.df_min_m)
    assert f.last.w == pytest.approx(-mu_far * p.big_w_radps)
    # Nothing seen and no side yet: straight on.
    f.reset()
    assert f((0, 0, 0), ObstacleView(), 0.02) == WheelSpeeds(p.big_v_mps, p.big_v_mps)
    assert f.side == 0
    with pytest.raises(ValueError, match="dl_min_m"):
        WallFollowerParams(dl_min_m=0.1, dl_max_m=0.05)


@pytest.mark.parametrize(
    ("name", "segments", "pose0", "duration_s"),
    [
        ("straight wall", [((-1.0, 0.2), (4.0, 0.2))], (0.0, 0.0, 0.0), 25.0),
        ("0.7 m box", _box(0.0, 0.15, 0.7, 0.85), (0.1, 0.0, 0.0), 40.0),
        ("0.3 m box", _box(0.0, 0.15, 0.3, 0.45), (0.1, 0.0, 0.0), 40.0),
        ("inner corner", [((-1.0, 0.2), (1.0, 0.2)), ((1.0, 0.2), (1.0, -2.0))], (0, 0, 0), 25.0),
    ],
)
def test_wall_follower_with_the_khepera_eight_ir_bearings(name, segments, pose0, duration_s):
    _, poses, gap = _follow(segments, pose0, duration_s, bearings_deg=KHEPERA_IR_DEG)
    assert gap.min() > 0.02, name
    path = np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T))
    assert path > 0.05 * duration_s  # it keeps moving (>= 5 cm/s on average)
    if name == "straight wall":
        p = WallFollowerParams()
        settled = gap[np.arange(len(gap)) * 0.02 > 8.0]
        assert settled.min() >= p.dl_min_m and settled.max() <= p.dl_max_m


def test_table_ii_with_the_raw_front_distance_touches_a_small_box():
    # Why lateral_block_ratio exists: with the paper's raw dF and the sparse IR ring the robot
    # cuts a corner of a 0.3 m box and touches it; the default keeps > 2 cm (test above).
    literal = WallFollowerParams(lateral_block_ratio=math.inf)
    _, _, gap = _follow(
        _box(0.0, 0.15, 0.3, 0.45),
        (0.1, 0.0, 0.0),
        40.0,
        params=literal,
        bearings_deg=KHEPERA_IR_DEG,
    )
    assert gap.min() <= 0.0
