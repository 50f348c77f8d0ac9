"""Sliver triangles of marching-tets surfaces merged away without changing the topology.

A crossing close to a mesh node makes tiny or needle-like triangles (areas 1e-6 of the mean and
below): they carry no geometry, but they spoil normals, shading and cotan weights. Each triangle
of area below ``tol`` × the mean area has its shortest edge collapsed (all such edges at once:
the classes of their graph become one vertex placed at one of its members, so every position is
an original crossing and moves by at most the collapsed edge lengths); triangles with a
repeated vertex disappear.

The surface's boundary stays where it is (on ∂M, or on a glued domain's faces where the display
surface is cut): a class's vertex is placed at its lowest-index *boundary* member when it has
one (else at its lowest-index member), and a class holding boundary vertices that are not
chained by the surface's boundary edges (two of them across the surface: a merge would pinch it
or move one off its place) is not merged. The result is accepted only when χ, boundary loops,
components, orientability and watertightness (:func:`.surftopo.surface_topology`) are those of
the input; otherwise the input is returned unchanged.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .surftopo import surface_topology, topology_and_boundary

__all__ = ["SLIVER_TOL", "merge_slivers"]

#: triangles below this fraction of the mean area are slivers
SLIVER_TOL = 1e-3

_KEYS = ("euler_characteristic", "boundary_loops", "components", "orientable", "watertight")


def merge_slivers(V: np.ndarray, F: np.ndarray, tol: float = SLIVER_TOL
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(V', F', kept)``: vertices and triangles with the slivers merged (module doc) and the
    indices into F of the triangles kept (F' = relabelled F[kept])."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    keep_all = np.arange(len(F))
    if len(F) == 0:
        return V, F, keep_all
    P = V[F]
    area = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
    sl = np.flatnonzero(area < tol * area.mean())
    if sl.size == 0:
        return V, F, keep_all
    L = np.linalg.norm(P[sl][:, [1, 2, 0]] - P[sl], axis=2)  # edge k: corner k -> k+1
    k = np.argmin(L, axis=1)
    before, bedges = topology_and_boundary(F)
    lab, rep = _classes(len(V), F[sl, k], F[sl, (k + 1) % 3], bedges)
    G = lab[F]
    kept = np.flatnonzero((G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2]))
    after = surface_topology(G[kept])
    if any(before[key] != after[key] for key in _KEYS):
        return V, F, keep_all
    # drop the vertices no triangle uses any more
    used = np.unique(G[kept])
    new = np.full(len(rep), -1, dtype=np.int64)
    new[used] = np.arange(used.size)
    return V[rep[used]], new[G[kept]], kept


def _classes(nv: int, a: np.ndarray, b: np.ndarray, bedges: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(lab (nv,), rep)``: the class of each vertex under the collapses a[i]-b[i] and the
    vertex each class is placed at (its lowest boundary member, else its lowest member), the
    classes numbered in the order of their lowest vertex. A
    class whose boundary vertices are not one chain of the boundary edges ``bedges`` (b,2)
    (#boundary vertices − #boundary edges inside it > 1) is split back into single vertices."""
    _, lab = connected_components(coo_matrix((np.ones(a.size), (a, b)), shape=(nv, nv)),
                                  directed=False)
    nc = int(lab.max()) + 1
    bnd = np.zeros(nv, dtype=bool)
    bnd[bedges.ravel()] = True
    inner = lab[bedges[:, 0]] == lab[bedges[:, 1]]
    excess = (np.bincount(lab[bnd], minlength=nc)
              - np.bincount(lab[bedges[inner, 0]], minlength=nc))
    split = excess[lab] > 1
    lab = lab.copy()
    lab[split] = nc + np.arange(int(split.sum()))
    _, low, lab = np.unique(lab, return_index=True, return_inverse=True)
    rank = np.empty(low.size, dtype=np.int64)
    rank[np.argsort(low)] = np.arange(low.size)
    lab = rank[lab.ravel()]  # classes numbered in the order of their lowest vertex
    order = np.lexsort((np.arange(nv), ~bnd, lab))  # by class, boundary first, then by id
    first = np.ones(nv, dtype=bool)
    first[1:] = lab[order[1:]] != lab[order[:-1]]
    return lab, order[first]
