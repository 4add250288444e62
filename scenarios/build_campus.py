"""Build relaymap's campus: scenarios/campus_map.{pgm,yaml}, four wings of offices under one roof.

A 56 x 44 m walled site (0.2 m perimeter wall) holds four office wings, 24.5 x 18.5 m each, two to the
south and two to the north of a 3 m concourse, with a 3 m hall between the west and east wings and 2 m
halls between the wings and the perimeter. Each wing has 0.15 m outer walls, a 1.8 m corridor along x
whose two ends are open entrances, and rooms to its north and south behind 0.1 m walls, each with a
0.9 m door onto the corridor; the wings differ in how many rooms they have. Outside the perimeter is
unknown (solid). The source stands where the concourse crosses the hall between the wings, so a relay
chain can reach every wing.

It exists so that a run can be tried at campus size (about 1140 x 900 cells at 0.05 m): the slow parts
of a world's start-up scale with the map, and the house and the office are too small to show them.
Every place on it has a wall within the lidar's 3.5 m. An earlier layout had an open courtyard, 12 m
across, with a few planters: there the robots' SLAM lost its heading (docs/slam.md, "Limits").

Run: python -m scenarios.build_campus [--out DIR]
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
WIDTH, HEIGHT = 56.0, 44.0
PERIMETER = 0.2
OUTER = 0.15
INNER = 0.1
DOOR = 0.9
B_W, B_H = 24.5, 18.5          # a wing's outline
CORRIDOR = (8.35, 10.15)       # clear y range of a wing's corridor, relative to its outline
SOURCE = (28.0, 22.0)          # where the concourse crosses the hall between the wings
# Wings: (x0, y0 of the outline, rooms north, rooms south); 2 m halls to the perimeter, 3 m between wings.
BUILDINGS = [(2.0, 2.0, 6, 5), (29.5, 2.0, 5, 4), (2.0, 23.5, 4, 6), (29.5, 23.5, 6, 6)]


def _partitions(n: int) -> list[float]:
    """Partition-wall centres (x, relative to the outline) that split a side into ``n`` equal rooms."""
    inner = B_W - 2 * OUTER
    return [OUTER + inner * k / n for k in range(1, n)]


def rooms() -> list[tuple[float, float, float, float]]:
    """Clear rectangles (site coordinates) of every room, building by building, north then south."""
    out = []
    for bx, by, n_north, n_south in BUILDINGS:
        for n, y0, y1 in ((n_north, CORRIDOR[1] + INNER, B_H - OUTER), (n_south, OUTER, CORRIDOR[0] - INNER)):
            edges = [OUTER] + [p for x in _partitions(n) for p in (x - INNER / 2, x + INNER / 2)] + [B_W - OUTER]
            out += [(bx + edges[i], by + y0, bx + edges[i + 1], by + y1) for i in range(0, len(edges), 2)]
    return out


def _building(grid, meta, bx: float, by: float, n_north: int, n_south: int) -> None:
    fill(grid, meta, bx, by, bx + B_W, by + B_H, OCCUPIED)
    fill(grid, meta, bx + OUTER, by + OUTER, bx + B_W - OUTER, by + B_H - OUTER, FREE)
    # Corridor walls, one door per room, centred in the room.
    for n, y0 in ((n_north, CORRIDOR[1]), (n_south, CORRIDOR[0] - INNER)):
        fill(grid, meta, bx, by + y0, bx + B_W, by + y0 + INNER, OCCUPIED)
        edges = [OUTER, *_partitions(n), B_W - OUTER]
        for a, b in zip(edges, edges[1:]):
            mid = (a + b) / 2
            fill(grid, meta, bx + mid - DOOR / 2, by + y0, bx + mid + DOOR / 2, by + y0 + INNER, FREE)
    for n, y0, y1 in ((n_north, CORRIDOR[1], B_H), (n_south, 0.0, CORRIDOR[0])):
        for x in _partitions(n):
            fill(grid, meta, bx + x - INNER / 2, by + y0, bx + x + INNER / 2, by + y1, OCCUPIED)
    # Both corridor ends are open entrances.
    for x0 in (bx, bx + B_W - OUTER):
        fill(grid, meta, x0, by + CORRIDOR[0], x0 + OUTER, by + CORRIDOR[1], FREE)


def build():
    """Return (grid, meta) for the campus."""
    meta = GridMeta(RES, -MARGIN_M, -MARGIN_M)
    shape = (int(round((HEIGHT + 2 * MARGIN_M) / RES)), int(round((WIDTH + 2 * MARGIN_M) / RES)))
    grid = np.full(shape, UNKNOWN, dtype=np.int8)
    fill(grid, meta, 0.0, 0.0, WIDTH, HEIGHT, OCCUPIED)
    fill(grid, meta, PERIMETER, PERIMETER, WIDTH - PERIMETER, HEIGHT - PERIMETER, FREE)
    for b in BUILDINGS:
        _building(grid, meta, *b)
    check(grid, meta)
    return grid, meta


def check(grid, meta, robot_radius: float = 0.2) -> None:
    """Raise if the perimeter leaks or a room cannot be reached by a robot of ``robot_radius``."""
    floorplan.check(grid, meta, SOURCE, rooms(), "campus", robot_radius)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent))
    args = ap.parse_args(argv)
    grid, meta = build()
    comment = "\n".join([
        "relaymap campus: 56 x 44 m walled site, four 24.5 x 18.5 m office wings on 2 to 3 m halls,",
        f"{len(rooms())} rooms with 0.9 m doors. Built by scenarios/build_campus.py; outside is unknown (solid).",
    ])
    out = save_map(Path(args.out) / "campus_map.yaml", grid, meta, comment=comment)
    print(f"wrote {out} ({grid.shape[1]} x {grid.shape[0]} cells, {len(rooms())} rooms)")


if __name__ == "__main__":
    main()
