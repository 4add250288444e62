import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta, world_to_cell
from mapcore.mapio import load_map, save_map
from mapcore.traversability import clearance_m, reachable_free
from world.scenario import Scenario, ScenarioError, load_scenario, place_robots

SCEN = Path(__file__).resolve().parent.parent / "scenarios"

BASE = """\
name: t
map: m.yaml
source: [1.0, 1.0]
robots: {count: 2, placement: near_source, spacing_m: 0.6}
radio: {range_m: 3.0, occlusion: false, drop_prob: 0.1}
"""


def _room(tmp_path, w=60, h=40):
    g = np.full((h, w), OCCUPIED, dtype=np.int8)
    g[2:-2, 2:-2] = FREE
    save_map(tmp_path / "m.yaml", g, GridMeta(0.05, 0.0, 0.0))
    return g


def _scen(tmp_path, text, name="s.yaml"):
    _room(tmp_path)
    (tmp_path / name).write_text(text)
    return tmp_path / name


def _check_poses(s: Scenario):
    clear = clearance_m(s.grid, s.meta)
    reach = reachable_free(s.grid, s.meta, s.source, s.robot.radius)
    sp = s.robots.spacing_m
    for i, (x, y, th) in enumerate(s.start_poses):
        r, c = world_to_cell(s.meta, x, y)
        assert s.grid[r, c] == FREE and reach[r, c]
        assert clear[r, c] > s.robot.radius + 0.05
        assert math.hypot(x - s.source[0], y - s.source[1]) >= sp - 1e-6
        assert -math.pi < th <= math.pi
        for x2, y2, _ in s.start_poses[i + 1:]:
            assert math.hypot(x - x2, y - y2) >= sp - 1e-6


@pytest.mark.parametrize("name, n", [("house", 3), ("office", 4), ("campus", 30)])
def test_builtin(name, n):
    s = load_scenario(name)
    assert s.name == name and s.n_robots == n and len(s.start_poses) == n
    assert s.grid.dtype == np.int8 and s.meta.resolution == pytest.approx(0.05)
    _check_poses(s)
    again = load_scenario(name)
    assert again.start_poses == s.start_poses  # deterministic
    json.dumps(s.to_dict())
    pub = s.public_dict()
    json.dumps(pub)
    assert "grid" not in pub and "map" not in pub and "odometry" not in pub
    assert set(pub["radio"]) == {"range_m"}
    assert pub["start_poses"] == [list(p) for p in s.start_poses]


def test_overrides():
    s = load_scenario("house", robots=6, range_m=2.5, seed=7, source=(-3.0, 3.0))
    assert s.n_robots == 6 and s.radio.range_m == 2.5 and s.seed == 7 and s.source == (-3.0, 3.0)
    _check_poses(s)
    # Facing away from the source.
    for x, y, th in s.start_poses:
        assert math.cos(th - math.atan2(y - 3.0, x + 3.0)) > 0.999


def test_many_robots_fit_in_house():
    s = load_scenario("house", robots=30)
    assert s.n_robots == 30
    _check_poses(s)


def test_full_file(tmp_path):
    s = load_scenario(str(_scen(tmp_path, BASE)))
    assert s.name == "t" and s.radio == type(s.radio)(range_m=3.0, occlusion=False, drop_prob=0.1)
    assert s.lidar.beams == 360 and s.limits.max_iterations == 100 and s.frontiers.min_size_cells == 8
    assert s.slam.teammate_fixes is True
    assert load_scenario(str(_scen(tmp_path, BASE + "slam: {teammate_fixes: false}\n"))).slam.teammate_fixes is False
    _check_poses(s)


@pytest.mark.parametrize("text, msg", [
    (BASE.replace("range_m: 3.0", "range_m: abc"),
     "scenario s.yaml: radio.range_m: must be a positive number, got 'abc'"),
    (BASE + "colour: red\n", "scenario s.yaml: colour: unknown key"),
    (BASE + "lidar: {beams: 360, range: 3}\n", "scenario s.yaml: lidar.range: unknown key"),
    (BASE + "lidar: {beams: 0}\n", "scenario s.yaml: lidar.beams: must be a positive integer, got 0"),
    (BASE + "lidar: {range_min: 4.0}\n", "scenario s.yaml: lidar.range_min: must be less than"),
    (BASE.replace("drop_prob: 0.1", "drop_prob: 1.5"), "scenario s.yaml: radio.drop_prob: must be a number in [0, 1]"),
    (BASE.replace("occlusion: false", "occlusion: 1"), "scenario s.yaml: radio.occlusion: must be true or false"),
    (BASE.replace("map: m.yaml", "map: nope.yaml"), "scenario s.yaml: map: file not found"),
    (BASE.replace("map: m.yaml\n", ""), "scenario s.yaml: map: required field missing"),
    (BASE.replace("[1.0, 1.0]", "[1.0]"), "scenario s.yaml: source: must be a list of 2 numbers"),
    (BASE.replace("[1.0, 1.0]", "[0.02, 0.02]"), "scenario s.yaml: source: [0.02, 0.02] is not on a free cell"),
    (BASE.replace("near_source", "random"), "scenario s.yaml: robots.placement: must be near_source or explicit"),
    (BASE.replace("placement: near_source", "placement: explicit"), "scenario s.yaml: robots.poses: must be"),
    (BASE.replace("placement: near_source", "placement: explicit, poses: [[1, 1, 0]]"),
     "scenario s.yaml: robots.count: must equal the number of robots.poses (1), got 2"),
    (BASE.replace("count: 2, placement: near_source", "placement: explicit, poses: [[1, 1, 0], [9, 9, 0]]"),
     "scenario s.yaml: robots.poses[1]: (9.0, 9.0) is not on a free cell"),
    (BASE.replace("spacing_m: 0.6", "spacing_m: 0.6, poses: [[1, 1, 0]]"),
     "scenario s.yaml: robots.poses: only allowed with placement: explicit"),
    (BASE.replace("count: 2", "count: 40"), "scenario s.yaml: robots: only"),
    (BASE + "slam: {teammate_fixes: yes please}\n", "scenario s.yaml: slam.teammate_fixes: must be true or false"),
])
def test_errors_name_the_field(tmp_path, text, msg):
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(_scen(tmp_path, text)))
    assert msg in str(e.value)


def test_bad_map_file_is_a_scenario_error(tmp_path):
    path = _scen(tmp_path, BASE)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 1.0]\n")
    with pytest.raises(ScenarioError, match=r"scenario s\.yaml: map: map m\.yaml: origin: only yaw 0"):
        load_scenario(str(path))


def test_override_errors():
    with pytest.raises(ScenarioError, match=r"radio\.range_m \(override\): must be a positive number, got 'abc'"):
        load_scenario("house", range_m="abc")
    with pytest.raises(ScenarioError, match=r"robots\.count \(override\)"):
        load_scenario("house", robots=0)
    with pytest.raises(ScenarioError, match="not a built-in scenario"):
        load_scenario("castle")


def test_explicit_poses(tmp_path):
    text = BASE.replace("count: 2, placement: near_source",
                        "placement: explicit, poses: [[1.0, 1.5, 0.0], [2.0, 1.5, 4.0], [2.5, 1.0, 0.0]]")
    s = load_scenario(str(_scen(tmp_path, text)))
    assert s.n_robots == 3
    assert s.start_poses[1][2] == pytest.approx(4.0 - 2 * math.pi)  # wrapped into (-pi, pi]
    assert load_scenario(str(tmp_path / "s.yaml"), robots=2).start_poses == s.start_poses[:2]
    with pytest.raises(ScenarioError, match="robots.poses lists only 3"):
        load_scenario(str(tmp_path / "s.yaml"), robots=4)


def test_bare_map_with_source(tmp_path):
    _room(tmp_path)
    s = load_scenario(str(tmp_path / "m.yaml"), source=(1.5, 1.0), robots=2)
    assert s.name == "m" and s.n_robots == 2 and s.radio.range_m == 4.0 and s.unknown_is_solid
    _check_poses(s)
    with pytest.raises(ScenarioError, match=r"scenario m\.yaml: source: required"):
        load_scenario(str(tmp_path / "m.yaml"))


def test_unknown_is_solid_false_opens_unknown(tmp_path):
    g = np.full((40, 60), UNKNOWN, dtype=np.int8)
    g[:, :2] = OCCUPIED
    save_map(tmp_path / "m.yaml", g, GridMeta(0.05, 0.0, 0.0))
    (tmp_path / "s.yaml").write_text("map: m.yaml\nsource: [1.0, 1.0]\nunknown_is_solid: false\n")
    s = load_scenario(str(tmp_path / "s.yaml"))
    assert (s.grid == FREE).sum() == 40 * 58 and (s.grid == UNKNOWN).sum() == 0


def test_place_robots_stays_on_source_side_of_wall():
    # Two rooms joined by a long detour; robots must not be placed in the room across the thin wall.
    g = np.full((60, 80), OCCUPIED, dtype=np.int8)
    g[2:58, 2:78] = FREE
    g[2:50, 39:41] = OCCUPIED  # dividing wall, open only at the top
    meta = GridMeta(0.05, 0.0, 0.0)
    poses = place_robots(g, meta, (1.7, 1.0), 4, 0.6, 0.2)
    assert len(poses) == 4
    assert all(x < 1.95 for x, _, _ in poses)
    assert place_robots(g, meta, (1.7, 1.0), 4, 0.6, 0.2) == poses


def test_place_robots_impossible():
    g = np.full((30, 30), OCCUPIED, dtype=np.int8)
    g[2:28, 2:28] = FREE  # 1.3 m square
    with pytest.raises(ScenarioError, match="only"):
        place_robots(g, GridMeta(0.05, 0.0, 0.0), (0.75, 0.75), 6, 0.6, 0.2)
    g[:] = OCCUPIED
    g[10:14, 10:14] = FREE  # too small for the robot at all
    with pytest.raises(ScenarioError):
        place_robots(g, GridMeta(0.05, 0.0, 0.0), (0.6, 0.6), 1, 0.6, 0.2)


# ---- the generated built-in maps

def _closed(grid, meta, src):
    lab, _ = ndimage.label(grid == FREE)
    reg = lab == lab[world_to_cell(meta, *src)]
    return reg, not (reg[0].any() or reg[-1].any() or reg[:, 0].any() or reg[:, -1].any())


def test_house_map():
    grid, meta = load_map(SCEN / "house_map.yaml")
    rows, cols = np.nonzero(grid == OCCUPIED)
    assert (cols.max() - cols.min() + 1) * meta.resolution == pytest.approx(15.15, abs=0.06)
    assert (rows.max() - rows.min() + 1) * meta.resolution == pytest.approx(10.70, abs=0.06)
    reg, closed = _closed(grid, meta, (-3.0, 1.0))
    assert closed and not (reg ^ (grid == FREE)).any()
    assert grid[world_to_cell(meta, 1.1, -0.175)] == OCCUPIED   # the sealed outer doorway
    assert grid[world_to_cell(meta, 1.1, -1.0)] == UNKNOWN      # the yard outside
    assert grid[world_to_cell(meta, 6.2, -0.175)] == FREE       # an interior doorway stays open
    assert (grid[0] == UNKNOWN).all() and (grid[:, -1] == UNKNOWN).all()  # margin


def test_house_map_matches_builder(shared_maps):
    from scenarios import build_house

    grid, meta, notes = build_house.build(shared_maps / "turtlebot3_house_walls.csv")
    g2, m2 = load_map(SCEN / "house_map.yaml")
    assert np.array_equal(grid, g2) and meta == m2
    assert any("sealed outer opening" in n for n in notes)


def test_office_map():
    from scenarios import build_office

    grid, meta = load_map(SCEN / "office_map.yaml")
    g2, m2 = build_office.build()
    assert np.array_equal(grid, g2) and meta == m2
    rows, cols = np.nonzero(grid == OCCUPIED)
    assert (cols.max() - cols.min() + 1) * meta.resolution == pytest.approx(22.0, abs=0.06)
    assert (rows.max() - rows.min() + 1) * meta.resolution == pytest.approx(14.0, abs=0.06)
    reg, closed = _closed(grid, meta, build_office.SOURCE)
    assert closed
    rooms = build_office.rooms()
    assert sum(r[1] > 7 for r in rooms) >= 5 and sum(r[1] < 7 for r in rooms) >= 5
    reach = reachable_free(grid, meta, build_office.SOURCE, 0.2)
    for x0, y0, x1, y1 in rooms:
        (r0, c0), (r1, c1) = world_to_cell(meta, x0, y0), world_to_cell(meta, x1, y1)
        assert reach[r0:r1, c0:c1].sum() > 0.3 * (r1 - r0) * (c1 - c0)
    # Corridor: 1.8 m of free cells across at mid-length.
    col = world_to_cell(meta, 11.0, 7.0)[1]
    r = world_to_cell(meta, 11.0, 7.0)[0]
    run = 0
    while grid[r + run, col] == FREE:
        run += 1
    down = 0
    while grid[r - down - 1, col] == FREE:
        down += 1
    assert (run + down) * meta.resolution == pytest.approx(1.8, abs=0.06)


def test_campus_map():
    from scenarios import build_campus

    grid, meta = load_map(SCEN / "campus_map.yaml")
    g2, m2 = build_campus.build()
    assert np.array_equal(grid, g2) and meta == m2
    rows, cols = np.nonzero(grid == OCCUPIED)
    assert (cols.max() - cols.min() + 1) * meta.resolution == pytest.approx(56.0, abs=0.06)
    assert (rows.max() - rows.min() + 1) * meta.resolution == pytest.approx(44.0, abs=0.06)
    reg, closed = _closed(grid, meta, build_campus.SOURCE)
    assert closed
    rooms = build_campus.rooms()
    assert len(rooms) >= 40
    reach = reachable_free(grid, meta, build_campus.SOURCE, 0.2)
    for x0, y0, x1, y1 in rooms:
        (r0, c0), (r1, c1) = world_to_cell(meta, x0, y0), world_to_cell(meta, x1, y1)
        assert reach[r0:r1, c0:c1].sum() > 0.3 * (r1 - r0) * (c1 - c0)
