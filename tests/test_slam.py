"""agents.slam.PoseTracker: a short drive through the house with noisy odometry stays accurate.

The world (World, Lidar, Odometry) simulates; the scripted drive steers on the true pose (it is the
test's recorder), the tracker only gets odometry poses and scans.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from agents.mapping import LogOddsGrid
from agents.slam import PoseTracker, compose, relative
from mapcore.grid import OCCUPIED
from mapcore.poses import wrap_angle
from world.odometry import OdometryNoise
from world.scenario import load_scenario
from world.sim import World

from test_mapping import room_scan  # the square room's exact ranges

NOISY = OdometryNoise(alpha_trans=0.1, alpha_rot=0.1, drift_rad_per_m=0.03, slip_prob_per_m=0.3,
                     slip_max_m=0.3, slip_max_deg=10.0)
# World waypoints in the house living area, from the start near the source (-3.0, 0.375).
ROUTE = [(-3.0, 1.2), (-3.0, 3.4), (-4.2, 4.2), (-2.0, 4.4), (-1.2, 2.6), (-3.0, 1.2)]


def drive(seed=4, noise=NOISY, mask=False, **tracker_kw):
    scn = dataclasses.replace(load_scenario("house", robots=1, seed=seed), odometry=noise)
    world = World(scn, seed=seed)
    start = world.robots[1].pose
    tracker = PoseTracker(LogOddsGrid(), **tracker_kw)
    k, errs, odo_errs = 0, [], []
    while world.t < 200.0 and k < len(ROUTE):
        odom, scan = world.sense(1)
        pose = world.robots[1].pose
        if scan is not None:
            if mask:
                scan = scan.copy()
                scan[100:140] = np.nan  # as the robot masks a teammate
            est = tracker.update(odom, scan)
            truth = relative(start, pose)
            errs.append((math.hypot(est[0] - truth[0], est[1] - truth[1]), abs(wrap_angle(est[2] - truth[2]))))
            odo_errs.append(math.hypot(odom[0] - truth[0], odom[1] - truth[1]))
        gx, gy = ROUTE[k]
        if math.hypot(gx - pose[0], gy - pose[1]) < 0.15:
            k += 1
            continue
        e = wrap_angle(math.atan2(gy - pose[1], gx - pose[0]) - pose[2])
        world.step({1: (0.22 * max(0.0, math.cos(e)) ** 4, max(-1.5, min(1.5, 2.5 * e)))})
    return tracker, np.array(errs), np.array(odo_errs), world.odometry[1].slips


def test_tracker_follows_a_noisy_drive():
    tracker, errs, odo, slips = drive()
    assert slips >= 1  # the drive includes at least one wheel slip
    assert len(errs) > 150
    rmse = math.sqrt(np.mean(errs[:, 0] ** 2))
    assert rmse < 0.05 and errs[:, 0].max() < 0.12, (rmse, errs[:, 0].max())
    assert math.degrees(errs[:, 1].max()) < 2.0
    assert math.sqrt(np.mean(odo ** 2)) > 5 * rmse
    st = tracker.stats
    assert st["init"] == 1 and st["accepted"] > 0.8 * len(errs)
    # Inserted only after motion: far fewer insertions than scans.
    assert 10 < st["inserts"] < 0.7 * len(errs)


def test_odometry_calibration_learns_the_heading_drift_from_matches():
    # NOISY's wheels turn 0.03 rad per metre that the body does not; the tracker sees only odometry and
    # scans, and its fully matched steps measure that drift.
    tracker, errs, _, _ = drive(odom_calibration=True)
    hd = tracker.heading_drift
    assert hd.travel_m > 2.0 and hd.steps > 50
    assert abs(hd.rate - NOISY.drift_rad_per_m) < 0.01, hd.rate
    assert math.sqrt(np.mean(errs[:, 0] ** 2)) < 0.05


def test_creep_test_and_facing_keep_the_noisy_drive_tracked():
    # The two session-8 options (off by default) on the same noisy drive: the creep test judges slides of
    # small steps from the pose dead-reckoned 5 scans back, the facing test pairs beams only with faces
    # they can reach. Neither may lose a drive the default tracks.
    tracker, errs, _, _ = drive(creep_window=5, facing=True)
    assert math.sqrt(np.mean(errs[:, 0] ** 2)) < 0.05 and errs[:, 0].max() < 0.12
    assert tracker.stats["accepted"] > 0.8 * len(errs)
    # The anchor is the dead reckoning from the estimate five scans back: that estimate, then the four
    # steps after it and this scan's (each 4 cm straight ahead along the heading, here +y).
    tracker._recent.clear()
    for i in range(5):
        tracker._recent.append(((1.0, 2.0 + 0.04 * i, math.pi / 2), (0.04, 0.0, 0.0)))
    anchor = tracker._creep_anchor((0.04, 0.0, 0.0))
    assert np.allclose(anchor, (1.0, 2.2, math.pi / 2))


def test_masked_beams_are_ignored():
    tracker, errs, _, _ = drive(mask=True)
    assert math.sqrt(np.mean(errs[:, 0] ** 2)) < 0.05
    assert (tracker.grid.to_grid() == OCCUPIED).sum() > 300


def test_first_scan_initialises_at_odometry_and_standing_still_does_not_insert():
    grid = LogOddsGrid(size_m=12.0)
    tr = PoseTracker(grid)
    # A 4 x 3 m box around the origin, walls off the cell boundaries (a wall on a boundary maps half a cell
    # off, which the matcher would then follow), as ranges from the origin.
    a = np.arange(360) * (2 * math.pi / 360)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        r = np.minimum(np.where(c != 0, np.abs(2.02 / c), np.inf), np.where(s != 0, np.abs(1.52 / s), np.inf))
    assert tr.update((0.0, 0.0, 0.0), r) == (0.0, 0.0, 0.0)
    assert tr.inserts == 1
    before = grid.logodds.copy()
    for _ in range(5):
        pose = tr.update((0.0, 0.0, 0.0), r)
    assert np.array_equal(grid.logodds, before)  # no motion, no insertion
    assert math.hypot(pose[0], pose[1]) < 0.01
    assert tr.stats["accepted"] == 5


def test_compose_relative_roundtrip():
    a, b = (1.0, -2.0, 0.7), (-0.3, 0.4, -2.9)
    c = compose(a, relative(a, b))
    assert np.allclose(c[:2], b[:2]) and abs(wrap_angle(c[2] - b[2])) < 1e-12


def test_map_is_held_along_an_unconstrained_corridor():
    # Driving straight down a featureless corridor: after hold_after_m without a fully constrained match
    # the scans stop going into the map while the map still explains them.
    from world.lidar import Lidar
    lidar = Lidar([(-10.0, -0.6, 10.0, -0.6), (10.0, 0.6, -10.0, 0.6)])
    rng = np.random.default_rng(2)

    def run(hold):
        tr = PoseTracker(LogOddsGrid(size_m=24.0), hold_after_m=hold)
        for k in range(60):
            pose = (0.025 * k, 0.0, 0.0)
            tr.update(pose, lidar.scan(pose, rng=rng))
        return tr

    held, plain = run(0.25), run(0.0)
    assert held.stats.get("partial", 0) > 50
    assert held.stats.get("held", 0) > 10 and "held" not in plain.stats
    assert held.inserts < plain.inserts


def test_write_protection_skips_explained_scans_and_freezes_the_grid():
    """known_skip: on the way back through a room it has mapped, the tracker does not insert the scans
    the map already explains; map_freeze sets the grid's write protection, match_freeze gives the matcher
    a write-protected grid of its own with the same insertions (docs/slam.md, "Measured and not taken")."""
    path = [(-1.0 + 0.05 * k, 0.3, 0.0) for k in range(41)]
    path += path[::-1]
    counts = {}
    for skip in (0.0, 0.9):
        grid = LogOddsGrid()
        tracker = PoseTracker(grid, known_skip=skip, map_freeze=2.0 if skip else 0.0)
        for p in path:
            est = tracker.update(relative(path[0], p), room_scan(p))
            assert math.hypot(est[0] - (p[0] - path[0][0]), est[1]) < 0.02
        counts[skip] = (tracker.inserts, tracker.stats.get("known_skipped", 0), grid.l_freeze)
    assert counts[0.0][1] == 0 and counts[0.0][2] is None
    assert counts[0.9][1] > 0 and counts[0.9][0] < counts[0.0][0] and counts[0.9][2] == 2.0
    grid = LogOddsGrid()
    tracker = PoseTracker(grid, match_freeze=2.0)
    for p in path:
        tracker.update(relative(path[0], p), room_scan(p))
    assert tracker.match_grid is not grid and tracker.match_grid.l_freeze == 2.0 and grid.l_freeze is None
    # Same insertions, different evidence: the robot's walls saturate at l_max, the matcher's mostly stop
    # once past 2 (a cell that several beams of one scan hit can still jump past it).
    assert np.array_equal(grid.to_grid() == OCCUPIED, tracker.match_grid.to_grid() == OCCUPIED)
    walls = grid.to_grid() == OCCUPIED
    assert np.mean(grid.logodds[walls] >= 3.99) > 2 * np.mean(tracker.match_grid.logodds[walls] >= 3.99)


def test_a_refused_jump_is_counted_and_waits_before_it_is_mapped(monkeypatch):
    """A correction the map does not support (scanmatch.jump_support) keeps the prior along it, and the
    scan is not inserted, for up to max_skipped_inserts scans in a row, as after a low score."""
    import agents.slam as slam
    real = slam.scanmatch.match

    def refusing(*args, **kwargs):
        res = real(*args, **kwargs)
        res.jump_refused = True
        return res

    path = [(-1.0 + 0.05 * k, 0.3, 0.0) for k in range(41)]

    def run():
        tracker = PoseTracker(LogOddsGrid(), max_skipped_inserts=3)
        for p in path:
            tracker.update(relative(path[0], p), room_scan(p))
        return tracker

    plain = run()
    monkeypatch.setattr(slam.scanmatch, "match", refusing)
    refused = run()
    assert refused.stats["jump_refused"] == 40 and "jump_refused" not in plain.stats
    # Every scan 5 cm on: the plain tracker inserts every second or third one; the refusing one waits
    # three scans before each insertion, but still maps (it does not stay blind in new space).
    assert plain.inserts >= 12
    assert 2 <= refused.inserts - 1 <= 0.6 * (plain.inserts - 1)


def test_back_propagation_redraws_what_came_after_the_reference():
    """backprop: a correction onto cells drawn long ago (in drift-prone travel) takes back the scans
    inserted since and redraws them moved by their share of the drift (docs/slam.md, "Measured and not taken")."""
    truth = [(-0.6 + 0.1 * k, 0.2, 0.0) for k in range(8)]
    drifted = [(p[0] + 0.01 * k, p[1], p[2]) for k, p in enumerate(truth)]  # 1 cm more per scan

    def fresh():
        tr = PoseTracker(LogOddsGrid(size_m=12.0, l_max=1e6), backprop=True, backprop_min_drift_m=0.5,
                         backprop_min_m=0.03)
        tr._pose = truth[0]
        tr._insert(room_scan(truth[0]))  # the reference, drawn at drift-prone travel 0
        return tr

    tr = fresh()
    for k in range(1, 8):
        tr._drift_m = 0.2 * k  # drift-prone travel when each was inserted
        tr._pose = drifted[k]
        tr._insert(room_scan(truth[k]))
    # Back at the reference with the estimate 7 cm off: the match moves it onto the reference's walls.
    pts = np.column_stack([np.cos(np.arange(360) * math.pi / 180), np.sin(np.arange(360) * math.pi / 180)])
    pts = pts * room_scan(truth[0])[:, None]
    tr._maybe_backpropagate(drifted[7], truth[7], pts[np.isfinite(pts[:, 0])])
    assert tr.stats["backprops"] == 1 and tr._drift_m == 0.0
    # Each scan had drifted by 1 cm per 0.2 m of drift-prone travel: the redraw puts every one at its
    # true pose, and the map is the map of the true poses.
    assert np.allclose([p[0] for p, _, _ in tr._excursion[1:]], [p[0] for p in truth[1:]], atol=1e-9)
    ref = fresh()
    for k in range(1, 8):
        ref._pose = truth[k]
        ref._insert(room_scan(truth[k]))
    assert np.allclose(tr.grid.logodds, ref.grid.logodds, atol=1e-4)
    assert np.allclose(tr._hits, ref._hits, atol=1e-4)
    # A correction onto cells drawn moments ago is a local one: nothing is redrawn.
    tr2 = fresh()
    tr2._drift_m = 0.3
    tr2._maybe_backpropagate(drifted[7], truth[7], pts[np.isfinite(pts[:, 0])])
    assert "backprops" not in tr2.stats
