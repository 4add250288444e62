"""agents.matefix: a teammate's disc measured in the scan, and the position fix along a corridor."""
from __future__ import annotations

import math

import numpy as np
import pytest

from agents.matefix import MateFixParams, fit_disc, fix_along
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
