"""The hierarchy's hand-down (thesis 3.4, Algorithm 6): what robot k of the order passes to robot k+1.

Robot k receives a FrontierList and a PassDown, chooses by Algorithm 6 (mapcore/choice.py) and hands
the remaining frontier points and the pass-down poses to the next robot of the order. The step is a
pure function of the two messages, so central can replay it to know what any robot of the order was
handed (central/replan.py) without asking it.
"""
from __future__ import annotations

from mapcore.choice import Choice, choose
from protocol.messages import FrontierList, PassDown, points_from_rows, rows_from_points


def choose_from(fl: FrontierList, pd: PassDown, robot: int) -> Choice:
    """Algorithm 6 for ``robot`` of ``fl.order`` (which must hold it, with its transform)."""
    below = len(fl.order) - fl.order.index(robot) - 1
    T = fl.transforms[robot]
    return choose(points_from_rows(fl.points), [tuple(p) for p in pd.poses], tuple(fl.source), fl.range_m,
                  below, (T[0], T[1]), w_r=fl.w_r, w_n=fl.w_n, passdown_kinds=pd.kinds)


def handed_on(fl: FrontierList, choice: Choice) -> tuple[FrontierList, PassDown]:
    """The lists the robot that made ``choice`` from ``fl`` hands to the next robot of the order."""
    nxt = FrontierList(fl.iteration, fl.revision, fl.order, fl.source, fl.range_m, rows_from_points(choice.frontiers),
                       fl.transforms, fl.w_r, fl.w_n)
    return nxt, PassDown(fl.iteration, fl.revision, [tuple(p) for p in choice.passdown], list(choice.passdown_kinds))


def handed_to(fl: FrontierList, pd: PassDown) -> dict[int, tuple[FrontierList, PassDown]]:
    """What each robot of ``fl.order`` is handed when the head of the order receives (``fl``, ``pd``):
    Algorithm 6 replayed down the order."""
    out = {}
    for i, robot in enumerate(fl.order):
        out[robot] = (fl, pd)
        if i + 1 < len(fl.order):
            fl, pd = handed_on(fl, choose_from(fl, pd, robot))
    return out
