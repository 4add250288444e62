"""A 2-D pose graph of submap origins, optimised with a robust loss (issue 22, part 1).

Nodes are poses (x, y, theta) in the robot's map frame; an edge (i, j) says "node j seen from node i is
``measured``" with an information matrix. Sequential edges chain consecutive submaps (scan-to-submap
matching and odometry); loop edges come from verified submap-to-submap matches
(``mapcore.submap_match``). ``optimise`` minimises the sum of squared whitened residuals with
``scipy.optimize.least_squares`` ("trf", sparse analytic Jacobian), the loop edges under a robust kernel
(Huber or Cauchy) as in Cartographer (Hess et al. 2016, where only inter-submap constraints carry a
Huber loss); ``optimise_gated`` then switches off loop edges whose chi-square after the optimisation is
beyond a gate, worst first, and optimises again (a closure that passed the matcher but contradicts the
rest of the graph, Olson 2009 "recognising places using spectrally clustered local matches" argues
for such consistency checks).

The residual of edge (i, j, Z) is ``relative(Z, relative(x_i, x_j))`` (mapcore.poses): the error of the
prediction in the measurement's own frame, heading wrapped to (-pi, pi]. It is whitened by the upper
Cholesky factor ``L`` of the information (``L^T L = information``), so its squared norm is the edge's
chi-square with 3 degrees of freedom.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.optimize import least_squares
from scipy.stats import chi2 as _chi2

from mapcore.poses import compose, invert, relative, wrap_angle

__all__ = ["Edge", "PoseGraph", "Solution", "DEFAULT_F_SCALE", "optimise", "edge_chi2", "flag_loops",
           "optimise_gated", "chain_poses", "chi2_gate"]

KINDS = ("sequential", "loop")
# The robust kernel turns from quadratic to its tail at this Mahalanobis distance: the 95 % point of a
# chi-square with 3 degrees of freedom, so a consistent edge is almost always in the quadratic part and
# the kernel changes nothing for it.
DEFAULT_F_SCALE = math.sqrt(float(_chi2.ppf(0.95, 3)))


def chi2_gate(confidence: float = 0.99, dof: int = 3) -> float:
    """The chi-square value a consistent edge stays below with probability ``confidence``."""
    return float(_chi2.ppf(confidence, dof))


def _sqrt_info(information=None, sigmas=None, sqrt_info=None) -> np.ndarray:
    """Upper-triangular L with L^T L = information, from exactly one of the three forms."""
    given = [a is not None for a in (information, sigmas, sqrt_info)]
    if sum(given) != 1:
        raise ValueError("give exactly one of information, sigmas, sqrt_info")
    if sqrt_info is not None:
        L = np.asarray(sqrt_info, dtype=np.float64).reshape(3, 3)
    elif sigmas is not None:
        s = np.asarray(sigmas, dtype=np.float64).ravel()
        if s.shape != (3,) or not np.all(s > 0):
            raise ValueError("sigmas must be three positive numbers (x, y, theta)")
        L = np.diag(1.0 / s)
    else:
        info = np.asarray(information, dtype=np.float64).reshape(3, 3)
        info = 0.5 * (info + info.T)
        L = np.linalg.cholesky(info).T  # raises LinAlgError unless positive definite
    if not np.all(np.isfinite(L)):
        raise ValueError("information must be finite")
    return L


@dataclass
class Edge:
    """Constraint "node j in node i's frame is ``measured``". ``sqrt_info`` L: L^T L is the information.
    ``active`` False: switched off (by ``optimise_gated`` or the caller), ignored by the optimiser."""

    i: int
    j: int
    measured: tuple
    sqrt_info: np.ndarray
    kind: str = "sequential"
    active: bool = True

    @property
    def information(self) -> np.ndarray:
        return self.sqrt_info.T @ self.sqrt_info


@dataclass
class PoseGraph:
    """Nodes (their current estimates, ``poses`` (N, 3)) and edges. Adding nodes and edges to a graph
    that has been optimised, after ``set_poses(solution.poses)``, warm-starts the next ``optimise``."""

    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    edges: list = field(default_factory=list)

    @property
    def n_nodes(self) -> int:
        return len(self.poses)

    def add_node(self, pose) -> int:
        """A node at the initial estimate ``pose``; its index."""
        p = np.array([float(pose[0]), float(pose[1]), wrap_angle(float(pose[2]))])
        self.poses = np.vstack([self.poses.reshape(-1, 3), p[None]])
        return self.n_nodes - 1

    def add_edge(self, i: int, j: int, measured, information=None, sigmas=None, sqrt_info=None,
                 kind: str = "sequential") -> int:
        """Edge (i, j): node j seen from node i is ``measured`` (x, y, theta); uncertainty as a 3x3
        ``information``, its upper Cholesky factor ``sqrt_info``, or independent ``sigmas`` (m, m, rad).
        Returns the edge's index."""
        n = self.n_nodes
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValueError(f"edge ({i}, {j}) needs two distinct nodes of the {n}")
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}")
        m = (float(measured[0]), float(measured[1]), wrap_angle(float(measured[2])))
        self.edges.append(Edge(int(i), int(j), m, _sqrt_info(information, sigmas, sqrt_info), kind))
        return len(self.edges) - 1

    def add_odometry_node(self, measured, information=None, sigmas=None, sqrt_info=None,
                          after: int | None = None) -> int:
        """A new node at ``compose(poses[after], measured)`` (``after``: the last node by default) and the
        sequential edge to it: the incremental step, whose initial estimate comes from the current
        (possibly optimised) estimate of its predecessor."""
        a = self.n_nodes - 1 if after is None else int(after)
        j = self.add_node(compose(tuple(self.poses[a]), measured))
        self.add_edge(a, j, measured, information, sigmas, sqrt_info, "sequential")
        return j

    def set_poses(self, poses) -> None:
        p = np.array(poses, dtype=np.float64).reshape(self.n_nodes, 3)
        p[:, 2] = [wrap_angle(t) for t in p[:, 2]]
        self.poses = p

    def loop_edges(self) -> list[int]:
        return [k for k, e in enumerate(self.edges) if e.kind == "loop"]

    def copy(self) -> "PoseGraph":
        return PoseGraph(self.poses.copy(), [Edge(e.i, e.j, e.measured, e.sqrt_info.copy(), e.kind, e.active)
                                            for e in self.edges])


@dataclass
class Solution:
    """Result of ``optimise``: ``poses`` (N, 3), headings wrapped; per edge (all edges, active or not,
    in ``graph.edges`` order) the whitened residual ``whitened`` (E, 3) at ``poses`` and its squared norm
    ``chi2`` (E,), the "normalised residual" a gate compares with ``chi2_gate``; ``active`` (E,) the edges
    that took part; and scipy's ``cost`` (robust), ``nfev``, ``success``, ``message``."""

    poses: np.ndarray
    chi2: np.ndarray
    whitened: np.ndarray
    active: np.ndarray
    cost: float
    nfev: int
    success: bool
    message: str

    @property
    def normalised(self) -> np.ndarray:
        """Per-edge Mahalanobis distance sqrt(chi2)."""
        return np.sqrt(self.chi2)


def edge_residuals(graph: PoseGraph, poses) -> np.ndarray:
    """Whitened residuals (E, 3) of every edge at ``poses``."""
    P = np.asarray(poses, dtype=np.float64)
    out = np.zeros((len(graph.edges), 3))
    for k, e in enumerate(graph.edges):
        err = relative(e.measured, relative(tuple(P[e.i]), tuple(P[e.j])))
        out[k] = e.sqrt_info @ np.asarray(err)
    return out


def edge_chi2(graph: PoseGraph, poses) -> np.ndarray:
    """Chi-square (squared whitened residual) of every edge at ``poses``."""
    r = edge_residuals(graph, poses)
    return np.einsum("ij,ij->i", r, r)


def chain_poses(graph: PoseGraph, start: int = 0) -> np.ndarray:
    """Initial estimates from the sequential edges alone (dead reckoning from ``graph.poses[start]``),
    walking edges forward and backward breadth-first; nodes they do not reach keep their estimate."""
    P = graph.poses.copy()
    seen = {start}
    frontier = [start]
    adj: dict[int, list] = {}
    for e in graph.edges:
        if e.kind == "sequential" and e.active:
            adj.setdefault(e.i, []).append((e.j, e.measured, False))
            adj.setdefault(e.j, []).append((e.i, e.measured, True))
    while frontier:
        nxt = []
        for a in frontier:
            for b, m, backward in adj.get(a, ()):
                if b in seen:
                    continue
                # Backward: node a = node b (+) m, so b = a (+) m^-1.
                P[b] = compose(tuple(P[a]), invert(m) if backward else m)
                seen.add(b)
                nxt.append(b)
        frontier = nxt
    return P


# ----------------------------------------------------------------------------------------- kernels
def _robust_rho(kind: str):
    """Per-edge robust kernel rho(s) and rho'(s) of the edge's chi-square s (in f_scale^2 units)."""
    if kind == "huber":
        return (lambda s: np.where(s <= 1.0, s, 2.0 * np.sqrt(s) - 1.0),
                lambda s: np.where(s <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(s, 1.0))))
    if kind == "cauchy":
        return np.log1p, lambda s: 1.0 / (1.0 + s)
    raise ValueError(f"loss must be 'huber', 'cauchy' or 'linear', not {kind!r}")


def _edge_loss(kind: str, loop_rows: np.ndarray):
    """scipy ``loss`` callable: squared loss on sequential edges, the robust kernel on loop edges.

    scipy's built-in losses act on each residual component on its own, which is not rotation invariant
    and cuts a 3-D error at a different size per axis. Here the kernel acts on the edge's whole
    chi-square s = sum of its three z: each component gets rho'(s) as its weight (IRLS, the scheme of
    g2o and Ceres), which makes scipy's gradient J^T (rho' f) exact; rho'' is left out of the
    Gauss-Newton model (``rho[2] = 0``), as Ceres does for a kernel whose curvature could be negative.
    """
    rho_f, drho_f = _robust_rho(kind)

    def loss(z):
        out = np.empty((3, z.size))
        out[0] = z
        out[1] = 1.0
        out[2] = 0.0
        if loop_rows.size:
            zl = z[loop_rows].reshape(-1, 3)
            s = zl.sum(axis=1)
            share = np.where((s > 0)[:, None], zl / np.where(s > 0, s, 1.0)[:, None], 1.0 / 3.0)
            out[0, loop_rows] = (rho_f(s)[:, None] * share).ravel()
            out[1, loop_rows] = np.repeat(drho_f(s), 3)
        return out

    return loss


# --------------------------------------------------------------------------------------- optimiser
def optimise(graph: PoseGraph, fixed=0, loss: str = "huber", f_scale: float = DEFAULT_F_SCALE, x0=None,
             jac: str = "analytic", max_nfev: int | None = None, tol: float = 1e-10) -> Solution:
    """Optimise the active edges of ``graph`` from ``x0`` (default: ``graph.poses``, the warm start).

    ``fixed``: the node (or nodes) held at their initial estimate, the gauge (the robot's first submap).
    ``loss``: the kernel on loop edges, "huber" (default), "cauchy" or "linear"; sequential edges are
    always squared. ``f_scale``: the Mahalanobis distance where the kernel leaves the quadratic.
    ``jac``: "analytic" (sparse, default) or "2-point" (scipy's finite differences on the sparsity
    pattern; slower, kept to check the analytic one). The graph is not changed; apply the result with
    ``graph.set_poses(solution.poses)``.
    """
    n = graph.n_nodes
    P0 = np.array(graph.poses if x0 is None else x0, dtype=np.float64).reshape(n, 3)
    fixed_set = {int(fixed)} if np.isscalar(fixed) else {int(f) for f in fixed}
    free = np.array([k for k in range(n) if k not in fixed_set], dtype=np.int64)
    col_of = np.full(n, -1, dtype=np.int64)
    col_of[free] = np.arange(free.size)
    act = [k for k, e in enumerate(graph.edges) if e.active]
    E = [graph.edges[k] for k in act]
    active_mask = np.zeros(len(graph.edges), dtype=bool)
    active_mask[act] = True

    def finish(P, cost=0.0, nfev=0, success=True, message="nothing to optimise"):
        P = P.copy()
        P[:, 2] = [wrap_angle(t) for t in P[:, 2]]
        r = edge_residuals(graph, P)
        return Solution(P, np.einsum("ij,ij->i", r, r), r, active_mask, float(cost), int(nfev), bool(success),
                        message)

    if free.size == 0 or not E:
        return finish(P0)

    ei = np.array([e.i for e in E], dtype=np.int64)
    ej = np.array([e.j for e in E], dtype=np.int64)
    Zth = np.array([e.measured[2] for e in E])
    L = np.stack([e.sqrt_info for e in E])  # (m, 3, 3)
    m = len(E)

    def poses_of(x):
        P = P0.copy()
        P[free] = x.reshape(-1, 3)
        return P

    def fun(x):
        P = poses_of(x)
        err = np.array([relative(e.measured, relative(tuple(P[e.i]), tuple(P[e.j]))) for e in E])
        return np.einsum("kab,kb->ka", L, err).ravel()

    # Sparsity: each edge's 3 rows touch the 3 columns of each of its free nodes.
    rows_b, cols_b = [], []
    for node in (ei, ej):
        c = col_of[node]
        ok = np.flatnonzero(c >= 0)
        r = (3 * ok[:, None, None] + np.arange(3)[None, :, None]) + np.zeros((1, 1, 3), dtype=np.int64)
        cc = (3 * c[ok][:, None, None] + np.arange(3)[None, None, :]) + np.zeros((1, 3, 1), dtype=np.int64)
        rows_b.append(r.ravel())
        cols_b.append(cc.ravel())
    rows = np.concatenate(rows_b)
    cols = np.concatenate(cols_b)
    shape = (3 * m, 3 * free.size)

    def jacobian(x):
        P = poses_of(x)
        ti, tj = P[ei, :2], P[ej, :2]
        ci, si = np.cos(P[ei, 2]), np.sin(P[ei, 2])
        cz, sz = np.cos(Zth), np.sin(Zth)
        # d = R_i^T (t_j - t_i); e_t = R_z^T (d - z_t); e_th = th_j - th_i - z_th (wrapped: derivative 1).
        dx, dy = tj[:, 0] - ti[:, 0], tj[:, 1] - ti[:, 1]
        RiT = np.stack([np.stack([ci, si], -1), np.stack([-si, ci], -1)], -2)  # (m, 2, 2)
        RzT = np.stack([np.stack([cz, sz], -1), np.stack([-sz, cz], -1)], -2)
        A = RzT @ RiT  # d e_t / d t_j
        d_local = np.einsum("kab,kb->ka", RiT, np.column_stack([dx, dy]))
        dth_i = np.einsum("kab,kb->ka", RzT, np.column_stack([d_local[:, 1], -d_local[:, 0]]))
        Ji = np.zeros((m, 3, 3))
        Jj = np.zeros((m, 3, 3))
        Ji[:, :2, :2] = -A
        Ji[:, :2, 2] = dth_i
        Ji[:, 2, 2] = -1.0
        Jj[:, :2, :2] = A
        Jj[:, 2, 2] = 1.0
        vals = []
        for node, Jn in ((ei, Ji), (ej, Jj)):
            ok = col_of[node] >= 0
            vals.append((L[ok] @ Jn[ok]).ravel())
        return sparse.csr_matrix((np.concatenate(vals), (rows, cols)), shape=shape)

    loop_rows = np.array([3 * k + c for k, e in enumerate(E) if e.kind == "loop" for c in range(3)],
                         dtype=np.int64)
    if loss == "linear" or loop_rows.size == 0:
        loss_fn = "linear"
    else:
        loss_fn = _edge_loss(loss, loop_rows)
    if jac == "analytic":
        kw = dict(jac=jacobian)
    elif jac == "2-point":
        kw = dict(jac="2-point", jac_sparsity=sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=shape))
    else:
        raise ValueError("jac must be 'analytic' or '2-point'")
    # lsmr is the trust-region solver for a sparse Jacobian; its default 1e-6 tolerances would stop the
    # inner solve short of the tight outer tolerance, so they follow ``tol``.
    res = least_squares(fun, P0[free].ravel(), method="trf", loss=loss_fn, f_scale=f_scale, x_scale="jac",
                        tr_solver="lsmr", tr_options=dict(atol=tol, btol=tol), ftol=tol, xtol=tol, gtol=tol,
                        max_nfev=max_nfev, **kw)
    return finish(poses_of(res.x), res.cost, res.nfev, res.success, res.message)


def flag_loops(graph: PoseGraph, solution: Solution, confidence: float = 0.99) -> list[int]:
    """Active loop edges whose chi-square at ``solution`` exceeds ``chi2_gate(confidence)``, worst first."""
    gate = chi2_gate(confidence)
    bad = [k for k, e in enumerate(graph.edges)
           if e.kind == "loop" and e.active and solution.chi2[k] > gate]
    return sorted(bad, key=lambda k: -solution.chi2[k])


def optimise_gated(graph: PoseGraph, fixed=0, loss: str = "huber", f_scale: float = DEFAULT_F_SCALE,
                   confidence: float = 0.99, max_rounds: int = 10, x0=None, **kw):
    """``optimise``, then switch off the worst loop edge beyond the chi-square gate and optimise again
    (warm-started), until no active loop edge is beyond it or ``max_rounds`` edges are off.

    One edge per round: a wrong closure bends the graph and raises its neighbours' residuals too, so
    switching off every edge beyond the gate at once would also drop correct ones. Switched-off edges
    stay in the graph with ``active = False`` (this changes ``graph.edges``, not ``graph.poses``).
    Returns (solution, indices of the edges switched off in this call, in order).
    """
    sol = optimise(graph, fixed, loss, f_scale, x0, **kw)
    off: list[int] = []
    for _ in range(max_rounds):
        bad = flag_loops(graph, sol, confidence)
        if not bad:
            break
        graph.edges[bad[0]].active = False
        off.append(bad[0])
        sol = optimise(graph, fixed, loss, f_scale, sol.poses, **kw)
    return sol, off
