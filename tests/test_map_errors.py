"""bench/map_errors.py: attributing a merged map's false wall cells to the robots' votes."""
import math

import numpy as np

from bench.map_errors import false_walls, values_at, vote_groups
from central.merge import merge_known
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta

META = GridMeta(0.05, 0.0, 0.0)


def _room():
    """A 2 x 2 m true room: walls on the border cells, free inside."""
    g = np.full((40, 40), FREE, np.int8)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = OCCUPIED
    return g


def test_a_displaced_wall_on_a_teammates_floor_is_a_tie_attributed_to_both():
    truth = _room()
    right = truth.copy()
    shifted = np.full_like(truth, UNKNOWN)
    shifted[1:-1, 6:-1] = FREE
    shifted[:, 5] = OCCUPIED  # robot 2 drew the west wall 5 cells (25 cm) into the room
    maps = {1: (right, META, (0.0, 0.0, 0.0)), 2: (shifted, META, (0.0, 0.0, 0.0))}
    merged, meta = merge_known(list(maps.values()))
    x, y = false_walls(merged, meta, truth, META)
    assert x.size == 36  # the displaced column but its ends, within a cell of the north and south walls
    groups = vote_groups(maps, x, y)
    assert groups == {((2,), (1,)): 36}


def test_values_at_reads_a_rotated_map_in_the_common_frame():
    g = np.full((10, 10), UNKNOWN, np.int8)
    g[2, 7] = OCCUPIED  # cell centre (0.375, 0.125) in the robot's frame
    # the robot's frame turned by 90 degrees and moved to (1, 1): that cell is at (1 - 0.125, 1 + 0.375)
    v = values_at(g, META, (1.0, 1.0, math.pi / 2), np.array([0.875, 0.5]), np.array([1.375, 0.5]))
    assert v.tolist() == [OCCUPIED, UNKNOWN]
