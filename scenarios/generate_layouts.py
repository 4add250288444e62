"""Seeded floor plans nobody tuned for: houses and offices for tests and benches (issue 22).

``house(seed)`` and ``office(seed)`` return a ``Layout``: the true map (0.05 m cells, 0.15 m walls, unknown
outside the outline), the source, the clear rectangles of its rooms, corridors, doorways and furniture.
The same seed gives the same plan; every plan passes ``floorplan.check`` (closed outline, every free cell
and every room reachable by a 0.2 m robot from the source).

How a plan is made: the building's outline is cut by straight walls (a guillotine partition), some cuts
leaving a strip between two walls as a corridor. An office takes one of four corridor networks (a
spine, a spine with cross corridors, a ring round a core of rooms, a spine off an entrance hall); a
house splits into a public zone (living room, kitchen, dining) and a private one (a hallway with
bedrooms, baths and closets, maybe a room at its end). The blocks left between corridors are cut into
rooms, a deep block into a front and a back row. A corner room may be dropped from the outline (an L
plan). Doorways (0.8 to 1.0 m) are placed from the corridors outward so every room is reached, a few
rooms get a second door, corridors meet over their full width and a house's living spaces over wide
openings. Furniture (desks, tables, shelves, beds, counters, pillars) is placed per room, flush against
a wall or at least 0.6 m from it, never in front of a doorway or round the source, and a piece is kept
only if the robot can still reach every part of the room it could reach before.

    python -m scenarios.generate_layouts --kind house --seed 3 --out DIR   # DIR/gen_house_3.yaml + map
    relaymap run --scenario DIR/gen_house_3.yaml --robots 3 --range 4

The scenario file takes every section but the map and the source from scenarios/office.yaml.
``load_layout(kind, seed)`` writes the files into a cache folder and returns the loaded Scenario.
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy import ndimage

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from mapcore.mapio import save_map
from scenarios import floorplan

RES = 0.05
CELLS_PER_M = 20
WALL = 3            # cells: every wall is 0.15 m
MARGIN = 10         # cells of unknown round the outline (0.5 m)
JAMB = 4            # cells of wall kept either side of a doorway (0.2 m)
DOOR_MIN_M = 0.8
CORRIDOR_MIN_M = 1.2
ROBOT_RADIUS = 0.2
FURNITURE_GAP_M = 0.6   # furniture is flush against a wall or at least this far from walls and other pieces
KINDS = ("house", "office")
LIVING = ("living", "kitchen", "dining", "entry", "hallway")   # a house's spaces joined by wide openings
OFFICE_YAML = Path(__file__).resolve().parent / "office.yaml"


def m(x: float) -> int:
    """Metres to whole cells."""
    return int(round(x * CELLS_PER_M))


def _metres(rect) -> tuple:
    """A cell rectangle (x0, y0, x1, y1, half-open) in metres of the building frame."""
    return tuple(round(v * RES, 4) for v in rect)


@dataclass
class Space:
    """A clear rectangle of floor between walls (cells, half-open): a corridor, a hall, a room, or a
    corner cut out of the outline (``outside``)."""

    rect: tuple
    kind: str           # corridor | hall | room | outside
    use: str            # corridor, hallway, lobby, office, meeting, open, storage, living, kitchen, ...
    doors: list = field(default_factory=list)


@dataclass
class Layout:
    """A generated plan: the true map and what the tests check it against (all in metres)."""

    kind: str
    seed: int
    name: str
    grid: np.ndarray
    meta: GridMeta
    source: tuple
    rooms: list          # clear rectangles of every room, hall and corridor (floorplan.check's rooms)
    corridors: list      # clear rectangles of the corridors (a house's hallway included)
    doors: list          # (x0, y0, x1, y1, width_m, axis): the opening cut through a wall; axis 0 = a wall along y
    furniture: list      # (what, (x0, y0, x1, y1))
    size_m: tuple        # outline (width, height)
    plan: str            # which corridor network / house arrangement
    description: str = ""


class _Retry(Exception):
    """This attempt's draw cannot be finished; the next attempt draws again (still deterministic)."""


# ---------------------------------------------------------------------------------------- partition
def _cut(rect, axis: int, at: int):
    """Two rectangles either side of a wall whose first cell is ``at`` (axis 0: a wall along y at x = at)."""
    x0, y0, x1, y1 = rect
    if axis == 0:
        return (x0, y0, at, y1), (at + WALL, y0, x1, y1)
    return (x0, y0, x1, at), (x0, at + WALL, x1, y1)


def _strip(rect, axis: int, lo: int, width: int):
    """(before, strip, after): a strip of clear ``width`` from ``lo`` across ``rect`` with a wall each side it
    does not share with ``rect``'s own edge; before / after are None where the strip touches that edge."""
    a0, a1 = (rect[0], rect[2]) if axis == 0 else (rect[1], rect[3])
    before = after = None
    rest = rect
    if lo > a0:
        before, rest = _cut(rect, axis, lo - WALL)
    hi = lo + width
    if hi < a1:
        strip, after = _cut(rest, axis, hi)
    else:
        strip = rest
    return before, strip, after


def _lengths(total: int, lo: int, hi: int, rng) -> list[int]:
    """Piece lengths in [lo, hi] cells that with a wall between each fill ``total``; [] if none fit."""
    n_min = max(1, math.ceil((total + WALL) / (hi + WALL)))
    n_max = (total + WALL) // (lo + WALL)
    if n_max < n_min:
        return []
    n = int(rng.integers(n_min, n_max + 1))
    slack = total - n * lo - (n - 1) * WALL
    cap = hi - lo
    extra = np.zeros(n, int)
    weights = rng.uniform(0.2, 1.0, n)
    while slack > 0:
        room = extra < cap
        share = weights * room
        add = np.minimum(np.floor(slack * share / share.sum()).astype(int), cap - extra)
        if add.sum() == 0:  # the last cells go one at a time to pieces with room left
            add[int(np.flatnonzero(room)[0])] = 1
        extra += add
        slack -= int(add.sum())
    return [lo + int(e) for e in extra]


def _row(rect, axis: int, lo_m: float, hi_m: float, rng) -> list:
    """``rect`` cut by walls across ``axis`` into pieces lo_m..hi_m long (one piece if it is shorter)."""
    a0, a1 = (rect[0], rect[2]) if axis == 0 else (rect[1], rect[3])
    lengths = _lengths(a1 - a0, m(lo_m), m(hi_m), rng) or [a1 - a0]
    out, pos = [], a0
    for n in lengths:
        out.append((pos, rect[1], pos + n, rect[3]) if axis == 0 else (rect[0], pos, rect[2], pos + n))
        pos += n + WALL
    return out


def _w(rect) -> int:
    return rect[2] - rect[0]


def _h(rect) -> int:
    return rect[3] - rect[1]


def _shared(a, b):
    """The wall between clear rectangles ``a`` and ``b`` if they face each other across one wall:
    (axis, wall start, lo, hi): axis 0 for a wall along y (first wall cell x = start, overlap y lo..hi);
    else None."""
    for axis in (0, 1):
        p0, p1 = (0, 2) if axis == 0 else (1, 3)   # the coordinates across the wall
        q0, q1 = (1, 3) if axis == 0 else (0, 2)   # along it
        for u, v in ((a, b), (b, a)):
            if u[p1] + WALL == v[p0]:
                lo, hi = max(u[q0], v[q0]), min(u[q1], v[q1])
                if hi > lo:
                    return axis, u[p1], lo, hi
    return None


def _side_toward(rect, wall) -> int:
    """Which side of ``rect`` a wall (from ``_shared``) lies on: 0 west, 1 south, 2 east, 3 north."""
    axis, start = wall[0], wall[1]
    if axis == 0:
        return 2 if start == rect[2] else 0
    return 3 if start == rect[3] else 1


# ------------------------------------------------------------------------------------- the plans
def _office_plan(rng, interior):
    """Corridors, halls and room blocks of an office; (plan name, open spaces, blocks)."""
    x0, y0, x1, y1 = interior
    hi = y1 - y0
    cw = m(rng.uniform(1.3, 2.2))
    open_spaces: list[Space] = []
    blocks: list = []
    plan = str(rng.choice(["spine", "cross", "ring", "lobby"]))
    if plan == "ring" and hi < 2 * m(3.0) + 2 * cw + m(3.2) + 4 * WALL:
        plan = "cross"
    rest = interior
    if plan == "lobby":
        hall_w = m(rng.uniform(3.5, 6.0))
        if rng.random() < 0.5:
            hall, rest = _cut(interior, 0, x0 + hall_w)
        else:
            rest, hall = _cut(interior, 0, x1 - hall_w - WALL)
        open_spaces.append(Space(hall, "hall", "lobby"))
    if plan == "ring":
        wl, wr = m(rng.uniform(1.3, 1.8)), m(rng.uniform(1.3, 1.8))
        _, link_w, mid = _strip(interior, 0, x0, wl)
        inset = m(rng.uniform(3.0, 4.5)) if rng.random() < 0.4 else 0
        before, link_e, end = _strip(mid, 0, mid[2] - inset - (WALL if inset else 0) - wr, wr)
        mid = before
        open_spaces += [Space(link_w, "corridor", "corridor"), Space(link_e, "corridor", "corridor")]
        if end is not None:
            blocks.append(end)
        ds = m(rng.uniform(3.0, 5.0)) if rng.random() < 0.8 else 0
        dn = m(rng.uniform(3.0, 5.0)) if rng.random() < 0.8 else 0
        cw2 = m(rng.uniform(1.3, 2.0))
        low = y0 + (ds + WALL if ds else 0)
        south, c1, upper = _strip(mid, 1, low, cw)
        top = upper[3] - (dn + WALL if dn else 0) - cw2
        if top - upper[1] < m(3.2) + WALL:  # the core needs room for a row of rooms
            raise _Retry
        core, c2, north = _strip(upper, 1, top, cw2)
        open_spaces += [Space(c1, "corridor", "corridor"), Space(c2, "corridor", "corridor")]
        blocks += [b for b in (south, core, north) if b is not None]
        return plan, open_spaces, blocks
    rx0, ry0, rx1, ry1 = rest
    if hi >= 2 * m(3.0) + cw + 2 * WALL and rng.random() < 0.85:
        ds = m(rng.uniform(3.0, (hi - cw - 2 * WALL) / CELLS_PER_M - 3.0))
        south, spine, north = _strip(rest, 1, ry0 + ds + WALL, cw)
    else:  # single-loaded: the corridor runs along an outer wall
        if rng.random() < 0.5:
            south, spine, north = _strip(rest, 1, ry0, cw)
        else:
            south, spine, north = _strip(rest, 1, ry1 - cw, cw)
    open_spaces.append(Space(spine, "corridor", "corridor"))
    sides = [b for b in (south, north) if b is not None]
    if plan == "cross" and _w(rest) > m(9.0):
        which = [s for s in sides if rng.random() < 0.7] or sides[:1]
        shared_x = None
        for block in sides:
            if block not in which:
                blocks.append(block)
                continue
            cw2 = m(rng.uniform(1.2, 1.8))
            if shared_x is not None and rng.random() < 0.6:
                lo = shared_x                      # a full crossing
            elif rng.random() < 0.25:
                lo = block[0] if rng.random() < 0.5 else block[2] - cw2   # along an end wall: an L or a U
            else:
                lo = block[0] + m(rng.uniform(2.8, (_w(block) - cw2) / CELLS_PER_M - 2.8))
            shared_x = lo
            a, cross, b = _strip(block, 0, lo, cw2)
            open_spaces.append(Space(cross, "corridor", "corridor"))
            blocks += [x for x in (a, b) if x is not None]
    else:
        blocks += sides
    return plan, open_spaces, blocks


def _office_rooms(block, open_spaces, rng, open_plan: bool) -> list[Space]:
    """A block's rooms, in a row along the corridor it faces (two rows when deep)."""
    faces = [(s, w) for s in open_spaces if (w := _shared(block, s.rect)) is not None and w[3] - w[2] >= m(1.2)]
    if not faces:
        raise _Retry
    best = max(faces, key=lambda f: f[1][3] - f[1][2])
    side = _side_toward(block, best[1])
    along = 0 if side in (1, 3) else 1        # rooms are cut by walls across the corridor's direction
    depth = _h(block) if along == 0 else _w(block)
    opposite = (side + 2) % 4
    opposite_faces = any(_side_toward(block, w) == opposite for _, w in faces)
    rows = [block]
    if depth > m(6.5):
        front = m(rng.uniform(3.0, 4.5)) if not opposite_faces else depth // 2 + m(rng.uniform(-0.8, 0.8))
        if depth - front - WALL >= m(2.6):
            axis = 1 if along == 0 else 0
            first = (block[1] if axis == 1 else block[0]) + (front if side in (0, 1) else depth - front - WALL)
            rows = list(_cut(block, axis, first))
    out = []
    for r in rows:
        lo, hi = (6.0, 10.0) if open_plan else (2.4, 5.2)
        for rect in _row(r, along, lo, hi, rng):
            area = _w(rect) * _h(rect) * RES * RES
            if min(_w(rect), _h(rect)) < m(1.8):
                raise _Retry
            use = ("open" if area > 28 else "storage" if area < 7.5 else
                   str(rng.choice(["office", "office", "meeting"])) if area > 12 else "office")
            out.append(Space(rect, "room", use))
    return out


def _house_plan(rng, interior):
    """A house's spaces: the public zone, the hallway and its rooms; (plan name, spaces)."""
    x0, y0, x1, y1 = interior
    wi, hi = x1 - x0, y1 - y0
    pub_w = m(rng.uniform(0.38, 0.5) * wi / CELLS_PER_M)
    east = rng.random() < 0.5
    if east:
        private, public = _cut(interior, 0, x1 - pub_w - WALL)
    else:
        public, private = _cut(interior, 0, x0 + pub_w)
    spaces: list[Space] = []
    # Public zone: two or three spaces one above the other, the largest the living room.
    parts = _row(public, 1, 3.0, 7.5, rng)
    if len(parts) == 1:
        parts = list(_cut(public, 1, public[1] + _h(public) // 2))
    order = sorted(range(len(parts)), key=lambda i: -_h(parts[i]))
    uses = ["living", "kitchen", "dining"]
    for k, i in enumerate(order):
        use = uses[k] if k < 3 else "dining"
        rect = parts[i]
        if use != "living" and _h(rect) < m(3.2):
            use = "entry"
        if use == "kitchen" and _w(rect) > m(7.0) and rng.random() < 0.6:
            a, b = _cut(rect, 0, rect[0] + _w(rect) // 2 + m(rng.uniform(-0.8, 0.8)))
            spaces += [Space(a, "room", "kitchen"), Space(b, "room", "dining")]
            continue
        spaces.append(Space(rect, "room", use))
    # Private zone: a hallway from the public zone's wall, maybe a room across its far end.
    cw = m(rng.uniform(1.25, 1.5))
    near, end = private, None
    if _w(private) > m(7.5) and rng.random() < 0.45:
        end_w = m(rng.uniform(2.8, 4.0))
        if east:
            end, near = _cut(private, 0, private[0] + end_w)
        else:
            near, end = _cut(private, 0, private[2] - end_w - WALL)
    lo = m(rng.uniform(2.6, (hi - cw - 2 * WALL) / CELLS_PER_M - 2.6))
    south, hall, north = _strip(near, 1, near[1] + lo + WALL, cw)
    spaces.append(Space(hall, "corridor", "hallway"))
    if end is not None:
        spaces.append(Space(end, "room", str(rng.choice(["bedroom", "study"]))))
    for block in (south, north):
        rows = [block]
        if _h(block) > m(5.2):  # a deep side: a back row of baths and closets behind the bedrooms
            back = m(rng.uniform(1.8, 2.4))
            if block is south:
                rows = list(_cut(block, 1, block[1] + back))[::-1]
            else:
                rows = list(_cut(block, 1, block[3] - back - WALL))
        for k, r in enumerate(rows):
            pieces = _row(r, 0, 2.0, 4.6, rng)
            for rect in pieces:
                small = _w(rect) < m(2.6) or _h(rect) < m(2.6)
                if k == 1:
                    use = "bath" if rng.random() < 0.5 else "closet"
                else:
                    use = "bath" if small else "bedroom"
                spaces.append(Space(rect, "room", use))
    if not any(s.use == "bath" for s in spaces):
        rooms = [s for s in spaces if s.use == "bedroom"]
        if rooms:
            min(rooms, key=lambda s: _w(s.rect) * _h(s.rect)).use = "bath"
    plan = f"public {'east' if east else 'west'}, hallway" + (", end room" if end is not None else "")
    return plan, spaces


# ------------------------------------------------------------------------------------------ doors
def _door(space_a: Space, space_b: Space, wall, width: int, rng, grid, meta, doors) -> bool:
    """Cut a doorway of ``width`` cells through the wall between two spaces; False if it does not fit."""
    axis, start, lo, hi = wall
    if hi - lo < width + 2 * JAMB:
        return False
    a, b = lo + JAMB, hi - JAMB - width
    if rng.random() < 0.5:  # most doors sit near a corner
        p = a + int(rng.integers(0, min(b - a, m(0.4)) + 1)) if rng.random() < 0.5 else \
            b - int(rng.integers(0, min(b - a, m(0.4)) + 1))
    else:
        p = int(rng.integers(a, b + 1))
    rect = (start, p, start + WALL, p + width) if axis == 0 else (p, start, p + width, start + WALL)
    _fill(grid, meta, rect, FREE)
    door = (rect, width, axis)
    doors.append(door)
    space_a.doors.append(door)
    space_b.doors.append(door)
    return True


def _open(space_a: Space, space_b: Space, wall, grid, meta, doors) -> None:
    """Take away the wall between two spaces over their whole overlap (corridors meeting)."""
    axis, start, lo, hi = wall
    rect = (start, lo, start + WALL, hi) if axis == 0 else (lo, start, hi, start + WALL)
    _fill(grid, meta, rect, FREE)
    door = (rect, hi - lo, axis)
    doors.append(door)
    space_a.doors.append(door)
    space_b.doors.append(door)


def _connect(spaces: list[Space], root: Space, rng, grid, meta, house: bool) -> list:
    """Doorways from ``root`` outward until every space is reached; then a few second doors."""
    doors: list = []
    live = [s for s in spaces if s.kind != "outside"]
    walls = {(i, j): w for i, a in enumerate(live) for j, b in enumerate(live) if i < j
             and (w := _shared(a.rect, b.rect)) is not None}

    def wall(i, j):
        return walls.get((min(i, j), max(i, j)))

    reached = {live.index(root)}
    pending = set(range(len(live))) - reached
    door_w = (lambda: m(rng.uniform(0.8, 0.9))) if house else (lambda: m(rng.uniform(0.85, 1.0)))
    while pending:
        # corridors and halls first (they join over their width), then a house's living spaces (wide
        # openings), then rooms off a corridor or a hall, then rooms off rooms
        width = door_w()
        options = []
        for j in sorted(pending):
            for i in sorted(reached):
                w = wall(i, j)
                if w is None:
                    continue
                a, b = live[i], live[j]
                both_open = a.kind in ("corridor", "hall") and b.kind in ("corridor", "hall")
                living = house and a.use in LIVING and b.use in LIVING
                rank = 0 if both_open else 1 if living else 2 if a.kind in ("corridor", "hall") else 3
                need = m(CORRIDOR_MIN_M) if both_open else \
                    m(1.2) + 2 * JAMB if living else width + 2 * JAMB
                if w[3] - w[2] >= need:
                    options.append((rank, j, i, w))
        if not options:
            raise _Retry
        best_rank = min(o[0] for o in options)
        choice = [o for o in options if o[0] == best_rank]
        rank, j, i, w = choice[int(rng.integers(len(choice)))]
        a, b = live[i], live[j]
        if rank == 0:
            _open(a, b, w, grid, meta, doors)
        elif rank == 1:
            _door(a, b, w, min(w[3] - w[2] - 2 * JAMB, m(rng.uniform(1.2, 2.6))), rng, grid, meta, doors)
        else:
            _door(a, b, w, width, rng, grid, meta, doors)
        reached.add(j)
        pending.discard(j)
    # Second doors between neighbouring rooms: loops through rooms, as real floors have.
    for (i, j), w in sorted(walls.items()):
        a, b = live[i], live[j]
        if a.kind == "room" and b.kind == "room" and rng.random() < 0.12 and \
                not any(d in b.doors for d in a.doors):
            _door(a, b, w, door_w(), rng, grid, meta, doors)
    return doors


# -------------------------------------------------------------------------------------- furniture
# Pieces per use: (what, length along a wall or its long side in m (lo, hi), depth (lo, hi), how placed,
# chance, count (lo, hi)). "wall": against a wall, its length along it; "free": standing in the room.
PIECES = {
    "office": [
        ('desk', (1.2, 1.8), (0.6, 0.8), 'wall', 1.0, (1, 3)),
        ('shelf', (0.8, 2.0), (0.3, 0.45), 'wall', 0.7, (1, 1)),
        ('cabinet', (0.5, 0.6), (0.45, 0.6), 'wall', 0.4, (1, 1)),
        ('pillar', (0.3, 0.5), None, 'free', 0.15, (1, 1)),
    ],
    "meeting": [
        ('table', (1.8, 3.6), (0.9, 1.4), 'free', 1.0, (1, 1)),
        ('shelf', (0.8, 1.8), (0.3, 0.45), 'wall', 0.5, (1, 1)),
    ],
    "open": [
        ('desk island', (2.4, 3.6), (1.2, 1.6), 'free', 1.0, (2, 5)),
        ('pillar', (0.3, 0.5), None, 'free', 0.8, (1, 3)),
        ('shelf', (1.0, 2.4), (0.35, 0.5), 'wall', 0.8, (1, 2)),
    ],
    "storage": [
        ('shelf', (1.0, 2.5), (0.4, 0.6), 'wall', 1.0, (2, 3)),
    ],
    "lobby": [
        ('pillar', (0.3, 0.6), None, 'free', 1.0, (2, 4)),
        ('counter', (1.6, 2.4), (0.6, 0.8), 'free', 0.7, (1, 1)),
        ('bench', (1.2, 2.0), (0.45, 0.5), 'wall', 0.5, (1, 2)),
    ],
    "living": [
        ('sofa', (1.8, 2.4), (0.8, 0.95), 'wall', 1.0, (1, 1)),
        ('coffee table', (0.8, 1.2), (0.5, 0.7), 'free', 0.8, (1, 1)),
        ('tv unit', (1.2, 2.0), (0.4, 0.45), 'wall', 0.7, (1, 1)),
        ('armchair', (0.75, 0.85), (0.75, 0.85), 'free', 0.5, (1, 2)),
        ('bookshelf', (0.8, 1.6), (0.3, 0.4), 'wall', 0.5, (1, 1)),
    ],
    "kitchen": [
        ('counter', (1.8, 3.6), (0.6, 0.65), 'wall', 1.0, (1, 2)),
        ('island', (1.2, 2.0), (0.8, 1.0), 'free', 0.5, (1, 1)),
        ('fridge', (0.7, 0.75), (0.65, 0.7), 'wall', 0.8, (1, 1)),
    ],
    "dining": [
        ('table', (1.4, 2.2), (0.8, 1.0), 'free', 1.0, (1, 1)),
        ('sideboard', (1.0, 1.6), (0.4, 0.5), 'wall', 0.5, (1, 1)),
    ],
    "entry": [
        ('shoe shelf', (0.8, 1.2), (0.3, 0.4), 'wall', 0.8, (1, 1)),
    ],
    "bedroom": [
        ('bed', (0.9, 1.8), (2.0, 2.1), 'wall', 1.0, (1, 1)),
        ('wardrobe', (1.0, 2.0), (0.55, 0.65), 'wall', 0.8, (1, 1)),
        ('desk', (1.0, 1.4), (0.5, 0.65), 'wall', 0.4, (1, 1)),
        ('nightstand', (0.4, 0.5), (0.4, 0.45), 'wall', 0.5, (1, 1)),
    ],
    "study": [
        ('desk', (1.2, 1.8), (0.6, 0.8), 'wall', 1.0, (1, 2)),
        ('bookshelf', (0.8, 2.0), (0.3, 0.4), 'wall', 0.9, (1, 2)),
    ],
    "bath": [
        ('tub', (1.5, 1.7), (0.7, 0.75), 'wall', 0.6, (1, 1)),
        ('vanity', (0.6, 1.2), (0.45, 0.55), 'wall', 1.0, (1, 1)),
    ],
    "closet": [
        ('shelf', (0.8, 1.6), (0.4, 0.5), 'wall', 1.0, (1, 2)),
    ],
}


def _fill(grid, meta, rect, value) -> None:
    """floorplan.fill of a cell rectangle of the building frame: its edges lie between cell centres."""
    x0, y0, x1, y1 = rect
    floorplan.fill(grid, meta, x0 * RES, y0 * RES, x1 * RES, y1 * RES, value)


def _cells(grid, rect):
    """The grid's view of a building-frame cell rectangle."""
    x0, y0, x1, y1 = rect
    return grid[MARGIN + y0:MARGIN + y1, MARGIN + x0:MARGIN + x1]


def _keep_clear(space: Space, source_cell) -> list:
    """Rectangles of ``space`` no furniture may touch: 1 m in front of each doorway, 0.25 m wider either
    side, and 1.4 m round the source."""
    x0, y0, x1, y1 = space.rect
    out = []
    deep, wide = m(1.0), m(0.25)
    for (dx0, dy0, dx1, dy1), _, axis in space.doors:
        if axis == 0:   # a doorway in the room's west or east wall
            out.append((x0, dy0 - wide, x0 + deep, dy1 + wide) if dx1 == x0 else
                       (x1 - deep, dy0 - wide, x1, dy1 + wide))
        else:           # in its south or north wall
            out.append((dx0 - wide, y0, dx1 + wide, y0 + deep) if dy1 == y0 else
                       (dx0 - wide, y1 - deep, dx1 + wide, y1))
    if source_cell is not None:
        sx, sy = source_cell
        r = m(1.4)
        out.append((sx - r, sy - r, sx + r, sy + r))
    return out


def _overlaps(a, b, gap: int = 0) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


def _robot_space(free: np.ndarray) -> np.ndarray:
    """Cells a robot's centre may take: farther from any solid cell (or the room's edge) than its radius
    and the half cell the distance transform measures to (as floorplan.check)."""
    d = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1] * RES
    return d > ROBOT_RADIUS + RES / 2


def _place_furniture(space: Space, grid, meta, rng, source_cell) -> list:
    """Place ``space``'s pieces one by one; a piece stays only where it keeps the room's free cells in
    one piece and leaves every place the robot could reach in the bare room reachable from its doors."""
    x0, y0, x1, y1 = space.rect
    room = _cells(grid, space.rect)
    clear = _keep_clear(space, source_cell)
    placed: list = []
    gap = m(FURNITURE_GAP_M)
    for what, length, depth, how, chance, count in PIECES.get(space.use, []):
        for _ in range(int(rng.integers(count[0], count[1] + 1)) if rng.random() < chance else 0):
            for _try in range(25):
                ln = m(rng.uniform(*length))
                dp = ln if depth is None else m(rng.uniform(*depth))
                if how == "wall":
                    side = int(rng.integers(4))
                    along_w = side in (1, 3)
                    w, h = (ln, dp) if along_w else (dp, ln)
                    span = (x1 - x0) if along_w else (y1 - y0)
                    if ln > span:
                        continue
                    if rng.random() < 0.4:   # in a corner
                        off = 0 if rng.random() < 0.5 else span - ln
                    elif span - ln >= 2 * gap:
                        off = int(rng.integers(gap, span - ln - gap + 1))
                    else:
                        continue
                    if along_w:
                        px = x0 + off
                        py = y0 if side == 1 else y1 - h
                    else:
                        py = y0 + off
                        px = x0 if side == 0 else x1 - w
                else:
                    w, h = (ln, dp) if rng.random() < 0.5 else (dp, ln)
                    if x1 - x0 - w < 2 * gap or y1 - y0 - h < 2 * gap:
                        continue
                    px = int(rng.integers(x0 + gap, x1 - gap - w + 1))
                    py = int(rng.integers(y0 + gap, y1 - gap - h + 1))
                rect = (px, py, px + w, py + h)
                # flush against a wall or a passage's width from it, and a passage from every other piece
                gaps = (px - x0, py - y0, x1 - rect[2], y1 - rect[3])
                if any(0 < g < gap for g in gaps) or any(_overlaps(rect, c) for c in clear) or \
                        any(_overlaps(rect, p, gap) for _, p in placed):
                    continue
                trial = room.copy()
                trial[py - y0:rect[3] - y0, px - x0:rect[2] - x0] = OCCUPIED
                free = trial == FREE
                if ndimage.label(free)[1] != 1:
                    continue
                reach = _robot_space(free)
                lab, _ = ndimage.label(reach, structure=np.ones((3, 3), bool))
                # the door fronts are kept clear, so one component of robot space keeps every part of the
                # room that the robot can take reachable from every doorway
                if lab.max() != 1:
                    continue
                room[:] = trial
                placed.append((what, rect))
                break
    return placed


# ---------------------------------------------------------------------------------------- building
def _attempt(kind: str, seed: int, attempt: int) -> Layout:
    rng = np.random.default_rng([KINDS.index(kind), seed, attempt])
    if kind == "office":
        wm, hm = rng.uniform(16.0, 26.0), rng.uniform(11.0, 18.0)
    else:
        wm, hm = rng.uniform(12.0, 20.0), rng.uniform(10.0, 15.0)
    W, H = 2 * m(wm / 2), 2 * m(hm / 2)   # whole 0.1 m
    meta = GridMeta(RES, -MARGIN * RES, -MARGIN * RES)
    grid = np.full((H + 2 * MARGIN, W + 2 * MARGIN), UNKNOWN, dtype=np.int8)
    _fill(grid, meta, (0, 0, W, H), OCCUPIED)
    interior = (WALL, WALL, W - WALL, H - WALL)
    if kind == "office":
        plan, open_spaces, blocks = _office_plan(rng, interior)
        open_plan = rng.random() < 0.35
        spaces = list(open_spaces)
        for k, block in enumerate(blocks):
            spaces += _office_rooms(block, open_spaces, rng, open_plan and k == 0)
        corridors = [s for s in spaces if s.kind == "corridor"]
        halls = [s for s in spaces if s.kind == "hall"]
        root = halls[0] if halls and rng.random() < 0.5 else max(corridors, key=lambda s: max(_w(s.rect), _h(s.rect)))
    else:
        plan, spaces = _house_plan(rng, interior)
        root = next(s for s in spaces if s.use == "living")
    # An L plan: a corner room that is not the source's is left out of the outline.
    if rng.random() < (0.45 if kind == "house" else 0.3):
        corner = [s for s in spaces if s.kind == "room" and s is not root and s.use not in ("living", "bath")
                  and (s.rect[0] == WALL) != (s.rect[2] == W - WALL) and (s.rect[1] == WALL) != (s.rect[3] == H - WALL)
                  and _w(s.rect) * _h(s.rect) < 0.2 * W * H]
        if corner:
            cut = corner[int(rng.integers(len(corner)))]
            cut.kind = "outside"
            plan += ", L outline"
    for s in spaces:
        if s.kind != "outside":
            _fill(grid, meta, s.rect, FREE)
    doors = _connect(spaces, root, rng, grid, meta, kind == "house")
    for s in spaces:
        if s.kind == "outside":  # out to the outline, so no stub of outer wall is left round it
            x0, y0, x1, y1 = s.rect
            _fill(grid, meta, (0 if x0 == WALL else x0, 0 if y0 == WALL else y0,
                               W if x1 == W - WALL else x1, H if y1 == H - WALL else y1), UNKNOWN)
    # The source: in the living room, the hall or a corridor, clear of the walls.
    rx0, ry0, rx1, ry1 = root.rect
    if root.kind == "corridor":
        along = _w(root.rect) >= _h(root.rect)
        t = float(rng.choice([0.1, 0.5, 0.9]))
        sx = rx0 + int(t * (rx1 - rx0)) if along else (rx0 + rx1) // 2
        sy = (ry0 + ry1) // 2 if along else ry0 + int(t * (ry1 - ry0))
        sx = min(max(sx, rx0 + m(0.8)), rx1 - m(0.8)) if along else sx
        sy = sy if along else min(max(sy, ry0 + m(0.8)), ry1 - m(0.8))
    else:
        sx = int(rng.integers(rx0 + m(1.0), max(rx0 + m(1.0), rx1 - m(1.0)) + 1))
        sy = int(rng.integers(ry0 + m(1.0), max(ry0 + m(1.0), ry1 - m(1.0)) + 1))
    source = (round((sx + 0.5) * RES, 3), round((sy + 0.5) * RES, 3))
    furniture = []
    for s in spaces:
        if s.kind in ("room", "hall"):
            furniture += _place_furniture(s, grid, meta, rng, (sx, sy) if s is root else None)
    live = [s for s in spaces if s.kind != "outside"]
    name = f"gen_{kind}_{seed}"
    layout = Layout(
        kind=kind, seed=seed, name=name, grid=grid, meta=meta, source=source,
        rooms=[_metres(s.rect) for s in live],
        corridors=[_metres(s.rect) for s in live if s.kind == "corridor"],
        doors=[(*_metres(r), round(width * RES, 3), axis) for r, width, axis in doors],
        furniture=[(what, _metres(r)) for what, r in furniture],
        size_m=(round(W * RES, 2), round(H * RES, 2)), plan=plan)
    n_rooms = sum(s.kind == "room" for s in live)
    layout.description = (f"generated {kind} (scenarios/generate_layouts.py, seed {seed}): {layout.size_m[0]} x "
                          f"{layout.size_m[1]} m, {plan}; {n_rooms} rooms, {len(layout.corridors)} corridors, "
                          f"{len(doors)} doorways, {len(furniture)} pieces of furniture")
    floorplan.check(grid, meta, source, layout.rooms, name, ROBOT_RADIUS)
    return layout


def generate(kind: str, seed: int) -> Layout:
    """The plan of ``kind`` (house or office) for ``seed``: the same every time."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    for attempt in range(50):
        try:
            return _attempt(kind, seed, attempt)
        except (_Retry, RuntimeError):  # a draw that does not fit, or fails floorplan.check: draw again
            continue
    raise RuntimeError(f"no {kind} plan for seed {seed} in 50 draws")


def house(seed: int) -> Layout:
    """A generated house: a public zone and a hallway with bedrooms, baths and closets."""
    return generate("house", seed)


def office(seed: int) -> Layout:
    """A generated office floor: a corridor network with rooms on its blocks."""
    return generate("office", seed)


# ------------------------------------------------------------------------------------------ files
def scenario_doc(layout: Layout, map_file: str) -> dict:
    """The scenario file of ``layout``: every section of scenarios/office.yaml, its own map and source."""
    base = yaml.safe_load(OFFICE_YAML.read_text(encoding="utf-8"))
    doc = {"name": layout.name, "description": layout.description, "map": map_file}
    doc.update({k: v for k, v in base.items() if k not in ("name", "description", "map", "source")})
    doc["source"] = [float(layout.source[0]), float(layout.source[1])]
    return doc


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``path`` unless it already holds ``data``; by rename, so concurrent writers never leave a torn
    file (benches load layouts from several processes)."""
    if path.is_file() and path.read_bytes() == data:
        return
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".")
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def write_layout(layout: Layout, out_dir) -> Path:
    """Write ``layout`` as OUT/NAME_map.{pgm,yaml} and the scenario OUT/NAME.yaml; returns the scenario."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        comment = f"{layout.description}\nOutside the outline is unknown (solid)."
        save_map(Path(tmp) / f"{layout.name}_map.yaml", layout.grid, layout.meta, comment=comment)
        for f in sorted(Path(tmp).iterdir()):
            _write_atomic(out_dir / f.name, f.read_bytes())
    text = f"# {layout.description}\n" + yaml.safe_dump(scenario_doc(layout, f"{layout.name}_map.yaml"),
                                                           sort_keys=False, default_flow_style=None, width=110)
    path = out_dir / f"{layout.name}.yaml"
    _write_atomic(path, text.encode("utf-8"))
    return path


def cache_dir() -> Path:
    """Where ``layout_path`` writes: $RELAYMAP_CACHE/layouts (default ~/.cache/relaymap/layouts)."""
    return Path(os.environ.get("RELAYMAP_CACHE", Path.home() / ".cache" / "relaymap")) / "layouts"


def layout_path(kind: str, seed: int, out_dir=None) -> Path:
    """The scenario file of layout (kind, seed), written (or refreshed) in ``out_dir`` or ``cache_dir()``."""
    return write_layout(generate(kind, seed), out_dir if out_dir is not None else cache_dir())


def load_layout(kind: str, seed: int, robots: int | None = None, range_m: float | None = None,
                run_seed: int = 1, out_dir=None):
    """Layout (kind, seed) as a loaded world.scenario.Scenario (``robots`` / ``range_m`` override the
    file's, ``run_seed`` is the scenario's seed)."""
    from world.scenario import load_scenario

    return load_scenario(str(layout_path(kind, seed, out_dir)), robots=robots, range_m=range_m, seed=run_seed)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", choices=KINDS, required=True)
    ap.add_argument("--seed", type=int, nargs="+", required=True, help="one or more layout seeds")
    ap.add_argument("--out", required=True, help="folder for NAME.yaml (the scenario) and NAME_map.{pgm,yaml}")
    args = ap.parse_args(argv)
    for seed in args.seed:
        layout = generate(args.kind, seed)
        path = write_layout(layout, args.out)
        print(f"wrote {path}: {layout.description}")


if __name__ == "__main__":
    main()
