"""Zero surfaces of real sections by marching tetrahedra in local trivializations (stage 5).

A section of a real flat line bundle with global coefficients ``f^σ`` reads, in tet τ,
``f_τ = Σ_σ ψ(U_τ,U_σ) f^σ φ_σ`` (paper §6-7). Its zero set is marched tet by tet on the
*local* nodal values ``ψ_τσ f^σ``: with a sign flip the surface may be one-sided, or have
boundary only on ∂M (paper §10, the non-orientable Seifert-like bands).

* P1: one crossing per sign-changing tet edge. P2: each tet is split into its 8 sub-tets (4 corner
  tets and the inner octahedron cut along its shortest diagonal: ``elements.P2_SUBTETS``) and
  the piecewise-linear interpolant of the 10 nodal values is marched.
* Welding: a crossing lies on a sub-edge whose endpoints are two global nodes (P1/P2 DOFs), and is
  keyed by that unordered pair. The product ψ_τa ψ_τb is the same in every tet around the edge
  (cocycle condition), so every tet finds the same sign change and the same parameter ``t``,
  bit for bit, because ``t = v_lo / (v_lo - v_hi)`` is evaluated with the endpoints in global
  order (a common sign flip of both values is exact in IEEE arithmetic).
* Exact zeros: zero coefficients are replaced by +tiny *before* ψ is applied (a consistent
  symbolic perturbation: the sign of a node in tet τ is ψ_τσ, the same pattern in every
  trivialization). The welded surface is then the zero set of a generic perturbation of f, a
  2-manifold by construction; its crossings at a zero node get ``t`` = 0 exactly.
* Two surfaces come out:
    - the **welded** (combinatorial) surface, vertices = crossing keys: all topology is computed
      on it (χ, boundary loops, components, orientability, genus / crosscaps, watertightness);
    - the **display** surface (``ZeroSurface.vertices`` / ``triangles``, written to files):
      crossings at a zero node are merged into one vertex at the node, the zero-area triangles
      this creates are dropped (counted in ``dropped_degenerate_triangles``), sliver triangles
      are merged away when that keeps the topology (:mod:`.slivers`), and on glued
      manifolds a welded vertex gets one copy per distinct model position (a crossing on a
      gluing face sits at two places of the fundamental domain), so every display triangle
      carries the geometry of the tet it was cut from. It is what :meth:`ZeroSurface.topology`
      reports as ``vertices`` / ``triangles`` / ``area``; every vertex of it is used, and its
      boundary vertices stay where they were cut (on ∂M, or on a gluing face).
* Orientation: inside a tet each triangle's normal points towards positive local values; then
  each component is reoriented coherently (from its lowest triangle) using the orientation
  double cover, on a non-orientable one across every edge but a shortest seam (:mod:`.seam`).

Areas are measured in ``mesh.metric`` (Euclidean: exact; otherwise the 3-edge-midpoint rule
for ∫ sqrt(det g) over each flat triangle, g the metric pulled back to the triangle). The mean
curvature of the display surface is a separate computation (``curvature.surface_curvature``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...mesh.metric import EUCLIDEAN
from ...mesh.tetmesh import LOCAL_EDGES, TetMesh
from ..spectrum.elements import node_positions, p2_cells, reference_nodes
from ..spectrum.fem import tet_dofs
from .slivers import merge_slivers
from .surftopo import (
    TOPOLOGY_KEYS,
    TriangleEdges,
    surface_topology,
    topology_and_boundary,
    triangle_edges,
)

__all__ = ["TOPOLOGY_KEYS", "ZeroSurface", "march_tets", "surface_topology", "zero_surface"]


# ---------------------------------------------------------------------- lookup tables
def _marching_tables() -> tuple[np.ndarray, np.ndarray]:
    """Per sign code (bit i = local vertex i positive): TRI (16,3) local edges of the single
    triangle (1/3 splits) and QUAD (16,4) local edges of the quad in cyclic order (2/2 splits),
    -1 elsewhere. Orientation: normal towards the positive vertices of a positive tet (fixed
    numerically on the reference tet; affine maps of positive tets preserve it)."""
    ref = reference_nodes(1)
    eid = {(int(a), int(b)): j for j, (a, b) in enumerate(LOCAL_EDGES)}
    tri = np.full((16, 3), -1, dtype=np.int64)
    quad = np.full((16, 4), -1, dtype=np.int64)
    for code in range(1, 15):
        P = [i for i in range(4) if (code >> i) & 1]
        N = [i for i in range(4) if not (code >> i) & 1]
        if len(P) == 2:
            (n1, n2), (p1, p2) = N, P
            pairs = [(n1, p1), (n1, p2), (n2, p2), (n2, p1)]
        else:
            lone, others = (P[0], N) if len(P) == 1 else (N[0], P)
            pairs = [(lone, o) for o in others]
        edges = [eid[(min(a, b), max(a, b))] for a, b in pairs]
        pts = np.array([0.5 * (ref[a] + ref[b]) for a, b in pairs])
        normal = np.cross(pts[1] - pts[0], pts[2] - pts[0])
        if np.dot(normal, ref[P].mean(0) - ref[N].mean(0)) < 0:
            edges = edges[::-1]
        (tri if len(edges) == 3 else quad)[code] = edges
    return tri, quad


_TRI, _QUAD = _marching_tables()
_POPCOUNT = np.array([bin(c).count("1") for c in range(16)], dtype=np.int64)


# ---------------------------------------------------------------------- result
@dataclass(eq=False)
class ZeroSurface:
    """The zero set of a section: display geometry plus the welded surface for topology."""

    vertices: np.ndarray  #: (k,3) display positions (model coordinates)
    triangles: np.ndarray  #: (f,3) display triangles (degenerate ones dropped)
    welded_triangles: np.ndarray  #: (f0,3) triangles on welded vertex ids (manifold)
    welded_keys: np.ndarray  #: (nv,2) node pair (lo, hi) of each welded vertex
    triangle_tets: np.ndarray  #: (f0,) tet each welded triangle was cut from
    triangle_areas: np.ndarray  #: (f0,) areas in the mesh metric
    order: int = 1
    max_weld_discrepancy: float = 0.0  #: max |t - t'| between tets sharing a crossing
    dropped_degenerate_triangles: int = 0
    merged_sliver_triangles: int = 0  #: display slivers merged away (.slivers)
    mesh: TetMesh | None = field(default=None, repr=False)
    #: (f,) the welded triangle each display triangle comes from (None: all, in order)
    display_index: np.ndarray | None = field(default=None, repr=False)
    #: (values, psi) of the section whose zero set this is (None for cuts)
    section: tuple | None = field(default=None, repr=False)
    #: (k,2) welded vertex ids of the orientation seam (empty when orientable; see .seam)
    seam_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64),
                                   repr=False)
    seam_length: float = 0.0  #: Euclidean length (model coordinates) of the seam
    #: half-edge structure of the welded triangles as marched (before the orientation flips),
    #: built once for the seam and reused by :meth:`topology` (None: built there)
    welded_edges: TriangleEdges | None = field(default=None, repr=False)
    #: what ``crossings.resolve_crossings`` did to the section before this zero set was
    #: taken (set by ``Pipeline.surface``; None: the plain zero set), in :meth:`topology`
    crossings: dict | None = field(default=None, repr=False)
    _topology: dict | None = field(default=None, init=False, repr=False)

    @property
    def area(self) -> float:
        """Area of the display surface (the one written to files) in the mesh metric."""
        F = np.asarray(self.triangles, dtype=np.int64).reshape(-1, 3)
        if not len(F):
            return 0.0
        metric = EUCLIDEAN if self.mesh is None else self.mesh.metric
        return float(_triangle_areas(np.asarray(self.vertices, dtype=np.float64)[F],
                                     metric).sum())

    @property
    def welded_area(self) -> float:
        """Area of the zero set as marched (the welded surface's triangles), in the metric."""
        return float(self.triangle_areas.sum())

    def topology(self) -> dict[str, Any]:
        """The report of the surface (JSON-ready). ``vertices``, ``triangles`` and ``area``
        are those of the display surface, the one written to files and shown (its area in the
        mesh metric: for the Euclidean one, the file's own area); the welded surface's counts
        and area are ``welded_vertices``, ``welded_triangles`` (χ = V - E + F on them) and
        ``welded_area``. All topology is the welded surface's (computed once):
        euler_characteristic, boundary_loops, components, orientable, genus (sum over
        orientable components of (2 - χ_c - b_c)/2) and/or crosscaps (sum over non-orientable
        components of 2 - χ_c - b_c), watertight, boundary_on_dM; and
        dropped_degenerate_triangles, merged_sliver_triangles, seam_length and seam_edges
        (length and edge count of the orientation seam, 0 when orientable),
        max_weld_discrepancy, order. On a non-glued mesh the display surface has this topology
        too; on a glued one it is cut along the fundamental domain's faces (a vertex per
        position), so only its counts and area are the file's. The mean curvature of the
        display surface is separate: :func:`.curvature.surface_curvature`."""
        if self._topology is None:
            top, bedges = topology_and_boundary(self.welded_triangles, self.welded_edges)
            top = {"welded_vertices": top.pop("vertices"),
                   "welded_triangles": top.pop("triangles"), "welded_area": self.welded_area,
                   **top}
            top["boundary_on_dM"] = self._boundary_on_dM(bedges)
            top.update(dropped_degenerate_triangles=int(self.dropped_degenerate_triangles),
                       merged_sliver_triangles=int(self.merged_sliver_triangles),
                       seam_length=float(self.seam_length),
                       seam_edges=int(len(self.seam_edges)),
                       max_weld_discrepancy=float(self.max_weld_discrepancy),
                       order=int(self.order))
            self._topology = top
        out = {"vertices": int(len(self.vertices)), "triangles": int(len(self.triangles)),
               "area": self.area, **self._topology}  # display positions may move (smoothing)
        if self.crossings is not None:
            out["crossings"] = self.crossings
        return out

    def _boundary_on_dM(self, bedges: np.ndarray) -> bool:
        """Every boundary edge's two crossings have node pairs spanning a boundary triangle of M
        (P2 midpoint nodes stand for their edge's two vertices)."""
        if bedges.size == 0:
            return True
        mesh = self.mesh
        if mesh is None or mesh.closed:
            return False
        n = mesh.n_vertices
        nodes = self.welded_keys[bedges].reshape(len(bedges), 4)
        mid = nodes >= n
        sup = np.stack([nodes, nodes], axis=-1)
        if mid.any():
            sup[mid] = mesh.edges[nodes[mid] - n]
        s = np.sort(sup.reshape(len(bedges), 8), axis=1)
        distinct = 1 + (np.diff(s, axis=1) != 0).sum(1)
        lo, hi = s[:, 0], s[:, -1]
        md = np.where((s != lo[:, None]) & (s != hi[:, None]), s, -1).max(1)
        if (distinct != 3).any():
            return False
        bt = mesh.triangles[mesh.boundary_triangles]
        return bool(np.isin(_row_codes(np.stack([lo, md, hi], 1), n),
                            _row_codes(bt, n)).all())


def _row_codes(a: np.ndarray, n: int) -> np.ndarray:
    """One comparable code per row of an int array with entries in [0, n)."""
    if float(n) ** a.shape[1] < 2.0**62:
        code = np.zeros(len(a), dtype=np.int64)
        for j in range(a.shape[1]):
            code = code * n + a[:, j]
        return code
    a = np.ascontiguousarray(a, dtype=np.int64)
    return a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).ravel()


# ---------------------------------------------------------------------- main entry
def zero_surface(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None = None,
                 order: int = 1) -> ZeroSurface:
    """Zero set of the real section with global coefficients ``values`` (P1: one per vertex;
    P2: vertices then edge midpoints, DOF n + edge id) and transition values ``psi`` ((m,4) or
    (m,10), ±1, None = trivial bundle): marching tetrahedra on ``ψ_τσ f^σ`` in each tet.

    No progress fraction: the stage takes well under a second even at 10⁶ tets, ending in a
    global weld (benchmarks/bench_progress.py), so a fraction would show one or two updates;
    the add-on shows its elapsed seconds."""
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, not {order}")
    nodes, ndof = tet_dofs(mesh, order)
    f = real_values(values, ndof, order)
    ps = real_psi(psi, mesh.n_tets, nodes.shape[1])
    nodes, v, s, X, cut = crossed_cells(mesh, nodes, f, ps, order)
    surf = march_tets(mesh, nodes, v, s, X, cut, ndof, order)
    surf.section = (f, ps)
    return surf


def crossed_cells(mesh: TetMesh, nodes: np.ndarray, f: np.ndarray, ps: np.ndarray | None,
                  order: int, tets: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """The cells the zero set crosses, with their marching data: P1 cells are tets, P2 cells
    the 8 sub-tets of each tet (``elements.P2_SUBTETS``). ``nodes`` (m,p): each tet's global
    nodes; ``f``: real global coefficients; ``ps``: ±1 transitions (None = trivial); ``tets``:
    only these tets (default all). Returns (nodes (K,4), exact local values v, sign values s
    (zeros as +tiny before ψ), corner positions X (K,4,3), parent tet (K,))."""
    if tets is not None:
        nodes, ps = nodes[tets], None if ps is None else ps[tets]
    f_sign = np.where(f == 0.0, np.finfo(np.float64).tiny, f)
    v = f[nodes] if ps is None else ps * f[nodes]  # local values, exact zeros kept
    s = f_sign[nodes] if ps is None else ps * f_sign[nodes]  # local values for signs
    pos = s > 0
    cut = np.flatnonzero(pos.any(1) & ~pos.all(1))  # tets the surface meets
    nodes, v, s = nodes[cut], v[cut], s[cut]
    if tets is not None:
        cut = np.asarray(tets)[cut]
    X = node_positions(mesh.corners[cut], order)  # (k,p,3) local node positions
    if order == 2:
        X, nodes, v, s, _ = p2_cells(X, nodes, v, s)
        cut = np.repeat(cut, 8)
        pos = s > 0
        keep = np.flatnonzero(pos.any(1) & ~pos.all(1))
        nodes, v, s, X, cut = nodes[keep], v[keep], s[keep], X[keep], cut[keep]
    return nodes, v, s, X, cut


def real_values(values: np.ndarray, ndof: int, order: int) -> np.ndarray:
    f = np.asarray(values)
    if f.ndim != 1 or f.shape[0] != ndof:
        raise ValueError(f"values must have shape ({ndof},) for P{order} on this mesh, "
                         f"got {f.shape}")
    if np.iscomplexobj(f):
        k = int(np.argmax(np.abs(f)))
        if abs(f[k]) > 0:
            f = f * (abs(f[k]) / f[k])  # remove a global phase
        if np.abs(f.imag).max() > 1e-8 * max(np.abs(f).max(), 1e-300):
            raise ValueError("values are complex: a zero surface needs a real section")
        f = f.real
    f = np.asarray(f, dtype=np.float64)
    if not np.isfinite(f).all():
        raise ValueError("values contain NaN or infinity")
    return f


def real_psi(psi: np.ndarray | None, m: int, nloc: int) -> np.ndarray | None:
    if psi is None:
        return None
    p = np.asarray(psi)
    if p.shape != (m, nloc):
        raise ValueError(f"psi must have shape ({m}, {nloc}), got {p.shape}")
    if np.iscomplexobj(p):
        if np.abs(p.imag).max(initial=0.0) > 1e-9:
            raise ValueError("psi is not real (±1): the zero surface needs a real line bundle")
        p = p.real
    p = np.asarray(p, dtype=np.float64)
    if not np.allclose(np.abs(p), 1.0, atol=1e-9):
        raise ValueError("psi values must be ±1 (real line bundle transitions)")
    return np.sign(p)


def march_tets(mesh: TetMesh, nodes: np.ndarray, v: np.ndarray, s: np.ndarray, X: np.ndarray,
               parent: np.ndarray, ndof: int, order: int) -> ZeroSurface:
    """Marching tetrahedra on positively oriented (sub)tets, welded by global node pairs.

    ``nodes`` (K,4): global node ids in [0, ``ndof``) of the corners (the welding keys: a
    crossing is keyed by its edge's unordered node pair); ``v`` (K,4): exact local values
    (``t`` is computed from them in global node order, so equal pairs give equal crossings);
    ``s`` (K,4): the values whose signs decide the crossings (no exact zeros); ``X`` (K,4,3):
    corner positions; ``parent`` (K,): the mesh tet of each (sub)tet; ``order``: recorded on
    the result. Used by :func:`zero_surface` and by ``cuts.cut_surface`` (virtual nodes)."""
    code = (s > 0).astype(np.int64) @ np.array([1, 2, 4, 8], dtype=np.int64)
    pc = _POPCOUNT[code]
    it = np.flatnonzero(pc != 2)
    iq = np.flatnonzero(pc == 2)

    def crossings(rows: np.ndarray, ledges: np.ndarray):
        a, b = LOCAL_EDGES[ledges, 0], LOCAL_EDGES[ledges, 1]  # (k,c)
        r = rows[:, None]
        ga, gb = nodes[r, a], nodes[r, b]
        swap = ga > gb
        lo, hi = np.where(swap, gb, ga), np.where(swap, ga, gb)
        va, vb = v[r, a], v[r, b]
        vlo, vhi = np.where(swap, vb, va), np.where(swap, va, vb)
        xa, xb = X[r, a], X[r, b]
        xlo = np.where(swap[..., None], xb, xa)
        xhi = np.where(swap[..., None], xa, xb)
        with np.errstate(invalid="ignore", divide="ignore"):  # 0/0 at two exact zeros
            t = vlo / (vlo - vhi)
        t = np.where(vlo == 0.0, 0.0, np.where(vhi == 0.0, 1.0, t))
        p = xlo + t[..., None] * (xhi - xlo)
        return lo, hi, t, p

    lo_t, hi_t, t_t, p_t = crossings(it, _TRI[code[it]])
    lo_q, hi_q, t_q, p_q = crossings(iq, _QUAD[code[iq]])
    # split each quad along its shorter diagonal (both splits keep the cyclic orientation)
    d02 = np.einsum("ij,ij->i", p_q[:, 0] - p_q[:, 2], p_q[:, 0] - p_q[:, 2])
    d13 = np.einsum("ij,ij->i", p_q[:, 1] - p_q[:, 3], p_q[:, 1] - p_q[:, 3])
    split = np.where((d02 <= d13)[:, None, None], np.array([[0, 1, 2], [0, 2, 3]]),
                     np.array([[0, 1, 3], [1, 2, 3]]))  # (kq,2,3)
    rq = np.arange(len(iq))[:, None, None]

    def q2t(a: np.ndarray) -> np.ndarray:
        return a[rq, split].reshape((-1, 3) + a.shape[2:])

    lo = np.concatenate([lo_t, q2t(lo_q)])
    hi = np.concatenate([hi_t, q2t(hi_q)])
    t = np.concatenate([t_t, q2t(t_q)])
    P = np.concatenate([p_t, q2t(p_q)])  # (f0,3,3)
    tet = np.concatenate([parent[it], np.repeat(parent[iq], 2)])

    # welding by node pair
    key = (lo * np.int64(ndof) + hi).ravel()
    ukey, first, inv = np.unique(key, return_index=True, return_inverse=True)
    inv = inv.ravel()
    wtri = inv.reshape(-1, 3)
    tflat = t.ravel()
    weld_err = float(np.abs(tflat - tflat[first][inv]).max(initial=0.0))
    wkeys = np.stack([ukey // ndof, ukey % ndof], 1)

    # coherent orientation of each component, across a shortest seam on non-orientable ones
    from .seam import orient_with_seam

    edges = triangle_edges(wtri) if len(wtri) else None  # the seam's and the topology's
    flip, seam_h, _ = orient_with_seam(wtri, P, edges)
    st, sc = seam_h // 3, seam_h % 3
    seam = np.stack([wtri[st, sc], wtri[st, (sc + 1) % 3]], 1)
    seam_len = float(np.linalg.norm(P[st, (sc + 1) % 3] - P[st, sc], axis=1).sum())
    wtri = np.where(flip[:, None], wtri[:, ::-1], wtri)
    P = np.where(flip[:, None, None], P[:, ::-1], P)
    lo = np.where(flip[:, None], lo[:, ::-1], lo)
    hi = np.where(flip[:, None], hi[:, ::-1], hi)
    t = np.where(flip[:, None], t[:, ::-1], t)

    areas = _triangle_areas(P, mesh.metric)

    # display surface: merge crossings at zero nodes, copy glued vertices per position
    slo = np.where(t == 1.0, hi, lo)
    shi = np.where(t == 0.0, lo, hi)
    cols = [(slo * np.int64(ndof) + shi).ravel()]
    if mesh.glued:
        ext = mesh.corners.reshape(-1, 3)
        scale = float(np.max(ext.max(0) - ext.min(0))) or 1.0
        q = np.round(P.reshape(-1, 3) / (1e-9 * scale)).astype(np.int64)
        cols += [q[:, 0], q[:, 1], q[:, 2]]
    did, dfirst = _unique_rows_index(np.stack(cols, 1))
    dtri = did.reshape(-1, 3)
    good = (dtri[:, 0] != dtri[:, 1]) & (dtri[:, 1] != dtri[:, 2]) & (dtri[:, 0] != dtri[:, 2])
    dverts = P.reshape(-1, 3)[dfirst]
    kept = np.flatnonzero(good)
    dverts, dtri_k, k2 = merge_slivers(dverts, dtri[kept])
    dverts, dtri_k = _used_vertices(dverts, dtri_k)
    kept = kept[k2]
    return ZeroSurface(vertices=dverts, triangles=dtri_k, welded_triangles=wtri,
                       welded_keys=wkeys, triangle_tets=tet, triangle_areas=areas, order=order,
                       max_weld_discrepancy=weld_err,
                       dropped_degenerate_triangles=int((~good).sum()), mesh=mesh,
                       merged_sliver_triangles=int(good.sum() - kept.size),
                       display_index=kept, seam_edges=seam,
                       seam_length=seam_len, welded_edges=edges)


def _used_vertices(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(V', F')`` without the vertices no triangle uses (those of dropped triangles only)."""
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    if used.all():
        return V, F
    new = np.cumsum(used) - 1
    return V[used], new[F]


def _unique_rows_index(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ids of the unique rows of an int array (in sorted order) and a first index of each."""
    if a.shape[1] == 1:
        _, first, inv = np.unique(a[:, 0], return_index=True, return_inverse=True)
        return inv.ravel(), first
    order = np.lexsort(a.T[::-1])
    sa = a[order]
    new = np.ones(len(a), dtype=bool)
    new[1:] = (sa[1:] != sa[:-1]).any(1)
    ids = np.cumsum(new) - 1
    out = np.empty(len(a), dtype=np.int64)
    out[order] = ids
    return out, order[new]


def _triangle_areas(P: np.ndarray, metric) -> np.ndarray:
    """Areas of flat triangles (f,3,3): Euclidean exactly, else 3-midpoint quadrature of
    sqrt(det g), g_ij = e_i^T G e_j the metric pulled back to the triangle."""
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    if metric.is_euclidean:
        return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    out = np.zeros(len(P))
    for a, b in ((0, 1), (1, 2), (0, 2)):
        G = metric.tensor(0.5 * (P[:, a] + P[:, b]))
        g11 = np.einsum("fi,fij,fj->f", e1, G, e1)
        g12 = np.einsum("fi,fij,fj->f", e1, G, e2)
        g22 = np.einsum("fi,fij,fj->f", e2, G, e2)
        out += np.sqrt(np.maximum(g11 * g22 - g12**2, 0.0))
    return out / 6.0
