"""Mean curvature of a zero surface from the section itself (paper §10.2).

The zero set Z = {f = 0} of a real section has unit normal N = ∇f/|∇f| (towards positive local
values: the orientation of :mod:`.zeroset`'s triangles) and

    H = ½ div N = ½ (Δf − N·(Hess f)N) / |∇f|,

H = (κ1 + κ2)/2 the *average* of the principal curvatures, as in :mod:`.curvature` (sphere
{|x|² = r²} with N outwards: H = 1/r; cylinder: 1/(2r)). The paper's H = −div N is −2 times this
value. For an eigenfunction −Δf = λf, so on Z the Laplacian term vanishes and H = −½ ∂_N|∇f| /
|∇f| = −½ N·(Hess f)N / |∇f| (``laplacian="eigen"``). Discretely the default is the equivalent
*tangential* form H = ½ tr((I − NNᵀ) Hess f) / |∇f| (the surface divergence of N): it does not
use the normal-normal second derivative, whose discrete error is the largest (a plane x = c of a
function of x alone gets H = 0 exactly, where the "eigen" form gives O(h f‴/f′)). Everything
is evaluated per display triangle at its centroid, in the trivialization of the tet it was cut
from (local values ψ_τσ f^σ, paper §6-7; ψ = ±1):

* P2: ∇f of the quadratic f_τ = Σ_n ψ_τn f^n λᵀQ_nλ in the tet; its Hessian (constant per tet,
  O(h) accurate and discontinuous) is averaged to the vertices and interpolated as below.
* P1: f_τ is linear, so the gradient is *recovered*: G_v = Σ_{τ∋v} |τ| ψ_τv ∇f_τ / Σ |τ| in
  the chart of the vertex v (u_v = ψ_τv u_τ), then interpolated linearly in each tet in its chart,
  G_τ = Σ_i λ_i ψ_τi G_{v_i}; ∇f ≈ G_τ(x); Hess f: sym(DG_τ) per tet, averaged to the vertices
  the same way and interpolated. Averaging compares vectors of different tets, so the tets
  around a vertex must share a frame: true for meshes embedded in R³ and for gluings by
  translations (the 3-torus); on other glued meshes (rotations) the estimate is None.

The mesh metric must be Euclidean (model coordinates), as for the cotan estimate.
"""

from __future__ import annotations

import numpy as np

from ...mesh.tetmesh import TetMesh
from ..bundle.sections import barycentric
from ..spectrum.elements import P2_QUADRATIC_FORMS
from ..spectrum.fem import grads_and_volumes, tet_dofs

__all__ = ["QUANTILES", "curvature_summary", "recovered_gradients", "section_curvature",
           "recovered_hessians", "section_mean_curvature",
           "translation_frames"]

#: the quantiles of |H| reported (area-weighted)
QUANTILES = (0.5, 0.9, 0.99)


def translation_frames(mesh: TetMesh, tol: float = 1e-9) -> bool:
    """True when all tets around a vertex share one frame: unglued, or every pair of tets on
    an interior triangle sees its edges as the same vectors (gluings by translations)."""
    if not mesh.glued:
        return True
    tt = mesh.triangle_tets
    inner = np.flatnonzero(tt[:, 1] >= 0)
    T = mesh.triangles[inner]  # (k,3)

    def pos(t: np.ndarray) -> np.ndarray:
        loc = np.argmax(mesh.tets[t][:, None, :] == T[:, :, None], axis=2)  # (k,3)
        return mesh.corners[t[:, None], loc]  # (k,3,3)

    a, b = pos(tt[inner, 0]), pos(tt[inner, 1])
    d = (a[:, 1:] - a[:, :1]) - (b[:, 1:] - b[:, :1])
    scale = float(np.ptp(mesh.corners.reshape(-1, 3), axis=0).max()) or 1.0
    return bool(np.abs(d).max(initial=0.0) <= tol * scale)


def _local_values(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None, order: int
                  ) -> np.ndarray:
    nodes, ndof = tet_dofs(mesh, order)
    f = np.asarray(values, dtype=np.float64)
    if f.shape != (ndof,):
        raise ValueError(f"values must have shape ({ndof},) for P{order}, got {f.shape}")
    v = f[nodes]
    if psi is not None:
        v = v * np.sign(np.asarray(psi).real)
    return v


def recovered_gradients(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None = None
                        ) -> np.ndarray:
    """(m,4,3) P1 recovered gradient at the corners of every tet, in that tet's chart:
    ψ_τi G_{v_i}, G_v the volume-weighted mean of ψ_τv ∇f_τ over the tets around v."""
    v = _local_values(mesh, values, psi, 1)
    g, vol = grads_and_volumes(mesh.corners)
    gt = np.einsum("mi,mid->md", v, g)  # (m,3) per-tet gradient in its chart
    ps = np.ones_like(v) if psi is None else np.sign(np.asarray(psi).real)
    n = mesh.n_vertices
    w = vol[:, None] * ps  # (m,4)
    idx = mesh.tets.ravel()
    G = np.stack([np.bincount(idx, weights=(w * gt[:, d:d + 1]).ravel(), minlength=n)
                  for d in range(3)], 1)
    G /= np.bincount(idx, weights=np.repeat(vol, 4), minlength=n)[:, None]
    return ps[..., None] * G[mesh.tets]


def _tet_hessians(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None, order: int,
                  rgrad: np.ndarray | None = None) -> np.ndarray:
    """(m,3,3) Hessian per tet in its chart: P1 sym(D G_τ) of the recovered gradient (``rgrad``
    when the caller has it), P2 the exact (constant) Hessian 2 Σ_n v_n ∇λᵀ Q_n ∇λ."""
    g, _ = grads_and_volumes(mesh.corners)
    if order == 1:
        if rgrad is None:
            rgrad = recovered_gradients(mesh, values, psi)
        D = np.einsum("mid,mie->mde", rgrad, g)
        return 0.5 * (D + np.swapaxes(D, 1, 2))
    M = np.einsum("mn,nab->mab", _local_values(mesh, values, psi, 2), P2_QUADRATIC_FORMS)
    return 2.0 * np.einsum("mab,mad,mbe->mde", M, g, g)


def recovered_hessians(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None, order: int,
                       rgrad: np.ndarray | None = None) -> np.ndarray:
    """(m,4,3,3) Hessian at the corners of every tet in its chart: ψ_τi Hv_{v_i}, Hv_v the
    volume-weighted mean of ψ_τv Hess f_τ over the tets around v (a Hessian transforms like f:
    by the factor ψ); P1 from the recovered gradient ``rgrad`` when given."""
    Ht = _tet_hessians(mesh, values, psi, order, rgrad)
    _, vol = grads_and_volumes(mesh.corners)
    ps = (np.ones((mesh.n_tets, 4)) if psi is None
          else np.sign(np.asarray(psi).real)[:, :4])
    n = mesh.n_vertices
    idx = mesh.tets.ravel()
    w = (vol[:, None] * ps).ravel()
    flat = Ht.reshape(-1, 9)
    Hv = np.stack([np.bincount(idx, weights=w * np.repeat(flat[:, c], 4), minlength=n)
                   for c in range(9)], 1)
    Hv /= np.bincount(idx, weights=np.repeat(vol, 4), minlength=n)[:, None]
    return ps[..., None, None] * Hv.reshape(n, 3, 3)[mesh.tets]


def section_mean_curvature(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None,
                           order: int, points: np.ndarray, tets: np.ndarray,
                           laplacian: str = "tangential") -> np.ndarray:
    """(k,) H = ½ div(∇f/|∇f|) at ``points`` (k,3) in ``tets`` (k,), NaN where ∇f = 0.

    ``laplacian``: "tangential" (default) ½ tr((I − NNᵀ) Hess f)/|∇f|, the surface divergence
    of N (exact for level sets of functions of one variable, e.g. planes); "eigen" Δf = 0 on the
    zero set of an eigenfunction, H = −½ N·Hess f·N/|∇f| (= −½ ∂_N|∇f| / |∇f|); "hessian"
    the same formula as "tangential" written Δf − N·Hess f·N. ∇f: P1 the recovered gradient,
    P2 the tet's own; Hess f: the per-tet Hessians (P1: of the recovered gradient) averaged to
    the vertices (:func:`recovered_hessians`) and interpolated linearly. Raises ValueError on a
    glued mesh whose gluings are not translations."""
    if laplacian not in ("tangential", "eigen", "hessian"):
        raise ValueError("laplacian must be 'tangential', 'eigen' or 'hessian'")
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, not {order}")
    if not translation_frames(mesh):
        raise ValueError("the recovered derivatives need gluings by translations")
    tets = np.asarray(tets, dtype=np.int64)
    lam = barycentric(mesh, tets, np.asarray(points, dtype=np.float64).reshape(-1, 3))
    rgrad = None
    if order == 1:  # the recovered gradient serves ∇f here and the Hessians below
        rgrad = recovered_gradients(mesh, values, psi)
        grad = np.einsum("ki,kid->kd", lam, rgrad[tets])
    else:
        g, _ = grads_and_volumes(mesh.corners[tets])
        M = np.einsum("kn,nab->kab", _local_values(mesh, values, psi, 2)[tets],
                      P2_QUADRATIC_FORMS)
        grad = 2.0 * np.einsum("kab,kb,kad->kd", M, lam, g)
    hess = np.einsum("ki,kide->kde", lam,
                     recovered_hessians(mesh, values, psi, order, rgrad)[tets])
    norm = np.linalg.norm(grad, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = grad / norm[:, None]
        nhn = np.einsum("kd,kde,ke->k", n, hess, n)
        lap = 0.0 if laplacian == "eigen" else np.trace(hess, axis1=1, axis2=2)
        H = 0.5 * (lap - nhn) / norm
    return np.where(norm > 0, H, np.nan)


def curvature_summary(H: np.ndarray, w: np.ndarray) -> dict[str, float | list | None]:
    """Area-weighted summary of |H|: ``mean`` ∫|H|/A, ``rms``, ``quantiles`` at
    :data:`QUANTILES` (the weighted distribution: the share of *area* below each value), all
    None when no value is finite."""
    ok = np.isfinite(H) & (w > 0)
    if not ok.any():
        return {"mean": None, "rms": None, "quantiles": None}
    h, a = np.abs(H[ok]), w[ok]
    o = np.argsort(h)
    cdf = np.cumsum(a[o]) / a.sum()
    q = [float(h[o][min(int(np.searchsorted(cdf, p)), h.size - 1)]) for p in QUANTILES]
    return {"mean": float((a * h).sum() / a.sum()), "rms": float(np.sqrt((a * h * h).sum()
                                                                          / a.sum())),
            "quantiles": q}


def section_curvature(surface, laplacian: str = "tangential") -> dict[str, float | list | None]:
    """Eigenfunction curvature keys of a :class:`.zeroset.ZeroSurface` that knows its section
    (``surface.section`` = (values, psi)): ``section_mean_abs_mean_curvature`` (area-weighted
    mean |H|), ``section_rms_mean_curvature`` and ``section_mean_curvature_quantiles`` (|H| at
    area fractions 0.5, 0.9, 0.99), H per display triangle at its centroid (module doc), over
    the triangles cut from tets without a vertex on ∂M (the vertex averages there are one-sided,
    as the cotan estimate leaves out the boundary rings). All
    None when there is no section (cuts), the metric is not Euclidean, or P1 on a glued mesh with
    rotations."""
    none = {"section_mean_abs_mean_curvature": None, "section_rms_mean_curvature": None,
            "section_mean_curvature_quantiles": None}
    mesh = getattr(surface, "mesh", None)
    sec = getattr(surface, "section", None)
    F = np.asarray(surface.triangles, dtype=np.int64).reshape(-1, 3)
    if mesh is None or sec is None or F.size == 0 or not mesh.metric.is_euclidean:
        return none
    if not translation_frames(mesh):
        return none
    V = np.asarray(surface.vertices, dtype=np.float64)
    P = V[F]
    area = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
    tets = surface.triangle_tets[surface.display_index]
    H = section_mean_curvature(mesh, sec[0], sec[1], surface.order, P.mean(1), tets, laplacian)
    if not mesh.closed:  # averages at ∂M vertices are one-sided: leave their tets out
        H = np.where(mesh.boundary_vertex_mask[mesh.tets[tets]].any(1), np.nan, H)
    s = curvature_summary(H, area)
    return {"section_mean_abs_mean_curvature": s["mean"], "section_rms_mean_curvature": s["rms"],
            "section_mean_curvature_quantiles": s["quantiles"]}
