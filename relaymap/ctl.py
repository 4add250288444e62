"""``relaymap ctl``: the operator's console for a running world (world/operator.py).

It connects as the run's ``operator`` user, whose only right is to ask the world's console
(``control/operator``) and hear the answer (protocol/access.py); the world carries the command out at
its next tick boundary.
"""
from __future__ import annotations

import zenoh

from protocol import keys
from protocol.codec import FrameError, decode, encode
from protocol.messages import OperatorCommand, OperatorStatus


class NoAnswer(ConnectionError):
    """The world did not answer (not running, not this port, or the router refused these credentials)."""


def ask(session: zenoh.Session, command: str, timeout_s: float = 10.0) -> OperatorStatus:
    """Send ``command`` to the world's console and return its answer."""
    for reply in session.get(keys.CONTROL_OPERATOR, payload=encode(OperatorCommand(command)), timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            return decode(reply.ok.payload.to_bytes(), OperatorStatus)
        except FrameError as e:
            raise NoAnswer(f"the world's answer does not decode: {e.reason}") from None
    raise NoAnswer(f"no answer from the world's console within {timeout_s:.0f} s")


def describe(status: OperatorStatus) -> str:
    """The answer as a line for the operator."""
    state = "over: " + status.ended if status.ended else ("paused" if status.paused else "running")
    live = ", ".join(str(r) for r in status.live) or "none"
    home = "" if status.home_at_s is None else f"; sent home at sim {status.home_at_s:.1f} s"
    line = (f"{status.scenario}: {state}; sim {status.sim_time_s:.1f} s (tick {status.tick}), iteration "
            f"{status.iteration}, coverage {status.coverage_pct:.1f} %, live robots {live} of "
            f"{len(status.robots)}{home}")
    return line if not status.detail else f"{status.detail}\n{line}"
