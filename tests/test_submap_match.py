"""Loop-closure verification between submaps (mapcore/submap_match.py, issue 22 part 1).

Submaps are built as a robot would build them: lidar scans (world.lidar, 1 cm noise) ray cast in a
synthetic floor plan from true poses, inserted into a LogOddsGrid (agents/mapping.py) in the submap's
own frame, with the per-cell end-point means the tracker keeps for its sub-cell finish. The two
submaps' frames are turned against each other, so their grids quantise the walls differently.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from agents.mapping import LogOddsGrid
from mapcore.poses import compose, relative
from mapcore.submap_match import SubmapMatchParams, displacement, match, match_submaps, prepare
from world.lidar import Lidar

RANGE_MAX = 3.5


def _box(x0, y0, x1, y1):
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


# An 8 x 6 m room: a wall stub from the south wall, a shelf, a table, a cabinet, a low partition.
ROOM = (_box(0, 0, 8, 6) + _box(1.0, 4.2, 2.2, 5.0) + _box(5.5, 1.0, 6.3, 1.6) + [(4.0, 0.0, 4.0, 2.2)]
        + _box(6.8, 4.0, 7.3, 4.5) + [(2.5, 2.5, 3.2, 2.5)])
# Another room of the same size, furnished differently: a place B was not.
OTHER_ROOM = (_box(0, 0, 8, 6) + _box(3.0, 3.0, 4.5, 3.6) + [(6.0, 6.0, 6.0, 3.5)] + _box(0.5, 0.5, 1.3, 1.1))
# A 30 m corridor 1.6 m wide, no doors: every shift along it looks the same.
CORRIDOR = _box(0, 0, 30, 1.6)


def _path(a, b, n):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return [tuple(a + (b - a) * t) for t in np.linspace(0.0, 1.0, n)]


def _submap(segments, poses, origin, seed, size_m=12.0):
    """A submap in the frame of ``origin``: the log-odds grid and the sub-cell end-point means."""
    rng = np.random.default_rng(seed)
    lidar = Lidar(segments, n_beams=360, range_max=RANGE_MAX, sigma=0.01)
    g = LogOddsGrid(size_m=size_m)
    hits = np.zeros((3, g.size, g.size))
    res = g.resolution
    for P in poses:
        r = lidar.scan(P, rng=rng).astype(np.float64)
        L = relative(origin, P)
        g.update(L, r, range_max=RANGE_MAX, range_min=0.12)
        i = np.flatnonzero(np.isfinite(r))
        ang = L[2] + i * 2.0 * math.pi / r.size
        ex = L[0] + r[i] * np.cos(ang) - g.meta.origin_x
        ey = L[1] + r[i] * np.sin(ang) - g.meta.origin_y
        c, rr = np.floor(ex / res).astype(int), np.floor(ey / res).astype(int)
        inside = (c >= 0) & (c < g.size) & (rr >= 0) & (rr < g.size)  # the grid clips beams the same way
        c, rr, ex, ey = c[inside], rr[inside], ex[inside], ey[inside]
        np.add.at(hits[0], (rr, c), ex - (c + 0.5) * res)
        np.add.at(hits[1], (rr, c), ey - (rr + 0.5) * res)
        np.add.at(hits[2], (rr, c), 1.0)
    n = np.maximum(hits[2], 1.0)
    return g, (hits[0] / n, hits[1] / n)


def _error(T, truth):
    d = relative(truth, T)
    return math.hypot(d[0], d[1]), abs(math.degrees(d[2]))


A0, B0 = (1.5, 1.5, 0.3), (5.0, 3.5, 2.2)


@pytest.fixture(scope="module")
def room_pair():
    a = _submap(ROOM, _path(A0, (3.0, 3.5, 1.0), 12), A0, seed=3)
    b = _submap(ROOM, _path(B0, (6.8, 2.5, 3.0), 12), B0, seed=4)
    return a, b, relative(A0, B0)


@pytest.mark.parametrize("err", [(0.4, -0.3, math.radians(8.0)), (-0.75, 0.55, math.radians(-14.0)),
                                 (0.13, 0.07, math.radians(2.5))])
def test_known_offset_between_two_room_submaps_is_found(room_pair, err):
    (ga, oa), (gb, ob), truth = room_pair
    guess = compose(truth, err)
    assert _error(guess, truth)[0] > 0.1  # the guess is off: the search has work to do
    m = match_submaps(ga.logodds, ga.meta, gb.logodds, gb.meta, guess, offsets_a=oa, offsets_b=ob)
    assert m.accepted, m
    dt, dth = _error(m.T, truth)
    assert dt < 0.015 and dth < 0.3, (dt, dth)
    assert m.rival_fit < 0.75 * m.fit  # a real room: no other placement comes close
    assert m.conflict <= 0.05 and m.fit >= 0.55


def test_cell_centres_and_ternary_grids_also_match(room_pair):
    """Without the sub-cell means (cell centres) and from the int8 grids sent over the radio."""
    (ga, _), (gb, _), truth = room_pair
    guess = compose(truth, (0.4, -0.3, math.radians(8.0)))
    for m in (match_submaps(ga.logodds, ga.meta, gb.logodds, gb.meta, guess),
              match_submaps(ga.to_grid(), ga.meta, gb.to_grid(), gb.meta, guess)):
        assert m.accepted, m
        dt, dth = _error(m.T, truth)
        assert dt < 0.03 and dth < 0.8, (dt, dth)


def test_guess_outside_the_window_is_not_found(room_pair):
    """The search is local: with a guess 2 m off and a 1 m window the truth is not a candidate; the
    gate must not accept whatever the window holds instead."""
    (ga, oa), (gb, ob), truth = room_pair
    guess = compose(truth, (2.0, -1.2, 0.0))
    m = match_submaps(ga.logodds, ga.meta, gb.logodds, gb.meta, guess, offsets_a=oa, offsets_b=ob)
    assert not m.accepted or _error(m.T, truth)[0] < 0.05, m


def test_a_different_room_is_refused(room_pair):
    (ga, oa), _, _ = room_pair
    gb, ob = _submap(OTHER_ROOM, _path(B0, (6.8, 2.5, 3.0), 12), B0, seed=5)
    for err in ((0.0, 0.0, 0.0), (0.3, -0.2, 0.1)):
        guess = compose(relative(A0, B0), err)
        m = match_submaps(ga.logodds, ga.meta, gb.logodds, gb.meta, guess, offsets_a=oa, offsets_b=ob)
        assert not m.accepted, m
        assert m.reason in ("low_fit", "conflict", "ambiguous", "small_overlap")


def test_featureless_corridor_is_refused_as_ambiguous():
    c0, d0 = (4.0, 0.8, 0.0), (7.0, 0.8, math.pi)
    gc, oc = _submap(CORRIDOR, _path(c0, (7.0, 0.8, 0.0), 10), c0, seed=6)
    gd, od = _submap(CORRIDOR, _path(d0, (10.0, 0.8, math.pi), 10), d0, seed=7)
    truth = relative(c0, d0)
    p = SubmapMatchParams()
    a, b = prepare(gc.logodds, gc.meta, p, oc), prepare(gd.logodds, gd.meta, p, od)
    for err in ((0.0, 0.0, 0.0), (0.5, 0.05, math.radians(2.0)), (-0.6, -0.04, math.radians(-3.0))):
        m = match(a, b, compose(truth, err), p)
        assert not m.accepted and m.reason == "ambiguous", m
        # The walls themselves fit (it is not a bad match), and the rival lies along the corridor.
        assert m.fit >= p.min_fit and m.conflict <= p.max_conflict
        assert displacement(m.T, m.rival_T, b.pts)[0] >= 0.5 * p.distinct_m
        assert abs(m.rival_T[1] - m.T[1]) < 0.05
        # The walls' information has its weak direction along the corridor (A's x axis).
        w, v = np.linalg.eigh(m.hessian[:2, :2])
        assert abs(v[0, 0]) > 0.95 and w[0] < 0.05 * w[1]


def test_corridor_with_a_room_off_it_is_unique():
    """The same corridor with a side room in view: the room's walls pin the along-corridor position,
    so the match must now be accepted (the ambiguity test refuses only what is ambiguous)."""
    side = [(5.0, 1.6, 5.0, 4.0), (5.0, 4.0, 7.5, 4.0), (7.5, 4.0, 7.5, 1.6)]
    segs = [s for s in CORRIDOR if not (s[1] == 1.6 and s[3] == 1.6)]  # the north wall gets a doorway
    segs += [(30.0, 1.6, 7.5, 1.6), (5.0, 1.6, 0.0, 1.6)] + side + _box(6.0, 2.8, 6.6, 3.4)
    c0, d0 = (4.0, 0.8, 0.0), (7.0, 0.8, math.pi)
    gc, oc = _submap(segs, _path(c0, (7.0, 0.8, 0.0), 10), c0, seed=8)
    gd, od = _submap(segs, _path(d0, (10.0, 0.8, math.pi), 10), d0, seed=9)
    truth = relative(c0, d0)
    m = match_submaps(gc.logodds, gc.meta, gd.logodds, gd.meta, compose(truth, (0.5, 0.05, math.radians(2.0))),
                      offsets_a=oc, offsets_b=od)
    assert m.accepted, m
    dt, dth = _error(m.T, truth)
    assert dt < 0.02 and dth < 0.3, (dt, dth)
