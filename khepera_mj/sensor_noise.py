"""Rangefinder noise and dropout: what a scenario's ``[disturbances]`` do to the readings.

The robot's readings (:meth:`~khepera_mj.robot.KheperaIV.read_ir`,
:meth:`~khepera_mj.robot.KheperaIV.read_ultrasonic`) are noise-free; :func:`corrupt_ranges`
turns one control period's readings into what the navigator senses. IR and ultrasonic are
corrupted together, in one fixed order of random draws (IR noise, ultrasonic noise, IR dropout,
ultrasonic dropout), so a seed gives the same readings whatever else reads the robot's sensors.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class RangeNoise:
    """How the rangefinders' readings are corrupted.

    Attributes:
        ir_noise_m: Standard deviation of Gaussian noise on every IR reading (m), >= 0; an
            IR reading pushed below 0 reads 0, and "no echo" (``inf``) stays ``inf``.
        us_noise_m: Standard deviation of Gaussian noise on every ultrasonic reading that saw
            an object beyond the near limit (m), >= 0; the "object near" reading (0) and "no
            echo" stay as they are.
        dropout: Probability (0 to 1) that a reading is lost: it reads "no echo" (``inf``).
    """

    ir_noise_m: float = 0.0
    us_noise_m: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        for name in ("ir_noise_m", "us_noise_m", "dropout"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{name}: expected a number, got {value!r}")
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
        if self.dropout > 1.0:
            raise ValueError(f"dropout: expected a probability in [0, 1], got {self.dropout!r}")

    @property
    def active(self) -> bool:
        """True when any reading can change (otherwise no random number is drawn)."""
        return self.ir_noise_m > 0 or self.us_noise_m > 0 or self.dropout > 0


def corrupt_ranges(
    ir_m: np.ndarray, us_m: np.ndarray, noise: RangeNoise, random_state
) -> tuple[np.ndarray, np.ndarray]:
    """One period's IR and ultrasonic readings with ``noise`` applied.

    Args:
        ir_m: IR distances from the rim (m), ``inf`` for no echo.
        us_m: Ultrasonic distances from the rim (m), ``inf`` for no echo, 0 for "object near".
        noise: What to apply.
        random_state: A ``numpy.random.RandomState`` or ``numpy.random.Generator`` (the
            environment's); draws, in this order, the IR noise, the ultrasonic noise, the IR
            dropout and the ultrasonic dropout, each only where that disturbance is on.

    Returns:
        ``(ir_m, us_m)``, new arrays (the inputs unchanged when ``noise`` is not active).
    """
    ir, us = ir_m, us_m
    if not noise.active:
        return ir, us
    if noise.ir_noise_m:
        ir = ir + random_state.normal(0.0, noise.ir_noise_m, ir.shape)
    us_hit = us > 0
    if noise.us_noise_m:
        us = np.where(us_hit, us + random_state.normal(0.0, noise.us_noise_m, us.shape), us)
    ir = np.where(ir < 0, 0.0, ir)
    if noise.dropout > 0:
        ir = np.where(random_state.uniform(size=ir.shape) < noise.dropout, np.inf, ir)
        us = np.where(random_state.uniform(size=us.shape) < noise.dropout, np.inf, us)
    return ir, us
