"""Point location in a tetrahedral mesh: which tet holds each point.

A geometric query in model coordinates (``TetMesh.corners``, so it works on glued manifolds in
the fundamental domain): used to follow a polyline through the mesh (the holonomy of a loop,
stage 2 in :mod:`..stages.topology.loops`) and to check that a meridian fits outside a carved tube
(:mod:`..manifolds.carving`).
"""

from __future__ import annotations

import numpy as np

from .tetmesh import TetMesh

__all__ = ["locate_points"]


def locate_points(mesh: TetMesh, pts: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Tet containing each point (barycentric coordinates ≥ -tol), -1 when outside the mesh.
    Candidates are the tets with the nearest barycentres (k-d tree), vectorized."""
    from scipy.spatial import cKDTree

    pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
    cor = mesh.corners
    tree = cKDTree(cor.mean(1))
    out = np.full(len(pts), -1, dtype=np.int64)
    todo = np.arange(len(pts))
    for k in (16, 64, 256):
        if todo.size == 0:
            break
        k = min(k, mesh.n_tets)
        _, cand = tree.query(pts[todo], k=k)
        cand = np.asarray(cand).reshape(todo.size, k)
        c = cor[cand]  # (p,k,4,3)
        J = np.swapaxes(c[:, :, 1:] - c[:, :, :1], -1, -2)  # (p,k,3,3) columns x_i - x_0
        rhs = pts[todo][:, None, :] - c[:, :, 0]
        lam = np.linalg.solve(J, rhs[..., None])[..., 0]
        bary = np.concatenate([1 - lam.sum(-1, keepdims=True), lam], axis=-1).min(-1)
        best = np.argmax(bary, axis=1)
        ok = bary[np.arange(todo.size), best] >= -tol
        out[todo[ok]] = cand[np.arange(todo.size), best][ok]
        todo = todo[~ok]
        if k == mesh.n_tets:
            break
    return out
