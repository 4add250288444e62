"""Map merging without known start poses: real maps cut into overlapping crops, each held in a robot frame
rotated and shifted by a known start pose, must come back to within 0.10 m and 2 degrees; maps that do
not overlap, or overlap only ambiguously, must not be merged."""
import math

import cv2
import numpy as np
import pytest

from bench.common import ROOT, frac_box, invert, quadrant_maps, robot_map
from bench.common import transform_error as error
from central.featuremerge import PairMatch, estimate_pair, estimate_transforms
from central.merge import merge_known
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from mapcore.poses import compose
from mapcore.mapio import load_map

TOL_M = 0.10
TOL_DEG = 2.0


@pytest.fixture
def world(request):
    """load(name) -> (grid, meta): a built-in scenario map (name ends in _map), else a shared map through
    conftest's ``shared_map``, which fails the test when the shared folder is missing."""
    def load(name):
        if name.endswith("_map"):
            return load_map(ROOT / "scenarios" / f"{name}.yaml")
        return request.getfixturevalue("shared_map")(name)
    return load


def pad(grid, meta, cells):
    """The same map with ``cells`` unknown cells added left and below: its origin moves far off."""
    g = np.full((grid.shape[0] + cells, grid.shape[1] + cells), UNKNOWN, np.int8)
    g[cells:, cells:] = grid
    r = meta.resolution
    return g, GridMeta(r, meta.origin_x - cells * r, meta.origin_y - cells * r)


def check_pair(world, name, box_a, box_b, pose_a, pose_b, res_b=None, origin_b=(0.0, 0.0), pad_b=0):
    wg, wm = world(name)
    ga, ma = robot_map(wg, wm, frac_box(wg, wm, *box_a), pose_a, origin=(0.013, 0.031))
    gb, mb = pad(*robot_map(wg, wm, frac_box(wg, wm, *box_b), pose_b, res_b, origin_b), pad_b)
    m = estimate_pair(ga, ma, gb, mb)
    assert m is not None, f"{name}: no match"
    assert isinstance(m, PairMatch)
    e = error(m.T, compose(invert(pose_a), pose_b))
    assert e[0] <= TOL_M and e[1] <= TOL_DEG, f"{name}: error {e[0]:.3f} m {e[1]:.2f} deg ({m})"
    return m


# ----------------------------------------------------------------------------------------- pairs

@pytest.mark.parametrize("name", ["aws_small_house", "aws_bookstore", "nav2_depot", "house_map", "office_map"])
def test_pair_split_left_right(world, name):
    check_pair(world, name, (0, 0, 0.62, 1), (0.38, 0, 1, 1), (1.0, -2.0, 0.4), (-3.0, 1.5, 2.9))


@pytest.mark.parametrize("name", ["aws_small_house", "aws_bookstore", "nav2_depot", "house_map", "office_map"])
def test_pair_split_bottom_top(world, name):
    # 30 % overlap: the office's middle fifth is its corridor alone, too bare to place a map by.
    check_pair(world, name, (0, 0, 1, 0.65), (0, 0.35, 1, 1), (-2.0, 0.5, -1.2), (4.0, 3.0, 1.7))


def test_pair_different_resolution_and_origin(world):
    # b at 0.1 m with its origin far off and off the lattice: metres must not pass for cells anywhere.
    check_pair(world, "aws_small_house", (0, 0, 0.65, 1), (0.35, 0, 1, 1), (0.5, 0.5, 0.0),
               (30.0, -20.0, -2.2), res_b=0.1, origin_b=(0.033, 0.071), pad_b=300)
    check_pair(world, "office_map", (0, 0, 0.62, 1), (0.38, 0, 1, 1), (2.0, 3.0, 1.0), (-5.0, 8.0, 0.3),
               res_b=0.1, origin_b=(0.061, 0.017), pad_b=150)


def test_pair_both_directions_agree(world):
    wg, wm = world("aws_bookstore")
    pa, pb = (1.0, 2.0, 0.3), (-2.0, 0.0, -1.9)
    ga, ma = robot_map(wg, wm, frac_box(wg, wm, 0, 0, 0.6, 1), pa)
    gb, mb = robot_map(wg, wm, frac_box(wg, wm, 0.4, 0, 1, 1), pb)
    ab, ba = estimate_pair(ga, ma, gb, mb), estimate_pair(gb, mb, ga, ma)
    assert ab is not None and ba is not None
    e = error(compose(ab.T, ba.T), (0.0, 0.0, 0.0))
    assert e[0] <= TOL_M and e[1] <= TOL_DEG


# ------------------------------------------------------------------------------------- no merge

def test_no_overlap_is_not_merged(world):
    wg, wm = world("aws_small_house")
    ga, ma = robot_map(wg, wm, frac_box(wg, wm, 0, 0, 0.45, 1), (0.0, 0.0, 0.0))
    gb, mb = robot_map(wg, wm, frac_box(wg, wm, 0.55, 0, 1, 1), (2.0, 1.0, 1.0))
    assert estimate_pair(ga, ma, gb, mb) is None
    assert estimate_pair(gb, mb, ga, ma) is None
    assert set(estimate_transforms({1: (ga, ma), 2: (gb, mb)})) == {1}


def test_different_buildings_are_not_merged(world):
    names = ["aws_small_house", "aws_bookstore", "nav2_depot", "house_map", "office_map"]
    crops = []
    for k, name in enumerate(names):
        wg, wm = world(name)
        crops.append(robot_map(wg, wm, frac_box(wg, wm, 0, 0, 0.7, 0.7), (0.3 * k, -0.2 * k, 0.7 * k)))
    for i in range(len(crops)):
        for j in range(i + 1, len(crops)):
            assert estimate_pair(*crops[i], *crops[j]) is None, (names[i], names[j])


def identical_rooms(n=3, room=80, wall=2):
    """A row of ``n`` identical furnished rooms (``room`` cells square) over a shared corridor."""
    h, w = room + 40, n * room + wall
    g = np.full((h, w), FREE, np.int8)
    g[0:wall, :] = g[-wall:, :] = OCCUPIED
    g[:, 0:wall] = g[:, -wall:] = OCCUPIED
    g[38:40, :] = OCCUPIED                                # corridor ceiling = rooms' floor
    for k in range(n):
        x = k * room
        g[40:, x:x + wall] = OCCUPIED
        g[38:40, x + 30:x + 48] = FREE                    # door
        g[70:80, x + 15:x + 35] = OCCUPIED                # table
        g[95:110, x + 55:x + 60] = OCCUPIED               # shelf
        g[55:58, x + 50:x + 70] = OCCUPIED                # bench
    return g, GridMeta(0.05, 0.0, 0.0)


def test_identical_rooms_never_merge_wrongly():
    wg, wm = identical_rooms()
    poses = [(1.0, 2.0, 0.5), (3.0, 1.0, -2.0), (0.0, 0.0, 3.0), (2.0, 4.0, 1.2)]
    for pa in poses:
        for pb in poses:
            # A sees rooms 1-2, B rooms 2-3, corridor ends cut off: a shift by one room fits as well.
            ga, ma = robot_map(wg, wm, (1.0, 0.5, 8.1, 5.9), pa)
            gb, mb = robot_map(wg, wm, (3.9, 0.5, 11.0, 5.9), pb)
            m = estimate_pair(ga, ma, gb, mb)
            if m is not None:
                e = error(m.T, compose(invert(pa), pb))
                assert e[0] <= TOL_M and e[1] <= TOL_DEG, f"wrong merge {m}"


def test_symmetric_world_never_merges_wrongly(world):
    # The TurtleBot3 sandbox is a hexagon with a 3x3 pillar grid: nearly symmetric under a half turn.
    wg, wm = world("tb3_sandbox")
    rng = np.random.default_rng(3)
    for k in range(8):
        pa = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
        pb = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
        split = (0, 0, 0.65, 1), (0.35, 0, 1, 1)
        if k % 2:
            split = (0, 0, 1, 0.65), (0, 0.35, 1, 1)
        ga, ma = robot_map(wg, wm, frac_box(wg, wm, *split[0]), pa)
        gb, mb = robot_map(wg, wm, frac_box(wg, wm, *split[1]), pb)
        m = estimate_pair(ga, ma, gb, mb)
        if m is not None:
            e = error(m.T, compose(invert(pa), pb))
            assert e[0] <= TOL_M and e[1] <= TOL_DEG, f"wrong merge {m}"


# -------------------------------------------------------------------------------------- all maps

def four_robots(world, name, poses, res=(None, None, 0.1, None)):
    """Four overlapping quadrant crops of a world map, one per robot, robot 3 at 0.1 m."""
    wg, wm = world(name)
    return quadrant_maps(wg, wm, dict(enumerate(poses, 1)), dict(enumerate(res, 1)),
                         {rid: (0.017 * rid, -0.029 * rid) for rid in (1, 2, 3, 4)})


POSES = [(1.0, -1.0, 0.3), (5.0, 2.0, -2.5), (-4.0, 6.0, 1.6), (8.0, 8.0, 3.1)]


@pytest.mark.parametrize("name", ["aws_small_house", "office_map", "nav2_depot"])
def test_four_maps_placed_in_anchor_frame(world, name):
    maps = four_robots(world, name, POSES)
    T = estimate_transforms(maps)
    assert set(T) == {1, 2, 3, 4}
    assert T[1] == (0.0, 0.0, 0.0)
    for rid in (2, 3, 4):
        e = error(T[rid], compose(invert(POSES[0]), POSES[rid - 1]))
        assert e[0] <= TOL_M and e[1] <= TOL_DEG, f"{name} robot {rid}: {e[0]:.3f} m {e[1]:.2f} deg"


def test_merged_map_matches_world(world):
    name = "aws_small_house"
    wg, wm = world(name)
    maps = four_robots(world, name, POSES, res=(None,) * 4)
    T = estimate_transforms(maps)
    merged, mm = merge_known([(g, m, T[i]) for i, (g, m) in maps.items()])
    # Back into the world frame through robot 1's start pose; most occupied cells land on world walls.
    rr, cc = np.nonzero(merged == OCCUPIED)
    x, y = mm.origin_x + (cc + 0.5) * mm.resolution, mm.origin_y + (rr + 0.5) * mm.resolution
    p = POSES[0]
    wx = math.cos(p[2]) * x - math.sin(p[2]) * y + p[0]
    wy = math.sin(p[2]) * x + math.cos(p[2]) * y + p[1]
    occ = (wg == OCCUPIED).astype(np.uint8)
    near = cv2.dilate(occ, np.ones((5, 5), np.uint8))    # within 2 cells
    r = np.floor((wy - wm.origin_y) / wm.resolution).astype(int)
    c = np.floor((wx - wm.origin_x) / wm.resolution).astype(int)
    assert np.mean(near[r, c]) > 0.97


def test_unmatched_map_kept_aside_then_placed_when_it_grows(world):
    wg, wm = world("aws_small_house")
    poses = {1: (0.0, 0.0, 0.0), 2: (1.0, 2.0, 2.0), 3: (-3.0, 1.0, -1.0)}
    maps = {1: robot_map(wg, wm, frac_box(wg, wm, 0, 0, 0.45, 1), poses[1]),
            2: robot_map(wg, wm, frac_box(wg, wm, 0.25, 0, 0.5, 1), poses[2]),
            3: robot_map(wg, wm, frac_box(wg, wm, 0.62, 0, 1, 1), poses[3])}
    T = estimate_transforms(maps)
    assert set(T) == {1, 2}                               # 3 overlaps nobody: never guessed
    # Robot 3 explores westwards until it overlaps robot 2's map.
    maps[3] = robot_map(wg, wm, frac_box(wg, wm, 0.3, 0, 1, 1), poses[3])
    T2 = estimate_transforms(maps, previous=T)
    assert set(T2) == {1, 2, 3}
    for rid in (2, 3):
        e = error(T2[rid], compose(invert(poses[1]), poses[rid]))
        assert e[0] <= TOL_M and e[1] <= TOL_DEG
    # Calling again with the result as previous keeps it.
    T3 = estimate_transforms(maps, previous=T2)
    for rid in T2:
        e = error(T3[rid], T2[rid])
        assert e[0] <= 0.02 and e[1] <= 0.5


def test_anchor_is_lowest_robot_with_a_map(world):
    maps = four_robots(world, "office_map", POSES)
    empty = (np.full((10, 10), UNKNOWN, np.int8), GridMeta(0.05, 0.0, 0.0))
    maps[1] = empty
    T = estimate_transforms(maps)
    assert T[2] == (0.0, 0.0, 0.0) and 1 not in T
    for rid in (3, 4):
        e = error(T[rid], compose(invert(POSES[1]), POSES[rid - 1]))
        assert e[0] <= TOL_M and e[1] <= TOL_DEG
    T = estimate_transforms(four_robots(world, "office_map", POSES), anchor=3)
    assert T[3] == (0.0, 0.0, 0.0)
    e = error(T[1], compose(invert(POSES[2]), POSES[0]))
    assert e[0] <= TOL_M and e[1] <= TOL_DEG
    assert estimate_transforms({}) == {}
    assert estimate_transforms({5: empty}) == {}


# ------------------------------------------------------------------ incremental merging (issue 21)

from bench.bench_featuremerge_scale import team_maps  # noqa: E402
from central.featuremerge import CORR_STEP_RAD, MergeCache, _MapData, _climb, _rotations  # noqa: E402
from mapcore.poses import wrap_angle  # noqa: E402


def truth_of(poses, anchor=1):
    return {r: compose(invert(poses[anchor]), p) for r, p in poses.items()}


@pytest.mark.parametrize("name", ["office_map", "house_map", "aws_bookstore", "tb3_sandbox"])
def test_rotation_candidates_hold_the_true_rotation(world, name):
    # The correlative search tries only rotations that line the walls up; the true one must be among
    # them, within the 2-degree grid of the full sweep (1 degree).
    wg, wm = world(name)
    rng = np.random.default_rng(7)
    for _ in range(6):
        pa = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        pb = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi))
        a = _MapData(*robot_map(wg, wm, frac_box(wg, wm, 0, 0, 0.6, 1), pa), wm.resolution)
        b = _MapData(*robot_map(wg, wm, frac_box(wg, wm, 0.4, 0, 1, 1), pb), wm.resolution)
        th = compose(invert(pa), pb)[2]
        rots = _rotations(a, b)
        assert len(rots) <= 48
        assert min(abs(math.degrees(wrap_angle(r - th))) for r in rots) <= 1.0


def _grid_angles(steps):
    return np.array([-math.pi + k * CORR_STEP_RAD for k in steps])


@pytest.mark.parametrize("peak", [0, 1, 2, 3, 4])
def test_rotation_climb_finds_the_best_rotation_of_a_run(peak):
    # One orientation peak's run of 5 grid steps, the correlation rising toward the true rotation: the
    # climb scores the best one and skips at least one of the others where the peak is not at an end.
    steps = [40, 41, 42, 43, 44]
    scored = []

    def score(r):
        scored.append(r)
        return -abs(r - peak)

    got = _climb(_grid_angles(steps), score)
    assert peak in got and got == sorted(set(scored))
    assert len(scored) == len(set(scored))                 # no rotation scored twice
    assert len(got) <= 4 if peak in (1, 2, 3) else len(got) <= 5


def test_rotation_climb_joins_the_run_across_minus_pi_and_climbs_each_run():
    n = int(round(2 * math.pi / CORR_STEP_RAD))
    steps = [0, 1, 2, 90, 91, 92, 93, 94, n - 2, n - 1]     # runs: {n-2, n-1, 0, 1, 2} and {90..94}
    ths = _grid_angles(steps)

    def score(r):                                          # best at step 1 and at step 90
        k = steps[r]
        return -(k - 90) if 90 <= k <= 94 else -min((k - 1) % n, (1 - k) % n)

    got = _climb(ths, score)
    assert steps.index(1) in got and steps.index(90) in got
    assert steps.index(94) not in got                      # the far side of the rise is never scored


def test_rotation_climb_scores_every_piece_of_a_long_run():
    # Two peaks side by side make a run of 10: each piece of CLIMB_RUN steps is climbed on its own.
    steps = list(range(60, 70))
    got = _climb(_grid_angles(steps), lambda r: -abs(r - 1) if r < 5 else -abs(r - 8))
    assert 1 in got and 8 in got


def test_incremental_equals_fresh_and_skips_unchanged(world):
    maps = four_robots(world, "office_map", POSES)
    fresh = estimate_transforms(maps, cache=False)
    cache = MergeCache()
    first = estimate_transforms(maps, cache=cache)
    assert set(first) == set(fresh) == {1, 2, 3, 4}
    for rid in first:
        e = error(first[rid], fresh[rid])
        assert e[0] <= 0.02 and e[1] <= 0.5
    n = cache.matched
    again = estimate_transforms(maps, previous=first, cache=cache)
    assert again == first and cache.matched == n          # nothing new: nothing matched
    # The cache is by content: the same maps in new arrays (as decoded from new frames) still hit.
    copies = {r: (g.copy(), m) for r, (g, m) in maps.items()}
    assert estimate_transforms(copies, previous=first, cache=cache) == first and cache.matched == n


def test_changed_map_is_rematched_and_agrees_with_fresh(world):
    wg, wm = world("office_map")
    maps, poses = team_maps(wg, wm, 8, seed=2)
    cache = MergeCache()
    T = estimate_transforms(maps, cache=cache)
    truth = truth_of(poses)
    # Robot 8's map grows by 1 m on every side: new content.
    grown, _ = team_maps(wg, wm, 8, seed=2, grow=1.0, only={8})
    n = cache.matched
    T2 = estimate_transforms(grown, previous=T, cache=cache)
    assert cache.matched - n <= 7                          # only pairs with robot 8
    fresh = estimate_transforms(grown, cache=False)
    assert set(T2) == set(fresh) and set(T2) >= set(T)
    for rid in T2:
        e = error(T2[rid], fresh[rid])
        assert e[0] <= TOL_M and e[1] <= TOL_DEG
        e = error(T2[rid], truth[rid])
        assert e[0] <= TOL_M and e[1] <= TOL_DEG, f"robot {rid}: {e}"


@pytest.mark.parametrize("name,seed", [("office_map", 3), ("house_map", 4)])
def test_team_of_crops_never_merges_wrongly(world, name, seed):
    # Twelve robot-sized crops (6 to 10 m) of a building with rows of identical offices: a crop may
    # fit an office down the corridor as well as its own; no map may be placed there.
    wg, wm = world(name)
    maps, poses = team_maps(wg, wm, 12, seed=seed)
    T = estimate_transforms(maps, cache=False)
    truth = truth_of(poses)
    assert len(T) >= 6
    for rid, t in T.items():
        e = error(t, truth[rid])
        assert e[0] <= TOL_M and e[1] <= TOL_DEG, f"{name} robot {rid}: {e[0]:.3f} m {e[1]:.2f} deg"


def test_pairs_that_orb_places_spare_the_full_search(world):
    # Twelve crops of the office: ORB's hypotheses alone place a joining pair for every map, so the
    # full search (correlative hypotheses, rivals) runs on little more than the pairs that join.
    wg, wm = world("office_map")
    maps, poses = team_maps(wg, wm, 12, seed=3)
    cache = MergeCache()
    T = estimate_transforms(maps, cache=cache)
    assert len(T) == 12
    assert cache.matched <= len(T) + 1                     # 11 joins; matching every pair in id order: 24
    truth = truth_of(poses)
    for rid, t in T.items():
        e = error(t, truth[rid])
        assert e[0] <= TOL_M and e[1] <= TOL_DEG, f"robot {rid}: {e}"


def test_pairs_that_orb_cannot_place_are_matched_in_full_after(world, monkeypatch):
    # With the cheap look failing every pair (as for maps too plain for ORB), every pair that would
    # join is still matched in full afterwards, and the same maps are placed.
    from central import featuremerge
    wg, wm = world("office_map")
    maps, poses = team_maps(wg, wm, 12, seed=3)
    usual = estimate_transforms(maps, cache=False)
    full = featuremerge._estimate_from

    def no_look(a, b, prior, correlative, features=True):
        return None if features and not correlative else full(a, b, prior, correlative, features)

    monkeypatch.setattr(featuremerge, "_estimate_from", no_look)
    cache = MergeCache()
    T = estimate_transforms(maps, cache=cache)
    assert set(T) == set(usual)
    assert cache.matched > len(T)                          # the pairs that fail went through in full
    truth = truth_of(poses)
    for rid, t in T.items():
        e = error(t, truth[rid])
        assert e[0] <= TOL_M and e[1] <= TOL_DEG, f"robot {rid}: {e}"
