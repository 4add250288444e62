"""The radio's impairment models, each against its parameters over many draws or ticks, and in the medium.

Tolerances are about four standard errors of the sample used, so a correct model fails them rarely and a
wrong parameterisation (a factor of two, an off-by-one tick) fails them always.
"""
import math

import numpy as np
import pytest

from world.bandwidth import TxQueues
from world.burst import GilbertElliott, transition_probs
from world.geometry import boundary_segments, rect_edges
from world.latency import Latency
from world.pathloss import LogDistance
from world.radio import Medium, Transmission, medium_for
from world.scenario import Radio

DT = 0.1


def tx(src, dst, data=b"x", kind="beacon", origin=None):
    return Transmission(src, dst, data, kind, src if origin is None else origin)


def runs(flags):
    """Lengths of the runs of True in a boolean sequence."""
    out, n = [], 0
    for f in flags:
        if f:
            n += 1
        elif n:
            out.append(n)
            n = 0
    if n:
        out.append(n)
    return out


# ---------------------------------------------------------------- latency

def test_latency_draws_are_uniform_around_the_latency():
    lat = Latency(0.1, 0.05, dt=DT, seed=3)
    d = np.array([lat.draw_s(0, 1) for _ in range(20000)])
    assert d.min() >= 0.05 and d.max() <= 0.15
    assert d.mean() == pytest.approx(0.1, abs=4 * 0.05 / math.sqrt(3) / math.sqrt(len(d)))
    assert d.std() == pytest.approx(0.05 / math.sqrt(3), rel=0.03)  # uniform on [L - J, L + J]
    # quantised up to ticks, at least one: P(delay > 0.1 s) = 1/2, so half the receptions take two ticks
    t = np.array([lat.ticks(x) for x in d])
    assert set(t) == {1, 2} and (t == 2).mean() == pytest.approx(0.5, abs=0.015)


def test_latency_quantisation():
    lat = Latency(0.0, dt=DT)
    assert [lat.ticks(x) for x in (0.0, 0.05, 0.1, 0.1000001, 0.25, 0.3)] == [1, 1, 1, 2, 3, 3]
    with pytest.raises(ValueError):
        Latency(0.1, 0.2)


def test_latency_per_link_streams_are_seeded_and_independent():
    a = Latency(0.2, 0.1, seed=5)
    first = [a.draw_s(1, 2) for _ in range(50)]
    b = Latency(0.2, 0.1, seed=5)
    mixed = []
    for _ in range(50):  # other links drawn in between change nothing on 1 -> 2
        b.draw_s(2, 1), b.draw_s(0, 2)
        mixed.append(b.draw_s(1, 2))
    assert first == mixed
    assert first != [Latency(0.2, 0.1, seed=6).draw_s(1, 2) for _ in range(50)]
    assert first != [Latency(0.2, 0.1, seed=5).draw_s(2, 1) for _ in range(50)]  # directed links differ


def test_medium_holds_delayed_frames_until_their_tick():
    m = Medium(range_m=5.0, latency=Latency(0.3, 0.0, dt=DT))
    pos = {0: (0.0, 0.0), 1: (1.0, 0.0)}
    got = [m.deliver([tx(0, 1, b"a")], pos)[1]]
    got += [m.deliver([], pos)[1] for _ in range(4)]
    # sent in call 0 -> the radio input of tick 3, which is call 2's result
    assert got == [[], [], [b"a"], [], []]
    r = m.report()
    assert m.counts["delivered"] == 1 and r["delayed"] == 1 and r["mean_delay_s"] == pytest.approx(0.3)
    assert r["in_flight_at_end"] == 0


def test_one_link_stays_in_order_and_others_are_not_held_back():
    m = Medium(range_m=5.0, latency=Latency(0.5, 0.5, dt=DT, seed=1))
    pos = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (0.0, 1.0)}
    seen = {1: [], 2: []}
    for k in range(400):
        frames = [tx(0, 1, f"{k}".encode())] + ([tx(2, 1, f"b{k}".encode())] if k % 3 == 0 else [])
        rx = m.deliver(frames if k < 300 else [], pos)
        for r in seen:
            seen[r] += rx[r]
    on_link = [int(x) for x in seen[1] if not x.startswith(b"b")]
    assert on_link == list(range(300))  # every frame, in order
    other = [int(x[1:]) for x in seen[1] if x.startswith(b"b")]
    assert other == sorted(other) and len(other) == 100
    r = m.report()
    assert r["delayed"] > 0 and r["max_delay_s"] <= 1.0 + 1e-9 and m.in_flight() == 0
    # uniform [0, 1] s quantised up to ticks, plus what in-order delivery adds: at least the mean draw
    assert 0.5 < r["mean_delay_s"] < 0.8


def test_a_held_frame_for_a_node_that_died_is_dropped_dead():
    m = Medium(range_m=5.0, latency=Latency(0.3, dt=DT))
    m.deliver([tx(0, 1)], {0: (0, 0), 1: (1, 0)})
    m.deliver([], {0: (0, 0), 1: (1, 0)})
    assert m.deliver([], {0: (0, 0)}) == {0: []}
    assert m.counts["dropped_dead"] == 1 and m.counts["delivered"] == 0


# ---------------------------------------------------------------- Gilbert-Elliott

def test_transition_probabilities_follow_from_bad_fraction_and_mean_bad_period():
    p, r = transition_probs(0.2, 1.0, DT)
    assert r == pytest.approx(0.1) and p == pytest.approx(0.025)
    assert p / (p + r) == pytest.approx(0.2)
    with pytest.raises(ValueError):
        transition_probs(0.2, 0.05, DT)  # bad periods shorter than a tick
    with pytest.raises(ValueError):
        transition_probs(0.95, 0.1, DT)  # would need good periods shorter than a tick


def test_gilbert_elliott_statistics_match_the_parameters():
    ticks = 200_000
    ge = GilbertElliott(0.2, mean_bad_s=1.0, loss_bad=0.8, loss_good=0.0, dt=DT, seed=11)
    bad, lost = np.zeros(ticks, bool), np.zeros(ticks, bool)
    for k in range(ticks):
        bad[k], lost[k] = ge.bad(0, 1, k), ge.lost(0, 1, k)
    bad_runs = runs(bad)
    good_runs = runs(~bad)
    assert bad.mean() == pytest.approx(0.2, abs=0.02)
    # about 4000 bad periods, geometric with mean 10 ticks (sd 9.5): standard error 0.15 ticks
    assert np.mean(bad_runs) * DT == pytest.approx(1.0, abs=0.06)
    assert np.mean(good_runs) * DT == pytest.approx(4.0, abs=0.3)  # mean_bad_s * (1 - pi_B) / pi_B
    assert lost.mean() == pytest.approx(0.2 * 0.8, abs=0.015)
    assert lost[bad].mean() == pytest.approx(0.8, abs=0.01)
    assert not lost[~bad].any()
    # bursty: a loss is followed by a loss far more often than the mean loss rate
    assert lost[1:][lost[:-1]].mean() > 0.6


def test_gilbert_elliott_loss_while_good():
    ge = GilbertElliott(0.0, loss_good=0.1, dt=DT, seed=2)
    lost = np.array([ge.lost(3, 4, k) for k in range(20000)])
    assert lost.mean() == pytest.approx(0.1, abs=0.01)


def test_a_link_state_sequence_depends_only_on_seed_and_link():
    def states(ge, link, ticks, others=()):
        out = []
        for k in ticks:
            for o in others:  # other links queried first, in between, and at other ticks
                ge.bad(*o, k)
                ge.lost(*o, k)
            out.append(ge.bad(*link, k))
        return out

    ticks = list(range(0, 3000, 7))
    alone = states(GilbertElliott(0.3, 0.5, dt=DT, seed=4), (1, 2), ticks)
    busy = states(GilbertElliott(0.3, 0.5, dt=DT, seed=4), (1, 2), ticks, others=[(2, 1), (0, 1), (1, 0)])
    assert alone == busy
    sparse = GilbertElliott(0.3, 0.5, dt=DT, seed=4)
    assert [sparse.bad(1, 2, k) for k in ticks[::5]] == alone[::5]  # queried less often: same states
    assert alone != states(GilbertElliott(0.3, 0.5, dt=DT, seed=5), (1, 2), ticks)
    assert alone != states(GilbertElliott(0.3, 0.5, dt=DT, seed=4), (2, 1), ticks)


def test_medium_counts_burst_drops():
    pos = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (0.0, 1.0)}
    m = Medium(range_m=5.0, burst=GilbertElliott(0.2, 1.0, 0.8, dt=DT, seed=1))
    for _ in range(5000):
        m.deliver([tx(0, -1)], pos)
    c = m.counts
    assert c["dropped_burst"] + c["delivered"] == 10000
    assert c["dropped_burst"] / 10000 == pytest.approx(0.16, abs=0.04)


# ---------------------------------------------------------------- bandwidth

def test_throughput_is_the_limit_and_overflow_is_dropped():
    q = TxQueues(250_000, queue_bytes=20_000, dt=DT)  # 3125 bytes per tick
    sent = 0
    for _ in range(200):
        for i in range(10):  # 10 kB offered per tick, three times the limit
            q.offer(1, i, 1000)
        sent += 1000 * len(q.release())
    assert sent == q.sent_bytes
    assert abs(sent - 200 * 3125) <= 1000  # the limit, to within one frame
    assert q.backlog_bytes(1) <= 20_000 and q.max_backlog_bytes <= 20_000
    assert q.dropped_bytes == 200 * 10_000 - sent - q.backlog_bytes(1)
    assert q.waited_frames > 0


def test_a_frame_larger_than_a_tick_waits_for_the_credit_and_idle_credit_is_lost():
    q = TxQueues(250_000, queue_bytes=50_000, dt=DT)
    q.offer(1, "big", 10_000)
    q.offer(1, "small", 100)
    out = [q.release() for _ in range(5)]
    assert out == [[], [], [], ["big", "small"], []]  # 4 ticks of 3125 bytes; what is left covers 'small'
    for _ in range(20):  # idle: no credit builds up
        q.release()
    q.offer(1, "a", 3000)
    q.offer(1, "b", 3000)
    assert q.release() == ["a"] and q.release() == ["b"]
    assert not q.offer(2, "huge", 60_000) and q.dropped_frames == 1


def test_queues_are_per_node_fifo():
    q = TxQueues(8 * 100 / DT, queue_bytes=10_000, dt=DT)  # 100 bytes per tick
    for i in range(3):
        q.offer(2, f"b{i}", 100)
        q.offer(1, f"a{i}", 100)
    assert [q.release() for _ in range(3)] == [["a0", "b0"], ["a1", "b1"], ["a2", "b2"]]


def test_medium_counts_capacity_drops_and_waits():
    pos = {0: (0.0, 0.0), 1: (1.0, 0.0)}
    m = Medium(range_m=5.0, bandwidth=TxQueues(80_000, queue_bytes=5000, dt=DT))  # 1000 bytes per tick
    got = []
    for k in range(50):
        got += m.deliver([tx(1, 0, bytes(400)) for _ in range(5)] if k < 20 else [], pos)[0]
    r = m.report()
    assert m.counts["sent"] == 100
    assert m.counts["dropped_capacity"] + m.counts["delivered"] == 100
    assert m.counts["dropped_capacity"] > 0 and r["capacity_dropped_bytes"] == 400 * m.counts["dropped_capacity"]
    assert r["capacity_waited"] > 0 and r["delayed"] == r["capacity_waited"] and r["mean_delay_s"] > DT
    assert m.deliver([], {0: (0, 0)}) == {0: []}  # node 1 gone: nothing left queued for it
    assert r["capacity_max_queue_bytes"] <= 5000


def test_frames_of_a_dead_node_queue_are_dropped_dead():
    m = Medium(range_m=5.0, bandwidth=TxQueues(8000, queue_bytes=5000, dt=DT))  # 100 bytes per tick
    m.deliver([tx(1, 0, bytes(100)) for _ in range(5)], {0: (0, 0), 1: (1, 0)})
    m.deliver([], {0: (0, 0)})
    assert m.counts["dropped_dead"] == 4 and m.counts["delivered"] == 1


# ---------------------------------------------------------------- path loss

def test_path_loss_reaches_exactly_range_in_line_of_sight():
    pl = LogDistance(4.0, exponent=2.0, wall_loss_db=5.0)
    assert pl.received(4.0) and pl.received(0.0) and not pl.received(4.0001)
    assert pl.rx_power_dbm(4.0) == pytest.approx(pl.sensitivity_dbm)
    assert pl.tx_power_dbm == pytest.approx(pl.sensitivity_dbm + pl.path_loss_db(4.0))
    # 10 n dB per decade, wall_loss_db per wall
    assert pl.path_loss_db(10.0) - pl.path_loss_db(1.0) == pytest.approx(20.0)
    assert pl.path_loss_db(3.0, 2) - pl.path_loss_db(3.0, 1) == pytest.approx(5.0)
    one = pl.reach_m(1)
    assert one == pytest.approx(4.0 * 10 ** (-5 / 20))
    assert pl.received(one * 0.999, 1) and not pl.received(one * 1.001, 1)
    assert pl.reach_m(2) == pytest.approx(4.0 * 10 ** (-10 / 20))
    steep = LogDistance(4.0, exponent=3.0, wall_loss_db=5.0)
    assert steep.reach_m(0) == 4.0 and steep.reach_m(1) == pytest.approx(4.0 * 10 ** (-5 / 30))


def test_walls_are_counted_once_each():
    m = Medium(range_m=10.0, segments=rect_edges([[1.0, -1.0, 1.2, 1.0], [3.0, -1.0, 4.0, 1.0]]))
    assert m.walls((0, 0), (0.5, 0)) == 0
    assert m.walls((0, 0), (2, 0)) == 1
    assert m.walls((0, 0), (5, 0)) == 2          # a thick wall counts once too
    assert m.walls((5, 0), (0, 0)) == 2
    assert m.walls((0, 2), (5, 2)) == 0          # above both
    # the world's own segments: solid/free faces of a grid, a 3-cell wall between two rooms
    from mapcore.grid import FREE, OCCUPIED, GridMeta

    g = np.full((20, 40), OCCUPIED, np.int8)
    g[2:18, 2:18] = FREE
    g[2:18, 21:38] = FREE
    meta = GridMeta(0.1, 0.0, 0.0)
    mg = Medium(range_m=10.0, segments=boundary_segments(g, meta))
    assert mg.walls((1.0, 1.0), (3.0, 1.0)) == 1 and mg.walls((1.0, 1.0), (1.5, 1.2)) == 0


def test_medium_with_path_loss_drops_through_walls_by_signal():
    wall = rect_edges([[0.9, -1.0, 1.1, 1.0]])
    pos = {0: (0.0, 0.0), 1: (2.0, 0.0), 2: (3.0, 0.0), 3: (0.0, 3.9), 4: (0.0, -4.1)}
    m = Medium(range_m=4.0, segments=wall, pathloss=LogDistance(4.0, 2.0, 5.0))
    rx = m.deliver([tx(0, -1)], pos)
    # through the wall: reach 2.25 m; node 1 (2 m) hears it, node 2 (3 m) does not; line of sight: 4 m
    assert rx == {0: [], 1: [b"x"], 2: [], 3: [b"x"], 4: []}
    assert m.counts["dropped_signal"] == 2 and m.counts["dropped_range"] == 0
    assert m.links(pos) == [(0, 1), (0, 3), (1, 2)]
    assert m.walls(pos[0], pos[2]) == 1


# ---------------------------------------------------------------- the medium as a scenario builds it

def test_the_default_radio_is_the_disk_alone():
    m = medium_for(Radio(), None, seed=1, dt=DT)
    assert (m.pathloss, m.burst, m.latency, m.bandwidth) == (None, None, None, None)
    r = Radio(model="pathloss", latency_s=0.1, jitter_s=0.05, bandwidth_bps=250_000,
              burst=type(Radio().burst)(bad_fraction=0.2))
    m = medium_for(r, None, seed=1, dt=DT)
    assert m.pathloss.range_m == 4.0 and m.latency.jitter_s == 0.05 and m.bandwidth.budget == 3125
    assert m.burst.p_good_bad == pytest.approx(0.025)


def test_impaired_medium_is_reproducible_and_counts_every_reception():
    pos = {i: (0.5 * i, 0.3 * (i % 2)) for i in range(5)}

    def run(seed):
        r = Radio(range_m=1.6, drop_prob=0.1, latency_s=0.2, jitter_s=0.1, bandwidth_bps=8000, queue_bytes=3000,
                  burst=type(Radio().burst)(bad_fraction=0.2))
        m = medium_for(r, None, seed=seed, dt=DT)
        rxs = [m.deliver([tx(n, -1, bytes(50 + (k * n) % 200)) for n in range(5)] if k < 400 else [], pos)
               for k in range(420)]
        return rxs, m, m.report()

    a, ma, ra = run(1)
    b, mb, rb = run(1)
    _, mc, _ = run(2)
    ca = ma.counts
    assert a == b and ca == mb.counts and ra == rb
    assert ca != mc.counts
    assert ca["dropped_capacity"] > 0 and ca["dropped_burst"] > 0 and ca["dropped_random"] > 0
    assert ca["dropped_range"] > 0 and ra["delayed"] > 0 and ra["capacity_waited"] > 0
    # every frame is dropped at its queue, still queued, or on the air to each of the 4 others, where each
    # reception is delivered, dropped for one cause, or still in flight
    on_air = ca["sent"] - ca["dropped_capacity"] - ma.bandwidth.backlog_frames()
    per_rx = sum(ca[k] for k in ("delivered", "dropped_range", "dropped_burst", "dropped_random"))
    assert per_rx + ma.in_flight() == 4 * on_air
