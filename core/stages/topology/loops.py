"""Loops on the dual complex and their holonomies (stage 1, paper §5 and §10.1).

A dual loop is a closed sequence of tets, consecutive ones sharing a triangle; the holonomy of a
dual 1-cochain around it is the sum of its values on the crossed triangles (mod 2, or signed
for integer cochains: + when stepping from the lower tet index to the higher). A polyline in
the manifold (a meridian, an axis loop of the 3-torus) is turned into a dual loop by locating
dense samples in tets and bridging gaps by shortest dual paths.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix

from ...mesh.locate import locate_points
from ...mesh.polylines import arc_length, at_arc_length
from ...mesh.tetmesh import LOCAL_FACES, TetMesh
from .reduction import TopologyError

__all__ = ["holonomy_along_polyline", "loop_holonomy", "loop_polyline", "primal_edge_cycle"]


def step_triangles(mesh: TetMesh, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Triangle shared by tets a[k] and b[k] (they must be adjacent)."""
    hit = mesh.tet_neighbors[a] == b[:, None]
    if not hit.any(1).all():
        raise TopologyError("consecutive tets of a dual loop are not adjacent")
    return mesh.tet_triangles[a, np.argmax(hit, axis=1)]


def dual_graph(mesh: TetMesh) -> csr_matrix:
    tt = mesh.triangle_tets[mesh.interior_triangles]
    m = mesh.n_tets
    g = coo_matrix((np.ones(len(tt), dtype=np.int8), (tt[:, 0], tt[:, 1])), shape=(m, m))
    return (g + g.T).tocsr()


def tree_loops(pred: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """Fundamental cycles of the dual forest: lo → ... → lca → ... → hi (then hi → lo by the
    cotree triangle). Ancestor chains are climbed for all endpoints at once."""
    ends = np.concatenate([lo, hi]).astype(np.int64)
    chains = [ends]
    cur = ends
    while np.any(cur >= 0):
        cur = np.where(cur >= 0, pred[np.maximum(cur, 0)], -1)
        chains.append(cur)
    ch = np.stack(chains, axis=1)
    loops = []
    g = lo.size
    for k in range(g):  # one per generator
        a = ch[k][ch[k] >= 0]
        b = ch[g + k][ch[g + k] >= 0]
        ia = int(np.argmax(np.isin(a, b)))
        ib = int(np.flatnonzero(b == a[ia])[0])
        loops.append(np.concatenate([a[: ia + 1], b[:ib][::-1]]))
    return loops


def loop_holonomy(mesh: TetMesh, cochains: np.ndarray, loop: np.ndarray,
                  integer: bool = False) -> np.ndarray:
    """Holonomy of dual cochains (g, nt) around a closed dual loop of tets: Σ c(η) mod 2, or
    for ``integer=True`` the signed sum (+ when stepping from the lower to the higher tet)."""
    loop = np.asarray(loop, dtype=np.int64)
    a, b = loop, np.roll(loop, -1)
    tri = step_triangles(mesh, a, b)
    c = np.atleast_2d(np.asarray(cochains))
    if integer:
        sign = np.where(a < b, 1, -1)
        return (c[:, tri].astype(np.int64) * sign).sum(1)
    return (c[:, tri].astype(np.int64).sum(1) % 2).astype(np.uint8)


def loop_polyline(mesh: TetMesh, loop: np.ndarray) -> np.ndarray:
    """(2k,3) closed polyline through tet barycentres and shared-face barycentres of a dual
    loop (model coordinates; the last point connects back to the first)."""
    loop = np.asarray(loop, dtype=np.int64)
    a, b = loop, np.roll(loop, -1)
    cor = mesh.corners
    cen = cor[a].mean(1)
    loc = np.argmax(mesh.tet_neighbors[a] == b[:, None], axis=1)
    face = cor[a[:, None], LOCAL_FACES[loc]].mean(1)
    out = np.empty((2 * loop.size, 3))
    out[0::2] = cen
    out[1::2] = face
    return out


def primal_edge_cycle(mesh: TetMesh, loop: np.ndarray) -> np.ndarray:
    """A closed primal edge path (vertex ids, consecutive ones joined by mesh edges, last
    joined to first) homotopic to a closed dual loop of tets: for each step τ_i → τ_{i+1} take
    the lowest vertex of their shared triangle; two consecutive such vertices lie in the common
    tet τ_{i+1}, so they are equal or joined by one of its edges. This is the H_1 loop as an
    edge cycle; its holonomy equals that of the dual loop (``loop_holonomy``)."""
    loop = np.asarray(loop, dtype=np.int64)
    a, b = loop, np.roll(loop, -1)
    tri = step_triangles(mesh, a, b)
    v = mesh.triangles[tri, 0]
    keep = v != np.roll(v, 1)
    v = v[keep] if keep.any() else v[:1]
    return v


def holonomy_along_polyline(mesh: TetMesh, cochains: np.ndarray, polyline: np.ndarray,
                            integer: bool = False, spacing: float | None = None,
                            closed: bool = True) -> np.ndarray:
    """Holonomy (g,) of dual cochains around a closed polyline (e.g. a meridian of a link
    component), Z2 by default (``integer=True``: signed sums, for integer cocycles).

    The polyline is sampled densely (``spacing``, default 0.3 × the mean tet size), samples
    are located in tets by barycentric coordinates, gaps between non-adjacent consecutive tets
    are refined and finally bridged by shortest dual paths (csgraph), and the holonomy is
    summed along the resulting closed dual loop. ``closed=False``: the polyline is not closed
    by a segment; its end tet is joined to its start tet by a shortest dual path (a polyline
    across a fundamental domain whose ends are glued). Raises ValueError when a sample lies
    outside the mesh."""
    from scipy.sparse.csgraph import dijkstra

    P, arc = arc_length(polyline, closed)
    L = arc[-1]
    if L <= 0:
        raise ValueError("polyline has zero length")
    h = spacing or 0.3 * float(np.mean(mesh.euclidean_volumes) * 6) ** (1 / 3)
    s = np.linspace(0.0, L, max(int(np.ceil(L / h)), 8) + 1)
    if closed:
        s = s[:-1]

    def at(sv: np.ndarray) -> np.ndarray:
        return at_arc_length(P, arc, sv)

    tets = locate_points(mesh, at(s))
    nb = mesh.tet_neighbors
    for _ in range(8):  # refine where consecutive samples are neither equal nor adjacent
        if np.any(tets < 0):
            bad = at(s[tets < 0][:1])[0]
            raise ValueError(f"the polyline leaves the mesh near {bad.tolist()}")
        nxt = np.roll(tets, -1)
        gap = (tets != nxt) & ~(nb[tets] == nxt[:, None]).any(1)
        if not closed:
            gap[-1] = False
        if not gap.any():
            break
        s2 = np.append(s, L)
        mid = 0.5 * (s2[:-1] + s2[1:])[gap]
        s = np.concatenate([s, mid])
        order = np.argsort(s, kind="stable")
        s = s[order]
        tets = np.concatenate([tets, locate_points(mesh, at(mid))])[order]
    if np.any(tets < 0):
        bad = at(s[tets < 0][:1])[0]
        raise ValueError(f"the polyline leaves the mesh near {bad.tolist()}")
    keep = tets != np.roll(tets, -1)
    tets = tets[keep] if keep.any() else tets[:1]
    if tets.size < 2:
        return np.zeros(np.atleast_2d(cochains).shape[0], dtype=np.int64 if integer else np.uint8)
    nxt = np.roll(tets, -1)
    gap = np.flatnonzero(~(nb[tets] == nxt[:, None]).any(1))
    pieces = np.split(tets, gap + 1)
    if gap.size:
        graph = dual_graph(mesh)
        for k, gi in enumerate(gap):  # few gaps left after refinement
            src, dst = int(tets[gi]), int(nxt[gi])
            _, pr = dijkstra(graph, directed=False, indices=src, unweighted=True,
                             return_predecessors=True)
            if pr[dst] < 0:
                raise ValueError("the polyline joins parts of the mesh that are not connected")
            path = []
            v = pr[dst]
            while v != src and v >= 0:
                path.append(v)
                v = pr[v]
            pieces[k] = np.concatenate([pieces[k], np.array(path[::-1], dtype=np.int64)])
    loop = np.concatenate(pieces)
    return loop_holonomy(mesh, cochains, loop, integer=integer)
