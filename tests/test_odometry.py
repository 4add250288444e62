import math

import numpy as np
import pytest

import dataclasses

from mapcore.poses import compose, relative, wrap_angle
from world.odometry import NO_NOISE, Odometry, OdometryNoise


def only(**levels) -> OdometryNoise:
    """Perfect odometry but for ``levels``."""
    return dataclasses.replace(NO_NOISE, **levels)


def random_walk(start, n, seed):
    """True world poses of a robot driving random (v, w) commands from ``start``."""
    rng = np.random.default_rng(seed)
    poses = [tuple(start)]
    for _ in range(n):
        x, y, th = poses[-1]
        v, w = rng.uniform(-0.1, 0.26), rng.uniform(-1.8, 1.8)
        th2 = th + w * 0.1
        poses.append((x + v * 0.1 * math.cos(th), y + v * 0.1 * math.sin(th), wrap_angle(th2)))
    return poses


def run(odo, poses):
    out = [odo.pose]
    for a, b in zip(poses[:-1], poses[1:]):
        out.append(odo.update(a, b))
    return np.array(out)


def test_pose_algebra():
    a, b = (1.0, -2.0, 2.5), (0.3, 0.7, -3.0)
    c = compose(a, b)
    assert relative(a, c) == pytest.approx(b)
    assert compose(a, relative(a, b)) == pytest.approx(b)
    assert wrap_angle(math.pi) == pytest.approx(math.pi) and wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(7.0) == pytest.approx(7.0 - 2 * math.pi)


def test_zero_noise_is_true_pose_in_start_frame():
    start = (2.0, -1.0, 2.8)
    poses = random_walk(start, 1000, seed=1)
    odo = Odometry(NO_NOISE, seed=5, start=start)
    assert odo.pose == (0.0, 0.0, 0.0)
    got = run(odo, poses)
    want = np.array([relative(start, p) for p in poses])
    want_ideal = np.array([odo.ideal(p) for p in poses])
    np.testing.assert_allclose(want, want_ideal)
    np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-9)
    d = np.abs(np.vectorize(wrap_angle)(got[:, 2] - want[:, 2]))
    assert d.max() < 1e-9
    assert np.all(got[:, 2] > -math.pi) and np.all(got[:, 2] <= math.pi)


def test_seeded_and_noisy():
    noise = only(alpha_trans=0.05, alpha_rot=0.05)
    poses = random_walk((0, 0, 0), 300, seed=2)
    a = run(Odometry(noise, seed=3), poses)
    b = run(Odometry(noise, seed=3), poses)
    c = run(Odometry(noise, seed=4), poses)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3
    truth = np.array(poses)
    err = np.hypot(*(a[:, :2] - truth[:, :2]).T)
    assert 1e-3 < err[-1] < 1.0


def test_no_motion_no_error():
    odo = Odometry(only(alpha_trans=0.5, alpha_rot=0.5, drift_rad_per_m=1.0, slip_prob_per_m=10,
                                 slip_max_m=1, slip_max_deg=90), seed=0)
    for _ in range(50):
        assert odo.update((1, 1, 1), (1, 1, 1)) == (0.0, 0.0, 0.0)


def test_translation_noise_scales_with_distance():
    noise = only(alpha_trans=0.1)
    errs = []
    for seed in range(400):
        odo = Odometry(noise, seed=seed)
        x, y, th = odo.update((0, 0, 0), (1.0, 0, 0))
        errs.append((x - 1.0, y, th))
    e = np.array(errs)
    assert e[:, 0].std() == pytest.approx(0.1, rel=0.2)
    assert e[:, 1].std() == pytest.approx(0.1, rel=0.2)
    assert np.all(e[:, 2] == 0.0)       # no rotation, no rotation noise


def test_rotation_noise_and_drift():
    rot = []
    for seed in range(400):
        rot.append(Odometry(only(alpha_rot=0.1), seed=seed).update((0, 0, 0), (0, 0, 1.0))[2])
    assert np.std(rot) == pytest.approx(0.1, rel=0.2)
    # Drift: a systematic heading bias per metre, no randomness.
    odo = Odometry(only(drift_rad_per_m=0.05), seed=0)
    for i in range(10):
        odo.update((0.1 * i, 0, 0), (0.1 * (i + 1), 0, 0))
    assert odo.pose[2] == pytest.approx(0.05, abs=1e-12)
    assert odo.pose[1] > 0                # it curved left as the heading drifted


def test_slips_are_bounded_and_counted():
    noise = only(slip_prob_per_m=1.0, slip_max_m=0.3, slip_max_deg=12)
    errs = []
    for seed in range(200):
        odo = Odometry(noise, seed=seed)
        x, y, th = odo.update((5, 5, 0), (6, 5, 0))      # 1 m: a slip is certain
        assert odo.slips == 1
        errs.append((math.hypot(x - 1, y), abs(th)))
    e = np.array(errs)
    assert e[:, 0].max() <= 0.3 + 1e-12 and e[:, 1].max() <= math.radians(12) + 1e-12
    assert e[:, 0].max() > 0.2 and e[:, 1].max() > math.radians(9)
    rare = Odometry(only(slip_prob_per_m=0.01, slip_max_m=0.3), seed=1)
    run(rare, random_walk((0, 0, 0), 500, seed=8))
    assert rare.slips <= 3
