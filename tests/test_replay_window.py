"""protocol/replay_window.py: exactly-once delivery's memory of what was delivered."""
import pickle
import random

import pytest

from protocol.replay_window import WINDOW, ReplayWindow
from protocol.routing import Router


def test_each_number_is_fresh_once_in_any_order_within_the_window():
    w = ReplayWindow(64)
    order = list(range(1, 61))
    random.Random(3).shuffle(order)
    assert all(w.fresh(s) for s in order)
    assert not any(w.fresh(s) for s in order)


def test_numbers_older_than_the_window_count_as_delivered():
    w = ReplayWindow(16)
    assert w.fresh(100)
    assert w.fresh(85)  # 15 below the top: inside
    assert not w.fresh(84)  # 16 below: outside, never delivered, still refused
    assert not w.fresh(0) and not w.fresh(-3)
    assert w.fresh(1000)  # a jump past the whole window forgets it
    assert not w.fresh(100) and w.fresh(999)


def test_it_agrees_with_a_set_of_everything_seen_on_a_long_noisy_stream():
    w, seen, rng = ReplayWindow(), set(), random.Random(7)
    top = 0
    for _ in range(60_000):
        top += rng.choice((0, 1, 1, 2))
        seq = max(1, top - int(rng.expovariate(1 / 40)))  # retransmissions and reordered copies
        expect = seq not in seen and top - seq < WINDOW
        got = w.fresh(seq)
        assert got == expect
        seen.add(seq)


def test_its_memory_is_bounded_by_the_window():
    w = ReplayWindow()
    for s in range(1, 200_000, 3):
        w.fresh(s)
    assert w.bits.bit_length() <= WINDOW
    assert len(pickle.dumps(w)) < WINDOW // 8 + 100


def test_a_bad_size_is_refused():
    with pytest.raises(ValueError, match="at least 1"):
        ReplayWindow(0)


def test_a_router_snapshot_with_the_old_sets_still_refuses_what_it_delivered():
    r = Router(0)
    state = r.__dict__.copy()
    del state["_delivered"]
    state["_seen"] = {3: {9001, 9003}}
    state["_seen_floor"] = {3: 9000}
    old = Router.__new__(Router)
    old.__setstate__(state)
    assert old._is_duplicate(3, 9001) and old._is_duplicate(3, 9000) and old._is_duplicate(3, 12)
    assert not old._is_duplicate(3, 9002) and not old._is_duplicate(3, 9004)
    back = pickle.loads(pickle.dumps(old))
    assert back._is_duplicate(3, 9004) and not back._is_duplicate(3, 9005)
