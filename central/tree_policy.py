"""The relay-tree policy (the default): central plans every robot's post on the merged map.

Beyond thesis Algorithms 6 and 7 (docs/algorithms.md, "The relay-tree policy"). From the merged map:
the reachable free space (traversable with the robot's radius, connected to the source), a relay graph
over it (mapcore/relay_graph.py; hops of the radio range less ``LINK_MARGIN_M``, line of sight when the
scenario's radio needs it), what each node would reveal (mapcore/viewpoints.py), and the tree of views and
relays the team can hold (mapcore/relay_tree.py). The posts form a PassDown list, one per robot of the
order, and central hands every robot its own at once (protocol/hierarchy.py ``handed_directly``).

The same search says what lies within the team's reach at all: the unknown cells seen from a node a chain
of at most n robots reaches. The run ends only when that is nothing worth a robot (``min_frontier_cells``
new cells), so it never ends while a frontier it could see is within reach. Cells a robot stood in view of
and still did not see are unobservable from where robots can stand, and are not planned for again.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mapcore import geodesic
from mapcore.frontiers import frontier_mask
from mapcore.grid import UNKNOWN, GridMeta, world_to_cell
from mapcore.relay_graph import RelayGraph, cell_centres, disk, line_of_sight, sample_positions
from mapcore.relay_tree import EXCURSION_WORTH, VIEW, Post, plan
from mapcore.traversability import traversable
from mapcore.viewpoints import visible_unknown

STRIDE_M = 0.25  # relay graph spacing (as the reach bound's sample positions)
LINK_MARGIN_M = 0.1  # planned hops are this much shorter than the range (0.25 m measured worse: house 2 robots at 3 m 55.6 % against 65.3 %)
UNSEEN_TRIES = 1  # a cell in view of this many completed views and still unknown is not planned for again (2 wasted iterations: house 3 robots at 2 m hit the 40-iteration cap)


@dataclass(frozen=True)
class Reach:
    """The frontier within the team's reach: unknown cells seen from a node a chain of at most n robots
    reaches (n = the robots of the order), left out the cells found unobservable."""

    cells: int  # unknown cells some reachable viewpoint sees
    unobservable: int  # cells left out after UNSEEN_TRIES views in vain


@dataclass(frozen=True)
class TreePlan:
    posts: list[Post]  # one per robot of the order, in order
    reach: Reach
    expected: dict  # robot -> world (x, y) centres of the cells its VIEW post should reveal

    @property
    def views(self) -> int:
        return sum(1 for p in self.posts if p.kind == VIEW)


class TreePolicy:
    """Plans the relay tree each iteration and remembers the cells that views did not reveal."""

    def __init__(self, source, range_m: float, lidar_range_m: float, robot_radius: float, min_gain: int,
                 occlusion: bool = False):
        self.source = tuple(source)
        self.range_m = float(range_m)
        self.lidar_range_m = float(lidar_range_m)
        self.robot_radius = float(robot_radius)
        self.min_gain = int(min_gain)
        self.occlusion = bool(occlusion)
        self.unseen: dict[tuple[int, int], int] = {}  # cell (world, in resolution units) -> views in vain

    def _cell_key(self, x: float, y: float, res: float) -> tuple[int, int]:
        return (int(np.floor(x / res)), int(np.floor(y / res)))

    def _targets(self, grid: np.ndarray, meta: GridMeta) -> np.ndarray:
        """Unknown cells still worth planning for (not found unobservable)."""
        targets = grid == UNKNOWN
        res = meta.resolution
        h, w = grid.shape
        for (kx, ky), n in self.unseen.items():
            if n >= UNSEEN_TRIES:
                r, c = world_to_cell(meta, (kx + 0.5) * res, (ky + 0.5) * res)
                if 0 <= r < h and 0 <= c < w:
                    targets[r, c] = False
        return targets

    def plan(self, grid: np.ndarray, meta: GridMeta, robot_xy: list[tuple[float, float]],
             excluded=lambda x, y: False, excursion_worth: float = EXCURSION_WORTH) -> TreePlan:
        """The posts of the robots at ``robot_xy`` (common frame, the order's), on the merged map.
        ``excluded(x, y)``: a spot central has dropped (goals failed there); ``excursion_worth``: as in
        mapcore.relay_tree.plan."""
        passable = traversable(grid, meta.resolution, self.robot_radius)
        src_cell = world_to_cell(meta, *self.source)
        reachable = np.isfinite(geodesic.distance_field(passable, src_cell, meta.resolution).dist)
        cells = sample_positions(reachable, meta, STRIDE_M)
        xy = cell_centres(cells, meta)
        keep = np.array([not excluded(x, y) for x, y in xy], dtype=bool) if len(xy) else np.zeros(0, bool)
        cells, xy = cells[keep], xy[keep]
        hop_range = max(self.range_m - LINK_MARGIN_M, 0.5 * self.range_m)
        linked = line_of_sight(grid, meta, hop_range) if self.occlusion else disk(hop_range)
        graph = RelayGraph(xy, self.source, hop_range, linked)
        targets = self._targets(grid, meta)
        seen = self._seen(grid, meta, cells, xy, targets)
        rows = [world_to_cell(meta, x, y) for x, y in robot_xy]
        travel = geodesic.coarse_distances_at(passable, rows, meta.resolution, cells)
        posts = plan(graph, seen, robot_xy, travel, self.min_gain, excursion_worth)
        hops = graph.hops_from().hops
        within = [seen[i] for i in range(len(graph)) if 1 <= hops[i] <= len(robot_xy)]
        n_reach = int(np.unique(np.concatenate(within)).size) if within else 0
        n_unobs = int(np.count_nonzero((grid == UNKNOWN) & ~targets))
        w = grid.shape[1]
        expected = {}
        for k, p in enumerate(posts):
            if p.kind == VIEW:
                flat = seen[p.node]
                expected[k] = [tuple(v) for v in cell_centres(np.column_stack([flat // w, flat % w]), meta)]
        return TreePlan(posts, Reach(n_reach, n_unobs), expected)

    def _seen(self, grid, meta, cells, xy, targets) -> list[np.ndarray]:
        """What each node would reveal; nodes farther than the lidar's range from every target cell see
        none, and are not ray-cast."""
        out = [np.zeros(0, dtype=np.int64) for _ in range(len(cells))]
        front = frontier_mask(grid) & targets
        fr, fc = np.nonzero(front)
        if fr.size == 0 or len(cells) == 0:
            return out
        near = cKDTree(cell_centres(np.column_stack([fr, fc]), meta))
        d, _ = near.query(xy, distance_upper_bound=self.lidar_range_m)
        cand = np.flatnonzero(np.isfinite(d))
        for i, s in zip(cand, visible_unknown(grid, meta, cells[cand], self.lidar_range_m, targets=targets)):
            out[i] = s
        return out

    def viewed(self, grid: np.ndarray, meta: GridMeta, expected_xy: list[tuple[float, float]]) -> None:
        """A robot completed a view expected to reveal the cells at ``expected_xy``: those still unknown
        on the new merged map count one view in vain."""
        h, w = grid.shape
        res = meta.resolution
        for x, y in expected_xy:
            r, c = world_to_cell(meta, x, y)
            if 0 <= r < h and 0 <= c < w and grid[r, c] == UNKNOWN:
                key = self._cell_key(x, y, res)
                self.unseen[key] = self.unseen.get(key, 0) + 1

