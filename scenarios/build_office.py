"""Build relaymap's own office floor: scenarios/office_map.{pgm,yaml}.

A 22 x 14 m floor with 0.15 m outer walls, a 1.8 m central corridor along x (y 6.1..7.9) behind 0.1 m
walls, six rooms to the north and five to the south, each with a 0.9 m door onto the corridor (two pairs
of rooms also share a connecting door), and desks, tables and cabinets as solid rectangles. The outline is
closed; cells outside it are unknown (solid). The source stands in the corridor near the west end.

Run: python -m scenarios.build_office [--out DIR]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from mapcore.mapio import save_map
from scenarios import floorplan
from scenarios.floorplan import fill

RES = 0.05
MARGIN_M = 0.5
WIDTH, HEIGHT = 22.0, 14.0
OUTER = 0.15
INNER = 0.1
DOOR = 0.9
CORRIDOR = (6.1, 7.9)  # clear y range of the corridor
SOURCE = (1.0, 7.0)
# Partition-wall centres (x) of the north and south rooms.
NORTH_PARTS = [3.8, 7.4, 11.0, 14.6, 18.2]
SOUTH_PARTS = [4.4, 8.8, 13.2, 17.6]
# Left edge of each room's corridor door.
NORTH_DOORS = [2.5, 4.2, 9.8, 11.4, 16.9, 18.6]
SOUTH_DOORS = [3.0, 4.8, 11.9, 13.6, 18.0]
# Connecting doors through partitions: (partition x, door bottom y).
SIDE_DOORS = [(7.4, 12.0), (13.2, 1.0)]
# Furniture rectangles (x0, y0, x1, y1); each leaves >= 0.7 m passages or sits flush against a wall.
FURNITURE = [
    (0.15, 13.15, 1.55, 13.85), (2.35, 13.15, 3.75, 13.85), (3.25, 9.5, 3.75, 10.7),      # N1 desks, cabinet
    (4.8, 10.2, 6.4, 11.4),                                                                # N2 meeting table
    (7.45, 9.8, 8.85, 10.5), (9.55, 9.8, 10.95, 10.5), (8.2, 13.15, 9.6, 13.85),           # N3 desks
    (11.05, 13.15, 12.45, 13.85), (11.05, 11.75, 11.75, 13.15), (12.8, 10.0, 13.8, 11.0),  # N4 L-desk, table
    (17.75, 9.0, 18.15, 13.0), (15.2, 11.5, 16.6, 12.2),                                   # N5 shelves, desk
    (19.3, 9.8, 20.8, 12.6),                                                               # N6 table
    (0.15, 0.15, 1.55, 0.85), (2.0, 0.15, 3.4, 0.85), (1.2, 2.8, 2.6, 3.8),                # S1 desks, table
    (5.6, 2.0, 7.6, 3.4),                                                                  # S2 meeting table
    (8.85, 2.5, 9.55, 3.9), (11.0, 0.15, 12.4, 0.85),                                      # S3 desks
    (13.25, 0.15, 16.0, 0.75), (14.6, 2.2, 16.0, 3.0),                                     # S4 counter, island
    (18.7, 2.0, 20.1, 3.4), (21.35, 4.0, 21.85, 5.5),                                      # S5 desk block, cabinet
]


def rooms() -> list[tuple[float, float, float, float]]:
    """Clear rectangles of the eleven rooms, north then south, west to east."""
    out = []
    for parts, y0, y1 in ((NORTH_PARTS, CORRIDOR[1] + INNER, HEIGHT - OUTER),
                          (SOUTH_PARTS, OUTER, CORRIDOR[0] - INNER)):
        edges = [OUTER] + [p for x in parts for p in (x - INNER / 2, x + INNER / 2)] + [WIDTH - OUTER]
        out += [(edges[i], y0, edges[i + 1], y1) for i in range(0, len(edges), 2)]
    return out


def build():
    """Return (grid, meta) for the office."""
    meta = GridMeta(RES, -MARGIN_M, -MARGIN_M)
    shape = (int(round((HEIGHT + 2 * MARGIN_M) / RES)), int(round((WIDTH + 2 * MARGIN_M) / RES)))
    grid = np.full(shape, UNKNOWN, dtype=np.int8)
    fill(grid, meta, 0.0, 0.0, WIDTH, HEIGHT, OCCUPIED)
    fill(grid, meta, OUTER, OUTER, WIDTH - OUTER, HEIGHT - OUTER, FREE)
    # Corridor walls, with a door per room.
    for y0, doors in ((CORRIDOR[1], NORTH_DOORS), (CORRIDOR[0] - INNER, SOUTH_DOORS)):
        fill(grid, meta, OUTER, y0, WIDTH - OUTER, y0 + INNER, OCCUPIED)
        for dx in doors:
            fill(grid, meta, dx, y0, dx + DOOR, y0 + INNER, FREE)
    for parts, y0, y1 in ((NORTH_PARTS, CORRIDOR[1], HEIGHT), (SOUTH_PARTS, 0.0, CORRIDOR[0])):
        for x in parts:
            fill(grid, meta, x - INNER / 2, y0, x + INNER / 2, y1, OCCUPIED)
    for x, dy in SIDE_DOORS:
        fill(grid, meta, x - INNER / 2, dy, x + INNER / 2, dy + DOOR, FREE)
    for rect in FURNITURE:
        fill(grid, meta, *rect, OCCUPIED)
    check(grid, meta)
    return grid, meta


def check(grid, meta, robot_radius: float = 0.2) -> None:
    """Raise if the outline leaks or a room cannot be reached by a robot of ``robot_radius``."""
    floorplan.check(grid, meta, SOURCE, rooms(), "office", robot_radius)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent))
    args = ap.parse_args(argv)
    grid, meta = build()
    comment = "\n".join([
        "relaymap office: 22 x 14 m, 1.8 m corridor (y 6.1..7.9), 11 rooms with 0.9 m doors, furniture.",
        "Built by scenarios/build_office.py; outside the outline is unknown (solid).",
    ])
    out = save_map(Path(args.out) / "office_map.yaml", grid, meta, comment=comment)
    print(f"wrote {out} ({grid.shape[1]} x {grid.shape[0]} cells, {len(rooms())} rooms)")


if __name__ == "__main__":
    main()
