"""Re-planning an iteration around a lost robot (central/replan.py): the next survivor gets what it had."""
from central.replan import Plan, replan
from protocol.hierarchy import handed_to
from protocol.messages import FrontierList, PassDown, rows_from_points
from mapcore.choice import FrontierPoint


def _plan(order):
    # frontier points out along a corridor from the source at (0, 0); radio range 2 m
    points = [FrontierPoint(x, 0.0, 40 - i, x, [(x - 1.0, 0.0), (0.0, 0.0)]) for i, x in enumerate((1.5, 3.0, 5.0, 7.5))]
    fl = FrontierList(4, 0, order, (0.0, 0.0), 2.0, rows_from_points(points),
                      {r: (0.1 * r, 0.0, 0.0) for r in order}, 1.0, 1.0)
    return Plan(fl, PassDown(4, 0, []))


def test_the_robots_below_a_lost_one_get_what_it_was_handed_as_the_next_revision():
    plan = _plan([1, 2, 3, 4])
    new = replan(plan, 2, gone={2}, completed=set())
    handed = handed_to(plan.frontiers, plan.passdown)[2]
    assert new.order == [3, 4]
    assert new.frontiers.revision == new.passdown.revision == 1 and new.frontiers.iteration == 4
    assert new.frontiers.points == handed[0].points and new.passdown.poses == handed[1].poses
    assert set(new.frontiers.transforms) == {3, 4}


def test_robots_lost_too_or_done_are_left_out_and_nothing_below_means_no_replan():
    plan = _plan([1, 2, 3, 4])
    assert replan(plan, 1, gone={1, 3}, completed={2}).order == [4]
    assert replan(plan, 1, gone={1}, completed={2, 3, 4}) is None
    assert replan(plan, 4, gone={4}, completed=set()) is None
    assert replan(plan, 9, gone={9}, completed=set()) is None
    again = replan(replan(plan, 1, gone={1}, completed=set()), 2, gone={1, 2}, completed=set())
    assert again.order == [3, 4] and again.frontiers.revision == 2
