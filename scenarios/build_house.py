"""Rebuild the TurtleBot3 house as a 0.05 m occupancy map: scenarios/house_map.{pgm,yaml}.

Source: the wall boxes of ROBOTIS-GIT/turtlebot3_simulations turtlebot3_gazebo/models/turtlebot3_house/model.sdf
(Apache-2.0, see LICENSE-house.txt), as listed in /work/shared/maps/turtlebot3_house_walls.csv. Only boxes
that cross the lidar plane (visible_at_0.132m) are drawn; each is a 0.15 m thick rectangle from (x0, y0) to
(x1, y1). The footprint is 15.15 x 10.70 m, drawn with a 0.5 m margin.

At lidar height the outline is NOT closed: the south wall of the living area (y = -0.175) has a 0.9 m
opening between x = 0.662 and 1.562 (Wall_108's two pieces leave a doorway with no lintel), so a flood
fill from the source (-3.0, 1.0) escapes into the yard. This script finds outer openings automatically
(gaps that a morphological closing fills and that touch both the inside and the outside) and seals them
with occupied cells, so the outside cannot be explored. Cells reachable from the source are free; walls
are occupied; everything else (outside, margin) is unknown, which scenarios treat as solid.

Run: python -m scenarios.build_house [--csv PATH] [--out DIR]
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from scipy import ndimage

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta, world_to_cell
from mapcore.mapio import save_map

RES = 0.05
THICKNESS = 0.15
MARGIN_M = 0.5
SOURCE = (-3.0, 1.0)
# Gaps up to about 2 * CLOSE_RADIUS_M wide are candidates for sealing; real outer doors are 0.9 m.
CLOSE_RADIUS_M = 0.7
DEFAULT_CSV = Path("/work/shared/maps/turtlebot3_house_walls.csv")


def read_walls(csv_path) -> list[tuple[float, float, float, float, float]]:
    """(x0, y0, x1, y1, thickness) of every box that crosses the lidar plane."""
    walls = []
    with open(csv_path, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if row["visible_at_0.132m"].strip().lower() == "true":
                walls.append(tuple(float(row[k]) for k in ("x0", "y0", "x1", "y1", "thickness")))
    return walls


def rasterise_boxes(walls, meta: GridMeta, shape) -> np.ndarray:
    """Cells whose centre lies inside any wall box (segment length x thickness, no end caps)."""
    h, w = shape
    xs = meta.origin_x + (np.arange(w) + 0.5) * meta.resolution
    ys = meta.origin_y + (np.arange(h) + 0.5) * meta.resolution
    X, Y = np.meshgrid(xs, ys)
    mask = np.zeros(shape, dtype=bool)
    for x0, y0, x1, y1, t in walls:
        length = float(np.hypot(x1 - x0, y1 - y0))
        ux, uy = (x1 - x0) / length, (y1 - y0) / length
        dx, dy = X - (x0 + x1) / 2, Y - (y0 + y1) / 2
        along = dx * ux + dy * uy
        across = -dx * uy + dy * ux
        # The epsilon keeps cells whose centre sits exactly on a box edge, so abutting boxes leave no slit.
        mask |= (np.abs(along) <= length / 2 + 1e-9) & (np.abs(across) <= t / 2 + 1e-9)
    return mask


def _touches_border(mask: np.ndarray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _region(free: np.ndarray, rc) -> np.ndarray:
    lab, _ = ndimage.label(free)  # 4-connected: a diagonal slip between wall cells is not a passage
    if lab[rc] == 0:
        raise ValueError(f"cell {rc} is not free")
    return lab == lab[rc]


def find_outer_openings(wall: np.ndarray, src_rc, radius_cells: int, thick_cells: int) -> list[np.ndarray]:
    """Masks of the gap fillers that join the source's region to the outside.

    A gap is a run of open cells in line with wall cells on both sides (closing with a horizontal or a
    vertical line element; the house is axis-aligned) whose filler is no thicker than a wall. The
    thickness test keeps hallways, which a closing also fills, from counting as gaps.
    """
    n = 2 * radius_cells + 1
    pad = radius_cells + 1
    padded = np.pad(wall, pad)
    grow = np.ones((3, 3), dtype=bool)
    fillers = []
    for axis, se in ((0, np.ones((1, n), dtype=bool)), (1, np.ones((n, 1), dtype=bool))):
        filler = ndimage.binary_closing(padded, structure=se)[pad:-pad, pad:-pad] & ~wall
        comps, k = ndimage.label(filler, structure=grow)
        for sl, idx in zip(ndimage.find_objects(comps), range(1, k + 1)):
            # axis 0: a gap in a horizontal wall spans columns, so its rows must be wall-thin.
            if sl[axis].stop - sl[axis].start <= thick_cells:
                fillers.append(comps == idx)
    closed = wall.copy()
    for f in fillers:
        closed |= f
    # Outside in the closed world: open cells connected to the border.
    lab, _ = ndimage.label(np.pad(~closed, 1, constant_values=True))
    near_out = ndimage.binary_dilation((lab == lab[0, 0])[1:-1, 1:-1], structure=grow)
    near_in = ndimage.binary_dilation(_region(~closed, src_rc), structure=grow)
    # Interior doorways touch only the inside; sealing them would cut rooms off.
    return [f for f in fillers if (f & near_out).any() and (f & near_in).any()]


def build(csv_path=DEFAULT_CSV):
    """Return (grid, meta, notes) for the house; notes describe the sealed openings."""
    walls = read_walls(csv_path)
    half = THICKNESS / 2
    # Box extents (vertical walls stick out by half a thickness in x, horizontal ones in y).
    x_min = min(min(w[0], w[2]) - (half if w[0] == w[2] else 0) for w in walls)
    x_max = max(max(w[0], w[2]) + (half if w[0] == w[2] else 0) for w in walls)
    y_min = min(min(w[1], w[3]) - (half if w[1] == w[3] else 0) for w in walls)
    y_max = max(max(w[1], w[3]) + (half if w[1] == w[3] else 0) for w in walls)
    meta = GridMeta(RES, round(x_min - MARGIN_M, 3), round(y_min - MARGIN_M, 3))
    shape = (int(np.ceil((y_max - meta.origin_y + MARGIN_M) / RES - 1e-6)),
             int(np.ceil((x_max - meta.origin_x + MARGIN_M) / RES - 1e-6)))
    wall = rasterise_boxes(walls, meta, shape)
    src_rc = world_to_cell(meta, *SOURCE)

    notes = [f"footprint {x_max - x_min:.2f} x {y_max - y_min:.2f} m "
             f"(x {x_min:.3f}..{x_max:.3f}, y {y_min:.3f}..{y_max:.3f})"]
    escaped = _touches_border(_region(~wall, src_rc))
    notes.append("outline closed at lidar height" if not escaped else
                 "outline NOT closed at lidar height: flood fill from the source escapes")
    if escaped:
        for comp in find_outer_openings(wall, src_rc, int(round(CLOSE_RADIUS_M / RES)),
                                        int(np.ceil(THICKNESS / RES)) + 1):
            r, c = np.nonzero(comp)
            x0, x1 = meta.origin_x + c.min() * RES, meta.origin_x + (c.max() + 1) * RES
            y0, y1 = meta.origin_y + r.min() * RES, meta.origin_y + (r.max() + 1) * RES
            notes.append(f"sealed outer opening x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f} "
                         f"({comp.sum()} cells set occupied)")
            wall |= comp
        if _touches_border(_region(~wall, src_rc)):
            raise RuntimeError("house outline still open after sealing the detected openings")

    inside = _region(~wall, src_rc)
    grid = np.full(shape, UNKNOWN, dtype=np.int8)
    grid[wall] = OCCUPIED
    grid[inside] = FREE
    return grid, meta, notes


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csv", default=str(DEFAULT_CSV))
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent))
    args = ap.parse_args(argv)
    grid, meta, notes = build(args.csv)
    comment = "\n".join([
        "TurtleBot3 house (turtlebot3_simulations, Apache-2.0: see LICENSE-house.txt),",
        "rebuilt by scenarios/build_house.py from the wall boxes that cross the lidar plane (z = 0.132 m).",
        *notes,
        "Free = reachable from the source (-3.0, 1.0); outside and margin are unknown (solid).",
    ])
    out = save_map(Path(args.out) / "house_map.yaml", grid, meta, comment=comment)
    for n in notes:
        print(n)
    print(f"wrote {out} ({grid.shape[1]} x {grid.shape[0]} cells)")


if __name__ == "__main__":
    main()
