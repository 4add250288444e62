"""The relay-tree plan: which viewpoints a team of n robots can hold at once, and who holds each post.

Beyond thesis Algorithms 6 and 7 (docs/algorithms.md, "The relay-tree policy"). Algorithm 6 chains a
robot to the source only through other frontier points and Algorithm 7 only at a spacing of r along one
path, one chain per robot. Here relays may stand at any reachable place (a node of the relay graph,
mapcore/relay_graph.py) and branches share them: the posts form a tree rooted at the source.

Greedy, one branch at a time: with the posts held so far as seeds, a breadth-first search gives every
node's fewest extra hops (= robots: the viewpoint and its new relays). Among the nodes the robots left can
reach, the viewpoint with the best ``viewpoints.score`` (unknown cells it would reveal that the posts so
far do not, less a cost per metre of travel) becomes a post, with its chain. It stops when the robots are
used up or no viewpoint reveals ``min_gain`` new cells. A relay sees too: what its post reveals counts as
covered. When no view within reach is worth a robot, or the best view beyond reach reveals
``excursion_worth`` times what they would together (``EXCURSION_WORTH``; central passes 0 once the views
within reach have stopped paying), one robot goes beyond reach (``excursion``). Posts
then go to robots by least total travel (the assignment problem, scipy's
``linear_sum_assignment``); a robot without a post holds where it stands.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from mapcore.post_kinds import HOLD, RELAY, VIEW
from mapcore.relay_graph import RelayGraph
from mapcore.viewpoints import score

# an excursion goes first when its view reveals this many times what the whole tree within reach would:
# otherwise a team whose frontier within reach has crumbled into small views spends an iteration on each
# (office, 1 robot at 4 m: 55 of its 100 iterations on views of tens of cells within reach, while the
# east wing's rooms waited beyond it, and the run hit the iteration cap at 85 %)
EXCURSION_WORTH = 4.0
_FAR = 1e9  # the assignment's cost of a post a robot cannot drive to


@dataclass(frozen=True)
class Post:
    node: int  # relay graph node (-1 for a hold: where the robot stands)
    xy: tuple[float, float]
    kind: str  # VIEW, RELAY or HOLD
    gain: int = 0  # unknown cells it reveals that the posts chosen before it do not (a VIEW's)


def choose_posts(graph: RelayGraph, seen: list[np.ndarray], robots: int, travel_m: np.ndarray,
                 min_gain: int) -> list[Post]:
    """The posts of the tree (module docstring), views and relays, at most ``robots`` of them.

    ``seen[i]``: flat indices of the unknown cells node i would reveal (viewpoints.visible_unknown);
    ``travel_m[i]``: the shortest drive to node i from the nearest robot (inf: no robot can drive there).
    """
    posts: list[Post] = []
    held: list[int] = []
    left = int(robots)
    n = len(graph)
    sizes = np.array([len(s) for s in seen[:n]], dtype=np.int64)
    # only nodes that could reveal min_gain cells are ever candidates; the others are skipped up front
    cand = np.flatnonzero((sizes >= min_gain) & np.isfinite(np.asarray(travel_m[:n], dtype=np.float64)))
    top = max((int(s.max()) for s in seen[:n] if len(s)), default=-1) + 1
    covered = np.zeros(top, dtype=bool)  # by flat cell index: revealed by a post held so far
    while left > 0 and cand.size:
        hops = graph.hops_from(held)
        need = hops.hops[cand]
        ok = cand[(need >= 1) & (need <= left)]
        best, best_value, best_gain = -1, -np.inf, 0
        for i in ok:  # ascending: the first of equal values wins, as before
            gain = int(sizes[i] - np.count_nonzero(covered[seen[i]]))
            if gain < min_gain:
                continue
            value = score(gain, travel_m[i])
            if value > best_value:
                best, best_value, best_gain = int(i), value, gain
        if best < 0:
            break
        chain = hops.chain(best)
        for k, node in enumerate(chain):
            xy = (float(graph.xy[node, 0]), float(graph.xy[node, 1]))
            posts.append(Post(node, xy, VIEW if k == 0 else RELAY, best_gain if k == 0 else 0))
            held.append(node)
            covered[seen[node]] = True
        left -= len(chain)
    return posts


def excursion(graph: RelayGraph, seen: list[np.ndarray], robots: int, travel_m: np.ndarray,
               min_gain: int) -> list[Post]:
    """When no view within the chain's reach is worth a robot: the best view a robot can drive to beyond
    it (``viewpoints.score``), and the other robots as relays on its chain from the source, as far out as
    they go. The robot maps out of reach and its map reaches central once it is back in reach (a robot
    without a route turns back after ``agents.deadlines.STRANDED_S``; the routing holds its frames until
    then). Empty when no view anywhere reveals ``min_gain`` cells."""
    if robots < 1 or not len(graph):
        return []
    best, best_value = -1, -np.inf
    for i in range(len(graph)):
        if len(seen[i]) >= min_gain and np.isfinite(travel_m[i]):
            value = score(len(seen[i]), travel_m[i])
            if value > best_value:
                best, best_value = i, value
    if best < 0:
        return []
    xy = lambda node: (float(graph.xy[node, 0]), float(graph.xy[node, 1]))  # noqa: E731
    posts = [Post(best, xy(best), VIEW, int(len(seen[best])))]
    chain = graph.hops_from().chain(best)[1:]  # toward the source; empty when the source is out of reach
    posts += [Post(node, xy(node), RELAY) for node in chain[::-1][:robots - 1]]
    return posts


def assign(posts: list[Post], travel_m: np.ndarray) -> dict[int, int]:
    """Post index -> robot row, least total travel. ``travel_m[k, node]``: robot k's shortest drive to
    the node (inf: it cannot drive there). Needs at least as many robots as posts."""
    if not posts:
        return {}
    cost = np.array([[travel_m[k, p.node] for p in posts] for k in range(travel_m.shape[0])], dtype=np.float64)
    cost = np.where(np.isfinite(cost), cost, _FAR)
    rows, cols = linear_sum_assignment(cost)
    return {int(c): int(r) for r, c in zip(rows, cols)}


def plan(graph: RelayGraph, seen: list[np.ndarray], robot_xy: list[tuple[float, float]], travel_m: np.ndarray,
         min_gain: int, excursion_worth: float = EXCURSION_WORTH) -> list[Post]:
    """Each robot's post (one per row of ``robot_xy``, in that order): the tree of ``choose_posts``
    assigned by ``assign``, and HOLD where the robot stands for a robot without one. The excursion
    replaces the tree when its view reveals more than ``excursion_worth`` times the tree's views (0: the
    excursion whenever there is one)."""
    k = len(robot_xy)
    nearest = travel_m.min(axis=0) if k else np.zeros(len(graph))
    posts = choose_posts(graph, seen, k, nearest, min_gain)
    within = sum(p.gain for p in posts if p.kind == VIEW)
    far = excursion(graph, seen, k, nearest, min_gain)
    if far and excursion_worth * within < far[0].gain:
        posts = far
    who = assign(posts, travel_m)
    out = [Post(-1, (float(x), float(y)), HOLD) for x, y in robot_xy]
    for i, row in who.items():
        out[row] = posts[i]
    return out
