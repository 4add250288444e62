"""2-D pose graph: robot poses at map insertions (nodes) tied by relative-pose measurements (edges).

Graph-based SLAM back end as in Grisetti et al. 2010, "A tutorial on graph-based SLAM": the error of an
edge i -> j with measurement z (the pose of j seen from i) is ``e = t2v(Z^-1 X_i^-1 X_j)``, weighted by
its information matrix; Gauss-Newton linearises every edge, solves the sparse normal equations with the
first node held fixed, and repeats. Consecutive insertions give the chain edges (the tracker's
estimate, information from how well the scans constrained it); loop edges come from matching a scan
against the submap of old nodes (``agents.loopclosure``).

Pure: no Zenoh, no time; poses are (x, y, theta) tuples in the robot's own frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.linalg import spsolve

from mapcore.poses import relative, wrap_angle

__all__ = ["Edge", "PoseGraph", "edge_information"]


@dataclass(frozen=True)
class Edge:
    """Measurement ``z`` = pose of node ``j`` in the frame of node ``i``, with information ``info``."""

    i: int
    j: int
    z: tuple
    info: np.ndarray
    loop: bool = False


def edge_information(sigma_along: float, sigma_across: float, sigma_theta: float, along_dir=(1.0, 0.0)) -> np.ndarray:
    """Information matrix (3x3) of a relative pose with standard deviations ``sigma_along`` along the unit
    direction ``along_dir`` (in the frame of node i), ``sigma_across`` across it, ``sigma_theta`` (rad)."""
    d = np.asarray(along_dir, dtype=np.float64)
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    R = np.array([[d[0], -d[1]], [d[1], d[0]]])
    cov = R @ np.diag([sigma_along ** 2, sigma_across ** 2]) @ R.T
    out = np.zeros((3, 3))
    out[:2, :2] = np.linalg.inv(cov)
    out[2, 2] = 1.0 / sigma_theta ** 2
    return out


def _rot(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s], [s, c]])


class PoseGraph:
    """Nodes (poses) and edges; ``optimize`` moves every node but the first."""

    def __init__(self) -> None:
        self.poses: list[tuple] = []
        self.edges: list[Edge] = []

    def __len__(self) -> int:
        return len(self.poses)

    def add_node(self, pose) -> int:
        self.poses.append(tuple(float(v) for v in pose))
        return len(self.poses) - 1

    def add_edge(self, i: int, j: int, z, info, loop: bool = False) -> None:
        self.edges.append(Edge(int(i), int(j), tuple(float(v) for v in z), np.asarray(info, dtype=np.float64), loop))

    def error(self, e: Edge, poses=None) -> np.ndarray:
        """Residual (3,) of edge ``e`` at ``poses`` (default: the graph's)."""
        p = poses if poses is not None else self.poses
        d = relative(e.z, relative(p[e.i], p[e.j]))
        return np.array([d[0], d[1], wrap_angle(d[2])])

    def chi2(self, poses=None) -> float:
        return float(sum(r @ e.info @ r for e in self.edges for r in [self.error(e, poses)]))

    def optimize(self, iters: int = 10, tol: float = 1e-6) -> float:
        """Gauss-Newton with node 0 fixed; returns the final chi2. Each iteration solves the sparse
        3N x 3N system; the angle increments are wrapped."""
        n = len(self.poses)
        if n < 2 or not self.edges:
            return self.chi2()
        X = np.array(self.poses, dtype=np.float64)
        for _ in range(iters):
            rows, cols, vals = [], [], []
            b = np.zeros(3 * n)
            for e in self.edges:
                xi, xj = X[e.i], X[e.j]
                Ri, Rz = _rot(xi[2]), _rot(e.z[2])
                dt = xj[:2] - xi[:2]
                dRi = np.array([[-math.sin(xi[2]), -math.cos(xi[2])], [math.cos(xi[2]), -math.sin(xi[2])]])
                et = Rz.T @ (Ri.T @ dt - np.asarray(e.z[:2]))
                eth = wrap_angle(xj[2] - xi[2] - e.z[2])
                r = np.array([et[0], et[1], eth])
                A = np.zeros((3, 3))
                B = np.zeros((3, 3))
                A[:2, :2] = -Rz.T @ Ri.T
                A[:2, 2] = Rz.T @ dRi.T @ dt
                A[2, 2] = -1.0
                B[:2, :2] = Rz.T @ Ri.T
                B[2, 2] = 1.0
                O = e.info
                blocks = ((e.i, e.i, A.T @ O @ A), (e.i, e.j, A.T @ O @ B), (e.j, e.i, B.T @ O @ A),
                          (e.j, e.j, B.T @ O @ B))
                for a, c, M in blocks:
                    rr, cc = np.meshgrid(np.arange(3 * a, 3 * a + 3), np.arange(3 * c, 3 * c + 3), indexing="ij")
                    rows.append(rr.ravel())
                    cols.append(cc.ravel())
                    vals.append(M.ravel())
                b[3 * e.i:3 * e.i + 3] += A.T @ O @ r
                b[3 * e.j:3 * e.j + 3] += B.T @ O @ r
            # Node 0 fixed: a stiff prior on it keeps the system regular.
            rows.append(np.arange(3))
            cols.append(np.arange(3))
            vals.append(np.full(3, 1e9))
            H = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n)).tocsc()
            dx = spsolve(H, -b).reshape(n, 3)
            X += dx
            X[:, 2] = np.arctan2(np.sin(X[:, 2]), np.cos(X[:, 2]))
            if float(np.abs(dx).max()) < tol:
                break
        self.poses = [tuple(map(float, x)) for x in X]
        return self.chi2()
