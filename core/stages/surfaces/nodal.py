"""Nodal lines of complex sections of flat U(1) bundles (stage 5 for complex characters).

A section with global coefficients ``f^σ`` reads ``u_τ = Σ_σ ψ(U_τ,U_σ) f^σ φ_σ`` in tet τ
(paper §6–7). For a complex bundle its zero set is, generically, a union of curves: in each tet
the intersection of {Re u_τ = 0} and {Im u_τ = 0}. It does not depend on the chart, since the
transitions are unit complex numbers: u_τ' = ω u_τ.

* P1: u_τ is linear on each tet, its zero set a segment. P2: the piecewise-linear interpolant of
  the 10 nodal values on the 8 sub-tets (``elements.P2_SUBTETS``) is used, a segment per sub-tet.
* A segment enters and leaves a (sub)tet through faces. On a face with nodes p < q < r (global
  DOF ids) the linear interpolant vanishes at the point with barycentrics μ ∝ (c_qr, c_rp, c_pq),
  ``c_ab = Im(conj(u_a) u_b)``, and inside the face iff the three have one sign. Each ``c_ab`` is
  gauge invariant (``conj(ψ_τa) ψ_τb = ψ(U_a,U_b)`` for every tet τ around the edge, §6), and is
  evaluated *once per global edge*, so both (sub)tets on a face take the same decision and weld.
  ``c = 0`` counts as positive (a consistent symbolic perturbation); exact zero coefficients are
  replaced by a tiny value in their own trivialization. A face whose three values lie in an open
  half-plane (an arc shorter than π) is never crossed (decided in one canonical chart).
* Orientation: on a positively oriented (sub)tet the segment runs from the face where the image
  triangle (u_a, u_b, u_c) of the outward-oriented face is negatively oriented to the one where it
  is positive; then the phase of f turns once positively (right-handed) around the segment, and
  a small loop around an oriented nodal curve sees winding +1 (on an orientable manifold).
* A (sub)tet whose faces do not pair up (one entry, one exit) can only come from round-off at a
  doubly degenerate configuration; it is counted in ``defects`` and its unpaired crossing ends a
  curve inside M.

Curves: the segments welded by crossing (one node per crossed face) form a graph of degree ≤ 2:
closed ``loops``, ``arcs`` ending on ∂M and ``open`` curves (an end inside M: a defect).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, depth_first_order

from ...mesh.tetmesh import LOCAL_EDGES, TetMesh
from ..spectrum.elements import P2_SUBTETS, node_positions, p2_cells, reference_nodes
from ..spectrum.fem import tet_dofs

__all__ = ["NodalCurves", "nodal_curves"]

#: outward vertex order of the face opposite local vertex i (LOCAL_FACES[i]) of a positively
#: oriented tet
OUT_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]], dtype=np.int64)
#: local edge index (LOCAL_EDGES) of the local vertex pair (a, b), either order
EDGE_OF = np.full((4, 4), -1, dtype=np.int64)
for _j, (_a, _b) in enumerate(LOCAL_EDGES):
    EDGE_OF[_a, _b] = EDGE_OF[_b, _a] = _j
#: an open half-plane test slack (radians), far above round-off of a change of chart
ARC_MARGIN = 1e-9


def _p2_face_parents() -> np.ndarray:
    """(3,8,4): the face of the parent tet (index into LOCAL_FACES) that face i of P2 sub-tet s
    (diagonal choice d) lies on, or -1 for a face inside the parent."""
    ref = reference_nodes(2)
    lam = np.hstack([1.0 - ref.sum(1, keepdims=True), ref])  # barycentrics of the 10 nodes
    out = np.full((3, 8, 4), -1, dtype=np.int64)
    for d in range(3):
        for s in range(8):
            for i in range(4):
                tri = np.delete(P2_SUBTETS[d, s], i)
                zero = np.flatnonzero(np.all(np.abs(lam[tri]) < 1e-12, axis=0))
                if zero.size:  # λ_j = 0 on the whole sub-face: it lies on parent face j
                    out[d, s, i] = zero[0]
    return out


_P2_FACE_PARENTS = _p2_face_parents()


# ---------------------------------------------------------------------- result
@dataclass(eq=False)
class NodalCurves:
    """The nodal set of a complex section: segments, welded crossings and the curves."""

    segment_points: np.ndarray  #: (s,2,3) entry and exit point, the tet's model coordinates
    segment_nodes: np.ndarray  #: (s,2) welded crossing ids of entry and exit
    segment_tets: np.ndarray  #: (s,) the mesh tet each segment lies in
    segment_lengths: np.ndarray  #: (s,) lengths in the mesh metric
    node_keys: np.ndarray  #: (n,3) sorted global DOF ids of the crossed (sub)face
    node_boundary: np.ndarray  #: (n,) the crossed face lies on ∂M
    curve_offsets: np.ndarray  #: (c+1,) curve i is curve_segments[off[i]:off[i+1]]
    curve_segments: np.ndarray  #: (s,) segment ids in traversal order, curve after curve
    curve_reversed: np.ndarray  #: (s,) traversed from exit to entry
    curve_kind: np.ndarray  #: (c,) 0 loop, 1 arc (both ends on ∂M), 2 open (an end inside M)
    defects: int = 0  #: (sub)tets whose crossed faces do not pair into entry/exit
    order: int = 1
    mesh: TetMesh | None = field(default=None, repr=False)

    @property
    def n_curves(self) -> int:
        return int(len(self.curve_kind))

    @property
    def length(self) -> float:
        return float(self.segment_lengths.sum())

    def curve_lengths(self) -> np.ndarray:
        """(c,) length of each curve."""
        per = self.segment_lengths[self.curve_segments]
        csum = np.concatenate([[0.0], np.cumsum(per)])
        return csum[self.curve_offsets[1:]] - csum[self.curve_offsets[:-1]]

    def oriented(self) -> bool:
        """Every curve is traversed along its segments' orientation (entry → exit): false on a
        non-orientable manifold whose nodal curves pass an orientation-reversing face, or at a
        defect."""
        rev = self.curve_reversed
        if rev.size == 0:
            return True
        cid = np.repeat(np.arange(self.n_curves), np.diff(self.curve_offsets))
        some = np.bincount(cid, weights=rev.astype(float), minlength=self.n_curves)
        return bool(np.all(some == 0))

    def summary(self) -> dict[str, Any]:
        """JSON-ready: nodal_loops (closed curves), nodal_arcs (curves ending on ∂M),
        nodal_length, nodal_open_curves (an end inside M: should be 0), nodal_curves,
        nodal_segments, nodal_loop_lengths, nodal_arc_lengths, nodal_defects, nodal_oriented,
        nodal_order."""
        lens = self.curve_lengths()
        k = self.curve_kind
        return {"nodal_loops": int((k == 0).sum()), "nodal_arcs": int((k == 1).sum()),
                "nodal_length": self.length, "nodal_open_curves": int((k == 2).sum()),
                "nodal_curves": self.n_curves, "nodal_segments": int(len(self.segment_nodes)),
                "nodal_loop_lengths": np.sort(lens[k == 0])[::-1].tolist(),
                "nodal_arc_lengths": np.sort(lens[k == 1])[::-1].tolist(),
                "nodal_defects": int(self.defects), "nodal_oriented": self.oriented(),
                "nodal_order": int(self.order)}

    def polylines(self) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
        """Display geometry: ``(vertices (v,3), pieces, closed (p,))``, each piece an index
        array into vertices along a curve. A curve is cut where its model coordinates jump (a
        gluing face of a closed manifold); a loop that never jumps is one closed piece."""
        seg = self.curve_segments
        if seg.size == 0:
            return np.zeros((0, 3)), [], np.zeros(0, dtype=bool)
        pts = self.segment_points[seg]
        pts = np.where(self.curve_reversed[:, None, None], pts[:, ::-1], pts)  # (s,2,3)
        nodes = self.segment_nodes[seg]
        nodes = np.where(self.curve_reversed[:, None], nodes[:, ::-1], nodes)
        ext = pts.reshape(-1, 3)
        scale = float(np.max(ext.max(0) - ext.min(0))) or 1.0
        q = np.round(ext / (1e-9 * scale)).astype(np.int64)
        keys = np.column_stack([nodes.reshape(-1), q])
        _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        vid = inv.reshape(-1, 2)
        pieces: list[np.ndarray] = []
        closed: list[bool] = []
        off = self.curve_offsets
        for c in range(self.n_curves):  # one per curve (not per simplex)
            v = vid[off[c]:off[c + 1]]
            cut = np.flatnonzero(v[1:, 0] != v[:-1, 1]) + 1  # the position jumps here
            parts = [np.append(p[:, 0], p[-1, 1]) for p in np.split(v, cut)]
            if self.curve_kind[c] == 0 and parts[-1][-1] == parts[0][0]:
                if len(parts) == 1:
                    pieces.append(parts[0][:-1])
                    closed.append(True)
                    continue
                parts = [np.concatenate([parts[-1][:-1], parts[0]])] + parts[1:-1]
            pieces += parts
            closed += [False] * len(parts)
        return ext[first], pieces, np.array(closed, dtype=bool)


# ---------------------------------------------------------------------- main entry
def nodal_curves(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None = None,
                 order: int = 1) -> NodalCurves:
    """Nodal curves of the complex section with global coefficients ``values`` (P1: one per
    vertex; P2: vertices then edge midpoints) and transition values ``psi`` ((m,4) or (m,10),
    unit complex numbers; None = trivial bundle)."""
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, not {order}")
    nodes, ndof = tet_dofs(mesh, order)
    f = np.asarray(values).astype(np.complex128)
    if f.shape != (ndof,):
        raise ValueError(f"values must have shape ({ndof},) for P{order} on this mesh, "
                         f"got {f.shape}")
    if not np.isfinite(f).all():
        raise ValueError("values contain NaN or infinity")
    scale = float(np.abs(f).max(initial=0.0))
    if scale > 0:  # exact zeros: a tiny positive value in their own trivialization
        f = np.where(f == 0, 1e-150 * scale, f)
    u = f[nodes]
    if psi is not None:
        p = np.asarray(psi)
        if p.shape != nodes.shape:
            raise ValueError(f"psi must have shape {nodes.shape}, got {p.shape}")
        u = u * p
    cut = np.flatnonzero(_may_vanish(u)) if scale > 0 else np.zeros(0, dtype=np.int64)
    g, u, X = nodes[cut], u[cut], node_positions(mesh.corners[cut], order)
    if order == 2:
        X, g, u, d = p2_cells(X, g, u)
        fpar = _P2_FACE_PARENTS[d].reshape(-1, 4)
        cut = np.repeat(cut, 8)
        keep = np.flatnonzero(_may_vanish(u))
        g, u, X, fpar, cut = g[keep], u[keep], X[keep], fpar[keep], cut[keep]
    else:
        fpar = np.broadcast_to(np.arange(4), g.shape)
    return _extract(mesh, g, u, X, cut, fpar, ndof, order)


def _may_vanish(u: np.ndarray) -> np.ndarray:
    """(K,) False where the values of a row lie in an open half-plane through 0 with room to
    spare (an arc shorter than π - ARC_MARGIN): then their convex hull misses 0."""
    if u.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    ang = np.sort(np.angle(u), axis=1)
    gaps = np.diff(ang, axis=1)
    wrap = 2 * np.pi - (ang[:, -1] - ang[:, 0])
    big = np.maximum(gaps.max(axis=1, initial=0.0), wrap)
    return (big <= np.pi + ARC_MARGIN) | (u == 0).any(1)


def _extract(mesh: TetMesh, g: np.ndarray, u: np.ndarray, X: np.ndarray, parent: np.ndarray,
             fpar: np.ndarray, ndof: int, order: int) -> NodalCurves:
    """Segments of the zero line in positively oriented (sub)tets: global node ids g (K,4),
    local values u (K,4), corner positions X (K,4,3), parent tets (K,), parent face of each
    local face (K,4; -1 inside the parent)."""
    K = len(g)
    # c_ab = Im(conj(u_a) u_b) on every local edge, oriented lo -> hi, one value per global edge
    ea, eb = LOCAL_EDGES[:, 0], LOCAL_EDGES[:, 1]
    ga, gb = g[:, ea], g[:, eb]
    ua, ub = u[:, ea], u[:, eb]
    c_loc = ua.real * ub.imag - ua.imag * ub.real
    c = np.where(ga < gb, c_loc, -c_loc)
    ekey = (np.minimum(ga, gb) * np.int64(ndof) + np.maximum(ga, gb)).ravel()
    _, efirst, einv = np.unique(ekey, return_index=True, return_inverse=True)
    c = c.ravel()[efirst][einv.ravel()].reshape(K, 6)
    # each local face in outward order, then its nodes sorted: p < q < r
    loc = np.broadcast_to(OUT_FACES, (K, 4, 3))
    gf = g[:, OUT_FACES]  # (K,4,3)
    srt = np.argsort(gf, axis=2, kind="stable")
    inv_count = (gf[..., 0] > gf[..., 1]).astype(int) + (gf[..., 0] > gf[..., 2]) \
        + (gf[..., 1] > gf[..., 2])
    parity = 1 - 2 * (inv_count % 2)  # +1 when the sorted order is the outward order
    lp, lq, lr = (np.take_along_axis(loc, srt, axis=2)[..., j] for j in range(3))
    rows = np.arange(K)[:, None]
    c_qr, c_pr, c_pq = c[rows, EDGE_OF[lq, lr]], c[rows, EDGE_OF[lp, lr]], c[rows, EDGE_OF[lp, lq]]
    s_qr = np.where(c_qr >= 0, 1, -1)
    s_rp = -np.where(c_pr >= 0, 1, -1)
    s_pq = np.where(c_pq >= 0, 1, -1)
    crossed = (s_qr == s_rp) & (s_rp == s_pq)  # (K,4), the same in both (sub)tets of a face
    t_i, f_i = np.nonzero(crossed)
    key = np.sort(gf[t_i, f_i], axis=1)  # (n_cross,3)
    _, kfirst, kinv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    kinv = kinv.ravel()
    # the canonical chart of a face (its first occurrence) decides the open-half-plane test
    arc_ok = _may_vanish(u[t_i, :][np.arange(len(t_i))[:, None], loc[t_i, f_i]])
    ok = arc_ok[kfirst][kinv]
    t_i, f_i, kinv = t_i[ok], f_i[ok], kinv[ok]
    used, node = np.unique(kinv, return_inverse=True)
    node = node.ravel()
    node_keys = key[kfirst[used]]
    n_nodes = len(used)
    # crossing points (sorted-order barycentrics: bitwise equal on both sides of a face)
    mu = np.stack([c_qr[t_i, f_i], -c_pr[t_i, f_i], c_pq[t_i, f_i]], axis=1)
    tot = mu.sum(1, keepdims=True)
    mu = np.where(tot != 0, mu / np.where(tot != 0, tot, 1.0), 1.0 / 3.0)
    corner = np.stack([lp[t_i, f_i], lq[t_i, f_i], lr[t_i, f_i]], axis=1)
    P = np.einsum("nk,nkd->nd", mu, X[t_i[:, None], corner])
    s_out = (s_qr[t_i, f_i] * parity[t_i, f_i]).astype(np.int64)
    # boundary crossings: the (sub)face lies on a parent face without a neighbour
    pf = fpar[t_i, f_i]
    on_b = (pf >= 0) & (mesh.tet_neighbors[parent[t_i], np.maximum(pf, 0)] < 0)
    node_boundary = np.zeros(n_nodes, dtype=bool)
    node_boundary[node[on_b]] = True
    # pair entries (s_out = -1) with exits (+1) inside each (sub)tet, rank by rank
    order_c = np.lexsort((f_i, -s_out, t_i))  # per tet: exits first, then entries
    t_s, s_s = t_i[order_c], s_out[order_c]
    grp = t_s * 2 + (s_s < 0)
    start = np.r_[0, np.flatnonzero(np.diff(grp)) + 1]
    rank = np.arange(len(grp)) - np.repeat(start, np.diff(np.r_[start, len(grp)]))
    pair_key = t_s * 8 + rank  # same key for the rank-j entry and exit of one tet
    ent = order_c[s_s < 0]
    ext = order_c[s_s > 0]
    kin, kout = pair_key[s_s < 0], pair_key[s_s > 0]
    common, ia, ib = np.intersect1d(kin, kout, return_indices=True)
    ent, ext = ent[ia], ext[ib]
    n_in = np.bincount(t_i[s_out < 0], minlength=K)
    n_ex = np.bincount(t_i[s_out > 0], minlength=K)
    defects = int(np.count_nonzero(n_in != n_ex))
    seg_nodes = np.stack([node[ent], node[ext]], axis=1)
    seg_pts = np.stack([P[ent], P[ext]], axis=1)
    seg_tets = parent[t_i[ent]]
    lengths = _segment_lengths(seg_pts, mesh.metric)
    off, segs, rev, kind = _curves(seg_nodes, n_nodes, node_boundary)
    return NodalCurves(segment_points=seg_pts, segment_nodes=seg_nodes, segment_tets=seg_tets,
                       segment_lengths=lengths, node_keys=node_keys,
                       node_boundary=node_boundary, curve_offsets=off, curve_segments=segs,
                       curve_reversed=rev, curve_kind=kind, defects=defects, order=order,
                       mesh=mesh)


def _segment_lengths(P: np.ndarray, metric) -> np.ndarray:
    """Lengths of straight segments (s,2,3): Euclidean exactly, else Simpson's rule for
    ∫ sqrt(eᵀ G e) dt."""
    e = P[:, 1] - P[:, 0]
    if metric.is_euclidean or len(P) == 0:
        return np.linalg.norm(e, axis=1)
    w = (1 / 6, 4 / 6, 1 / 6)
    out = np.zeros(len(P))
    for t, wt in zip((0.0, 0.5, 1.0), w, strict=True):
        G = metric.tensor(P[:, 0] + t * e)
        out += wt * np.sqrt(np.einsum("si,sij,sj->s", e, G, e))
    return out


# ---------------------------------------------------------------------- curves
def _curves(seg: np.ndarray, n: int, boundary: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Order the segments (s,2) of a graph of degree ≤ 2 on n nodes into curves: offsets,
    segment ids in traversal order, reversed flags, kinds (0 loop, 1 arc, 2 open). Each curve is
    traversed along the orientation of its first segment; an arc starts at an end."""
    s = len(seg)
    if s == 0:
        z = np.zeros(0, dtype=np.int64)
        return np.zeros(1, dtype=np.int64), z, np.zeros(0, dtype=bool), z
    a, b = seg[:, 0], seg[:, 1]
    adj = coo_matrix((np.ones(s), (a, b)), shape=(n, n))
    nc, comp = connected_components(adj, directed=False)
    deg = np.bincount(seg.ravel(), minlength=n)
    nn = np.bincount(comp, minlength=nc)
    ns = np.bincount(comp[a], minlength=nc)
    is_loop = (ns == nn) & (np.bincount(comp, weights=(deg == 2), minlength=nc) == nn)
    ends = deg == 1
    n_bend = np.bincount(comp[ends & boundary], minlength=nc)
    kind = np.where(is_loop, 0, np.where(n_bend == 2, 1, 2)).astype(np.int64)
    # start node per curve: an end whose segment leaves it (entry), else the lowest end; a loop
    # starts at the entry of its lowest segment
    start = np.full(nc, n, dtype=np.int64)
    np.minimum.at(start, comp, np.arange(n))  # isolated crossings (no segment): themselves
    first_seg = np.full(nc, s, dtype=np.int64)
    np.minimum.at(first_seg, comp[a], np.arange(s))
    has = first_seg < s
    start[has] = a[first_seg[has]]
    cand = np.flatnonzero(ends)
    if cand.size:
        leaves = np.zeros(n, dtype=bool)
        leaves[a] = True
        pref = np.lexsort((cand, ~leaves[cand], comp[cand]))
        cc = comp[cand[pref]]
        firsts = np.r_[True, cc[1:] != cc[:-1]]
        start[cc[firsts]] = cand[pref][firsts]
    # one depth-first order from a super-source linked to every start visits each curve in turn
    src = n
    rows = np.concatenate([a, np.full(nc, src)])
    cols = np.concatenate([b, start])
    big = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    order = depth_first_order(big, src, directed=False, return_predecessors=False)[1:]
    ocomp = comp[order]
    pos = np.empty(n, dtype=np.int64)
    pos[order] = np.arange(n)
    # consecutive nodes of a curve are joined by a segment; a loop also closes last -> first
    cstart = np.full(nc, n, dtype=np.int64)  # each curve is one block of the order
    np.minimum.at(cstart, comp, pos)
    same = np.r_[ocomp[1:] == ocomp[:-1], False]
    u1, v1 = order[:-1][same[:-1]], order[1:][same[:-1]]
    loops = np.flatnonzero(is_loop)
    cl_u = order[cstart[loops] + nn[loops] - 1]
    cl_v = order[cstart[loops]]
    code = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
    srt = np.argsort(code, kind="stable")
    code_s = code[srt]
    path_code = np.minimum(u1, v1).astype(np.int64) * n + np.maximum(u1, v1)
    close_code = np.minimum(cl_u, cl_v).astype(np.int64) * n + np.maximum(cl_u, cl_v)
    sp = srt[np.searchsorted(code_s, path_code, side="left")]
    sc = srt[np.searchsorted(code_s, close_code, side="right") - 1]  # a 2-segment loop
    from_node = np.concatenate([u1, cl_u])
    seg_ids = np.concatenate([sp, sc])
    cid = np.concatenate([comp[u1], loops])
    rank = np.concatenate([pos[u1] - cstart[comp[u1]], nn[loops] - 1])
    o = np.lexsort((rank, cid))
    seg_ids, from_node, cid = seg_ids[o], from_node[o], cid[o]
    rev = a[seg_ids] != from_node
    keep = ns > 0  # curves with at least one segment
    cid = (np.cumsum(keep) - 1)[cid]
    kind = kind[keep]
    off = np.r_[0, np.cumsum(ns[keep])]
    # traverse each curve along its first segment's orientation (entry -> exit)
    flip = rev[off[:-1]]
    if flip.any():
        idx = np.arange(s)
        lo, hi = off[:-1][cid], off[1:][cid] - 1
        new = np.where(flip[cid], lo + hi - idx, idx)
        seg_ids, rev = seg_ids[new], rev[new] ^ flip[cid]
    return off, seg_ids, rev, kind


