"""Combinatorial topology of triangle surfaces (vertex ids): χ, boundary loops, components,
orientability, genus / crosscaps, watertightness (used for zero surfaces, cuts and slivers).

All of it comes from the half-edges (h = 3 t + c from F[t, c] to F[t, c+1]): edges are the
unordered vertex pairs, interior edges those of exactly two half-edges, and the orientation
double cover (triangle × {±}, sheets continue across an edge traversed in opposite directions
and swap across one traversed the same way) has one or two components over each component of
the surface (one: non-orientable). :class:`TriangleEdges` holds that structure so the
orientation seam (:mod:`.seam`) and the topology build it once.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ...mesh.manifold import components_per_group

__all__ = ["TOPOLOGY_KEYS", "TriangleEdges", "mismatched_edges", "surface_topology",
           "topology_and_boundary", "triangle_edges"]


def _half_edges(F: np.ndarray) -> tuple[np.ndarray, ...]:
    """Half-edges of triangles: start, end vertex, unique edge id of each, edge counts."""
    start = F.ravel()
    end = F[:, [1, 2, 0]].ravel()
    lo, hi = np.minimum(start, end), np.maximum(start, end)
    nv = int(F.max()) + 1 if F.size else 0
    _, eid, cnt = np.unique(lo * np.int64(nv) + hi, return_inverse=True, return_counts=True)
    return start, end, eid.ravel(), cnt


def _edge_pairs(eid: np.ndarray, cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two half-edges of every edge shared by exactly two triangles."""
    order = np.argsort(eid, kind="stable")
    first = np.searchsorted(eid[order], np.flatnonzero(cnt == 2))
    return order[first], order[first + 1]


def double_cover_labels(f: int, h1: np.ndarray, h2: np.ndarray,
                         start: np.ndarray) -> np.ndarray:
    """Component labels of the orientation double cover, nodes t (+) and t + f (-): across an
    edge traversed in opposite directions the sheets continue, in the same direction they swap."""
    t1, t2 = h1 // 3, h2 // 3
    same = start[h1] == start[h2]
    a = np.concatenate([t1, t1 + f])
    b = np.concatenate([np.where(same, t2 + f, t2), np.where(same, t2, t2 + f)])
    _, lab = connected_components(coo_matrix((np.ones(a.size), (a, b)), shape=(2 * f, 2 * f)),
                                  directed=False)
    return lab


class TriangleEdges(NamedTuple):
    """The half-edge structure of triangles F (f,3), built once (:func:`triangle_edges`) and
    shared by the orientation seam (:mod:`.seam`) and :func:`topology_and_boundary`. Half-edge
    h = 3 t + c runs from F[t, c] to F[t, c+1]."""

    F: np.ndarray  #: (f,3) int64 triangles the structure is of
    start: np.ndarray  #: (3f,) start vertex of each half-edge
    end: np.ndarray  #: (3f,) end vertex
    eid: np.ndarray  #: (3f,) unique (undirected) edge id of each half-edge
    cnt: np.ndarray  #: (e,) number of half-edges of each edge
    h1: np.ndarray  #: the two half-edges of every edge in exactly two triangles
    h2: np.ndarray
    cover: np.ndarray  #: (2f,) component labels of the orientation double cover
    comp: np.ndarray  #: (f,) connected component of each triangle (through shared edges)


def triangle_edges(triangles: np.ndarray) -> TriangleEdges:
    """The :class:`TriangleEdges` of a non-empty triangle array."""
    F = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    f = len(F)
    start, end, eid, cnt = _half_edges(F)
    h1, h2 = _edge_pairs(eid, cnt)
    cover = double_cover_labels(f, h1, h2, start)
    _, comp = connected_components(coo_matrix((np.ones(h1.size), (h1 // 3, h2 // 3)),
                                              shape=(f, f)), directed=False)
    return TriangleEdges(F, start, end, eid, cnt, h1, h2, cover, comp)


#: the combinatorial type of a surface, as :func:`surface_topology` reports it (studies and
#: rounds compare these; genus/crosscaps follow from them)
TOPOLOGY_KEYS = ("euler_characteristic", "boundary_loops", "components", "orientable")


def mismatched_edges(triangles: np.ndarray) -> np.ndarray:
    """(k,2) vertex pairs (sorted) of the edges whose two triangles traverse them the same way:
    where an orientation disagrees across an edge — for a zero surface oriented coherently but
    across its seam (:mod:`.seam`), the seam itself."""
    F = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if not F.size:
        return np.zeros((0, 2), dtype=np.int64)
    start, end, eid, cnt = _half_edges(F)
    h1, h2 = _edge_pairs(eid, cnt)
    same = h1[start[h1] == start[h2]]
    return np.sort(np.stack([start[same], end[same]], 1), axis=1)


def surface_topology(triangles: np.ndarray) -> dict[str, Any]:
    """Topology of a triangle surface given by vertex ids (see :func:`topology_and_boundary`)."""
    return topology_and_boundary(triangles)[0]


def topology_and_boundary(triangles: np.ndarray, edges: TriangleEdges | None = None
                          ) -> tuple[dict[str, Any], np.ndarray]:
    """Topology of a triangle surface given combinatorially (vertex ids), and its (b,2)
    boundary edges; ``edges`` is the surface's :class:`TriangleEdges` when already built (of
    these triangles, or of the same ones with some reversed: nothing here depends on the
    orientation of single triangles).

    χ = V - E + F per connected component (through shared edges); boundary loops = connected
    components of the boundary-edge graph; orientable iff the orientation double cover (triangle
    × {±}, adjacent sheets swapped across edges traversed in the same direction) has twice as many
    components; genus g = (2 - χ - b)/2 per orientable component, crosscaps k = 2 - χ - b per
    non-orientable one; watertight = every edge in 1 or 2 triangles and every vertex star one fan.
    """
    F = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    f = len(F)
    if f == 0:
        return {"vertices": 0, "triangles": 0, "euler_characteristic": 0, "boundary_loops": 0,
                "components": 0, "orientable": True, "genus": 0,
                "watertight": True}, np.zeros((0, 2), dtype=np.int64)
    if edges is None:
        edges = triangle_edges(F)
    F, start, end, eid, cnt, h1, h2, cover, comp = edges
    used = np.unique(F)
    nv = int(len(used))
    ne = len(cnt)
    t1, t2 = h1 // 3, h2 // 3
    nc = int(comp.max() + 1)
    # vertex / edge component (any incident triangle: they agree on a connected star)
    vcomp = np.zeros(int(F.max()) + 1, dtype=np.int64)
    vcomp[F.ravel()] = np.repeat(comp, 3)
    ecomp = np.zeros(ne, dtype=np.int64)
    ecomp[eid] = np.repeat(comp, 3)
    chi_c = (np.bincount(vcomp[used], minlength=nc) - np.bincount(ecomp, minlength=nc)
             + np.bincount(comp, minlength=nc))
    # boundary loops
    bh = np.flatnonzero(cnt[eid] == 1)
    bedges = np.stack([start[bh], end[bh]], 1)
    if bh.size:
        bv, binv = np.unique(bedges, return_inverse=True)
        binv = binv.reshape(-1, 2)
        nl, llab = connected_components(
            coo_matrix((np.ones(len(bh)), (binv[:, 0], binv[:, 1])), shape=(bv.size, bv.size)),
            directed=False)
        loop_comp = np.zeros(nl, dtype=np.int64)
        loop_comp[llab[binv[:, 0]]] = comp[bh // 3]
        b_c = np.bincount(loop_comp, minlength=nc)
    else:
        nl, b_c = 0, np.zeros(nc, dtype=np.int64)
    # orientability per component via the double cover
    same = start[h1] == start[h2]
    orient_c = np.ones(nc, dtype=bool)
    orient_c[comp[cover[:f] == cover[f:]]] = False
    # manifold vertices: the corners at a vertex form one fan through shared edges
    c1s, c1e = h1, 3 * t1 + (h1 % 3 + 1) % 3
    c2s, c2e = h2, 3 * t2 + (h2 % 3 + 1) % 3
    la = np.concatenate([c1s, c1e])
    lb = np.concatenate([np.where(same, c2s, c2e), np.where(same, c2e, c2s)])
    fans = components_per_group(3 * f, la, lb, F.ravel(), int(F.max()) + 1)
    watertight = bool(cnt.max() <= 2 and (fans[used] == 1).all())

    chi = int(chi_c.sum())
    out: dict[str, Any] = {
        "vertices": nv, "triangles": int(f), "euler_characteristic": chi,
        "boundary_loops": int(nl), "components": nc, "orientable": bool(orient_c.all()),
        "watertight": watertight,
    }
    if orient_c.any():
        out["genus"] = int(((2 - chi_c - b_c)[orient_c] // 2).sum())
    if not orient_c.all():
        out["crosscaps"] = int((2 - chi_c - b_c)[~orient_c].sum())
    return out, bedges
