"""Mean curvature of triangulated surfaces (paper §10.2: zero sets look nearly minimal).

Discrete mean-curvature normal by the cotangent formula (Meyer, Desbrun, Schröder, Barr 2003):

    (L x)_i = ½ Σ_j (cot α_ij + cot β_ij) (x_j - x_i),      H_i n_i = -(L x)_i / (2 A_i),

with α_ij, β_ij the angles opposite edge ij and A_i the *mixed* Voronoi area of vertex i (Voronoi
area in non-obtuse triangles, |T|/2 or |T|/4 in obtuse ones). Convention: H = (κ1 + κ2)/2, the
*average* of the principal curvatures (sphere of radius r: 1/r, cylinder: 1/(2r)); the paper's
``H = -div N`` is the trace, twice this value. The sign is taken against the area-weighted vertex
normal of a coherently oriented surface (a sphere oriented outwards has H > 0); on a surface that
is not coherently oriented (e.g. one-sided zero sets) |H| is returned.

Only interior vertices get a value: vertices on boundary or non-manifold edges (edge in ≠ 2
triangles), and optionally ``exclude_rings`` rings of neighbours around them, are NaN. Zero-area
triangles (marching-tets slivers) are dropped first; their vertices then count as boundary.

Vertex-level curvature of marching-tets output is noisy (the crossing points are only O(h²)
accurate, so second differences are O(1) noisy). ``rings = k`` averages the *integrated*
curvature vector over the k-ring patch: H_i = |Σ_{j∈patch} (L x)_j| / (2 Σ_{j∈patch} A_j) — the
vector sum telescopes (it is a boundary integral of the conormal), so the noise cancels.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ...mesh.trisurf import face_vectors, vertex_normals

__all__ = ["cotan_laplacian", "mean_curvature_stats", "mixed_areas", "surface_curvature",
           "taubin_smooth", "vertex_mean_curvature"]


def _clean(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if F.size == 0:
        return V, F
    dbl = 2.0 * _areas(V, F)
    scale = np.ptp(V[np.unique(F)], axis=0).max() if F.size else 1.0
    return V, F[dbl > 1e-12 * max(scale, 1e-300) ** 2]


def _areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(face_vectors(V, F), axis=1)


def _cotangents(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f,3) cotangent of the angle at corner k, and (f,3) squared length of the opposite edge."""
    P = V[F]  # (f,3,3)
    a = P[:, [1, 2, 0]] - P  # edge from corner k to k+1
    b = P[:, [2, 0, 1]] - P  # edge from corner k to k+2
    dot = np.einsum("fkd,fkd->fk", a, b)
    crs = np.linalg.norm(np.cross(a, b), axis=2)
    opp = P[:, [2, 0, 1]] - P[:, [1, 2, 0]]
    return dot / crs, np.einsum("fkd,fkd->fk", opp, opp)


def cotan_laplacian(V: np.ndarray, F: np.ndarray) -> sp.csr_matrix:
    """Cotangent Laplacian L (nv×nv, symmetric, rows sum to 0): (L x)_i = ½ Σ_j (cot α_ij +
    cot β_ij)(x_j - x_i); for a closed surface x·(-L x) is twice the area."""
    V, F = _clean(V, F)
    cot, _ = _cotangents(V, F)
    i, j = F[:, [1, 2, 0]].ravel(), F[:, [2, 0, 1]].ravel()  # edge opposite corner k
    w = 0.5 * cot.ravel()
    n = len(V)
    W = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                      shape=(n, n)).tocsr()
    return (W - sp.diags(np.asarray(W.sum(1)).ravel())).tocsr()


def mixed_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(nv,) mixed Voronoi areas (Meyer et al. 2003); they sum to the total area."""
    V, F = _clean(V, F)
    cot, l2 = _cotangents(V, F)
    area = _areas(V, F)
    # Voronoi part at corner k: (|e_k,k+1|² cot(k+2) + |e_k,k+2|² cot(k+1)) / 8
    vor = (l2[:, [2, 0, 1]] * cot[:, [2, 0, 1]] + l2[:, [1, 2, 0]] * cot[:, [1, 2, 0]]) / 8.0
    obtuse = cot < 0
    any_obt = obtuse.any(1, keepdims=True)
    A = np.where(any_obt, np.where(obtuse, area[:, None] / 2, area[:, None] / 4), vor)
    return np.bincount(F.ravel(), weights=A.ravel(), minlength=len(V))


def _boundary_vertices(F: np.ndarray, nv: int) -> tuple[np.ndarray, bool]:
    """(nv,) vertices on an edge not shared by exactly two triangles (or unused), and whether
    the triangles are coherently oriented (each shared edge traversed both ways)."""
    s, e = F.ravel(), F[:, [1, 2, 0]].ravel()
    lo, hi = np.minimum(s, e), np.maximum(s, e)
    _, eid, cnt = np.unique(lo * np.int64(nv) + hi, return_inverse=True, return_counts=True)
    eid = eid.ravel()
    bad = cnt[eid] != 2
    bnd = np.ones(nv, dtype=bool)
    bnd[F.ravel()] = False
    bnd[s[bad]] = True
    bnd[e[bad]] = True
    fwd = np.bincount(eid, weights=(s < e).astype(np.float64), minlength=len(cnt))
    coherent = bool(np.all(fwd[cnt == 2] == 1))
    return bnd, coherent


def _ring_adjacency(F: np.ndarray, nv: int) -> sp.csr_matrix:
    i, j = F.ravel(), F[:, [1, 2, 0]].ravel()
    A = sp.coo_matrix((np.ones(2 * i.size), (np.concatenate([i, j]), np.concatenate([j, i]))),
                      shape=(nv, nv)).tocsr()
    A = A + sp.identity(nv, format="csr")
    A.data[:] = 1.0
    return A


def taubin_smooth(V: np.ndarray, F: np.ndarray, iterations: int, lam: float = 0.5,
                  mu: float = -0.53, fixed: np.ndarray | None = None) -> np.ndarray:
    """Taubin λ|μ smoothing (uniform umbrella weights; boundary and non-manifold vertices
    fixed, and those where ``fixed`` (nv,) bool is set): ``iterations`` pairs x += λ U x,
    x += μ U x. A low-pass filter with little shrinkage: it removes the O(h²) vertex jitter of
    marching-tets surfaces (which makes vertex curvature O(1) noisy) and keeps bending on
    scales of many edges."""
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3).copy()
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if iterations <= 0 or F.size == 0:
        return V
    nv = len(V)
    bnd, _ = _boundary_vertices(F, nv)
    R = _ring_adjacency(F, nv) - sp.identity(nv, format="csr")
    R.data[:] = 1.0
    deg = np.asarray(R.sum(1)).ravel()
    free = ~bnd & (deg > 0) if fixed is None else ~bnd & (deg > 0) & ~np.asarray(fixed, bool)
    move = free.astype(np.float64)[:, None] / np.maximum(deg, 1)[:, None]
    for _ in range(iterations):
        for f in (lam, mu):
            V = V + f * move * (R @ V - deg[:, None] * V)
    return V


def _curvature(V: np.ndarray, F: np.ndarray, exclude_rings: int, rings: int, smooth: int = 0
               ) -> tuple[np.ndarray, np.ndarray]:
    V = taubin_smooth(V, F, smooth)
    V, F = _clean(V, F)
    nv = len(V)
    if F.size == 0:
        return np.full(nv, np.nan), np.zeros(nv)
    Lx = cotan_laplacian(V, F) @ V  # (nv,3) = -2 H A n
    A = mixed_areas(V, F)
    bnd, coherent = _boundary_vertices(F, nv)
    R = _ring_adjacency(F, nv)
    excl = bnd.copy()
    for _ in range(exclude_rings):
        excl = (R @ excl.astype(np.float64)) > 0
    if rings:
        M = R.copy()
        for _ in range(rings - 1):
            M = M @ R
        M.data[:] = 1.0
        M = M.multiply((~bnd).astype(np.float64)[None, :]).tocsr()  # interior patch members
        Lx, A = M @ Lx, M @ A
    with np.errstate(invalid="ignore", divide="ignore"):
        Hn = -Lx / (2.0 * A[:, None])
    H = np.linalg.norm(Hn, axis=1)
    if coherent:
        vn = vertex_normals(V, F)
        if rings:
            vn = M @ vn
        H = np.where(np.einsum("vd,vd->v", Hn, vn) < 0, -H, H)
    H = np.where(excl | ~(A > 0), np.nan, H)
    return H, mixed_areas(V, F)


def vertex_mean_curvature(V: np.ndarray, F: np.ndarray, exclude_rings: int = 0,
                          rings: int = 0, smooth: int = 0) -> np.ndarray:
    """(nv,) mean curvature H = (κ1+κ2)/2 at every vertex by the cotangent formula: signed
    against the vertex normal of a coherently oriented surface, |H| otherwise; NaN on boundary /
    non-manifold vertices (and ``exclude_rings`` rings around them) and unused vertices.
    ``rings`` > 0 averages the curvature vector over the k-ring patch (see module doc)."""
    return _curvature(V, F, exclude_rings, rings, smooth)[0]


def mean_curvature_stats(V: np.ndarray, F: np.ndarray, exclude_rings: int = 0,
                         rings: int = 0, smooth: int = 0) -> dict[str, float | int | None]:
    """Summary of |H| over the interior vertices (weights: mixed areas): keys
    max_abs_mean_curvature, mean_abs_mean_curvature (area-weighted), rms_mean_curvature
    (area-weighted), interior_vertices, interior_area; None when no vertex is interior."""
    H, A = _curvature(V, F, exclude_rings, rings, smooth)
    ok = np.isfinite(H)
    if not ok.any():
        return {"max_abs_mean_curvature": None, "mean_abs_mean_curvature": None,
                "rms_mean_curvature": None, "interior_vertices": 0, "interior_area": 0.0}
    h, a = np.abs(H[ok]), A[ok]
    return {"max_abs_mean_curvature": float(h.max()),
            "mean_abs_mean_curvature": float((a * h).sum() / a.sum()),
            "rms_mean_curvature": float(np.sqrt((a * h * h).sum() / a.sum())),
            "interior_vertices": int(ok.sum()), "interior_area": float(a.sum())}


def surface_curvature(surface, smooth: int = 10, exclude_rings: int = 1, rings: int = 2
                      ) -> dict[str, float | list | None]:
    """Mean curvature summary of a zero surface or cut (a :class:`.zeroset.ZeroSurface`: its
    display ``vertices`` / ``triangles`` and ``mesh``), the JSON keys reported next to
    ``ZeroSurface.topology()``:

    * cotan estimate of the display surface, H = (κ1+κ2)/2 after ``smooth`` Taubin steps, the
      curvature vector integrated over ``rings``-ring patches (module doc), over interior
      vertices at least ``exclude_rings + 1`` rings from the boundary: ``max_mean_curvature``
      (max |H|), ``mean_abs_mean_curvature`` (area-weighted mean |H|),
      ``mean_curvature_quantiles`` (|H| at area fractions 0.5, 0.9, 0.99);
    * the estimate from the section itself (:func:`.sectioncurv.section_curvature`):
      ``section_mean_abs_mean_curvature``, ``section_rms_mean_curvature``,
      ``section_mean_curvature_quantiles``.

    Vertex-level cotan curvature (``rings=0``) of marching-tets output is dominated by sliver
    triangles (cot weights ~ 1/area) on the O(h²) vertex jitter: 0.47 on the flat
    torus3-unknot-smooth membrane, 0.14 with 2-ring patches, 0.14 from the section. None when
    the mesh metric is not Euclidean (curvature in model coordinates would mislead) or no vertex
    qualifies."""
    from .sectioncurv import curvature_summary, section_curvature

    mesh = getattr(surface, "mesh", None)
    if mesh is not None and not mesh.metric.is_euclidean:
        return {"max_mean_curvature": None, "mean_abs_mean_curvature": None,
                "mean_curvature_quantiles": None, **section_curvature(surface)}
    H, A = _curvature(surface.vertices, surface.triangles, exclude_rings, rings, smooth)
    s = curvature_summary(H, A)
    ok = np.isfinite(H)
    return {"max_mean_curvature": float(np.abs(H[ok]).max()) if ok.any() else None,
            "mean_abs_mean_curvature": s["mean"], "mean_curvature_quantiles": s["quantiles"],
            **section_curvature(surface)}
