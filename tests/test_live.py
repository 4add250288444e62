"""The live view (relaymap run --live): a Foxglove WebSocket client receives a map and a pose during a
real corridor run; a port out of range stops with a message; with nobody watching, no stream is built."""
import asyncio
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]
# the Foxglove WebSocket protocol; foxglove-sdk 0.30's server speaks it as "foxglove.sdk.v1"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # binary opcode: subscription id (uint32 LE), log time (uint64 LE), payload
WANTED = ("/map", "/robot1/pose/true")


async def watch(port: int, deadline: float, seen: list) -> dict:
    """Connect (retrying until the server is up), subscribe to WANTED, and return each one's first payload.
    ``seen`` gathers what the server sent (ops, advertised topics, data by topic), for a failure to show."""
    import websockets

    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, open_timeout=2)
            break
        except (OSError, asyncio.TimeoutError, websockets.exceptions.InvalidHandshake):
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.5)
    got, subs = {}, {}
    async with ws:
        assert ws.subprotocol in SUBPROTOCOLS
        while len(got) < len(WANTED) and time.monotonic() < deadline:
            try:
                msg = await asyncio.wait_for(ws.recv(), 1.0)
            except asyncio.TimeoutError:
                continue
            except websockets.exceptions.ConnectionClosed as e:
                seen.append(f"closed: {e}")  # the run ended: what came until then is the answer
                break
            if isinstance(msg, str):
                body = json.loads(msg)
                seen.append(body.get("op"))
                if body.get("op") == "advertise":
                    seen.append([ch["topic"] for ch in body["channels"]])
                    for ch in body["channels"]:
                        if ch["topic"] in WANTED and ch["topic"] not in subs.values():
                            assert (ch["encoding"], ch["schemaEncoding"]) == ("cdr", "ros2msg")
                            sid = len(subs) + 1
                            subs[sid] = ch["topic"]
                            await ws.send(json.dumps({"op": "subscribe",
                                                      "subscriptions": [{"id": sid, "channelId": ch["id"]}]}))
            elif msg[0] == MESSAGE_DATA:
                topic = subs[int.from_bytes(msg[1:5], "little")]
                if topic not in got:
                    seen.append(topic)
                got.setdefault(topic, (int.from_bytes(msg[5:13], "little"), bytes(msg[13:])))
    return got


def test_a_client_receives_a_map_and_a_pose_during_a_run(tmp_path):
    from mcap_ros2._dynamic import generate_dynamic

    from recording.encoding import decode_occupancy_grid
    from recording.ros2_defs import definition
    from relaymap.launcher import free_port

    scenario = corridor_scenario(tmp_path)
    port = free_port()
    got, seen = {}, []

    def client():
        got.update(asyncio.run(watch(port, time.monotonic() + 240, seen)))

    th = threading.Thread(target=client, daemon=True)
    th.start()
    proc = subprocess.run(
        [sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2", "--range", "3",
         # paced at 3x real time, as one would watch a run: 40 s of wall time for the client to connect and
         # subscribe, however busy the machine (a lockstep corridor run can be over in a few seconds). Paced,
         # the nodes do not hold the clock: beside a 30-robot run, 60 s of sim time once ended before
         # central's first merged map was out.
         "--seed", "3", "--max-sim-time", "120", "--rtf", "3", "--live", str(port), "--out", str(tmp_path / "out")],
        cwd=ROOT, capture_output=True, text=True, timeout=600)
    th.join(30)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"live view on ws://127.0.0.1:{port}" in proc.stdout
    assert set(got) == set(WANTED), (got.keys(), seen[:20])
    t_pose, data = got["/robot1/pose/true"]
    pose = generate_dynamic("geometry_msgs/PoseStamped", definition("geometry_msgs/PoseStamped"))[
        "geometry_msgs/PoseStamped"](data)
    assert pose.header.frame_id == "map"
    assert t_pose == pose.header.stamp.sec * 10**9 + pose.header.stamp.nanosec  # log time is sim time
    assert 0.0 < pose.pose.position.x < 15.0 and 0.0 < pose.pose.position.y < 5.0  # inside the corridor's map
    head, cells = decode_occupancy_grid(got["/map"][1])
    assert head.header.frame_id == "map" and cells.size > 0 and (cells >= 0).sum() > 100


def test_a_port_out_of_range_stops_with_a_message():
    for argv in (["relaymap.cli", "run", "--live", "0"], ["relaymap.cli", "run", "--live", "70000"],
                 ["world", "--live", "x"]):
        proc = subprocess.run([sys.executable, "-m", *argv], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and "argument --live" in proc.stderr and "1-65535" in proc.stderr, proc.stderr


def test_a_taken_port_stops_the_world_with_a_message():
    from recording.live_sink import LiveSink
    from relaymap.launcher import free_port

    taken = LiveSink(0)
    try:
        proc = subprocess.run([sys.executable, "-m", "world", "--scenario", "house", "--no-auth", "--listen",
                               f"tcp/127.0.0.1:{free_port()}", "--live", str(taken.port)], cwd=ROOT, capture_output=True, text=True,
                              timeout=120)
    finally:
        taken.close()
    assert proc.returncode == 2 and "argument --live" in proc.stderr, proc.stderr[-2000:]


def test_nobody_watching_costs_no_stream_messages():
    """Streams are built only for a subscribed client; the state topics are kept for late subscribers."""
    from recording.live_sink import LiveSink
    from recording.topics import Topics

    sink = LiveSink(0)
    topics = Topics([sink])
    built = []
    encode = topics.enc.encode
    topics.enc.encode = lambda schema, msg: built.append(schema) or encode(schema, msg)
    try:
        for i in range(20):
            topics.true_poses(i * 0.2, {1: (1.0, 2.0, 0.0), 2: (2.0, 2.0, 0.0)})
            topics.scan(i * 0.2, 1, np.ones(360, np.float32), 0.12, 3.5, 0.2)
        assert built == []
        topics.merged_map(4.0, np.zeros((4, 5), np.int8), 0.05, (0.0, 0.0))
        assert built == ["nav_msgs/OccupancyGrid"]
    finally:
        topics.close()
