"""An episode's per-control-period record, kept as preallocated columns.

:class:`StepRecords` is what :attr:`khepera_mj.task.NavigationTask.records` holds: one row per
control period, written in place into one numpy array per field (grown by doubling), so that
recording a period costs a few array writes rather than a record object and its small arrays.
It reads as a sequence of :class:`StepRecord` (``records[-1].pose``, ``len(records)``,
iteration), and :meth:`StepRecords.series` gives the columns themselves.

Units: SI, world frame (see :class:`StepRecord`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence

import numpy as np


@dataclasses.dataclass
class StepRecord:
    """One control period of an episode, as recorded by the task (SI units, world frame)."""

    time_s: float
    pose: np.ndarray
    pose_estimate: np.ndarray
    reference: np.ndarray  # x_r, y_r, a_r, v_r, w_r, s_r
    error: np.ndarray  # x_e, y_e, a_e (eq. 6)
    mode: int
    wheel_command_mps: np.ndarray
    wheel_speed_mps: np.ndarray
    slip: np.ndarray
    clearance_m: float
    contacts: int


#: Each field's shape in one row and its dtype (the dtypes a stack of records had).
COLUMNS: dict[str, tuple[tuple[int, ...], type]] = {
    "time_s": ((), np.float64),
    "pose": ((3,), np.float64),
    "pose_estimate": ((3,), np.float64),
    "reference": ((6,), np.float64),
    "error": ((3,), np.float64),
    "mode": ((), np.int64),
    "wheel_command_mps": ((2,), np.float64),
    "wheel_speed_mps": ((2,), np.float64),
    "slip": ((2,), np.float64),
    "clearance_m": ((), np.float64),
    "contacts": ((), np.int64),
}
assert tuple(COLUMNS) == tuple(f.name for f in dataclasses.fields(StepRecord))


class StepRecords(Sequence[StepRecord]):
    """The rows recorded so far, one per control period.

    Args:
        capacity: Rows allocated at first (more are added by doubling as needed), >= 1.
    """

    def __init__(self, capacity: int = 256) -> None:
        capacity = max(1, int(capacity))
        self._n = 0
        self._columns = {
            name: np.zeros((capacity, *shape), dtype=dtype)
            for name, (shape, dtype) in COLUMNS.items()
        }

    def __len__(self) -> int:
        return self._n

    def _grow(self) -> None:
        for name, column in self._columns.items():
            grown = np.zeros((2 * len(column), *column.shape[1:]), dtype=column.dtype)
            grown[: self._n] = column[: self._n]
            self._columns[name] = grown

    def append(
        self,
        time_s: float,
        pose,
        pose_estimate,
        reference,
        error,
        mode: int,
        wheel_command_mps,
        wheel_speed_mps,
        slip,
        clearance_m: float,
        contacts: int,
    ) -> None:
        """Records one control period (the arguments are :class:`StepRecord`'s fields)."""
        i = self._n
        c = self._columns
        if i == len(c["time_s"]):
            self._grow()
        c["time_s"][i] = time_s
        c["pose"][i] = pose
        c["pose_estimate"][i] = pose_estimate
        c["reference"][i] = reference
        c["error"][i] = error
        c["mode"][i] = mode
        c["wheel_command_mps"][i] = wheel_command_mps
        c["wheel_speed_mps"][i] = wheel_speed_mps
        c["slip"][i] = slip
        c["clearance_m"][i] = clearance_m
        c["contacts"][i] = contacts
        self._n = i + 1

    def _row(self, i: int) -> StepRecord:
        values = {}
        for name, column in self._columns.items():
            value = column[i]
            values[name] = value.copy() if value.ndim else value.item()
        return StepRecord(**values)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self._row(i) for i in range(*index.indices(self._n))]
        i = index.__index__()
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(f"record index {index} out of range ({self._n} records)")
        return self._row(i)

    def __iter__(self) -> Iterator[StepRecord]:
        return (self._row(i) for i in range(self._n))

    def series(self) -> dict[str, np.ndarray]:
        """Each field's column over the rows recorded (copies), keyed by field name."""
        return {name: column[: self._n].copy() for name, column in self._columns.items()}
