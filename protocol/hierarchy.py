"""The hierarchy's hand-down (thesis 3.4, Algorithm 6): what robot k of the order passes to robot k+1.

Robot k receives a FrontierList and a PassDown, chooses by Algorithm 6 (mapcore/choice.py) and hands
the remaining frontier points and the pass-down poses to the next robot of the order. The step is a
pure function of the two messages, so central can replay it to know what any robot of the order was
handed (central/replan.py) without asking it.

A plan made by central (the relay tree, greedy) has nothing left for a robot to decide, so central
hands every robot its own post at once (``handed_directly``) instead of down the order: in a team of 30
spread over several hops, the hand-down took about 0.7 s of sim time a robot, and the robots that had
their posts drove off and broke the routes the lists still had to travel (campus, 30 robots at 4 m:
the lists reached robot 13 of 30 and stalled, and the iteration was re-planned three times).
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


def handed_directly(fl: FrontierList, pd: PassDown) -> dict[int, tuple[FrontierList, PassDown]]:
    """A centrally planned iteration (``pd`` one post per robot of ``fl.order``, in order, with its kind):
    for each robot, lists naming it alone, with its post, so that it chooses that post (Algorithm 6's
    first case) and hands nothing on. What it chooses is what the hand-down would have given it."""
    if len(pd.poses) != len(fl.order) or len(pd.kinds) != len(fl.order):
        raise ValueError(f"a central plan needs one post and one kind per robot of the order: "
                         f"{len(fl.order)} robots, {len(pd.poses)} posts, {len(pd.kinds)} kinds")
    out = {}
    for robot, pose, kind in zip(fl.order, pd.poses, pd.kinds):
        mine = FrontierList(fl.iteration, fl.revision, [robot], fl.source, fl.range_m, fl.points,
                            {robot: fl.transforms[robot]}, fl.w_r, fl.w_n)
        out[robot] = (mine, PassDown(fl.iteration, fl.revision, [tuple(pose)], [kind]))
    return out
