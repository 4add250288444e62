"""Recordings (relaymap run --record): the ROS 2 definitions, the encoding, that recording changes
nothing in the run, and a real corridor run's OUT/run.mcap read back with the mcap reader."""
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]
STREAMS = ("pose/true", "pose/estimate", "scan")


def record_in_process(scenario: Path, out: Path, until_s: float, record: bool = True) -> dict:
    """The corridor in one process (relaymap/inprocess.py) for ``until_s`` sim seconds, with the world's feed
    writing OUT/run.mcap as python -m world --record does; the result dict."""
    from recording.mcap_sink import McapSink
    from recording.topics import Topics
    from relaymap.inprocess import InProcessRun
    from world.run_feed import RunFeed, metadata
    from world.scenario import load_scenario

    sc = load_scenario(str(scenario), robots=2, range_m=3.0, seed=3)
    run = InProcessRun(sc, 3)
    if record:
        out.mkdir(parents=True, exist_ok=True)
        run.engine.feed = RunFeed(run.world, Topics([McapSink(out / "run.mcap", metadata(sc, 3))]))
    res = run.run(until_s=until_s)
    if record:
        run.engine.feed.close()
    return res


def test_every_definition_parses_and_round_trips():
    from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

    from recording.ros2_defs import DEFS, definition

    for name in DEFS:
        text = definition(name)
        enc, dec = serialize_dynamic(name, text)[name], generate_dynamic(name, text)[name]
        assert type(dec(enc({}))).__name__ == name.split("/")[1]
    marker_array = definition("visualization_msgs/MarkerArray")
    for dep in ("visualization_msgs/Marker", "builtin_interfaces/Time", "builtin_interfaces/Duration",
                "sensor_msgs/CompressedImage", "visualization_msgs/UVCoordinate", "visualization_msgs/MeshFile",
                "geometry_msgs/Pose", "std_msgs/ColorRGBA"):
        assert marker_array.count(f"\nMSG: {dep}\n") == 1, dep
    assert "MSG: geometry_msgs/Point\n" in definition("geometry_msgs/PoseStamped")


def test_a_grid_is_encoded_as_the_generic_encoder_does_and_reads_back():
    from recording import messages as m
    from recording.encoding import Encoders, decode_occupancy_grid

    enc = Encoders()
    rng = np.random.default_rng(4)
    for shape in [(0, 0), (1, 1), (5, 7), (61, 33)]:
        grid = rng.choice(np.array([-1, 0, 100], np.int8), size=shape)
        msg = m.occupancy_grid(12.3, "map", grid, 0.05, (1.0, -2.0, 0.7))
        fast = enc.encode("nav_msgs/OccupancyGrid", msg)
        assert fast == enc.encoder("nav_msgs/OccupancyGrid")({**msg, "data": grid.ravel().tolist()})
        head, cells = decode_occupancy_grid(fast)
        assert (cells == grid).all() and head.info.resolution == pytest.approx(0.05)
        assert head.header.stamp.sec == 12 and head.header.stamp.nanosec == 300_000_000
    with pytest.raises(ValueError):
        decode_occupancy_grid(fast[:-1])


def test_recording_changes_nothing_in_the_run(tmp_path):
    """The feed only reads: the same 40 sim seconds with and without it give the same evaluation."""
    scenario = corridor_scenario(tmp_path)
    with_rec = record_in_process(scenario, tmp_path / "rec", 40.0)
    without = record_in_process(scenario, tmp_path / "plain", 40.0, record=False)
    for res in (with_rec, without):
        res.pop("wall_time_s")
        res.pop("real_time_factor")
    assert with_rec == without
    assert (tmp_path / "rec" / "run.mcap").stat().st_size > 10_000


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("recorded")
    scenario = corridor_scenario(tmp)
    out = tmp / "out"
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2", "--range", "3",
         "--seed", "3", "--record", "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=1200)
    result = json.loads((out / "result.json").read_text()) if (out / "result.json").exists() else None
    return proc, result, out, time.monotonic() - t0


def test_the_recording_has_every_topic_at_its_rate(recorded_run):
    from recording.summary import summarize

    proc, result, out, _ = recorded_run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"recording: {out / 'run.mcap'}" in proc.stdout
    info = summarize(out / "run.mcap")
    assert info["profile"] == "ros2"
    types = {t: v["type"] for t, v in info["topics"].items()}
    expected = {"/map": "nav_msgs/OccupancyGrid", "/tf": "tf2_msgs/TFMessage", "/radio/links": "visualization_msgs/MarkerArray",
                "/frontiers": "visualization_msgs/MarkerArray", "/goals": "visualization_msgs/MarkerArray",
                "/relay_chains": "visualization_msgs/MarkerArray", "/iterations": "std_msgs/String"}
    for r in (1, 2):
        expected |= {f"/robot{r}/map": "nav_msgs/OccupancyGrid", f"/robot{r}/pose/true": "geometry_msgs/PoseStamped",
                     f"/robot{r}/pose/estimate": "geometry_msgs/PoseStamped", f"/robot{r}/scan": "sensor_msgs/LaserScan"}
    assert types == expected
    assert all(v["encoding"] == "cdr" for v in info["topics"].values())
    count = {t: v["messages"] for t, v in info["topics"].items()}
    sim = result["sim_time_s"]
    lidar_ticks = int(sim * 5)  # 5 Hz: one per lidar tick of the run
    for r in (1, 2):
        assert abs(count[f"/robot{r}/pose/true"] - lidar_ticks) <= 1
        assert abs(count[f"/robot{r}/scan"] - lidar_ticks) <= 1
        assert count[f"/robot{r}/pose/estimate"] >= lidar_ticks - 5
        assert 1 <= count[f"/robot{r}/map"] <= sim / 2 + 2  # a robot sends its map at most every 2 s
    assert abs(count["/tf"] - lidar_ticks) <= 1
    assert abs(count["/radio/links"] - int(sim)) <= 1  # 1 Hz
    assert count["/map"] >= result["iterations"]  # one per iteration, and the final one
    assert count["/iterations"] == len(result["iteration_log"])
    assert count["/frontiers"] >= result["iterations"] - 1
    assert info["end_s"] == pytest.approx(sim, abs=0.2)
    meta = info["metadata"]
    assert (meta["scenario"], meta["seed"], meta["robots"], float(meta["range_m"])) == ("corridor", "3", "2", 3.0)
    assert json.loads(meta["radio"])["range_m"] == 3.0
    assert len(meta["commit"]) == 40 or meta["commit"] == "unknown"


def test_the_last_map_decodes_to_centrals_final_map(recorded_run):
    """The last /map, decoded by mcap-ros2-support's own decoder, is the map central wrote (map.yaml)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from mapcore.mapio import load_map

    _, _, out, _ = recorded_run
    with open(out / "run.mcap", "rb") as f:
        maps = [(m.log_time, d) for _, _, m, d in make_reader(f, decoder_factories=[DecoderFactory()])
                .iter_decoded_messages(topics=["/map"])]
    _, last = maps[-1]
    assert last.header.frame_id == "map"
    grid = np.array(last.data, np.int8).reshape(last.info.height, last.info.width)
    want, meta = load_map(out / "map.yaml")
    assert grid.shape == want.shape and (grid == want).all()
    assert last.info.resolution == pytest.approx(meta.resolution)
    assert (last.info.origin.position.x, last.info.origin.position.y) == pytest.approx((meta.origin_x, meta.origin_y))
    assert set(np.unique(grid)) <= {-1, 0, 100}


def test_record_needs_out_and_the_world_says_so():
    proc = subprocess.run([sys.executable, "-m", "world", "--scenario", "house", "--no-auth", "--record"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--record" in proc.stderr and "--out" in proc.stderr


class ListSink:
    """A sink that keeps (topic, schema, time) of everything written."""

    def __init__(self):
        self.got = []

    def wants(self, topic, schema, state):
        return True

    def write(self, topic, schema, data, t, state):
        self.got.append((topic, schema, t))

    def close(self):
        pass


def test_the_feed_reads_the_air_once_per_frame_and_skips_what_does_not_decode(tmp_path):
    import zlib

    from protocol.codec import deflate_cells, encode
    from protocol.messages import KIND_DATA, Frame, MapUpdate
    from recording.topics import Topics
    from world.radio import Transmission
    from world.run_feed import RunFeed
    from world.scenario import load_scenario
    from world.sim import World

    sc = load_scenario(str(corridor_scenario(tmp_path)), robots=2, range_m=3.0, seed=3)
    world = World(sc, 3)
    sink = ListSink()
    feed = RunFeed(world, Topics([sink]))

    def frame(src, seq, payload, origin=None, ptype="map"):
        origin = src if origin is None else origin
        raw = encode(Frame(src, 0, KIND_DATA, origin, 0, seq, 16, 1, ptype, payload))
        return Transmission(src=src, dst=0, data=raw, kind=ptype, origin=origin)

    grid = np.zeros((20, 30), np.int8)
    good = encode(MapUpdate(1, 5, 1.0, 20, 30, 0.05, (-0.5, -0.5), deflate_cells(grid)))
    bomb = encode(MapUpdate(2, 1, 1.0, 100_000, 100_000, 0.05, (0.0, 0.0), zlib.compress(bytes(10**6))))
    feed.on_air({1: [Transmission(1, 0, b"\xc1junk", "map", 1), frame(1, 7, good)],
                 2: [frame(2, 7, good, origin=1), frame(2, 8, bomb), frame(2, 9, b"\x93not a map")]})
    feed.on_air({1: [frame(1, 7, good)]})  # a retransmission: the same (kind, origin, seq)
    older = encode(MapUpdate(1, 4, 1.0, 20, 30, 0.05, (-0.5, -0.5), deflate_cells(grid)))
    feed.on_air({1: [frame(1, 10, older)]})  # an older version than the one recorded
    assert [g[0] for g in sink.got] == ["/robot1/map"]
    assert feed.undecoded == 3  # the junk frame, the map too large for the building, the broken payload


def test_the_feed_takes_a_robot_s_path_from_its_beacon_s_own_info(tmp_path):
    from protocol.codec import encode
    from protocol.messages import BROADCAST, KIND_BEACON, BeaconInfo, BeaconVector, Frame
    from recording.topics import Topics
    from world.radio import Transmission
    from world.run_feed import RunFeed
    from world.scenario import load_scenario
    from world.sim import World

    sc = load_scenario(str(corridor_scenario(tmp_path)), robots=2, range_m=3.0, seed=3)
    feed = RunFeed(World(sc, 3), Topics([ListSink()]))
    info = encode(BeaconInfo(2.0, 2.2, True, [2.5, 2.2, 3.0, 2.2], 0.2, 0.0, 1.0, 0.0))
    brief = encode(BeaconInfo(5.0, 2.2, True, [], 0.2, 0.0, 1.0, 0.0))  # robot 2's, relayed in the vector
    vec = encode(BeaconVector(info, b"", [2], [900], [1], [brief]))
    raw = encode(Frame(1, BROADCAST, KIND_BEACON, 1, BROADCAST, 1000, 1, 1, "beacon", vec))
    feed.on_air({1: [Transmission(1, BROADCAST, raw, "beacon", 1)]})
    assert feed.paths == {1: [(2.0, 2.2), (2.5, 2.2), (3.0, 2.2)]}
