"""agents.odomcal.HeadingDrift: the odometry's systematic heading drift from matched steps."""
from __future__ import annotations

import math

import numpy as np
import pytest

from agents.odomcal import HeadingDrift


def steps(rng, n, drift, turn_std=0.0, noise_frac=0.1, dist=0.05):
    """n steps of ``dist`` m: the body turns ``turn`` (matched exactly), the wheels turn it plus the
    drift plus noise proportional to the turn."""
    for _ in range(n):
        turn = rng.normal(0.0, turn_std) if turn_std else 0.0
        odom = turn + drift * dist + noise_frac * abs(turn) * rng.normal() + rng.normal(0.0, math.radians(0.05))
        yield dist, odom, turn


def test_straight_driving_gives_the_drift():
    rng = np.random.default_rng(1)
    hd = HeadingDrift()
    for s in steps(rng, 100, 0.015):  # 5 m
        assert hd.add(*s)
    assert hd.rate == pytest.approx(0.015, abs=0.0015)


def test_turning_steps_count_less_than_straight_ones():
    # Turning scrubs the wheels: 10 % of every turn is noise, far more than 0.015 rad/m over 5 cm.
    rng = np.random.default_rng(2)
    weighted, plain = HeadingDrift(), HeadingDrift(rot_frac=0.0)
    for s in list(steps(rng, 60, 0.015)) + list(steps(rng, 60, 0.015, turn_std=0.3)):
        weighted.add(*s)
        plain.add(*s)
    assert abs(weighted.rate - 0.015) < 0.005
    assert abs(weighted.rate - 0.015) < abs(plain.rate - 0.015)


def test_nothing_is_corrected_before_enough_travel_and_slips_are_ignored():
    hd = HeadingDrift(min_m=2.0)
    for _ in range(30):  # 1.5 m
        hd.add(0.05, 0.05 * 0.02, 0.0)
    assert hd.rate == 0.0 and hd.correct((0.05, 0.0, 0.1)) == (0.05, 0.0, 0.1)
    assert not hd.add(0.05, math.radians(8.0), 0.0)  # a slip's jump is not drift
    assert not hd.add(0.0, 0.01, 0.0)                # turning in place: no distance
    for _ in range(20):
        hd.add(0.05, 0.05 * 0.02, 0.0)
    assert hd.rate == pytest.approx(0.02)
    dx, dy, dth = hd.correct((0.3, 0.4, 0.1))
    assert (dx, dy) == (0.3, 0.4) and dth == pytest.approx(0.1 - 0.02 * 0.5)


def test_the_estimate_is_clipped_and_bad_settings_are_refused():
    hd = HeadingDrift(min_m=0.1, max_rate=0.05)
    for _ in range(10):
        hd.add(0.05, math.radians(2.0), 0.0)  # 0.7 rad/m: beyond the clip
    assert hd.rate == 0.05
    with pytest.raises(ValueError):
        HeadingDrift(min_m=0.0)
