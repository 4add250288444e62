"""agents.phantom_filter: teammates seen but not heard are left out of the map; walls, corners and door
posts are kept."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from agents.mapping import LogOddsGrid
from agents.phantom_filter import PhantomParams, drop_phantoms, erase_seen_side, phantom_beams
from mapcore.grid import GridMeta
from world.lidar import Lidar

R = 0.2
DATA = Path(__file__).parent / "data" / "phantom_house_4r_3m_s1.npz"


def box(x0, y0, x1, y1):
    """The four faces of a solid rectangle."""
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


# A 1 m hallway (the house's) between two 0.15 m walls, 8 m long, closed at both ends.
HALLWAY = box(-4.0, 0.5, 4.0, 0.65) + box(-4.0, -0.65, 4.0, -0.5) + box(-4.15, -0.65, -4.0, 0.65) \
    + box(4.0, -0.65, 4.15, 0.65)


def scan(segments, pose, others=(), seed=0):
    return Lidar(segments).scan(pose, others=[(*o, R) for o in others], rng=np.random.default_rng(seed))


def on_disc(segments, pose, mate, seed=0):
    """Beams the teammate's disc stops short of the walls."""
    with_mate = scan(segments, pose, [mate], seed).astype(np.float64)
    bare = Lidar(segments).ranges(pose)
    return np.isfinite(with_mate) & ~(np.abs(np.nan_to_num(bare, posinf=1e9) - with_mate) < 0.05)


@pytest.mark.parametrize("pose, mate", [((-3.0, 0.0, 0.0), (-1.0, 0.05)), ((-3.0, 0.1, 0.3), (-0.5, -0.1)),
                                         ((1.0, -0.2, 2.5), (0.2, 0.2)), ((-2.0, 0.0, -1.0), (-1.4, 0.0))])
def test_a_teammate_in_a_hallway_is_dropped_and_nothing_else(pose, mate):
    s = scan(HALLWAY, pose, [mate])
    on = on_disc(HALLWAY, pose, mate)
    assert on.sum() >= 6
    drop = phantom_beams(s, pose, R)
    assert not (drop & ~on).any()  # no wall beam
    assert (drop & on).sum() >= on.sum() - 1  # the teammate's, at most a grazing edge beam left
    out, found = drop_phantoms(s, pose, R)
    assert len(found) == 1 and np.array_equal(np.isnan(out), drop)
    assert np.array_equal(out[~drop], s[~drop])
    # the disc's centre, in the body frame
    c, si = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = mate[0] - pose[0], mate[1] - pose[1]
    assert math.hypot(found[0][1][0] - (c * dx + si * dy), found[0][1][1] - (-si * dx + c * dy)) < 0.03


def test_two_teammates_side_by_side_in_view():
    pose = (-3.0, 0.0, 0.0)
    s = scan(HALLWAY, pose, [(-1.5, 0.25), (-0.2, -0.25)])
    drop = phantom_beams(s, pose, R)
    on = on_disc(HALLWAY, pose, (-1.5, 0.25)) | on_disc(HALLWAY, pose, (-0.2, -0.25))
    assert not (drop & ~on).any() and drop.sum() >= on.sum() - 2


# Structure that must stay: a room with a door in one wall, whose wall ends are door posts seen from
# every side, a free-standing wall stub, and an outer corner.
ROOM = (box(-3.0, -3.0, 3.0, -2.85) + box(-3.0, 2.85, 3.0, 3.0) + box(-3.0, -2.85, -2.85, 2.85)
        + box(2.85, -2.85, 3.0, -0.4) + box(2.85, 0.4, 3.0, 2.85)  # the door: a 0.8 m gap
        + box(-0.3, 1.0, 0.0, 1.15)  # a 0.3 m stub, as wide as a robot
        + box(-1.5, -1.5, -1.0, -1.0))  # a 0.5 m block: an outer corner seen diagonally


@pytest.mark.parametrize("pose", [(x, y, th) for x in (-2.0, -0.8, 0.6, 2.2) for y in (-2.2, -0.3, 0.5, 2.2)
                                  for th in (0.0, 2.0)])
def test_walls_corners_door_posts_and_a_stub_are_kept(pose):
    for seed in range(3):
        s = scan(ROOM, pose, seed=seed)
        assert not phantom_beams(s, pose, R).any(), (pose, seed)


def test_door_posts_seen_from_the_hallway_outside_are_kept():
    outside = ROOM + box(3.0, -2.0, 6.0, -1.85) + box(3.0, 1.85, 6.0, 2.0)
    for x in (3.4, 4.0, 5.0):
        for y in (-1.2, 0.0, 1.3):
            for th in (math.pi, 2.5, -2.5):
                pose = (x, y, th)
                assert not phantom_beams(scan(outside, pose), pose, R).any(), pose


def test_a_flat_face_as_wide_as_a_robot_is_not_a_disc():
    # a 0.35 m face standing free, seen head on from 1 m
    pose = (0.0, 0.0, 0.0)
    s = scan(box(1.0, -0.175, 1.15, 0.175), pose)
    assert not phantom_beams(s, pose, R).any()


def test_a_wall_ending_at_the_lidars_range_is_kept():
    # a wall whose middle is just within 3.5 m and whose ends are beyond: hits between two no-hits
    pose = (0.0, 0.0, 0.0)
    s = scan([(3.45, -2.0, 3.45, 2.0)], pose)
    assert np.isfinite(s).sum() >= 4
    assert not phantom_beams(s, pose, R).any()


def test_a_disc_the_map_already_holds_is_kept():
    # A round object the robot has mapped (seen from elsewhere, or a teammate drawn before) is structure.
    pose = (-3.0, 0.0, 0.0)
    mate = (-1.0, 0.0)
    grid = LogOddsGrid(size_m=12.0)
    s = scan(HALLWAY, pose, [mate])
    assert phantom_beams(s, pose, R, grid.logodds, grid.meta).any()  # unknown there: dropped
    for _ in range(4):
        grid.update(pose, s, range_max=3.5)
    assert not phantom_beams(s, pose, R, grid.logodds, grid.meta).any()
    # one scan of it (a missed sighting) does not make it structure yet
    once = LogOddsGrid(size_m=12.0)
    once.update(pose, s, range_max=3.5)
    assert phantom_beams(s, pose, R, once.logodds, once.meta).any()


def test_masked_neighbours_do_not_count_as_free_space():
    # a wall piece between two masked (NaN) teammates is not standing free
    pose = (0.0, 0.0, 0.0)
    s = scan([(1.0, -2.0, 1.0, 2.0)], pose).astype(np.float64)
    s[np.r_[8:20]] = np.nan
    s[np.r_[340:352]] = np.nan
    assert not phantom_beams(s, pose, R).any()


@pytest.mark.parametrize("case", ["full", "half"])
def test_recorded_case_house_4_robots_3m_seed_1(case):
    """Robot 4 sees robot 3, a relay it cannot hear, in the house (4 robots, 3 m, seed 1): the scan, robot
    4's estimate and a 7.2 m window of its log-odds map as they were before the scan, from a run without
    the filter (the run that ended at 51.2 %). ``full``: at 12.6 s, robot 3 standing free 3.4 m away on
    cells robot 4 has seen free; ``half``: at 16.2 s, robot 3 where it stays as a relay, 3.2 m away, half
    hidden by a door jamb, on cells robot 4 had not seen. Beams are labelled from the world's truth when
    recorded: ``on_mate`` end on robot 3, ``on_heard`` on robots 1 and 2, which robot 4 heard and masked."""
    d = np.load(DATA)
    meta = GridMeta(0.05, float(d[f"{case}_origin"][0]), float(d[f"{case}_origin"][1]))
    s = d[f"{case}_scan"].astype(np.float64)
    s[d[f"{case}_on_heard"]] = np.nan  # as Robot._mask_teammates left it
    pose, on, lo = d[f"{case}_est"], d[f"{case}_on_mate"], d[f"{case}_logodds"]
    drop = phantom_beams(s, pose, R, lo, meta)
    assert not (drop & ~on).any()
    assert (drop & on).sum() >= on.sum() - 1
    # without the filter these beams drew the phantom: the cells they end on are not walls in the map
    a = pose[2] + np.flatnonzero(on) * (2 * math.pi / len(s))
    col = ((pose[0] + s[on] * np.cos(a) - meta.origin_x) / meta.resolution).astype(int)
    row = ((pose[1] + s[on] * np.sin(a) - meta.origin_y) / meta.resolution).astype(int)
    assert (lo[row, col] < PhantomParams().explained_logodds).all()


def test_erase_seen_side_takes_back_a_missed_sighting_and_keeps_the_wall_behind():
    # a teammate 1 cm in front of a wall, seen from the origin: the hits a missed scan drew on its near
    # side go back to unknown; the wall right behind it, within reach of its centre but on its far side,
    # stays
    grid = LogOddsGrid(size_m=8.0)
    pose = (0.0, 0.0, 0.0)
    mate = (2.0, 0.0)
    wall = [(2.21, -2.0, 2.21, 2.0)]
    s = scan(wall, pose, [mate])
    for _ in range(3):
        grid.update(pose, scan(wall, pose), range_max=3.5)  # the wall, mapped before
    for _ in range(4):
        grid.update(pose, s, range_max=3.5)  # missed sightings: the teammate drawn over the free cells
    occ = grid.logodds >= grid.occ_threshold
    r_w, c_w = grid.cell_of(2.22, 0.0)
    r_m, c_m = grid.cell_of(float(s[0]), 0.0)
    assert occ[r_m, c_m] and occ[r_w, c_w]
    n = erase_seen_side(grid.logodds, grid.meta, pose, (2.0, 0.0), R)
    assert n > 0 and grid.logodds[r_m, c_m] == 0.0
    assert grid.logodds[r_w, c_w] >= grid.occ_threshold
    assert (grid.logodds >= grid.occ_threshold)[:, c_w].sum() == occ[:, c_w].sum()  # all of the wall
