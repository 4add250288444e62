"""The reach bound (world/reach_bound.py) on hand-made maps whose answers are known, and the vectorised
link test it relies on against the medium's own."""
import numpy as np
import pytest
import yaml

from mapcore.grid import GridMeta
from mapcore.mapio import save_map
from world.geometry import boundary_segments
from world.radio import medium_for
from mapcore.relay_graph import hop_levels
from world.reach_bound import reach_bound
from world.scenario import load_scenario

RES = 0.05


def _scenario(tmp_path, free_boxes, size, source, radio=None, name="hand"):
    W, H = int(size[0] / RES), int(size[1] / RES)
    g = np.full((H, W), 100, np.int8)
    for x0, y0, x1, y1 in free_boxes:
        g[int(y0 / RES):int(y1 / RES), int(x0 / RES):int(x1 / RES)] = 0
    save_map(tmp_path / f"{name}_map.yaml", g, GridMeta(RES, 0.0, 0.0))
    doc = {"name": name, "map": f"{name}_map.yaml", "source": list(source),
           "robots": {"count": 1, "placement": "near_source", "spacing_m": 0.6}, "radio": radio or {"range_m": 3.0}}
    (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(doc))
    return load_scenario(str(tmp_path / f"{name}.yaml"))


def test_a_chain_down_a_corridor_reaches_n_hops_and_sees_a_lidar_range_beyond():
    """A 40 m corridor, 2 m wide, the source at its west end: n robots at 3 m stand at most 3n m down it,
    and a 3.5 m lidar sees 3.5 m further. The bound is that length over the corridor's."""
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as d:
        sc = _scenario(Path(d), [(0.5, 1.0, 40.5, 3.0)], (41.0, 4.0), (1.0, 2.0))
        for n in (1, 2, 4):
            b = reach_bound(sc, robots=n, range_m=3.0)
            # free length 40 m: the chain's far end is within one 0.25 m sample of 1 + 3n, seen to +3.5 m
            expected = 100.0 * (1.0 + 3.0 * n + 3.5 - 0.5) / 40.0
            assert b.bound_pct == pytest.approx(expected, abs=100.0 * 0.35 / 40.0), (n, b)
        assert reach_bound(sc, robots=20, range_m=3.0).bound_pct == 100.0  # the whole corridor


def test_line_of_sight_hops_go_round_a_wall_the_disk_goes_through(tmp_path):
    """Two rooms side by side, a 0.3 m wall between them and a door only at the far end. Through walls
    (the default disk) one robot at 3 m reaches across the wall near the source; with occlusion it must
    go round through the door, 8 m away, which one hop cannot."""
    rooms = [(0.5, 0.5, 9.5, 3.5), (0.5, 3.8, 9.5, 6.8), (8.5, 3.4, 9.5, 3.9)]
    disk = _scenario(tmp_path, rooms, (10.0, 7.5), (1.0, 2.0), {"range_m": 3.0}, name="disk")
    occluded = _scenario(tmp_path, rooms, (10.0, 7.5), (1.0, 2.0), {"range_m": 3.0, "occlusion": True},
                         name="occl")
    through, round_ = reach_bound(disk, robots=1), reach_bound(occluded, robots=1)
    assert through.bound_pct > round_.bound_pct + 15.0
    # enough robots go round by the door: everything, with either radio
    assert reach_bound(occluded, robots=12).bound_pct == 100.0 == reach_bound(disk, robots=12).bound_pct


def test_hop_levels_are_the_fewest_hops():
    xy = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [2.9, 0.5], [10.0, 0.0]])
    always = lambda a, b: np.ones(len(a), dtype=bool)  # noqa: E731
    assert hop_levels(xy, (0.0, 0.0), 1.1, always, 8).tolist() == [1, 2, 3, 3, 0]
    assert hop_levels(xy, (0.0, 0.0), 2.1, always, 8).tolist() == [1, 1, 2, 2, 0]
    assert hop_levels(xy, (0.0, 0.0), 1.1, always, 2).tolist() == [1, 2, 0, 0, 0]
    never = lambda a, b: np.zeros(len(a), dtype=bool)  # noqa: E731
    assert hop_levels(xy, (0.0, 0.0), 5.0, never, 8).tolist() == [0, 0, 0, 0, 0]


@pytest.mark.parametrize("radio", [{"range_m": 4.0, "occlusion": True}, {"range_m": 4.0, "model": "pathloss"},
                                   {"range_m": 4.0}])
def test_the_vectorised_link_test_agrees_with_the_medium_s(radio):
    sc = load_scenario("house", range_m=4.0, overrides=[f"radio.{k}={str(v).lower()}" for k, v in radio.items()
                                                         if k != "range_m"])
    m = medium_for(sc.radio, boundary_segments(sc.grid, sc.meta, sc.unknown_is_solid), 0, 0.1)
    rng = np.random.default_rng(0)
    a = rng.uniform([-8, -6], [8, 6], (3000, 2))
    b = a + rng.uniform(-4.5, 4.5, (3000, 2))
    one = np.array([m._linked(x, y) == "ok" for x, y in zip(a, b)])
    assert (m.linked_many(a, b) == one).all()
    assert 0 < one.sum() < len(one)


def test_relaymap_bound_prints_a_row_per_cell_and_refuses_a_bad_range(capsys):
    from relaymap.cli import main
    assert main(["bound", "--scenario", "house", "--robots", "1", "--range", "2", "--json"]) == 0
    out = capsys.readouterr().out
    assert "house, 1 robot, range 2 m (disk through walls): 37.07 %" in out
    assert '"bound_pct": 37.07' in out
    with pytest.raises(SystemExit) as e:
        main(["bound", "--robots", "1", "--range", "-2"])
    assert e.value.code == 2
