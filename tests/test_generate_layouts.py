"""scenarios/generate_layouts.py: seeded houses and offices that a robot can explore."""
from __future__ import annotations

import numpy as np
import pytest

from mapcore.grid import FREE, OCCUPIED, world_to_cell
from mapcore.mapio import load_map
from scenarios import floorplan
from scenarios import generate_layouts as gen
from world.scenario import builtin_dir, load_scenario

LAYOUTS = [(kind, seed) for kind in gen.KINDS for seed in range(1, 11)]


@pytest.fixture(scope="module")
def layouts():
    return {(k, s): gen.generate(k, s) for k, s in LAYOUTS}


def _cells(layout, rect):
    """The grid cells of a rectangle in metres."""
    x0, y0, x1, y1 = rect
    r0, c0 = world_to_cell(layout.meta, x0 + 0.01, y0 + 0.01)
    r1, c1 = world_to_cell(layout.meta, x1 - 0.01, y1 - 0.01)
    return layout.grid[r0:r1 + 1, c0:c1 + 1]


def test_the_same_seed_gives_the_same_plan(layouts):
    for kind, seed in (("house", 4), ("office", 7)):
        again = gen.generate(kind, seed)
        first = layouts[(kind, seed)]
        assert np.array_equal(first.grid, again.grid) and first.meta == again.meta
        assert (first.source, first.rooms, first.doors, first.furniture) == \
               (again.source, again.rooms, again.doors, again.furniture)
    assert np.array_equal(gen.house(4).grid, layouts[("house", 4)].grid)
    assert np.array_equal(gen.office(7).grid, layouts[("office", 7)].grid)


def test_twenty_plans_are_closed_and_every_room_is_reachable(layouts):
    for (kind, seed), layout in layouts.items():
        floorplan.check(layout.grid, layout.meta, layout.source, layout.rooms, layout.name, robot_radius=0.2)
        w, h = layout.size_m
        lo_w, lo_h = (12, 10) if kind == "house" else (16, 11)
        assert lo_w <= w <= 26 and lo_h <= h <= 18, (kind, seed, layout.size_m)
        assert layout.meta.resolution == 0.05
        assert sum(1 for r in layout.rooms if r not in layout.corridors) >= 3
        # furniture of several kinds and sizes, every piece solid in the map
        sizes = {(round(x1 - x0, 2), round(y1 - y0, 2)) for _, (x0, y0, x1, y1) in layout.furniture}
        assert len(sizes) >= 5 and len({what for what, _ in layout.furniture}) >= 3, (kind, seed)
        for _, rect in layout.furniture:
            assert (_cells(layout, rect) == OCCUPIED).all()


def test_doorways_and_corridors_are_wide_enough_and_kept_clear(layouts):
    for (kind, seed), layout in layouts.items():
        assert layout.corridors, (kind, seed)
        for x0, y0, x1, y1 in layout.corridors:
            assert min(x1 - x0, y1 - y0) >= gen.CORRIDOR_MIN_M - 1e-9
            assert (_cells(layout, (x0, y0, x1, y1)) == FREE).all()  # nothing stands in a corridor
        for x0, y0, x1, y1, width, axis in layout.doors:
            assert width >= gen.DOOR_MIN_M - 1e-9
            thick = x1 - x0 if axis == 0 else y1 - y0
            assert thick == pytest.approx(0.15)  # a doorway goes through one 0.15 m wall
            # the opening and 0.5 m either side of it are free floor: no furniture blocks a doorway
            box = (x0 - 0.5, y0, x1 + 0.5, y1) if axis == 0 else (x0, y0 - 0.5, x1, y1 + 0.5)
            assert (_cells(layout, box) == FREE).all(), (kind, seed, (x0, y0, x1, y1))


def test_seeds_differ_from_each_other_and_from_the_built_in_maps(layouts):
    builtins = [load_map(builtin_dir() / f"{n}_map.yaml")[0] for n in ("house", "office")]
    grids = [layout.grid for layout in layouts.values()] + builtins
    for i in range(len(grids)):
        for j in range(i + 1, len(grids)):
            a, b = grids[i], grids[j]
            if a.shape == b.shape:
                assert np.mean(a != b) > 0.05, (i, j)
    assert len({layout.plan for layout in layouts.values()}) >= 6  # several corridor networks and house plans


def test_the_written_scenario_loads_with_the_office_settings(tmp_path):
    gen.main(["--kind", "house", "--seed", "3", "--out", str(tmp_path)])
    path = tmp_path / "gen_house_3.yaml"
    assert path.is_file() and (tmp_path / "gen_house_3_map.pgm").is_file()
    layout = gen.house(3)
    sc = load_scenario(str(path), robots=3, range_m=4.0)
    office = load_scenario("office")
    assert sc.name == "gen_house_3" and np.array_equal(sc.grid, layout.grid) and sc.meta == layout.meta
    assert tuple(sc.source) == pytest.approx(layout.source)
    assert (sc.lidar, sc.odometry, sc.robot, sc.limits) == (office.lidar, office.odometry, office.robot, office.limits)
    assert len(sc.start_poses) == 3 and sc.radio.range_m == 4.0
    # load_layout: the same scenario straight from (kind, seed), through a cache folder
    again = gen.load_layout("house", 3, robots=3, range_m=4.0, out_dir=tmp_path / "cache")
    assert np.array_equal(again.grid, sc.grid) and again.start_poses == sc.start_poses
    # the files are rewritten only when they change: a second write leaves them as they are
    before = path.stat().st_mtime_ns
    gen.write_layout(layout, tmp_path)
    assert path.stat().st_mtime_ns == before
