"""Key expressions: the only place key strings are spelled.

Three planes:
- ``sim``: the world's lockstep clock and each robot's own hardware (sensors in, motor commands out).
- ``radio``: frames a node transmits (``tx``) and frames the world delivers to it (``rx``). Nodes talk to
  each other only through these; the world decides what arrives.
- ``eval`` and ``control``: ground truth and metrics for the evaluator, and run control. No decision code
  in a robot or in central subscribes to ``eval``.
"""
from __future__ import annotations

PREFIX = "relaymap"

CLOCK = f"{PREFIX}/sim/clock"
CONTROL_END = f"{PREFIX}/control/end"
CONTROL_SHUTDOWN = f"{PREFIX}/control/shutdown"
# the operator's console (relaymap ctl): a query to the world, which owns the clock; the world hands a
# "go home" on to central, and tells every node it is paused while it holds the clock
CONTROL_OPERATOR = f"{PREFIX}/control/operator"
CONTROL_HOME = f"{PREFIX}/control/home"
CONTROL_PAUSED = f"{PREFIX}/control/paused"
# the world's start-up status (protocol/messages.py Starting), every few seconds until the first tick
CONTROL_STARTING = f"{PREFIX}/control/starting"
EVAL_TRUTH = f"{PREFIX}/eval/truth"
EVAL_MAP = f"{PREFIX}/eval/map"
EVAL_ITERATION = f"{PREFIX}/eval/iteration"
EVAL_PLACEMENT = f"{PREFIX}/eval/placement"
ALIVE_ALL = f"{PREFIX}/alive/*"


def radio_tx(node: int) -> str:
    """Frames node ``node`` transmits; the world reads them."""
    return f"{PREFIX}/radio/tx/{node}"


def radio_rx(node: int) -> str:
    """Frames the world delivers to ``node`` (one batch per tick)."""
    return f"{PREFIX}/radio/rx/{node}"


def sensors(node: int) -> str:
    """A robot's own odometry and lidar, from the world."""
    return f"{PREFIX}/sim/sensors/{node}"


def cmd(node: int) -> str:
    """A robot's velocity command, to the world."""
    return f"{PREFIX}/sim/cmd/{node}"


def working(node: int) -> str:
    """A node's "still computing this tick" notes (protocol/messages.py Working), to the world."""
    return f"{PREFIX}/sim/working/{node}"


def alive(node: int) -> str:
    """Liveliness token of a node."""
    return f"{PREFIX}/alive/{node}"


def eval_stats(node: int) -> str:
    return f"{PREFIX}/eval/stats/{node}"


def eval_estimate(node: int) -> str:
    return f"{PREFIX}/eval/estimate/{node}"


def eval_team(node: int) -> str:
    """What ``node`` noticed of its team (teammates lost and back, re-plans), for the evaluator."""
    return f"{PREFIX}/eval/team/{node}"


def node_from_key(key: str) -> int | None:
    """The trailing node id of a per-node key, or None if it is not a non-negative integer."""
    tail = str(key).rsplit("/", 1)[-1]
    if not tail.isdigit() or len(tail) > 6:
        return None
    return int(tail)


def config(node: int) -> str:
    """Queryable in the world: a node's start-up configuration (RobotConfig or MissionConfig)."""
    return f"{PREFIX}/sim/config/{node}"


CONFIG_ALL = f"{PREFIX}/sim/config/*"
