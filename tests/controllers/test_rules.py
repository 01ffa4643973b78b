"""Tables I-IV reproduced at the membership peaks, and checks of their transcription."""

from __future__ import annotations

import math

import pytest

from controllers.avoider import FuzzyAvoider, FuzzyAvoiderParams
from controllers.fuzzy_tracker import FuzzyTracker, FuzzyTrackerParams
from controllers.rules import TABLE_I, TABLE_II, TABLES_III_IV, parse_table
from controllers.wall_follower import FuzzyWallFollower, WallFollowerParams


def _singletons_tracker(p: FuzzyTrackerParams):
    return {
        "v": {"Z_v": 0.0, "S_v": p.small_v_mps, "B_v": p.big_v_mps},
        "w": {"Z_w": 0.0, "S_w": p.small_w_radps, "B_w": p.big_w_radps},
    }


def _singletons_wall(p: WallFollowerParams):
    return {
        "v": {"Z_v": 0.0, "S_v": p.small_v_mps, "B_v": p.big_v_mps},
        "w": {"Z_w": 0.0, "B_w": p.big_w_radps},
    }


def _singletons_avoider(p: FuzzyAvoiderParams):
    vals = {"Z": 0.0, "S": p.small_mps, "M": p.medium_mps, "B": p.big_mps, "VB": p.very_big_mps}
    return {"V_R": vals, "V_L": vals}


def _value(label: str, table: dict[str, float]) -> float:
    return -table[label[1:]] if label.startswith("-") else table[label]


CASES = [
    (
        "Table I",
        FuzzyTracker(FuzzyTrackerParams()).system,
        TABLE_I,
        _singletons_tracker(FuzzyTrackerParams()),
    ),
    (
        "Table I prod",
        FuzzyTracker(FuzzyTrackerParams(and_op="prod")).system,
        TABLE_I,
        _singletons_tracker(FuzzyTrackerParams()),
    ),
    (
        "Table II",
        FuzzyWallFollower(WallFollowerParams()).system,
        TABLE_II,
        _singletons_wall(WallFollowerParams()),
    ),
    (
        "Tables III/IV",
        FuzzyAvoider(FuzzyAvoiderParams()).system,
        TABLES_III_IV,
        _singletons_avoider(FuzzyAvoiderParams()),
    ),
]


@pytest.mark.parametrize(
    ("name", "system", "tables", "singletons"), CASES, ids=[c[0] for c in CASES]
)
def test_every_cell_is_reproduced_at_the_membership_peaks(name, system, tables, singletons):
    row_var, col_var = system.input_names
    n_cells = 0
    for out, (rows, cols, cells) in tables.items():
        assert rows == system.terms[row_var] and cols == system.terms[col_var]
        for i, row in enumerate(rows):
            for j, col in enumerate(cols):
                x = system.membership[row_var][row].peak
                y = system.membership[col_var][col].peak
                expected = _value(cells[i][j], singletons[out])
                assert system.evaluate(x, y)[out] == expected, (name, out, row, col)
                assert system.evaluate_batch([x], [y])[out][0] == pytest.approx(expected)
                n_cells += 1
    assert n_cells == sum(len(r) * len(c) for r, c, _ in tables.values())


def test_table_transcription_invariants():
    # Table I: w is antisymmetric in e_phi, v symmetric; Near stops the robot.
    _, _, v = TABLE_I["v"]
    _, _, w = TABLE_I["w"]
    for row_v, row_w in zip(v, w, strict=True):
        assert row_v[0] == row_v[2]
        assert row_w[1] == "Z_w" and row_w[2] == "-" + row_w[0]
    assert v[0] == ["Z_v"] * 3
    # Tables III/IV: phi-mirror images of each other except three cells of Table IV.
    rows, cols, right = TABLES_III_IV["V_R"]
    _, _, left = TABLES_III_IV["V_L"]
    differ = {
        (rows[i], cols[j])
        for i in range(len(rows))
        for j in range(len(cols))
        if left[i][j] != right[i][len(cols) - 1 - j]
    }
    assert differ == {("L", "PM"), ("VL", "NS"), ("VL", "EZ")}
    # Obstacle on the left (P*) never turns the robot left (V_L >= V_R), and conversely.
    order = {"Z": 0, "S": 1, "M": 2, "B": 3, "VB": 4}
    for i in range(len(rows)):
        for j, col in enumerate(cols):
            if col.startswith("P"):
                assert order[left[i][j]] >= order[right[i][j]], (rows[i], col)
            if col.startswith("N"):
                assert order[right[i][j]] >= order[left[i][j]], (rows[i], col)


def test_parse_table_rejects_ragged_rows():
    with pytest.raises(ValueError, match="cells"):
        parse_table("a\\b X Y\nR1 p\n")
    rows, cols, cells = parse_table("a\\b X Y\nR1 p q\nR2 r s\n")
    assert (rows, cols, cells) == (("R1", "R2"), ("X", "Y"), [["p", "q"], ["r", "s"]])


def test_tracker_reads_table_i_towards_the_point():
    # The reference point 45 deg to the left and far: the tracker turns left (w > 0).
    tracker = FuzzyTracker()
    ref = type(
        "R",
        (),
        {"x_m": 0.1, "y_m": 0.1, "heading_rad": 0.0, "v_mps": 0.0, "w_radps": 0.0, "dv_mps2": 0.0},
    )()
    ws = tracker((0.0, 0.0, 0.0), ref, 0.02)
    assert ws.right_mps > ws.left_mps
    assert tracker.last.e_phi_rad == pytest.approx(math.pi / 4)
    assert tracker.last.w == pytest.approx(FuzzyTrackerParams().big_w_radps)
