import numpy as np

from agents.local_explore import pick_local_goal
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta


def test_picks_the_largest_frontier_near_the_anchor_only():
    g = np.full((100, 100), UNKNOWN, np.int8)
    meta = GridMeta(0.05, -2.5, -2.5)
    g[40:60, 10:90] = FREE  # a known strip along x, open at both ends
    g[39, 10:90] = OCCUPIED
    g[60, 10:90] = OCCUPIED
    goal = pick_local_goal(g, meta, (0.0, 0.0, 0.0), (1.5, 0.0), robot_radius=0.2, radius_m=2.5)
    assert goal is not None and goal[0] > 1.5  # the east end, near the anchor
    # nothing within the radius: the nearest frontier
    near = pick_local_goal(g, meta, (0.0, 0.0, 0.0), (1.0, 0.0), robot_radius=0.2, radius_m=0.5)
    assert near is not None and near[0] > 1.5
    g[40:60, 10:90] = OCCUPIED
    assert pick_local_goal(g, meta, (0.0, 0.0, 0.0), (0.0, 0.0), robot_radius=0.2) is None
