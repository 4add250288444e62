"""The reach bound: the most of m_complete a team of n robots with radio range r could see at all.

A robot at p can explore only while a relay chain source -> p1 -> ... -> pk = p holds, k <= n, each hop a
link of the scenario's radio (the disk through walls by default; with ``occlusion`` line of sight too;
with ``model: pathloss`` above the receiver's sensitivity through the walls crossed, world/radio.py).
The bound is the share of m_complete that a lidar sees from such positions, counted exactly as
result.json's completion is (world/evaluate.py): positions are the same reachable sample positions
(one per 0.25 m block of the robot-reachable free space) that m_complete is computed from, and
visibility is the same ray march. So the bound is 100 % exactly when the chain reaches every sample, and
a run's completion can approach it but, up to the merged map's own errors, not pass it.

Chain reachability is a breadth-first search over the samples by hops: hop 1 is the samples linked to
the source, hop j + 1 the samples linked to one of hop j's, up to n hops. It bounds what the team sees
while its chain holds, not a plan: it assumes the relays stand still wherever they are needed and
ignores the time it takes. A robot that drives out of reach, maps, and brings its map back in reach can
see more (docs/algorithms.md, "The reach bound").
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from mapcore.relay_graph import cell_centres, hop_levels, sample_positions
from mapcore.traversability import reachable_free
from world.evaluate import complete_mask_cached, visible_cells
from world.geometry import boundary_segments
from world.radio import medium_for

STRIDE_M = 0.25  # as m_complete's sample positions (world/evaluate.py visible_cells)


@dataclass(frozen=True)
class Bound:
    robots: int
    range_m: float
    bound_pct: float  # the share of m_complete a lidar sees from chain-reachable positions
    positions: int  # chain-reachable sample positions
    samples: int  # every robot-reachable sample position (what m_complete is seen from)
    hops_needed: int  # chain hops to reach every sample that any number of robots reaches; 0 if none
    # the share seen from the chain-reachable positions a robot can drive to without leaving the chain's
    # reach (the ones that join the source's by steps between neighbouring positions)
    connected_pct: float = 0.0

    def to_dict(self) -> dict:
        return {"robots": self.robots, "range_m": self.range_m, "bound_pct": round(self.bound_pct, 2),
                "connected_pct": round(self.connected_pct, 2), "positions": self.positions,
                "samples": self.samples, "hops_needed": self.hops_needed}


def reach_bound(scenario, robots: int | None = None, range_m: float | None = None,
                max_hops_probe: int = 64) -> Bound:
    """The reach bound of ``scenario`` (world/scenario.py) for a team of ``robots`` at radio range
    ``range_m`` (default: the scenario's), with the scenario's radio model."""
    n = int(robots if robots is not None else scenario.n_robots)
    radio = scenario.radio if range_m is None else _with_range(scenario.radio, range_m)
    grid, meta = scenario.grid, scenario.meta
    reach = reachable_free(grid, meta, scenario.source, scenario.robot.radius)
    cells = sample_positions(reach, meta, STRIDE_M)
    xy = cell_centres(cells, meta)
    medium = medium_for(radio, boundary_segments(grid, meta, scenario.unknown_is_solid), seed=0, dt=0.1)
    levels = hop_levels(xy, scenario.source, radio.range_m, medium.linked_many, max(n, max_hops_probe))
    reached = (levels >= 1) & (levels <= n)
    complete = complete_mask_cached(scenario.name, grid, meta, scenario.source, scenario.robot.radius,
                                    range_max=scenario.lidar.range_max)
    total = int(np.count_nonzero(complete))
    def share(which: np.ndarray) -> float:
        mask = np.zeros(grid.shape, dtype=bool)
        mask[cells[which, 0], cells[which, 1]] = True
        seen = visible_cells(grid, meta, mask, range_max=scenario.lidar.range_max, stride_m=STRIDE_M)
        return 100.0 * int(np.count_nonzero(seen & complete)) / total if total else 0.0

    pct = share(reached)
    connected = _driven_within_reach(xy, reached, scenario.source)
    return Bound(n, float(radio.range_m), pct, int(np.count_nonzero(reached)), len(cells),
                 int(levels.max()) if levels.size else 0, share(connected) if connected.any() else 0.0)


def _driven_within_reach(xy: np.ndarray, reached: np.ndarray, source_xy) -> np.ndarray:
    """The chain-reachable positions joined to the one nearest the source by steps between neighbouring
    positions (one stride apart, diagonals included) that all stay chain-reachable: where a team that
    keeps its chain at every moment can drive."""
    idx = np.flatnonzero(reached)
    out = np.zeros(len(xy), dtype=bool)
    if idx.size == 0:
        return out
    pts = xy[idx]
    pairs = cKDTree(pts).query_pairs(STRIDE_M * 1.5 + 1e-6, output_type="ndarray")
    graph = csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(idx), len(idx)))
    _, label = connected_components(graph, directed=False)
    start = int(np.argmin(((pts - np.asarray(source_xy)) ** 2).sum(axis=1)))
    out[idx[label == label[start]]] = True
    return out


def _with_range(radio, range_m: float):
    from dataclasses import replace
    if not (math.isfinite(range_m) and range_m > 0):
        raise ValueError(f"range must be a positive number, got {range_m!r}")
    return replace(radio, range_m=float(range_m))
