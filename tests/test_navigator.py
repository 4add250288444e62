"""The navigator's drive ends (agents/navigator.py): each failure says why, and a new drive forgets it."""
import numpy as np

from agents import deadlines
from agents.mapping import LogOddsGrid
from agents.navigator import Navigator
from tests.test_modes import _robot_config


def _walled_in_grid():
    """A robot at the origin inside a closed 1 m box of walls, the goal 3 m away outside it."""
    g = LogOddsGrid(size_m=8.0)
    for a in np.linspace(-0.5, 0.5, 41):
        for x, y in ((a, -0.5), (a, 0.5), (-0.5, a), (0.5, a)):
            r, c = g.cell_of(x, y)
            g.logodds[r, c] = g.l_max
    return g


def test_a_drive_with_no_path_fails_and_says_so():
    nav = Navigator(_robot_config())
    g = _walled_in_grid()
    nav.set_goal((3.0, 0.0), 0.0)
    t, status = 0.0, "planning"
    for _ in range(deadlines.MAX_PLAN_FAILURES * 3):
        _, _, status = nav.step((0.0, 0.0, 0.0), g, t)
        if status == "failed":
            break
        t += deadlines.PLAN_RETRY_S + 0.01
    assert status == "failed"
    assert nav.failure == f"no path on its map {deadlines.MAX_PLAN_FAILURES} times in a row"
    nav.set_goal((0.1, 0.0), t)
    assert nav.failure == ""


def test_a_drive_past_its_deadline_fails_and_says_so():
    nav = Navigator(_robot_config())
    nav.set_goal((3.0, 0.0), 0.0)
    nav.step((0.0, 0.0, 0.0), LogOddsGrid(size_m=8.0), 0.0)
    _, _, status = nav.step((0.0, 0.0, 0.0), LogOddsGrid(size_m=8.0), nav.deadline + 1.0)
    assert status == "failed" and nav.failure.startswith("drive deadline")
