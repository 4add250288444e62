"""A brute-force oracle for Algorithm 6 (mapcore.choice.choose, empty PassDownPathList).

choose()'s contract (its docstring): a frontier point is valid when a chain of
frontier points leads from it to the source with every hop <= r and at most ``robots_below`` relays; the
first valid point in list order is chosen, and its PassDownPathList is the chain minimising
g = sum over the candidate and its relays of w_r * rank + w_n (rank = index in the FrontierList), ordered
from the candidate toward the source. Ties between chains of equal g, as choose() documents in its
comments: fewer relays win ("a chain with fewer relays wins a tie"), then the higher-ranked (lower-index)
relay next to the candidate, and so on along the chain ("ties go to the lowest index") -- that is, the
least (g, number of relays, relay indices) in lexicographic order. No valid point: Algorithm 7; these
points carry no collision-free path, so the answer is the start pose.

The oracle knows nothing of choose()'s hop-limited Bellman-Ford: it enumerates every ordered sequence of
distinct other points (itertools.permutations) of every length up to robots_below for every candidate.
"""
from __future__ import annotations

import itertools
import math
import random
from dataclasses import dataclass
from typing import NamedTuple

from mapcore.choice import FrontierPoint, choose

SOURCE = (0.0, 0.0)
START = (0.2, -0.1)
N_INSTANCES = 300
# (w_r, w_n): multiples of 0.5, so every g is exact in floating point and ties are real ties. The
# default (1, 1); w_r = 0 makes every chain of as many relays tie; w_n = 0 makes the rank-0 relay free.
WEIGHTS = [(1.0, 1.0)] * 3 + [(0.0, 1.0)] * 3 + [(1.0, 0.0), (2.0, 0.5), (0.5, 2.0), (0.0, 0.0)]
LADDER_WEIGHTS = [(0.0, 1.0), (0.0, 1.0), (0.0, 0.0), (1.0, 1.0)]       # mostly ties
ROUTE_WEIGHTS = [(1.0, 1.0), (2.0, 0.5), (1.0, 0.0), (0.5, 2.0)]       # ranks can outweigh a robot


@dataclass(frozen=True)
class Instance:
    seed: int
    pts: tuple            # ((x, y), ...) in FrontierList order
    r: float
    robots_below: int
    w_r: float
    w_n: float

    def frontiers(self):
        return [FrontierPoint(x, y, 10 + k) for k, (x, y) in enumerate(self.pts)]

    def __str__(self):
        pts = ", ".join(f"({x:.4f}, {y:.4f})" for x, y in self.pts)
        return (f"seed {self.seed}: points [{pts}], source {SOURCE}, r={self.r:.4f}, "
                f"robots_below={self.robots_below}, w_r={self.w_r}, w_n={self.w_n}")


def _rotate(a, along, side):
    """The point ``along`` metres out of the source at angle a, ``side`` metres to its left."""
    return (along * math.cos(a) - side * math.sin(a), along * math.sin(a) + side * math.cos(a))


def instance(seed: int) -> Instance:
    """3 to 7 frontier points, 0 to 4 robots below (a hierarchy of 1 to 5 robots), range 0.5 to 3 m, in
    four families by seed mod 4, each shuffled (ranks do not follow the geometry):

    0. branching chains out of the source, each point a step of 0.5 to 1.2 ranges, mostly outward,
       from the previous point (30 %: from any earlier one): long chains, the hop limit binds;
    1. a ladder, two points side by side every 0.7 to 0.95 ranges along a ray, mostly with w_r = 0:
       chains of as many relays tie and the tie-break decides;
    2. a cloud, uniform in a disc of 1.2 to 2.5 ranges around the source;
    3. two routes: a point 1.55 to 1.9 ranges out, placed first in the list, reached through one relay
       on the straight line (often ranked last) or two relays on a bend (too far from it for one),
       plus fillers: the ranks and weights decide between one low-ranked relay and two high-ranked
       ones, as in the thesis's cost g.

    Redrawn while any distance lies within 1e-6 of r, so the hop test cannot depend on rounding."""
    rng = random.Random(seed)
    family = seed % 4
    while True:
        n = rng.randint(3, 7)
        r = rng.uniform(0.5, 3.0)
        a = rng.uniform(-math.pi, math.pi)
        pts = []
        if family == 0:
            for _ in range(n):
                x0, y0 = (pts[-1] if rng.random() < 0.7 else rng.choice(pts)) if pts else SOURCE
                out = math.atan2(y0, x0) if pts else a
                b, d = out + rng.uniform(-1.2, 1.2), r * rng.uniform(0.5, 1.2)
                pts.append((x0 + d * math.cos(b), y0 + d * math.sin(b)))
        elif family == 1:
            step = r * rng.uniform(0.7, 0.95)
            for k in range(n):
                pts.append(_rotate(a, step * (k // 2 + 1), r * rng.uniform(0.05, 0.3) * (1 if k % 2 else -1)))
        elif family == 2:
            radius = r * rng.uniform(1.2, 2.5)
            for _ in range(n):
                b, d = rng.uniform(-math.pi, math.pi), radius * math.sqrt(rng.random())
                pts.append((d * math.cos(b), d * math.sin(b)))
        else:
            n = rng.randint(5, 7)
            far = r * rng.uniform(1.55, 1.9)
            bend = r * rng.uniform(0.3, 0.6) * rng.choice((-1, 1))
            pts = [_rotate(a, far / 2, r * rng.uniform(-0.05, 0.05)),
                   _rotate(a, far / 3, bend), _rotate(a, 2 * far / 3, bend)]
            for _ in range(n - 4):
                b, d = rng.uniform(-math.pi, math.pi), 2.5 * r * math.sqrt(rng.random())
                pts.append((d * math.cos(b), d * math.sin(b)))
        if family == 3:
            straight = pts.pop(0)
            rng.shuffle(pts)
            pts.insert(rng.choice((rng.randint(0, len(pts)), len(pts))), straight)  # often ranked last
            pts.insert(0, _rotate(a, far, 0.0))
        else:
            rng.shuffle(pts)
        w_r, w_n = rng.choice({1: LADDER_WEIGHTS, 3: ROUTE_WEIGHTS}.get(family, WEIGHTS))
        robots_below = rng.randint(2 if family == 3 else 0, 4)
        inst = Instance(seed, tuple(pts), r, robots_below, w_r, w_n)
        dists = [math.dist(p, q) for p, q in itertools.combinations(inst.pts + (SOURCE,), 2)]
        if all(abs(d - r) > 1e-6 for d in dists):
            return inst


def g(inst: Instance, chain) -> float:
    """The thesis's cost of a chain of FrontierList indices (candidate first, then the relays)."""
    return sum(inst.w_r * k + inst.w_n for k in chain)


def hops_ok(inst: Instance, chain) -> bool:
    poses = [inst.pts[k] for k in chain] + [SOURCE]
    return all(math.dist(a, b) <= inst.r for a, b in zip(poses, poses[1:]))


class Expected(NamedTuple):
    index: int            # the first valid point
    relays: tuple         # its chain by the documented order: least (g, number of relays, indices)
    cost: float           # g of that chain, candidate included
    optimal: int          # how many of its chains cost g: more than one and the tie-break decides
    fewest: int           # the fewest relays of any of its valid chains


def oracle(inst: Instance) -> Expected | None:
    """What choose() must answer, by enumerating every chain of every candidate; None: no valid point."""
    n = len(inst.pts)
    for i in range(n):
        others = [k for k in range(n) if k != i]
        chains = [relays for m in range(inst.robots_below + 1)
                  for relays in itertools.permutations(others, m) if hops_ok(inst, (i, *relays))]
        if chains:
            best = min(chains, key=lambda rel: (g(inst, (i, *rel)), len(rel), rel))
            cost = g(inst, (i, *best))
            return Expected(i, best, cost, sum(g(inst, (i, *rel)) == cost for rel in chains),
                            min(len(rel) for rel in chains))
    return None


def disagreement(inst: Instance, expected: Expected | None, chooser=choose) -> str | None:
    """None when ``chooser`` answers as the oracle does on ``inst``, else what differs."""
    frontiers = inst.frontiers()
    c = chooser(frontiers, [], SOURCE, inst.r, inst.robots_below, START, w_r=inst.w_r, w_n=inst.w_n)
    if expected is None:
        want = ("start", START, [], None, frontiers)
        got = (c.kind, c.pose, c.passdown, c.chosen_index, c.frontiers)
        return None if got == want else f"no valid point, expected {want[:4]}, got {got[:4]}"
    i, relays, cost = expected.index, list(expected.relays), expected.cost
    index = {p: k for k, p in enumerate(inst.pts)}
    got = [c.chosen_index, *(index.get(tuple(p)) for p in c.passdown)]
    problems = []
    if c.kind != ("relay" if relays else "direct"):
        problems.append(f"kind {c.kind}")
    if c.chosen_index != i or c.pose != inst.pts[i]:
        problems.append(f"chose index {c.chosen_index} at {c.pose}, oracle: index {i}")
    if None in got:
        problems.append(f"pass-down poses {c.passdown} are not all frontier points")
    else:
        if not hops_ok(inst, got) or len(got) - 1 > inst.robots_below:
            problems.append(f"chain {got} is not valid (a hop > r or more relays than robots below)")
        if g(inst, got) != cost:
            problems.append(f"chain {got} costs g={g(inst, got)}, the optimum is {cost}")
        elif got[1:] != relays:
            problems.append(f"relays {got[1:]} cost the optimum but the tie-break (fewer relays, then lower"
                            f" indices from the candidate on) gives {relays}")
    if c.frontiers != [f for k, f in enumerate(frontiers) if k != i]:
        problems.append("the FrontierList passed on is not the received one minus the chosen point")
    return "; ".join(problems) or None


INSTANCES = [instance(seed) for seed in range(N_INSTANCES)]
EXPECTED = [oracle(inst) for inst in INSTANCES]


def test_choose_agrees_with_brute_force_on_random_instances():
    bad = [(inst, msg) for inst, exp in zip(INSTANCES, EXPECTED) if (msg := disagreement(inst, exp))]
    assert not bad, f"{len(bad)} of {len(INSTANCES)} instances disagree; first: {bad[0][0]}: {bad[0][1]}"


def test_instances_cover_the_cases_that_matter():
    """The comparison means little unless the instances exercise every branch, the cost and the tie-break."""
    valid = [(inst, e) for inst, e in zip(INSTANCES, EXPECTED) if e is not None]
    assert len(INSTANCES) == N_INSTANCES
    assert len(INSTANCES) - len(valid) >= 10                               # nothing valid: start pose
    assert sum(len(e.relays) == 0 for _, e in valid) >= 20                 # direct
    assert sum(len(e.relays) == 1 for _, e in valid) >= 20                 # one relay
    assert sum(len(e.relays) >= 2 for _, e in valid) >= 20                 # a chain of relays
    assert sum(e.index > 0 for _, e in valid) >= 20                        # the first point is not valid
    assert sum(len(e.relays) == inst.robots_below > 0 for inst, e in valid) >= 20  # the hop limit binds
    assert sum(len(e.relays) > e.fewest for _, e in valid) >= 5            # g prefers more, better relays
    assert sum(e.optimal > 1 and len(e.relays) > 0 for _, e in valid) >= 15  # the tie-break decides
    assert len({(inst.w_r, inst.w_n) for inst in INSTANCES}) == len(set(WEIGHTS + LADDER_WEIGHTS + ROUTE_WEIGHTS))


def test_oracle_catches_wrong_choosers():
    """Each deliberately wrong chooser disagrees with the oracle somewhere: the comparison can fail."""
    def one_relay_too_many(frontiers, passdown, source, r, robots_below, start, **w):
        return choose(frontiers, passdown, source, r, robots_below + 1, start, **w)

    def one_relay_too_few(frontiers, passdown, source, r, robots_below, start, **w):
        return choose(frontiers, passdown, source, r, max(0, robots_below - 1), start, **w)

    def ranks_ignored(frontiers, passdown, source, r, robots_below, start, w_r, w_n):
        return choose(frontiers, passdown, source, r, robots_below, start, w_r=0.0, w_n=1.0)

    def relays_reversed(*args, **kw):
        c = choose(*args, **kw)
        c.passdown = c.passdown[::-1]
        return c

    def last_valid(frontiers, passdown, source, r, robots_below, start, **w):
        c = choose(frontiers[::-1], passdown, source, r, robots_below, start, **w)
        if c.chosen_index is not None:
            c.chosen_index = len(frontiers) - 1 - c.chosen_index
        return c

    for wrong in (one_relay_too_many, one_relay_too_few, ranks_ignored, relays_reversed, last_valid):
        caught = sum(disagreement(inst, exp, wrong) is not None for inst, exp in zip(INSTANCES, EXPECTED))
        assert caught > 0, f"{wrong.__name__} passes the oracle comparison"
