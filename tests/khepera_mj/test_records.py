"""Per-period records as columns: rows in, the same rows and columns out, growth by doubling."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_mj.records import COLUMNS, StepRecord, StepRecords


def _row(i: int) -> dict:
    return {
        "time_s": 0.02 * i,
        "pose": np.array([i, i + 0.5, -0.1 * i]),
        "pose_estimate": np.array([i, i + 0.25, 0.1]),
        "reference": np.arange(6.0) + i,
        "error": (0.01 * i, -0.02, 0.3),
        "mode": i % 3,
        "wheel_command_mps": (0.1, 0.2 + i),
        "wheel_speed_mps": np.array([0.1, 0.2]) * i,
        "slip": np.array([np.nan, 0.5]),
        "clearance_m": 0.3 - 0.01 * i,
        "contacts": i // 2,
    }


def test_rows_come_back_as_records_and_columns_past_the_first_allocation():
    records = StepRecords(capacity=2)
    assert len(records) == 0 and not records
    for i in range(5):
        records.append(**_row(i))
    assert len(records) == 5
    last = records[-1]
    assert isinstance(last, StepRecord) and last.mode == 4 % 3 and last.contacts == 2
    np.testing.assert_array_equal(last.pose, [4, 4.5, -0.4])
    assert [r.time_s for r in records] == [0.02 * i for i in range(5)]
    assert [r.mode for r in records[1:3]] == [1, 2]
    series = records.series()
    assert list(series) == list(COLUMNS)
    for name, (shape, dtype) in COLUMNS.items():
        assert series[name].shape == (5, *shape) and series[name].dtype == dtype, name
    np.testing.assert_array_equal(series["wheel_command_mps"][:, 1], [0.2 + i for i in range(5)])
    series["pose"][0] = 99.0  # a copy: the record is untouched
    assert records[0].pose[0] == 0.0
    with pytest.raises(IndexError, match="5 records"):
        records[5]
