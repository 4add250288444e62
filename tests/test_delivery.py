"""result.json ``delivery`` (world/delivery.py) from the nodes' router counters."""
from world.delivery import delivery


def test_a_robot_s_maps_and_lists_are_reconciled_from_both_ends():
    stats = {
        0: {"received/map/1": 5, "newest/map/1": 6, "received/completion/1": 2, "sent/frontiers/1": 3, "acked/frontiers/1": 3,
            "sent/passdown/1": 3, "acked/passdown/1": 3},
        1: {"sent/map/0": 7, "superseded/map/0": 1, "acked/map/0": 5, "pending/map/0": 1, "sent/completion/0": 2,
            "acked/completion/0": 2, "received/frontiers/0": 3, "received/passdown/0": 3},
    }
    rows = delivery(stats, [1])["1"]
    # versions 1..7 sent, 5 of them came, the newest was 6: one below it never came (superseded), 7 did not
    assert rows["maps"] == {"sent": 7, "delivered": 5, "superseded": 1, "lost": 1, "in_flight": 1}
    assert rows["completions"]["lost"] == 0 and rows["frontier_lists"]["delivered"] == 3
    assert rows["passdowns"] == {"sent": 3, "delivered": 3, "superseded": 0, "lost": 0, "in_flight": 0}


def test_a_robot_that_died_leaves_its_own_counts_unknown_and_what_it_was_sent_is_judged_by_its_acks():
    stats = {0: {"received/map/2": 4, "newest/map/2": 6, "sent/frontiers/2": 2, "acked/frontiers/2": 1, "pending/frontiers/2": 1},
             1: {"sent/frontiers/2": 1, "pending/frontiers/2": 1}}
    rows = delivery(stats, [1, 2])["2"]
    assert rows["maps"]["sent"] is None and rows["maps"]["no_counts_from"] == ["2"]
    assert rows["maps"]["delivered"] == 4 and rows["maps"]["superseded"] == 2
    assert rows["frontier_lists"] == {"sent": 3, "delivered": 1, "superseded": 0, "lost": 2, "in_flight": 2}
