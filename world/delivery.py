"""result.json ``delivery``: what became of the messages that must arrive, per robot.

Every node's router counts its reliable messages (protocol/routing.py ``delivery_stats``): per type and
addressee how many it sent, how many were acknowledged, and how many it replaced with a newer one before
their acknowledgement (a newer map supersedes the old one); and per type and origin how many distinct
ones it received. Per robot: the maps and completions it sent to central, and the frontier lists and
pass-downs sent to it (by central or the robot above it in the hierarchy). ``delivered`` is what the
addressee received; ``lost`` is what was neither delivered nor superseded by the end of the run (still
queued, or gone with a process that died); ``in_flight`` is what the senders still held unacknowledged
at the end. Maps are numbered 1, 2, ... by their robot, so central's newest version tells exactly which
never came: those below it were superseded before delivery, those above it were lost. (A sender cannot
tell: a map it replaced before the acknowledgement came may have arrived.) A robot killed for good reports nothing: its rows say so, and count what its addressees
received.
"""
from __future__ import annotations

OUTGOING = {"map": "maps", "completion": "completions", "choice": "choice_reports"}  # robot -> central
INCOMING = {"frontiers": "frontier_lists", "passdown": "passdowns"}  # central or a robot -> the robot


def _get(stats: dict, node: int, key: str) -> int:
    return int(stats.get(node, {}).get(key, 0))


def _row(stats: dict, ptype: str, senders, addressee: int) -> dict:
    sent = sum(_get(stats, s, f"sent/{ptype}/{addressee}") for s in senders)
    superseded = sum(_get(stats, s, f"superseded/{ptype}/{addressee}") for s in senders)
    in_flight = sum(_get(stats, s, f"pending/{ptype}/{addressee}") for s in senders)
    if addressee in stats:
        delivered = sum(_get(stats, addressee, f"received/{ptype}/{s}") for s in senders)
    else:  # the addressee died: what it acknowledged, it received
        delivered = sum(_get(stats, s, f"acked/{ptype}/{addressee}") for s in senders)
    newest = stats.get(addressee, {}).get(f"newest/{ptype}/{senders[0]}") if len(senders) == 1 else None
    if newest is not None:  # numbered messages (maps): what never came below the newest was superseded
        superseded = int(newest) - delivered
        lost = sent - int(newest)
    else:
        lost = sent - superseded - delivered
    row = {"sent": sent, "delivered": delivered, "superseded": superseded, "lost": max(0, lost), "in_flight": in_flight}
    silent = sorted(s for s in senders if s not in stats)
    if silent:  # a sender that died took its counts along: what it sent is not known
        row["no_counts_from"] = ["central" if s == 0 else str(s) for s in silent]
        if len(silent) == len(senders):
            row.update(sent=None, lost=None, in_flight=None)
            if newest is None:
                row["superseded"] = None
    return row


def delivery(stats: dict[int, dict], robots) -> dict:
    """The ``delivery`` section from every node's final counters (``stats``: node -> counters)."""
    nodes = [0, *sorted(robots)]
    out = {}
    for r in sorted(robots):
        rows = {name: _row(stats, ptype, [r], 0) for ptype, name in OUTGOING.items()}
        rows.update({name: _row(stats, ptype, [n for n in nodes if n != r], r) for ptype, name in INCOMING.items()})
        out[str(r)] = rows
    return out
