"""Orientation of zero surfaces with a shortest seam on the non-orientable components.

A non-orientable surface S has no consistent side, so a two-sided rendering must flip along some
set of edges C (the *seam*); S \\ C is orientable iff C, as a relative 1-cycle, is Poincaré–
Lefschetz dual to the first Stiefel–Whitney class w1 ∈ H¹(S; Z2) ≅ H_1(S, ∂S; Z2): for every
closed curve γ in S, |γ ∩ C| ≡ w1(γ) (mod 2), w1(γ) the number of orientation reversals along γ.
For a band with one crosscap this is one arc from boundary to boundary.

We pick C as the shortest *single* cycle of that class through a base point (Erickson–Whittlesey:
the shortest cycle of a class through a base point is a fundamental cycle of its shortest-path
tree), the base point being the whole boundary, collapsed to one node (so cycles through it are
arcs between boundary points); a closed component takes its lowest vertex. Steps, per
non-orientable component (a loop over those, a handful):

1. generators of H_1(S; Z2) as dual cycles (tree–cotree): a BFS tree T* of the dual graph
   (triangles, interior edges); a spanning tree T' of the primal edges not dual to T*, the
   boundary collapsed; each edge in neither closes a dual cycle γ_j = ℓ_j + T*-path. Their
   number is 1 − χ (with boundary) or 2 − χ (closed);
2. w1(γ_j) = the number of edges of γ_j that the two triangles traverse the same way, mod 2;
3. the shortest-path tree (edge lengths) from the base point; for every edge e = (u, v) the
   fundamental cycle C_e = path(u) + e + path(v) has length d(u) + |e| + d(v) and meets γ_j in
   I_j(u) + [e ∈ γ_j] + I_j(v) points (I_j: parities along tree paths, by pointer jumping);
4. C = the shortest C_e meeting every γ_j w1(γ_j) times; the triangles are then oriented
   coherently across every edge but C (orientation double cover, as for orientable ones).

When no single cycle has the class (several crosscaps needing several arcs), the seam is the
mismatch set of the orientation along T* (consistent, not shortest). Vectorized: the loops are
over components, generators and the nodes of one path.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from .surftopo import TriangleEdges, double_cover_labels, triangle_edges

__all__ = ["orient_with_seam"]


def _tree_edges(n: int, a: np.ndarray, b: np.ndarray, ids: np.ndarray, pred: np.ndarray
                ) -> np.ndarray:
    """Edge id of the tree link node–pred[node] (−1 at roots); links (a, b) carry ``ids``
    (parallel links: the first one)."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    code = lo * np.int64(n) + hi
    order = np.argsort(code, kind="stable")
    cs = code[order]
    nodes = np.flatnonzero(pred >= 0)
    q = np.minimum(nodes, pred[nodes]) * np.int64(n) + np.maximum(nodes, pred[nodes])
    out = np.full(n, -1, dtype=np.int64)
    out[nodes] = ids[order[np.searchsorted(cs, q)]]
    return out


def _path_parity(pred: np.ndarray, root: int, x: np.ndarray) -> np.ndarray:
    """(n, k) sum mod 2 of x (n, k) (x[node] = value of the tree edge node–pred) along the tree
    path from the root to every node (pointer jumping)."""
    acc = x.copy()
    acc[root] = 0
    anc = np.where(pred < 0, root, pred)
    while np.any(anc != root):
        acc = (acc + acc[anc]) % 2
        anc = anc[anc]
    return acc


def _path_edges(pred: np.ndarray, tedge: np.ndarray, node: int) -> list[int]:
    out = []
    while pred[node] >= 0:
        out.append(int(tedge[node]))
        node = int(pred[node])
    return out


def _component_seam(tri: np.ndarray, F: np.ndarray, e1: np.ndarray, t1: np.ndarray,
                    t2: np.ndarray, w: np.ndarray, eu: np.ndarray, ev: np.ndarray,
                    elen: np.ndarray, bvert: np.ndarray) -> tuple[np.ndarray, bool]:
    """Seam edges (ids into the interior-edge arrays) of one non-orientable component (its
    triangles ``tri``; interior edges e1 with triangles t1, t2, mismatch w, vertices eu, ev,
    lengths elen, all restricted to it) and whether it is a shortest single cycle."""
    f = len(tri)
    tl = np.full(int(tri.max()) + 1, -1, dtype=np.int64)
    tl[tri] = np.arange(f)
    a, b = tl[t1], tl[t2]
    ne = len(e1)
    ids = np.arange(ne)
    # 1. dual BFS tree, then the primal spanning tree of the rest, boundary collapsed to node 0
    D = coo_matrix((np.ones(ne), (a, b)), shape=(f, f)).tocsr()
    _, dpred = breadth_first_order(D, 0, directed=False, return_predecessors=True)
    dpred = np.where(dpred < 0, -1, dpred).astype(np.int64)
    dtree = _tree_edges(f, a, b, ids, dpred)
    in_dual_tree = np.zeros(ne, dtype=bool)
    in_dual_tree[dtree[dtree >= 0]] = True
    verts = np.unique(F[tri])
    vl = np.full(int(F.max()) + 1, -1, dtype=np.int64)
    has_bnd = bool(bvert[verts].any())
    inner = verts[~bvert[verts]] if has_bnd else verts
    vl[inner] = np.arange(len(inner)) + (1 if has_bnd else 0)
    if has_bnd:
        vl[verts[bvert[verts]]] = 0
    nn = len(inner) + (1 if has_bnd else 0)
    u, v = vl[eu], vl[ev]
    rest = np.flatnonzero(~in_dual_tree & (u != v))
    G = coo_matrix((np.ones(rest.size), (u[rest], v[rest])), shape=(nn, nn)).tocsr()
    _, ppred = breadth_first_order(G, 0, directed=False, return_predecessors=True)
    ppred = np.where(ppred < 0, -1, ppred).astype(np.int64)
    ptree = _tree_edges(nn, u[rest], v[rest], rest, ppred)
    in_ptree = np.zeros(ne, dtype=bool)
    in_ptree[ptree[ptree >= 0]] = True
    gens = np.flatnonzero(~in_dual_tree & ~in_ptree)
    # 2. the generators' edge sets (X[e, j]: e ∈ γ_j) and w1 on them
    X = np.zeros((ne, len(gens)), dtype=np.int64)
    for j, g in enumerate(gens):
        pa = _path_edges(dpred, dtree, int(a[g]))
        pb = _path_edges(dpred, dtree, int(b[g]))
        np.add.at(X[:, j], np.array(pa + pb + [int(g)], dtype=np.int64), 1)
    X %= 2
    target = (w.astype(np.int64) @ X) % 2
    if target.any():
        # 3. shortest-path tree from the base point (parallel links: the shortest)
        tiny = 1e-12 * max(float(elen.max(initial=0.0)), 1e-300)
        keep = u != v
        lo, hi = np.minimum(u, v)[keep], np.maximum(u, v)[keep]
        order = np.lexsort((elen[keep], lo * np.int64(nn) + hi))
        code = (lo * np.int64(nn) + hi)[order]
        first = np.r_[True, code[1:] != code[:-1]]
        sel = np.flatnonzero(keep)[order[first]]
        S = coo_matrix((elen[sel] + tiny, (u[sel], v[sel])), shape=(nn, nn)).tocsr()
        dist, spred = dijkstra(S, directed=False, indices=0, return_predecessors=True)
        spred = np.where(spred < 0, -1, spred).astype(np.int64)
        stree = _tree_edges(nn, u[sel], v[sel], sel, spred)
        xs = np.zeros((nn, len(gens)), dtype=np.int64)
        hasp = stree >= 0
        xs[hasp] = X[stree[hasp]]
        Ipar = _path_parity(spred, 0, xs)
        par = (Ipar[u] + Ipar[v] + X) % 2
        ok = np.flatnonzero((par == target).all(1) & np.isfinite(dist[u] + dist[v]))
        if ok.size:
            # 4. the shortest valid fundamental cycle (tails shared by both paths cancel)
            e = int(ok[np.argmin((dist[u] + dist[v] + elen)[ok])])
            cyc = _path_edges(spred, stree, int(u[e])) + _path_edges(spred, stree, int(v[e]))
            cnt = np.bincount(np.array(cyc + [e], dtype=np.int64), minlength=ne) % 2
            return np.flatnonzero(cnt), True
    # fallback: the mismatches of the orientation along the dual tree
    side = _path_parity(dpred, 0, np.where(dtree >= 0, w[np.maximum(dtree, 0)], 0)[:, None]
                        .astype(np.int64))[:, 0]
    return np.flatnonzero((side[a] + side[b] + w) % 2 == 1), False


def orient_with_seam(F: np.ndarray, P: np.ndarray, edges: TriangleEdges | None = None
                     ) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(flip, seam, shortest)`` for triangles F (f,3) with corner positions P (f,3,3):
    ``flip`` (f,) bool, the triangles to reverse so that every component is coherently oriented
    like its lowest triangle except across ``seam`` (k,) (ids of half-edges ``3 t + c``, one per
    seam edge), empty on orientable components; ``shortest``: every non-orientable component
    got a shortest single-cycle seam (module doc). ``edges``: F's half-edge structure when the
    caller has it (it keeps it for the topology)."""
    F = np.asarray(F, dtype=np.int64)
    f = len(F)
    if f == 0:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=np.int64), True
    _, start, end, eid, cnt, h1, h2, lab, comp = triangle_edges(F) if edges is None else edges
    nonorientable = lab[:f] == lab[f:]  # both sheets of t in one cover component
    if not nonorientable.any():  # the usual case: no seam, the cover's sheets orient it
        _, first = np.unique(lab, return_index=True)
        return first[lab[:f]] > first[lab[f:]], np.zeros(0, dtype=np.int64), True
    t1, t2 = h1 // 3, h2 // 3
    same = start[h1] == start[h2]
    nv = int(F.max()) + 1
    hlen = np.linalg.norm(P[:, [1, 2, 0]] - P, axis=2).ravel()
    bvert = np.zeros(nv, dtype=bool)
    bh = np.flatnonzero(cnt[eid] == 1)
    bvert[start[bh]] = True
    bvert[end[bh]] = True
    bad = np.unique(comp[nonorientable])
    cut = np.zeros(len(h1), dtype=bool)
    shortest = True
    ecomp = comp[t1]
    for c in bad:
        sel = np.flatnonzero(ecomp == c)
        s, ok = _component_seam(np.flatnonzero(comp == c), F, sel, t1[sel], t2[sel], same[sel],
                                start[h1[sel]], end[h1[sel]], hlen[h1[sel]], bvert)
        cut[sel[s]] = True
        shortest &= ok
    keep = ~cut
    lab = double_cover_labels(f, h1[keep], h2[keep], start)
    _, first = np.unique(lab, return_index=True)
    flip = first[lab[:f]] > first[lab[f:]]
    return flip, h1[cut], shortest
