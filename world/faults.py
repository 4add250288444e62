"""Faults as part of the experiment: which process gets which signal at which sim time or iteration.

A fault is ``ACTION:NODE@WHEN[+DOWN]`` (``relaymap run --fault``, or the scenario's ``faults:`` list):

- ``kill:robotK@WHEN``: SIGKILL; the robot is lost for good (its supervisor does not restart it).
- ``kill:central@WHEN[+DOWN]``: SIGKILL; the supervisor restarts central from its saved state, and the
  world lets it back in ``DOWN`` sim seconds later (default 10). ``restart:central`` is the same.
- ``restart:robotK@WHEN[+DOWN]``: the same for a robot: killed, restarted from its saved state.
- ``stop:NODE@WHEN+DOWN``: SIGSTOP, then SIGCONT ``DOWN`` sim seconds later.

``WHEN`` is a sim time (``120s``) or the start of an iteration (``iteration2``). The world owns the
schedule because it owns the clock: at the fault's tick it asks its supervisor (``relaymap run``) for
the signal and waits for it to be sent, then takes the node out of the lockstep; at the return tick it
holds the clock until the node is back. So the same scenario, seed and faults give the same run
(docs/architecture.md, "Faults and the sim clock").
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass

ACTIONS = ("kill", "stop", "restart")
DEFAULT_DOWN_S = 10.0
_SPEC = re.compile(r"^(?P<action>[a-z]+):(?P<node>central|robot(?P<robot>\d+))@"
                   r"(?:(?P<t>\d+(?:\.\d+)?)s|iteration(?P<it>\d+))(?:\+(?P<down>\d+(?:\.\d+)?)s)?$")
REQUEST = "@fault "  # a line the world prints for its supervisor; the supervisor answers ACK + id on stdin
ACK = "@done "


class FaultError(ValueError):
    """A fault spec that cannot be carried out; the message names it."""


@dataclass(frozen=True)
class Fault:
    action: str
    node: int  # 0 is central
    at_s: float | None  # sim time, or
    at_iteration: int | None  # the start of this iteration
    down_s: float | None  # sim seconds until it is let back in; None: never (a robot killed)

    @property
    def returns(self) -> bool:
        return self.down_s is not None

    def spec(self) -> str:
        who = "central" if self.node == 0 else f"robot{self.node}"
        when = f"{self.at_s:g}s" if self.at_s is not None else f"iteration{self.at_iteration}"
        return f"{self.action}:{who}@{when}" + (f"+{self.down_s:g}s" if self.down_s is not None else "")


def parse(text: str, robots: int | None = None) -> Fault:
    """A fault from its spec (module docstring); ``robots``: the team size, to check robot ids."""
    m = _SPEC.match(str(text).strip())
    if not m:
        raise FaultError(f"fault {text!r}: must be ACTION:NODE@WHEN[+DOWN], e.g. kill:robot2@120s, "
                         f"stop:robot2@200s+40s, kill:central@iteration2")
    action = m["action"]
    if action not in ACTIONS:
        raise FaultError(f"fault {text!r}: the action must be one of {', '.join(ACTIONS)}, got {action!r}")
    node = 0 if m["node"] == "central" else int(m["robot"])
    if m["robot"] is not None and (node < 1 or (robots is not None and node > robots)):
        raise FaultError(f"fault {text!r}: there is no robot {node} (robots are 1..{robots})")
    down = None if m["down"] is None else float(m["down"])
    if action == "stop" and down is None:
        raise FaultError(f"fault {text!r}: a stop needs its length, e.g. stop:robot2@200s+40s")
    if action == "kill" and node != 0 and down is not None:
        raise FaultError(f"fault {text!r}: a killed robot stays lost; to bring it back use restart:robot{node}@...")
    if down is None and (action == "restart" or (action == "kill" and node == 0)):
        down = DEFAULT_DOWN_S  # a central killed is restarted by its supervisor, as a restart is
    if down is not None and down <= 0:
        raise FaultError(f"fault {text!r}: the time down must be positive")
    at_it = None if m["it"] is None else int(m["it"])
    if at_it is not None and at_it < 1:
        raise FaultError(f"fault {text!r}: iterations count from 1")
    return Fault(action, node, None if m["t"] is None else float(m["t"]), at_it, down)


@dataclass
class _Return:
    fault: Fault
    at_s: float


class FaultSchedule:
    """Which faults are due at a tick, and which nodes are due back. Pure: sim time and iteration in."""

    def __init__(self, faults):
        self.pending = list(faults)
        self.returning: list[_Return] = []

    def due(self, t: float, iteration: int) -> list[Fault]:
        """The faults that fire at sim time ``t`` (iteration ``iteration`` has started), in spec order."""
        now = [f for f in self.pending if (f.at_s is not None and t + 1e-9 >= f.at_s)
               or (f.at_iteration is not None and iteration >= f.at_iteration)]
        for f in now:
            self.pending.remove(f)
            if f.returns:
                self.returning.append(_Return(f, t + f.down_s))
        return now

    def back(self, t: float) -> list[Fault]:
        """The faults whose node is due back at sim time ``t``."""
        now = [r for r in self.returning if t + 1e-9 >= r.at_s]
        for r in now:
            self.returning.remove(r)
        return [r.fault for r in now]

    def held_out(self) -> set[int]:
        """Nodes down by a fault and not yet due back: not let in even if they come up early."""
        return {r.fault.node for r in self.returning}


def request(fault_id: int, signal: str, fault: Fault) -> str:
    """The line the world prints to ask its supervisor to signal ``fault``'s node (``signal``: kill,
    stop, cont), restarting it from its saved state after a kill if the fault brings it back."""
    return REQUEST + json.dumps({"id": fault_id, "signal": signal, "node": fault.node,
                                 "restart": signal == "kill" and fault.returns, "spec": fault.spec()})


def parse_request(line: str) -> dict | None:
    """A supervisor's reading of a world's line: the request, or None if the line is not one."""
    if not line.startswith(REQUEST):
        return None
    try:
        req = json.loads(line[len(REQUEST):])
    except json.JSONDecodeError:
        return None
    ok = (isinstance(req, dict) and isinstance(req.get("id"), int) and req.get("signal") in ("kill", "stop", "cont")
          and isinstance(req.get("node"), int) and isinstance(req.get("restart"), bool))
    return req if ok else None
