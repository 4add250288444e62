"""Giving way: who is in whose path, and where a robot can wait clear of it."""
import math

import numpy as np

from agents.yielding import Mate, in_the_way, near, refuge, upcoming
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta

RES = 0.05


def corridor_with_alcove():
    """A 10 m x 1 m corridor along x (y in 0..1) with a 1.2 m x 1.2 m room off its north side at x 4..5.2."""
    g = np.full((60, 220), OCCUPIED, np.int8)
    meta = GridMeta(RES, -0.5, -0.5)

    def free(x0, y0, x1, y1):
        g[int((y0 + 0.5) / RES):int((y1 + 0.5) / RES), int((x0 + 0.5) / RES):int((x1 + 0.5) / RES)] = FREE

    free(0.0, 0.0, 10.0, 1.0)
    free(4.0, 1.0, 5.2, 2.2)
    return g, meta


def test_in_the_way_only_of_moving_teammates():
    path = [(x * 0.3, 0.5) for x in range(10)]
    assert in_the_way((1.5, 0.55), [Mate(1, 0.0, 0.5, True, path)])
    assert not in_the_way((1.5, 0.55), [Mate(1, 0.0, 0.5, False, path)])
    assert not in_the_way((1.5, 2.0), [Mate(1, 0.0, 0.5, True, path)])


def test_refuge_is_the_alcove_not_behind_the_mover():
    g, meta = corridor_with_alcove()
    mover = Mate(1, 3.0, 0.5, True, [(3.0 + 0.3 * i, 0.5) for i in range(9)])  # driving east
    spot = refuge(g, meta, (4.4, 0.5), [mover], robot_radius=0.2)
    assert spot is not None
    assert spot[1] > 1.0, spot  # in the alcove, off the corridor
    for px, py in mover.path:
        assert math.hypot(spot[0] - px, spot[1] - py) >= 0.75


def test_only_teammates_near_enough_to_matter_are_checked_and_the_refuge_stays_the_same():
    g, meta = corridor_with_alcove()
    mover = Mate(1, 3.0, 0.5, True, [(3.0 + 0.3 * i, 0.5) for i in range(9)])
    far = [Mate(10 + i, 30.0 + i, 20.0, True, [(30.0 + i, 21.0)]) for i in range(30)]
    coming = Mate(50, 40.0, 0.5, True, [(40.0, 0.5), (9.0, 0.5)])  # far away, but its path passes close
    assert [m.id for m in near([mover, *far, coming], (4.4, 0.5), 6.4)] == [1, 50]
    assert refuge(g, meta, (4.4, 0.5), [mover, *far], 0.2) == refuge(g, meta, (4.4, 0.5), [mover], 0.2)


def test_no_refuge_when_boxed_in():
    g, meta = corridor_with_alcove()
    g[:, :] = OCCUPIED
    g[20:30, 20:30] = FREE
    mover = Mate(1, 0.75, 0.75, True, [(0.75, 0.75), (0.8, 0.8)])
    assert refuge(g, meta, (0.75, 0.75), [mover], robot_radius=0.2) is None


def test_refuge_never_on_unknown():
    g, meta = corridor_with_alcove()
    g[g == OCCUPIED] = UNKNOWN
    mover = Mate(1, 3.0, 0.5, True, [(3.0 + 0.3 * i, 0.5) for i in range(9)])
    spot = refuge(g, meta, (4.4, 0.5), [mover], robot_radius=0.2)
    r, c = int((spot[1] + 0.5) / RES), int((spot[0] + 0.5) / RES)
    assert g[r, c] == FREE


def test_upcoming_takes_the_path_ahead_of_the_robot():
    path = [(0.1 * i, 0.0) for i in range(60)]
    ahead = upcoming(path, (2.0, 0.05), ahead_m=1.0)
    xs = [p[0] for p in ahead]
    assert min(xs) >= 1.95 and max(xs) <= 3.05
    assert upcoming([], (0, 0)) == []
