"""agents.matefix: a teammate's disc measured in the scan, and the position fix along a corridor."""
from __future__ import annotations

import math

import numpy as np
import pytest

from agents.matefix import MateFixParams, fit_disc, fix_tracked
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


def test_fix_tracked_first_sighting_moves_only_along_the_weak_direction_and_weighs_the_travel():
    # The robot believes x = 1.00 after 4 m of corridor and is at 1.10. A still teammate whose beacon
    # says (3.0, 0.0) is seen 1.9 m ahead: the robot must be at 1.10 along the corridor.
    p = MateFixParams()
    pose, centre = (1.00, 0.02, 0.0), (1.90, -0.02)
    fixed, gain, track = fix_tracked(None, pose, (1.0, 0.0), 4.0, (3.0, 0.0), centre, 0.0, p)
    # along x: the robot (1.5 cm)^2 per m x 4 m + its localised floor (1 cm)^2, the teammate (5 cm)^2, the fit (1 cm)^2
    assert fixed[0] == pytest.approx(1.00 + 0.10 * 0.0010 / 0.0036)
    assert fixed[1] == pose[1] and fixed[2] == pose[2]  # only along the weak direction
    assert gain == pytest.approx(1.0 - (0.0010 - 0.0010 ** 2 / 0.0036) / 0.0010)
    assert track.b[0] == pytest.approx(0.10 * 0.0025 / 0.0036)  # the teammate's share of the innovation
    # A teammate that itself drove far unconstrained counts for less; one 0.6 m off is not this teammate;
    # before the robot has travelled unconstrained there is nothing to fix.
    _, weak, _ = fix_tracked(None, pose, (1.0, 0.0), 4.0, (3.0, 0.0), centre, 6.0, p)
    assert 0.0 < weak < gain
    assert fix_tracked(None, pose, (1.0, 0.0), 4.0, (3.5, 0.0), (1.9, 0.0), 0.0, p)[0] is None
    assert fix_tracked(None, pose, (1.0, 0.0), 0.1, (3.0, 0.0), (1.9, 0.0), 0.0, p)[0] is None


def test_fix_tracked_learns_a_teammates_error_while_localised_and_uses_it_in_the_corridor():
    # A teammate at (3, 0) beacons (2.92, 0): 8 cm off. Fully localised at x = 0 the robot measures that
    # (no weak direction: nothing is fixed). Then it drives 2 m along the corridor, its odometry losing
    # 6 cm, and sees the teammate again: it must come back to within 2 cm of the truth, where a fix that
    # trusts the beacon (and the untracked one, which starts afresh) would put it 8 cm off.
    p = MateFixParams()
    track = None
    for _ in range(10):
        pose, gain, track = fix_tracked(track, (0.0, 0.0, 0.0), None, 0.0, (2.92, 0.0), (3.0, 0.0), 0.0, p)
        assert pose is None
    assert track.b[0] == pytest.approx(-0.08, abs=0.01)
    true_x, est_err, travel = 2.0, -0.06, 2.0
    for _ in range(15):
        new, gain, track = fix_tracked(track, (true_x + est_err, 0.0, 0.0), (1.0, 0.0), travel, (2.92, 0.0),
                                       (3.0 - true_x, 0.0), 0.0, p)
        if new is not None:
            est_err = new[0] - true_x
            travel *= 1.0 - gain
    assert abs(est_err) < 0.02


def test_carried_forward_moves_a_driving_teammate_along_its_travel():
    from agents.yielding import Mate
    from agents.matefix import carried_forward, carried_var
    p = MateFixParams()
    m = Mate(2, 1.0, 1.0, True, [], speed=0.2, t_est=10.0, heading=math.pi / 2)
    c = carried_forward(m, 10.5)
    assert (c.x, c.y) == pytest.approx((1.0, 1.1))
    assert carried_var(m, 10.5, p) == pytest.approx((0.25 * 0.1) ** 2)
    still = Mate(2, 1.0, 1.0, False, [], speed=0.0, t_est=10.0)
    assert carried_var(still, 12.0, p) == 0.0 and (carried_forward(still, 12.0).x, carried_forward(still, 12.0).y) == (1.0, 1.0)


def test_fix_tracked_is_not_pulled_onto_a_displaced_teammate():
    # The teammate's beacon is 10 cm off (it re-localised onto its own displaced map); the robot is right.
    # Fusing every sighting as new evidence would walk the robot onto the teammate's error; the track does not.
    p = MateFixParams()
    err, track = _sightings([0.0] * 40, -0.10, p)
    assert abs(err) < 0.015
    assert track.b[0] == pytest.approx(-0.10, abs=0.02)


def test_fix_tracked_holds_the_robot_to_a_still_teammate_while_its_odometry_walks():
    # A robot whose odometry loses 3 mm per scan for 40 scans (12 cm) next to a well-placed teammate.
    p = MateFixParams()
    err, _ = _sightings([-0.003] * 40, 0.0, p)
    assert abs(err) < 0.03  # without the teammate: -0.12 m


def test_fix_tracked_widens_a_teammate_that_moved():
    p = MateFixParams()
    _, still = _sightings([0.0] * 20, -0.05, p)
    _, moved = _sightings([0.0] * 20, -0.05, p, mate_moves={19: 0.5})
    assert moved.P[2, 2] > 1.15 * still.P[2, 2]  # what the robot knew of its error is worth less


@pytest.mark.parametrize("text, on", [("", True), ("slam: {teammate_fixes: false}\n", False)])
def test_the_scenario_turns_teammate_fixes_on_and_off_in_every_robot(tmp_path, text, on):
    import agents.robot
    from protocol.codec import decode, encode
    from protocol.messages import RobotConfig
    from world.__main__ import robot_config
    from world.scenario import load_scenario
    from world.sim import World
    base = load_scenario("house", robots=2)
    path = tmp_path / "s.yaml"
    path.write_text(f"map: {base.map_file}\nsource: {list(base.source)}\nrobots: {{count: 2}}\n" + text)
    sc = load_scenario(str(path))
    world = World(sc, 1)
    cfg = decode(encode(robot_config(sc, world, 1)), RobotConfig)  # as the robot receives it
    assert cfg.teammate_fixes is on
    assert agents.robot.Robot(cfg).teammate_fixes is on


@pytest.mark.parametrize("flag, on", [([], True), (["--teammate-fixes", "off"], False), (["--teammate-fixes", "on"], True)])
def test_the_command_line_overrides_the_scenario_and_the_result_says_so(tmp_path, flag, on):
    import json

    from protocol.codec import decode, encode
    from protocol.messages import RobotConfig
    from world.__main__ import parse_args, robot_config, with_overrides
    from world.recorder import Recorder
    from world.scenario import load_scenario
    from world.sim import World
    args = parse_args(["--scenario", "house", "--robots", "2"] + flag)
    sc = with_overrides(load_scenario("house", robots=2), args)
    world = World(sc, 1)
    assert decode(encode(robot_config(sc, world, 2)), RobotConfig).teammate_fixes is on
    res = Recorder(sc, world, 1).result(1.0)
    assert json.loads(json.dumps(res))["settings"]["slam"] == {"teammate_fixes": on}
    assert res["settings"]["odometry"]["alpha_trans"] == sc.odometry.alpha_trans
