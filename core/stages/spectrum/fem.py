"""P1/P2 Lagrange finite elements on tets for the bundle Laplacian (paper §7, stage 4).

A section with global coefficients f^σ reads, in tet τ's trivialization,
``f_τ = Σ_{σ∈τ} ψ(U_τ,U_σ) f^σ φ_σ`` (CONTRACT). Hence the element matrices enter as

    A[σ,μ] += conj(ψ_τσ) ψ_τμ K^τ_σμ,   B[σ,μ] += conj(ψ_τσ) ψ_τμ M^τ_σμ,

with ``K^τ_σμ = ∫_τ ∇φ_σᵀ G⁻¹ ∇φ_μ √det G dx`` and ``M^τ_σμ = ∫_τ φ_σ φ_μ √det G dx`` in model
coordinates (metric ``G = mesh.metric``). A and B are Hermitian (real symmetric when every ψ is
±1), B is positive definite, and A is singular exactly when the bundle has a parallel section.

DOFs: P1 = vertex ids; P2 = vertex ids, then ``n_vertices + edge id`` (edge midpoints); the local
node order in a tet is its 4 vertices, then its 6 edges in LOCAL_EDGES order. The reference
element (nodes, basis, moments, quadrature) lives in core/stages/spectrum/elements.py.

Euclidean metric: exact element integrals (closed forms through barycentric moments
``∫_τ λ^α = 6|τ| α!/(|α|+3)!``). Other metrics: a collapsed Gauss–Jacobi (Stroud conical product)
rule with positive weights, exact to degree 3 (8 points, P1) or 5 (27 points, P2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ...hugepages import before_large_arrays
from ...mesh.tetmesh import TetMesh
from .elements import REFERENCE_MATRICES, basis_values, tet_quadrature

__all__ = ["Assembly", "assemble", "element_matrices", "grads_and_volumes", "tet_dofs", "volume"]


@dataclass(frozen=True, eq=False)
class Assembly:
    """Global stiffness ``A`` and mass ``B`` (CSR, float64 or complex128 Hermitian)."""

    A: sp.csr_matrix
    B: sp.csr_matrix
    n_dofs: int
    tet_dofs: np.ndarray  #: (m,4) for P1, (m,10) for P2: global DOF of each local node
    order: int

    @property
    def real(self) -> bool:
        return not np.iscomplexobj(self.A.data)


# ---------------------------------------------------------------------- geometry
def grads_and_volumes(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m,4,3) barycentric gradients ∇λ_i and (m,) Euclidean volumes (model coordinates)."""
    e = corners[:, 1:, :] - corners[:, :1, :]
    c23 = np.cross(e[:, 1], e[:, 2])
    c31 = np.cross(e[:, 2], e[:, 0])
    c12 = np.cross(e[:, 0], e[:, 1])
    det = np.einsum("ij,ij->i", e[:, 0], c23)
    g = np.empty((len(corners), 4, 3))
    g[:, 1] = c23 / det[:, None]
    g[:, 2] = c31 / det[:, None]
    g[:, 3] = c12 / det[:, None]
    g[:, 0] = -(g[:, 1] + g[:, 2] + g[:, 3])
    return g, det / 6.0


def _metric_at(mesh: TetMesh, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """G⁻¹ (m,3,3) and √det G (m,) at the point with barycentrics lam (4,) of every tet."""
    x = np.einsum("i,tid->td", lam, mesh.corners)
    G = mesh.metric.tensor(x)
    return np.linalg.inv(G), np.sqrt(np.linalg.det(G))


def element_matrices(mesh: TetMesh, order: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Element stiffness K (m,p,p) and mass M (m,p,p) with p = 4 (P1) or 10 (P2)."""
    C, D, Mref = REFERENCE_MATRICES[order]
    g, vol = grads_and_volumes(mesh.corners)
    p = Mref.shape[0]
    if mesh.metric.is_euclidean:
        gram = np.einsum("tkd,tqd->tkq", g, g).reshape(-1, 16)
        K = (gram * vol[:, None]) @ D.reshape(p * p, 16).T
        K = K.reshape(-1, p, p)
        M = vol[:, None, None] * Mref[None]
        return K, M
    lam_q, w_q = tet_quadrature(3 if order == 1 else 5)
    K = np.zeros((mesh.n_tets, p, p))
    M = np.zeros((mesh.n_tets, p, p))
    for lam, w in zip(lam_q, w_q, strict=True):
        Ginv, sdet = _metric_at(mesh, lam)
        s = w * vol * sdet
        grad = np.einsum("nkl,l,tkd->tnd", C, lam, g)  # (m,p,3)
        K += s[:, None, None] * np.einsum("tnd,tde,tme->tnm", grad, Ginv, grad)
        phi = basis_values(order, lam)
        M += s[:, None, None] * np.outer(phi, phi)[None]
    return K, M


def volume(mesh: TetMesh) -> float:
    """Riemannian volume ∫_M √det G dx (exact sum of tet volumes when Euclidean)."""
    _, vol = grads_and_volumes(mesh.corners)
    if mesh.metric.is_euclidean:
        return float(vol.sum())
    lam_q, w_q = tet_quadrature(5)
    total = np.zeros(mesh.n_tets)
    for lam, w in zip(lam_q, w_q, strict=True):
        _, sdet = _metric_at(mesh, lam)
        total += w * sdet
    return float((total * vol).sum())


# ---------------------------------------------------------------------- assembly
def tet_dofs(mesh: TetMesh, order: int = 1) -> tuple[np.ndarray, int]:
    """(m,p) global DOF ids of the local nodes, and the number of DOFs."""
    if order == 1:
        return mesh.tets, mesh.n_vertices
    if order == 2:
        return np.hstack([mesh.tets, mesh.n_vertices + mesh.tet_edges]), \
            mesh.n_vertices + len(mesh.edges)
    raise ValueError(f"order must be 1 or 2, not {order!r}")


def psi_array(psi, order: int, m: int) -> np.ndarray | None:
    """The (m,p) transition values from an array or a Bundle-like object; None if trivial."""
    if psi is None:
        return None
    if not isinstance(psi, np.ndarray) and hasattr(psi, "psi_vertex"):
        psi = psi.psi_vertex if order == 1 else psi.psi_p2
    psi = np.asarray(psi)
    p = 4 if order == 1 else 10
    if psi.shape != (m, p):
        raise ValueError(f"psi must have shape (n_tets, {p}) = {(m, p)} for P{order}, "
                         f"got {psi.shape}")
    if np.iscomplexobj(psi):
        if np.all(psi.imag == 0):
            psi = psi.real
        else:
            return psi.astype(np.complex128)
    return psi.astype(np.float64)


def _csr(rows: np.ndarray, cols: np.ndarray, data: np.ndarray, n: int) -> sp.csr_matrix:
    """Sum element matrices data (m,p,p) into an n x n CSR matrix (rows/cols: their DOFs)."""
    mat = sp.coo_matrix((data.ravel(), (rows, cols)), shape=(n, n)).tocsr()
    mat.sum_duplicates()
    return mat


def assemble(mesh: TetMesh, psi=None, order: int = 1) -> Assembly:
    """Assemble A (stiffness) and B (mass) for the flat bundle given by ``psi``.

    ``psi``: None (trivial bundle), an (m,4) / (m,10) array of ψ(U_τ,U_σ) for the local nodes
    (P1 / P2), or a Bundle with ``psi_vertex`` / ``psi_p2``. Real (float64) matrices when every ψ
    is real (±1), complex128 Hermitian otherwise. Turns numpy's huge-page advice off first
    where it stalls (:func:`...hugepages.before_large_arrays`).
    """
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, not {order!r}")
    before_large_arrays()
    dofs, n = tet_dofs(mesh, order)
    K, M = element_matrices(mesh, order)
    ps = psi_array(psi, order, mesh.n_tets)
    if ps is not None:
        w = np.conj(ps)[:, :, None] * ps[:, None, :]
        if np.iscomplexobj(w):
            K, M = K * w, M * w
        else:  # ±1: in place, no second copy of the element matrices
            K *= w
            M *= w
        del w
    p = dofs.shape[1]
    rows = np.repeat(dofs, p, axis=1).ravel()
    cols = np.tile(dofs, (1, p)).ravel()
    A = _csr(rows, cols, K, n)
    del K
    return Assembly(A=A, B=_csr(rows, cols, M, n), n_dofs=n, tet_dofs=dofs, order=order)
