"""The thesis's published results (Cappel 2020, chapter 4, Tables 4.1 and 4.2): iterations and map
completion for 1 to 4 robots at 2 to 5 m of radio range, on the house and the office map.

ROS, Gazebo, gmapping, perfect odometry and one run per cell; reference data for relaymap's own sweeps
(bench/thesis_tables.py sets them side by side, relaymap/plots.py draws them).
"""
from __future__ import annotations

__all__ = ["THESIS", "published"]

# scenario -> (robots, range m) -> (iterations, completion %)
THESIS = {
    "house": {
        (1, 2): (5, 15.38), (1, 3): (6, 21.32), (1, 4): (10, 26.10), (1, 5): (16, 58.21),
        (2, 2): (10, 50.23), (2, 3): (7, 51.12), (2, 4): (14, 64.87), (2, 5): (11, 69.44),
        (3, 2): (7, 61.97), (3, 3): (9, 71.90), (3, 4): (7, 96.17), (3, 5): (18, 100.00),
        (4, 2): (10, 64.10), (4, 3): (11, 90.68), (4, 4): (15, 100.00), (4, 5): (12, 100.00),
    },
    "office": {
        (1, 2): (4, 11.32), (1, 3): (10, 16.94), (1, 4): (14, 41.87), (1, 5): (6, 30.67),
        (2, 2): (8, 36.58), (2, 3): (12, 50.59), (2, 4): (16, 69.02), (2, 5): (23, 73.81),
        (3, 2): (14, 49.96), (3, 3): (14, 71.45), (3, 4): (29, 87.79), (3, 5): (19, 100.00),
        (4, 2): (12, 65.60), (4, 3): (19, 100.00), (4, 4): (27, 100.00), (4, 5): (19, 100.00),
    },
}


def published(scenario: str | None, robots: int) -> list[tuple[float, int, float]]:
    """(range m, iterations, completion %) of every cell the thesis published for ``robots`` robots on
    ``scenario``, by range; empty for a scenario or team size it did not run."""
    table = THESIS.get(scenario or "", {})
    return [(float(r), it, comp) for (n, r), (it, comp) in sorted(table.items()) if n == robots]
