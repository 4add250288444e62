"""result.json ``faults``: when a node went down and came back (the world's own view: it runs the
lockstep), and when each teammate and central noticed (what they reported, EvalTeamEvent), and how
central re-planned. Noticing is the nodes' business (protocol/presence.py): the world only records it.
"""
from __future__ import annotations


def _name(node: int) -> str:
    return "central" if node == 0 else str(node)


class FaultLog:
    def __init__(self):
        self.outages: list[dict] = []  # {"node", "down_at_s", "how", "back_at_s"}
        self.events: list[dict] = []  # what the nodes reported, in arrival order

    def on_down(self, node: int, t: float, how: str) -> None:
        if not any(o["node"] == node and o["back_at_s"] is None for o in self.outages):
            self.outages.append({"node": node, "down_at_s": round(t, 2), "how": how, "back_at_s": None})

    def on_up(self, node: int, t: float) -> None:
        for o in self.outages:
            if o["node"] == node and o["back_at_s"] is None:
                o["back_at_s"] = round(t, 2)

    def on_team_event(self, msg) -> None:
        self.events.append({"t": round(msg.t, 2), "node": msg.node, "about": msg.about, "event": msg.event,
                            "detail": msg.detail})

    def to_dict(self) -> dict:
        """Per outage: who noticed it (each node's first "lost" report about it at or after it went down,
        and before it came back) and how long that took; central's re-plans; every report, by sim time
        and node (reports reach the world over Zenoh, in an order the transport picks: with the team on
        two routers it differs from one; each node's own reports keep their order)."""
        events = sorted(self.events, key=lambda e: (e["t"], e["node"]))
        outages = []
        for o in self.outages:
            end = float("inf") if o["back_at_s"] is None else o["back_at_s"]
            noticed = {}
            for e in events:
                if (e["event"] == "lost" and e["about"] == o["node"] and o["down_at_s"] <= e["t"] <= end
                        and _name(e["node"]) not in noticed):
                    noticed[_name(e["node"])] = {"at_s": e["t"], "after_s": round(e["t"] - o["down_at_s"], 2)}
            replans = [e["detail"] for e in events
                       if e["event"] == "replan" and e["about"] == o["node"] and o["down_at_s"] <= e["t"] <= end]
            outages.append({"node": _name(o["node"]), "down_at_s": o["down_at_s"], "how": o["how"],
                            "back_at_s": o["back_at_s"], "noticed": dict(sorted(noticed.items())),
                            "replans": replans})
        return {"outages": outages,
                "reports": [{**e, "node": _name(e["node"]), "about": _name(e["about"])} for e in events]}
