"""The manifold check of a tet mesh: every edge link a circle or an arc, every vertex link a
sphere or a disk (used by :meth:`.TetMesh.manifold_defects`).

Edge e: its fan (the tets around e, linked through the interior triangles containing e) must be
one cycle (interior edge) or one path (two boundary triangles contain e). Vertex v: its star (the
tets at v, linked through interior triangles at v) must be connected, and the link Lk(v) must
have Euler characteristic V - E + F = 2 (interior) or 1 (v on a boundary triangle), with
V, E, F the edges, triangles and tets at v.

Only the vertex stars are traversed (one breadth-first search from the lowest node of every
star: a star is connected iff the search reaches all its nodes). Once no triangle lies in more
than two tets and no two tets share their four vertices, the vertex test implies the edge test
at every edge of a good vertex: the fan of e = vw is the link of w in Lk(v), a graph of degree
≤ 2 (a union of paths and cycles, no loops or double links), with c_w ≥ 1 components.
Splitting every vertex w of Lk(v) into its c_w fans gives a surface S with
χ(S) = χ(Lk v) + Σ_w (c_w - 1), connected when the star is, and with boundary exactly when v
lies on a boundary triangle. A connected closed surface has χ ≤ 2, one with boundary χ ≤ 1, so
a good vertex forces every c_w = 1: each fan at v is connected, hence one cycle or one path (a
connected graph of degree ≤ 2), with 0 or 2 boundary triangles. So a bad edge has two bad ends,
and the edge fans are followed only for those.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def components_per_group(n_nodes: int, a: np.ndarray, b: np.ndarray,
                          group_of_node: np.ndarray, n_groups: int) -> np.ndarray:
    """Number of connected components of the link graph inside each group (star)."""
    g = coo_matrix((np.ones(a.size), (a, b)), shape=(n_nodes, n_nodes))
    n_lab, lab = connected_components(g, directed=False)
    comp_group = np.empty(n_lab, dtype=np.int64)
    comp_group[lab] = group_of_node  # links stay inside a star: one group per component
    return np.bincount(comp_group, minlength=n_groups)


def manifold_defects(mesh) -> tuple[np.ndarray, np.ndarray]:
    """(bad edge ids, bad vertex ids) of a :class:`~.tetmesh.TetMesh` (module docstring)."""
    _ = mesh.triangle_tets  # raises on triangles in > 2 tets
    nv = mesh.n_vertices
    apart = mesh.vertex_stars.disconnected()  # one search from the lowest node of each star
    chi = (np.bincount(mesh.edges.ravel(), minlength=nv)
           - np.bincount(mesh.triangles.ravel(), minlength=nv)
           + np.bincount(mesh.tets.ravel(), minlength=nv))
    expect = np.where(mesh.boundary_vertex_mask, 1, 2)
    bad_v = np.flatnonzero(apart | (chi != expect))
    bad = np.zeros(nv, dtype=bool)
    bad[bad_v] = True
    cand = np.flatnonzero(bad[mesh.edges[:, 0]] & bad[mesh.edges[:, 1]])
    if cand.size == 0:
        return cand, bad_v
    return cand[_broken_fans(mesh, cand)], bad_v


def _broken_fans(mesh, cand: np.ndarray) -> np.ndarray:
    """Mask over the edges ``cand``: fan not one component, or not 0 or 2 boundary triangles."""
    ne = len(mesh.edges)
    keep = np.zeros(ne, dtype=bool)
    keep[cand] = True
    a, b, _ = mesh.star_links("edge")
    slot_edge = mesh.tet_edges.ravel()
    inside = keep[slot_edge[a]]
    n_comp = components_per_group(6 * mesh.n_tets, a[inside], b[inside], slot_edge, ne)
    bd = np.bincount(mesh.triangle_edges[~mesh.interior_triangles].ravel(), minlength=ne)
    return ((n_comp != 1) | ((bd != 0) & (bd != 2)))[cand]
