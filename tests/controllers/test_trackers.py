"""Trackers on an exact unicycle: 20 ms loop, one period of delay, 0.8 m/s wheel limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.fuzzy_tracker import FuzzyTracker, FuzzyTrackerParams
from controllers.kanayama import KanayamaParams, KanayamaTracker
from controllers.smc import SlidingModeParams, SlidingModeTracker
from tests.controllers._helpers import (
    RefSample,
    circle_reference,
    figure_eight_reference,
    offset_start,
    run_tracking,
)

REFERENCES = {"circle": circle_reference(), "figure-eight": figure_eight_reference()}
# 0.1 m off (behind, ahead, left, right of the reference) and rotated by 30 deg.
STARTS = [(-0.1, 0.0, 30.0), (0.1, 0.0, -30.0), (0.0, 0.1, 30.0), (0.0, -0.1, -30.0)]
DURATION_S = 40.0


def _start(ref, start):
    ahead, left, rot = start
    return offset_start(ref(0.0), ahead, left, math.radians(rot))


@pytest.mark.parametrize("ref_name", list(REFERENCES))
@pytest.mark.parametrize("start", STARTS)
def test_sliding_mode_converges_below_1mm(ref_name, start):
    ref = REFERENCES[ref_name]
    run = run_tracking(SlidingModeTracker(), ref, _start(ref, start), DURATION_S)
    assert run.pos_err_m[0] == pytest.approx(0.1)
    assert run.rms_last(10.0) < 1e-3
    assert np.abs(run.cmd).max() <= 0.8 + 1e-12


@pytest.mark.parametrize("ref_name", list(REFERENCES))
@pytest.mark.parametrize("start", STARTS)
def test_kanayama_converges_below_1mm(ref_name, start):
    ref = REFERENCES[ref_name]
    run = run_tracking(KanayamaTracker(), ref, _start(ref, start), DURATION_S)
    assert run.rms_last(10.0) < 1e-3


def _straight(t: float) -> RefSample:
    return RefSample(0.15 * t, 0.0, 0.0, 0.15, 0.0, 0.0)


def test_kanayama_bound_leaves_the_law_unchanged_near_the_path():
    bounded, literal = KanayamaTracker(), KanayamaTracker(KanayamaParams(max_approach_rad=None))
    ref = _straight(0.0)
    # Ky y_e within Kth sin(60 deg): 0.08 m < 0.0866 m.
    for pose in [(-0.02, 0.08, 0.3), (0.01, -0.08, -0.5), (0.0, 0.03, 1.0)]:
        assert bounded(pose, ref, 0.02) == literal(pose, ref, 0.02)
    assert bounded((0.0, 0.09, 0.0), ref, 0.02) != literal((0.0, 0.09, 0.0), ref, 0.02)


def test_kanayama_bound_limits_the_approach_angle_from_far_off():
    # 0.5 m left of a straight reference, heading along it: the literal law turns the robot
    # nearly square to the path, the bounded one closes in at max_approach_rad.
    bound = KanayamaParams().max_approach_rad
    headings = {}
    for name, angle in (("bounded", bound), ("literal", None)):
        tracker = KanayamaTracker(KanayamaParams(max_approach_rad=angle))
        run = run_tracking(tracker, _straight, (0.0, 0.5, 0.0), DURATION_S)
        assert run.rms_last(10.0) < 1e-3
        headings[name] = float(np.abs(np.unwrap(run.pose[:, 2])).max())
    assert headings["bounded"] <= bound + math.radians(1.0)
    assert headings["literal"] > math.radians(75.0)


@pytest.mark.parametrize("ref_name", list(REFERENCES))
def test_fuzzy_tracker_converges_with_a_larger_error(ref_name):
    ref = REFERENCES[ref_name]
    for start in STARTS:
        fuzzy = run_tracking(FuzzyTracker(), ref, _start(ref, start), DURATION_S)
        smc = run_tracking(SlidingModeTracker(), ref, _start(ref, start), DURATION_S)
        late = fuzzy.t_s >= DURATION_S - 10.0
        # Converged: from 0.1 m to a bounded lag well inside the 40 mm tracking distance...
        assert fuzzy.pos_err_m[late].max() < FuzzyTrackerParams().d_track_m
        # ...but much larger than the sliding-mode error (the paper's Figs. 15 vs 18).
        assert fuzzy.rms_last(10.0) > 10.0 * smc.rms_last(10.0)
        assert fuzzy.rms_last(10.0) > 1e-3


def _smc_run(ref, start, **params):
    diags = []
    tracker = SlidingModeTracker(SlidingModeParams(**params))
    run = run_tracking(
        tracker, ref, _start(ref, start), 30.0, on_step=lambda c: diags.append(c.last)
    )
    s1 = np.array([d.s1 for d in diags])
    s2 = np.array([d.s2 for d in diags])
    y_e = np.array([d.y_e for d in diags])
    return run, s1, s2, y_e


def _first_index_staying_inside(s1, s2, phi1, phi2):
    inside = (np.abs(s1) < phi1) & (np.abs(s2) < phi2)
    stays = np.flip(np.cumprod(np.flip(inside))).astype(bool)
    return int(np.argmax(stays)) if stays.any() else None


# Below this V (|y_e| about 1.4e-10 m) the increments of V are rounding noise.
V_FLOOR_M2 = 1e-20


@pytest.mark.parametrize("start", STARTS)
def test_lyapunov_function_does_not_increase_on_the_surface(start):
    p = SlidingModeParams()
    _, s1, s2, y_e = _smc_run(REFERENCES["circle"], start)
    k0 = _first_index_staying_inside(s1, s2, p.phi1_m, p.phi2_rad)
    assert k0 is not None and k0 * 0.02 < 5.0
    v = 0.5 * y_e[k0:] ** 2
    live = v[:-1] > V_FLOOR_M2
    dv = np.diff(v)
    assert live.sum() > 100
    assert np.all(dv[live] <= 0.0)  # V never increases while it is above rounding noise
    assert v[-1] < 1e-6 * v[0]


def _sign_flips(x):
    s = np.sign(x)
    s = s[s != 0]
    return int(np.sum(s[1:] != s[:-1]))


@pytest.mark.parametrize("start", STARTS)
def test_boundary_layer_prevents_chattering(start):
    ref = REFERENCES["figure-eight"]
    p = SlidingModeParams()
    run, s1, s2, y_e = _smc_run(ref, start)
    k0 = _first_index_staying_inside(s1, s2, p.phi1_m, p.phi2_rad)
    n = len(run.t_s) - k0
    turn_increments = np.diff(run.cmd[k0:, 1] - run.cmd[k0:, 0])
    dv = np.diff(0.5 * y_e[k0:] ** 2)
    # With the boundary layer: a handful of sign changes over ~1400 periods, from the
    # figure-eight's own curvature changes.
    assert _sign_flips(turn_increments) < 0.02 * n
    assert _sign_flips(dv) < 0.02 * n
    # Without it (phi -> 0, i.e. sign(s)) the same run chatters at the control rate.
    run_sw, _, _, y_sw = _smc_run(ref, start, phi1_m=1e-6, phi2_rad=1e-6)
    sw_turn = np.diff(run_sw.cmd[k0:, 1] - run_sw.cmd[k0:, 0])
    assert _sign_flips(sw_turn) > 0.2 * n
    assert _sign_flips(np.diff(0.5 * y_sw[k0:] ** 2)) > 0.2 * n


def test_literal_paper_law_is_eq17_as_printed():
    rng = np.random.default_rng(30)
    p = SlidingModeParams(literal_paper=True)
    literal = SlidingModeTracker(p)
    corrected = SlidingModeTracker()
    for _ in range(50):
        pose = rng.uniform(-0.2, 0.2, 3)
        ref = RefSample(
            *rng.uniform(-0.2, 0.2, 3),
            rng.uniform(0.1, 0.3),
            rng.uniform(-1, 1),
            rng.uniform(-0.1, 0.1),
        )
        literal(pose, ref, 0.02)
        corrected(pose, ref, 0.02)
        d = literal.last
        x_e, y_e, a_e, v_r = d.x_e, d.y_e, d.a_e, ref.v_mps
        dd = 1.0 + (v_r * y_e) ** 2
        s2 = a_e + math.atan(v_r * y_e)
        sat2 = max(-1.0, min(1.0, s2 / p.phi2_rad))
        sat1 = max(-1.0, min(1.0, x_e / p.phi1_m))
        w = (
            ref.w_radps
            + y_e / dd * ref.dv_mps2
            + v_r / dd * (v_r * math.sin(a_e) + p.k2_radps * sat2)
        )
        assert d.s2 == pytest.approx(s2, abs=1e-15)
        assert d.w == pytest.approx(w, abs=1e-12)
        assert d.v == pytest.approx(y_e * w + v_r * math.cos(a_e) + p.k1_mps * sat1, abs=1e-12)
        assert abs(corrected.last.w - d.w) > 1e-6
    # At v_r = 0 the printed law has no reaching term left: w = w_r whatever s2 is.
    ref0 = RefSample(0.0, 0.0, 0.5, 0.0, 0.2, 0.0)
    literal((0.0, 0.0, 0.0), ref0, 0.02)
    corrected((0.0, 0.0, 0.0), ref0, 0.02)
    assert literal.last.w == pytest.approx(0.2)
    assert corrected.last.w == pytest.approx(0.2 + SlidingModeParams().k2_radps)


@pytest.mark.parametrize("ref_name", list(REFERENCES))
def test_literal_paper_law_tracks_far_worse(ref_name):
    ref = REFERENCES[ref_name]
    for start in STARTS:
        lit = run_tracking(
            SlidingModeTracker(SlidingModeParams(literal_paper=True)),
            ref,
            _start(ref, start),
            DURATION_S,
        )
        cor = run_tracking(SlidingModeTracker(), ref, _start(ref, start), DURATION_S)
        assert lit.rms_last(10.0) > 10e-3 > 1e-3 > cor.rms_last(10.0)


def test_parameter_validation_and_reset():
    with pytest.raises(ValueError, match="k1_mps"):
        SlidingModeParams(k1_mps=0.0)
    with pytest.raises(ValueError, match="min_divisor"):
        SlidingModeParams(min_divisor=1.5)
    with pytest.raises(ValueError, match="ky_1pm2"):
        KanayamaParams(ky_1pm2=-1.0)
    with pytest.raises(ValueError, match="max_approach_rad"):
        KanayamaParams(max_approach_rad=2.0)
    with pytest.raises(ValueError, match="d_stop_m"):
        FuzzyTrackerParams(d_stop_m=0.05, d_track_m=0.04)
    with pytest.raises(ValueError, match="dt_s"):
        SlidingModeTracker()((0, 0, 0), REFERENCES["circle"](0.0), 0.0)
    tracker = SlidingModeTracker()
    tracker((0, 0, 0), REFERENCES["circle"](0.0), 0.02)
    assert tracker.last is not None
    tracker.reset()
    assert tracker.last is None


def test_divisor_floor_is_active_only_far_ahead():
    tracker = SlidingModeTracker()
    ref = RefSample(0.0, 0.0, 0.0, 0.15, 0.0, 0.0)
    tracker((0.1, 0.0, 0.0), ref, 0.02)  # robot 0.1 m ahead: 1 + 15 * (-0.1) < 0.5
    assert tracker.last.divisor == SlidingModeParams().min_divisor
    tracker((-0.01, 0.0, 0.0), ref, 0.02)  # 1 cm behind: the exact law
    assert tracker.last.divisor == pytest.approx(1.0 + 100.0 * 0.15 * 0.01)
