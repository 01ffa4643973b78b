"""Rangefinder noise and dropout: invariants, the order of the random draws, validation."""

from __future__ import annotations

import numpy as np
import pytest

from khepera_mj.sensor_noise import RangeNoise, corrupt_ranges

IR = np.array([0.001, 0.05, np.inf, 0.2, np.inf, 0.1, 0.0, 0.24])
US = np.array([0.0, 0.5, np.inf, 1.2, 0.3])  # 0.0 is "object near"


def test_no_noise_draws_nothing_and_returns_the_readings():
    random_state = np.random.RandomState(0)
    before = random_state.get_state()[1].copy()
    ir, us = corrupt_ranges(IR, US, RangeNoise(), random_state)
    np.testing.assert_array_equal(ir, IR)
    np.testing.assert_array_equal(us, US)
    np.testing.assert_array_equal(random_state.get_state()[1], before)


def test_noise_keeps_the_sensor_conventions():
    random_state = np.random.RandomState(1)
    noise = RangeNoise(ir_noise_m=0.05, us_noise_m=0.05)
    for _ in range(50):
        ir, us = corrupt_ranges(IR, US, noise, random_state)
        assert (ir >= 0.0).all()  # pushed below the rim, IR reads 0
        assert np.isinf(ir[[2, 4]]).all() and np.isinf(us[2])  # no echo stays no echo
        assert us[0] == 0.0  # "object near" stays as the driver reports it
        assert np.isfinite(ir[[0, 1, 3, 5, 6, 7]]).all() and np.isfinite(us[[1, 3, 4]]).all()
    assert not np.array_equal(ir, IR) and not np.array_equal(us, US)


def test_full_dropout_loses_every_reading():
    ir, us = corrupt_ranges(IR, US, RangeNoise(dropout=1.0), np.random.RandomState(2))
    assert np.isinf(ir).all() and np.isinf(us).all()


def test_the_draws_come_in_a_fixed_order():
    noise = RangeNoise(ir_noise_m=0.01, us_noise_m=0.02, dropout=0.3)
    ir, us = corrupt_ranges(IR, US, noise, np.random.RandomState(3))
    draws = np.random.RandomState(3)
    ir_noise = draws.normal(0.0, 0.01, 8)
    us_noise = draws.normal(0.0, 0.02, 5)
    ir_lost = draws.uniform(size=8) < 0.3
    us_lost = draws.uniform(size=5) < 0.3
    expected_ir = np.where(ir_lost, np.inf, np.maximum(IR + ir_noise, 0.0))
    expected_us = np.where(us_lost, np.inf, np.where(US > 0, US + us_noise, US))
    np.testing.assert_array_equal(ir, expected_ir)
    np.testing.assert_array_equal(us, expected_us)


def test_a_generator_works_as_the_random_state():
    noise = RangeNoise(ir_noise_m=0.01, dropout=0.1)
    first = corrupt_ranges(IR, US, noise, np.random.default_rng(4))
    second = corrupt_ranges(IR, US, noise, np.random.default_rng(4))
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ir_noise_m": -0.01}, "ir_noise_m"),
        ({"us_noise_m": float("nan")}, "us_noise_m"),
        ({"dropout": 1.5}, "dropout"),
        ({"dropout": True}, "dropout"),
        ({"ir_noise_m": "0.1"}, "ir_noise_m"),
    ],
)
def test_bad_noise_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RangeNoise(**kwargs)
