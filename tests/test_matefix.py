"""agents.matefix: a teammate's disc measured in the scan, and the position fix along a corridor."""
from __future__ import annotations

import math

import numpy as np
import pytest

from agents.matefix import MateFixParams, fit_disc, fix_along, fix_tracked
from world.lidar import Lidar

CORRIDOR = [(-10.0, -0.8, 10.0, -0.8), (10.0, 0.8, -10.0, 0.8)]


def disc_points(pose, mate, radius=0.2, seed=0):
    """Body-frame end points of the beams of a scan at ``pose`` that hit the teammate's disc."""
    lidar = Lidar(CORRIDOR)
    r = lidar.scan(pose, others=[(*mate, radius)], rng=np.random.default_rng(seed)).astype(np.float64)
    bare = lidar.scan(pose).astype(np.float64)
    on = np.isfinite(r) & ~(np.abs(np.nan_to_num(bare, posinf=1e9) - r) < 0.05)  # beams the disc stopped short
    a = np.arange(len(r))[on] * (2 * math.pi / len(r))
    return np.column_stack([r[on] * np.cos(a), r[on] * np.sin(a)])


@pytest.mark.parametrize("mate, heading", [((2.0, 0.1), 0.0), ((-1.5, -0.3), 0.7), ((3.0, 0.4), -2.0)])
def test_fit_disc_recovers_a_teammates_centre_from_its_visible_arc(mate, heading):
    pose = (0.3, 0.0, heading)
    pts = disc_points(pose, mate)
    assert len(pts) >= 6
    centre, rms = fit_disc(pts, 0.2)
    c, s = math.cos(heading), math.sin(heading)
    dx, dy = mate[0] - pose[0], mate[1] - pose[1]
    truth = (c * dx + s * dy, -s * dx + c * dy)
    assert math.hypot(centre[0] - truth[0], centre[1] - truth[1]) < 0.01
    assert rms < 0.015
    # A straight wall is not a disc: its fit is poor or refused.
    wall = np.column_stack([np.full(10, 1.0), np.linspace(-0.2, 0.2, 10)])
    fit = fit_disc(wall, 0.2)
    assert fit is None or fit[1] > 0.015


def test_fix_along_moves_only_along_the_weak_direction_and_weighs_the_travel():
    # The robot believes it is at x = 1.00 after 4 m of corridor; it is at 1.10. A still teammate whose
    # beacon says (3.0, 0.0) is seen 1.9 m ahead: the robot must be at 1.10 along the corridor.
    pose = (1.00, 0.02, 0.0)
    centre = (1.90, -0.02)
    fixed, gain = fix_along(pose, (1.0, 0.0), 4.0, (3.0, 0.0), centre, 0.0)
    # variances: the robot (1.5 cm)^2 per m x 4 m, the teammate (5 cm)^2 + the fit (1 cm)^2
    assert gain == pytest.approx(0.0009 / (0.0009 + 0.0026))
    assert fixed[0] == pytest.approx(1.00 + gain * 0.10)
    assert fixed[1] == pose[1] and fixed[2] == pose[2]  # across the corridor the matcher's value stays
    # A teammate that itself drove far unconstrained counts for less.
    _, weak = fix_along(pose, (1.0, 0.0), 4.0, (3.0, 0.0), centre, 6.0)
    assert weak < gain


def test_fix_along_refuses_outliers_and_waits_for_drift():
    p = MateFixParams()
    pose = (1.0, 0.0, 0.0)
    assert fix_along(pose, (1.0, 0.0), 4.0, (3.5, 0.0), (1.9, 0.0), 0.0, p) is None  # 0.6 m: not this mate
    assert fix_along(pose, (1.0, 0.0), 0.1, (3.0, 0.0), (1.9, 0.0), 0.0, p) is None  # nothing to fix yet


def _sightings(errors, mate_bias, p, mate_moves=None, u=(1.0, 0.0)):
    """A robot drives a corridor along +x past a still teammate truly at x = 3.0 whose beacon is off by
    ``mate_bias``; ``errors[k]`` is the robot's own odometry error added before sighting k (a random
    walk, 4 cm of travel per scan). Returns the robot's final error and the track."""
    est_err, travel, track = 0.0, 1.0, None
    true_x = 0.0
    mate_true = 3.0
    for k, e in enumerate(errors):
        true_x += 0.04
        travel += 0.04
        est_err += e
        if mate_moves and k in mate_moves:
            mate_true += mate_moves[k]
        pose = (true_x + est_err, 0.0, 0.0)
        centre = (mate_true - true_x, 0.0)
        uu = u if k % 2 == 0 else (-u[0], -u[1])  # the weak eigenvector's sign flips between scans
        new, gain, track = fix_tracked(track, pose, uu, travel, (mate_true + mate_bias, 0.0), centre, 0.0, p)
        if new is not None:
            est_err = new[0] - true_x
            travel *= 1.0 - gain
    return est_err, track


def test_fix_tracked_first_sighting_is_fix_along():
    p = MateFixParams(tracked=True)
    pose, centre = (1.00, 0.02, 0.0), (1.90, -0.02)
    fixed, gain, track = fix_tracked(None, pose, (1.0, 0.0), 4.0, (3.0, 0.0), centre, 0.0, p)
    ref, ref_gain = fix_along(pose, (1.0, 0.0), 4.0, (3.0, 0.0), centre, 0.0, p)
    assert fixed == pytest.approx(ref) and gain == pytest.approx(ref_gain)
    # the teammate's share of the innovation: its variance (5 cm)^2 of the total (0.0035 m^2)
    assert track.b == pytest.approx(0.10 * 0.0025 / 0.0035)


def test_fix_tracked_is_not_pulled_onto_a_displaced_teammate():
    # The teammate's beacon is 10 cm off (it re-localised onto its own displaced map); the robot is right.
    # Fusing every sighting as new evidence walks the robot onto the teammate's error; the track does not.
    p = MateFixParams(tracked=True)
    err, track = _sightings([0.0] * 40, -0.10, p)
    assert abs(err) < 0.015
    assert track.b == pytest.approx(-0.10, abs=0.02)
    est_err, travel = 0.0, 1.0
    pose_x = 0.0
    for k in range(40):
        pose_x += 0.04
        travel += 0.04
        r = fix_along((pose_x + est_err, 0.0, 0.0), (1.0, 0.0), travel, (2.9, 0.0), (3.0 - pose_x, 0.0), 0.0, p)
        if r is not None:
            est_err = r[0][0] - pose_x
            travel *= 1.0 - r[1]
    assert est_err < -0.04  # the untracked fix follows the teammate


def test_fix_tracked_holds_the_robot_to_a_still_teammate_while_its_odometry_walks():
    # A robot whose odometry loses 3 mm per scan for 40 scans (12 cm) next to a well-placed teammate.
    p = MateFixParams(tracked=True)
    err, _ = _sightings([-0.003] * 40, 0.0, p)
    assert abs(err) < 0.03  # without the teammate: -0.12 m


def test_fix_tracked_widens_a_teammate_that_moved():
    p = MateFixParams(tracked=True)
    _, still = _sightings([0.0] * 20, -0.05, p)
    _, moved = _sightings([0.0] * 20, -0.05, p, mate_moves={19: 0.5})
    assert moved.P[1, 1] > 1.2 * still.P[1, 1]  # what the robot knew of its error is worth less
