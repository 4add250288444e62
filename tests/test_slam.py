"""agents.slam.PoseTracker: a short drive through the house with noisy odometry stays accurate.

The world (World, Lidar, Odometry) simulates; the scripted drive steers on the true pose (it is the
test's recorder), the tracker only gets odometry poses and scans. Every tracker here is the robots' own
configuration (``SlamConfig()``) unless a test says which field it changes and why.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from agents.mapping import LogOddsGrid
from agents.slam import PoseTracker, SlamConfig, compose, relative
from mapcore.grid import OCCUPIED
from mapcore.poses import wrap_angle
from world.odometry import OdometryNoise
from world.scenario import load_scenario
from world.sim import World

from bench.common import room_scan  # the square room's exact ranges

ROOM_HALF = 2.02  # the square room's walls at x, y = +-ROOM_HALF, off the cell boundaries
NOISY = OdometryNoise(alpha_trans=0.1, alpha_rot=0.1, drift_rad_per_m=0.03, slip_prob_per_m=0.3,
                     slip_max_m=0.3, slip_max_deg=10.0)
# World waypoints in the house living area, from the start near the source (-3.0, 0.375).
ROUTE = [(-3.0, 1.2), (-3.0, 3.4), (-4.2, 4.2), (-2.0, 4.4), (-1.2, 2.6), (-3.0, 1.2)]


def drive(seed=4, noise=NOISY, mask=False):
    scn = dataclasses.replace(load_scenario("house", robots=1, seed=seed), odometry=noise)
    world = World(scn, seed=seed)
    start = world.robots[1].pose
    tracker = PoseTracker(LogOddsGrid())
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
    # the scans stop going into the map while the map still explains them (never, with an infinite
    # hold_after_m).
    from world.lidar import Lidar
    lidar = Lidar([(-10.0, -0.6, 10.0, -0.6), (10.0, 0.6, -10.0, 0.6)])
    rng = np.random.default_rng(2)

    def run(hold):
        tr = PoseTracker(LogOddsGrid(size_m=24.0), SlamConfig(hold_after_m=hold))
        for k in range(60):
            pose = (0.025 * k, 0.0, 0.0)
            tr.update(pose, lidar.scan(pose, rng=rng))
        return tr

    held, plain = run(SlamConfig().hold_after_m), run(math.inf)
    assert held.stats.get("partial", 0) > 50
    assert held.stats.get("held", 0) > 10 and "held" not in plain.stats
    assert held.inserts < plain.inserts


def test_a_refused_jump_is_counted_and_waits_before_it_is_mapped(monkeypatch):
    """A correction the map does not support (scanmatch.jump_support) keeps the prior along it, and the
    scan is not inserted, for up to max_skipped_inserts (3) scans in a row, as after a low score."""
    import agents.slam as slam
    real = slam.scanmatch.match

    def refusing(*args, **kwargs):
        res = real(*args, **kwargs)
        res.jump_refused = True
        return res

    path = [(-1.0 + 0.05 * k, 0.3, 0.0) for k in range(41)]

    def run():
        tracker = PoseTracker(LogOddsGrid())
        for p in path:
            tracker.update(relative(path[0], p), room_scan(p, ROOM_HALF))
        return tracker

    plain = run()
    monkeypatch.setattr(slam.scanmatch, "match", refusing)
    refused = run()
    assert refused.stats["jump_refused"] == 40 and "jump_refused" not in plain.stats
    # Every scan 5 cm on: the plain tracker inserts every second or third one; the refusing one waits
    # three scans before each insertion, but still maps (it does not stay blind in new space).
    assert plain.inserts >= 12
    assert 2 <= refused.inserts - 1 <= 0.6 * (plain.inserts - 1)


def test_the_robot_runs_the_default_configuration():
    """``SlamConfig()`` is what a robot builds from a scenario's defaults, and the robot sets only what the
    scenario says (the lidar's range, teammate fixes), so tests of ``PoseTracker(grid)`` test the product."""
    import agents.robot
    from protocol.codec import decode, encode
    from protocol.messages import RobotConfig
    from world.__main__ import robot_config
    from world.scenario import load_scenario
    from world.sim import World

    for name in ("house", "office"):
        sc = load_scenario(name, robots=2)
        cfg = decode(encode(robot_config(sc, World(sc, 1), 1)), RobotConfig)  # as the robot receives it
        assert agents.robot.Robot(cfg).tracker.config == SlamConfig()
    sc = load_scenario("house", robots=2)
    sc = dataclasses.replace(sc, lidar=dataclasses.replace(sc.lidar, range_max=5.0),
                             slam=dataclasses.replace(sc.slam, teammate_fixes=False))
    cfg = decode(encode(robot_config(sc, World(sc, 1), 1)), RobotConfig)
    robot = agents.robot.Robot(cfg)
    assert robot.tracker.config == SlamConfig(range_max=5.0, mate_fix=False)
    assert robot.teammate_fixes is False


def test_the_tracker_keeps_only_its_latest_timings_and_they_survive_a_save():
    # A robot's process may run for days: its per-call timings are bounded, saved and restored as such.
    import pickle

    import pytest

    from agents.slam import TIMES_KEPT
    tracker = PoseTracker(LogOddsGrid())
    for k in range(TIMES_KEPT + 10):
        tracker.times["match_ms"].append(float(k))
    assert len(tracker.times["match_ms"]) == TIMES_KEPT and tracker.times["match_ms"][0] == 10.0
    back = pickle.loads(pickle.dumps(tracker))
    back.times["match_ms"].append(-1.0)
    assert len(back.times["match_ms"]) == TIMES_KEPT and back.times["match_ms"][-1] == -1.0
    assert back.stats["match_mean_ms"] == pytest.approx(sum(back.times["match_ms"]) / TIMES_KEPT)


def test_a_saved_tracker_restores_its_sub_cell_hits_exactly_and_saves_only_the_hit_cells():
    import pickle

    from mapcore.grid import crop_box

    tracker = PoseTracker(LogOddsGrid())
    pose = (0.0, 0.0, 0.0)
    for k in range(6):
        odom = (0.05 * k, 0.0, 0.0)
        pose = tracker.update(odom, room_scan(odom, 3.0))
    assert tracker._hits[2].sum() > 0
    blob = pickle.dumps(tracker)
    back = pickle.loads(blob)
    assert np.array_equal(back._hits, tracker._hits) and back.pose == tracker.pose
    # the dense window it replaced, for scale: the room's walls are a small part of it
    dense = len(pickle.dumps(crop_box(tracker._hits, tracker.grid._touched)))
    assert len(pickle.dumps(back.__getstate__()["_hits"])) * 4 < dense
    # a snapshot from before (the dense window) still loads
    old = tracker.__getstate__()
    old["_hits"] = crop_box(tracker._hits, tracker.grid._touched)
    again = PoseTracker.__new__(PoseTracker)
    again.__setstate__(old)
    assert np.array_equal(again._hits, tracker._hits)
