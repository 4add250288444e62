"""Message codecs: round trips, and rejection of malformed, foreign and oversized input."""
import logging

import msgpack
import pytest

from protocol import codec
from protocol.codec import FrameError, RejectLog, decode, encode
from protocol.messages import Cmd, Completion, Frame, FrontierList, MapUpdate, Sensors, TxBatch


def test_round_trips():
    msgs = [
        Cmd(3, 0.2, -0.1),
        TxBatch(4, [b"a", b"bc"]),
        Sensors(5, 0.5, (1.0, 2.0, 0.3), b"\x00" * 1440),
        Sensors(6, 0.6, (1.0, 2.0, 0.3), None),
        Frame(1, -1, "beacon", 1, -1, 9, 16, 1, "beacon", b""),
        MapUpdate(2, 7, 12.5, 3, 4, 0.05, (-1.0, 2.0), b"zz"),
        FrontierList(1, 0, [1, 2, 3], (0.0, 1.0), 4.0, [[1.0, 2.0, 30.0, 5.5, 1.0, 2.0, 0.0, 1.0]],
                     {1: (0.0, 0.0, 0.0)}, 1.0, 1.0),
        Completion(2, 3, "arrived", "direct", 17, (1.0, 2.0)),
    ]
    for m in msgs:
        assert decode(encode(m)) == m


@pytest.mark.parametrize("data,reason", [
    (b"\xc1\xff garbage", "bad msgpack"),
    (msgpack.packb([1, 2, 3]), "not a map"),
    (msgpack.packb({"_v": 99, "_t": "cmd", "tick": 1, "v": 0.0, "w": 0.0}), "wrong version"),
    (msgpack.packb({"_v": 1, "_t": "nope"}), "unknown type"),
    (msgpack.packb({"_v": 1, "_t": "cmd", "tick": "1", "v": 0.1, "w": 0.0}), "field tick: expected int"),
    (msgpack.packb({"_v": 1, "_t": "cmd", "tick": 1, "w": 0.0}), "missing fields"),
    (msgpack.packb({"_v": 1, "_t": "cmd", "tick": 1, "v": 0.0, "w": 0.0, "x": 1}), "unknown fields ['x']"),
])
def test_rejects_malformed(data, reason):
    with pytest.raises(FrameError) as e:
        decode(data)
    if reason:
        assert e.value.reason == reason


def test_rejects_wrong_field_types_and_non_finite():
    body = msgpack.unpackb(encode(Cmd(1, 0.0, 0.0)))
    body["w"] = float("nan")
    with pytest.raises(FrameError, match="not finite"):
        decode(msgpack.packb(body))
    body["w"] = True
    with pytest.raises(FrameError, match="expected number"):
        decode(msgpack.packb(body))


def test_rejects_unexpected_type_and_oversized():
    with pytest.raises(FrameError, match="unexpected type"):
        decode(encode(Cmd(1, 0.0, 0.0)), TxBatch)
    with pytest.raises(FrameError, match="oversized"):
        decode(b"\x00" * (codec.MAX_MESSAGE_BYTES + 1))


def test_reject_log_counts_and_logs_once_per_reason(caplog):
    log = RejectLog("robot 1", logging.getLogger("test.reject"), log_first=1)
    with caplog.at_level(logging.WARNING, logger="test.reject"):
        for _ in range(5):
            assert log.decode("k", b"\xc1") is None
        assert log.decode("k", encode(Cmd(1, 0.0, 0.0)), Cmd) == Cmd(1, 0.0, 0.0)
    assert log.total == 5 and log.by_reason == {"bad msgpack": 5}
    assert len([r for r in caplog.records if "rejected" in r.getMessage()]) == 1


def test_map_cells_round_trip_and_a_bomb_is_refused_before_it_inflates():
    import resource
    import zlib

    import numpy as np

    from protocol.codec import deflate_cells, inflate_cells

    g = (np.arange(20 * 30).reshape(20, 30) % 3 * 50 - 1).astype(np.int8)
    assert np.array_equal(inflate_cells(deflate_cells(g), 20, 30, max_cells=600), g)
    # 64 MiB of zeros deflate to about 64 KiB; declared as a small map it must stop at the declared size
    bomb = zlib.compress(bytes(64 << 20), 9)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for rows, cols, reason in ((20, 30, "do not match the declared shape"),
                               (8192, 8192, "larger than the mission allows")):
        with pytest.raises(FrameError, match=reason):
            inflate_cells(bomb, rows, cols, max_cells=1_000_000)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 16 * 1024  # KiB: no 64 MiB spike
    with pytest.raises(FrameError, match="do not inflate"):
        inflate_cells(b"not zlib", 2, 2, max_cells=10)
    with pytest.raises(FrameError, match="declared shape"):
        inflate_cells(deflate_cells(g) + b"tail", 20, 30, max_cells=600)
