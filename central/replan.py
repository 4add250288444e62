"""Re-planning an iteration on the survivors when a robot of its order is lost (thesis Algorithms 6, 7).

The thesis hands the frontier list down the hierarchy and waits for every robot; a robot that dies
holding the list, or on the way to a goal that robots below it counted on, would stall the iteration
(docs/algorithms.md, "Losing a robot"). Central knows what it handed the head of the order, and the
hand-down is a pure function (protocol/hierarchy.py), so it knows what the lost robot was handed. It
hands exactly that to the next survivor below it: the robots above keep their choices, the survivors
below choose again in hierarchy order (Algorithm 6, with Algorithm 7's fallback), and a pass-down
relay the lost robot would have taken goes to the next robot down. The new lists carry the next
revision of the iteration, so a robot that chose from the old ones chooses again.
"""
from __future__ import annotations

from dataclasses import dataclass

from protocol.hierarchy import handed_to
from protocol.messages import FrontierList, PassDown


@dataclass(frozen=True)
class Plan:
    """The lists the head of an iteration's (current revision's) order was handed."""

    frontiers: FrontierList
    passdown: PassDown

    @property
    def order(self) -> list[int]:
        return list(self.frontiers.order)


def replan(plan: Plan, lost: int, gone: set[int], completed: set[int]) -> Plan | None:
    """The next revision of ``plan`` after robot ``lost`` is lost: what ``lost`` was handed, for the
    robots below it that are neither ``gone`` (lost too) nor ``completed`` (done with the iteration).
    None when ``lost`` is not in the order or no robot below it is left to re-plan."""
    order = plan.order
    if lost not in order:
        return None
    rest = [r for r in order[order.index(lost) + 1:] if r not in gone and r not in completed]
    if not rest:
        return None
    fl, pd = handed_to(plan.frontiers, plan.passdown)[lost]
    rev = fl.revision + 1
    return Plan(FrontierList(fl.iteration, rev, rest, fl.source, fl.range_m, fl.points,
                             {r: fl.transforms[r] for r in rest}, fl.w_r, fl.w_n),
                PassDown(fl.iteration, rev, list(pd.poses), list(pd.kinds)))
