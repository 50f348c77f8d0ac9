"""Linear algebra in the B inner product for the block eigensolver (:mod:`.blockeig`).

⟨x, y⟩_B = xᴴ B y. Classical Gram–Schmidt twice against a B-orthonormal basis, SVQB
(B-orthonormalisation by the eigendecomposition of the Gram matrix, rank-revealing), fresh random
directions B-orthogonal to a basis, grouping of nearly equal eigenvalues into clusters, a fixed
basis inside each cluster, and the final Rayleigh–Ritz step with A.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla


def herm(M: np.ndarray) -> np.ndarray:
    return (M + M.conj().T) / 2


def _ct(X: np.ndarray) -> np.ndarray:
    """Conjugate transpose (a view for real arrays)."""
    return X.T.conj() if np.iscomplexobj(X) else X.T


def _rand(rng: np.random.Generator, n: int, m: int, dtype) -> np.ndarray:
    X = rng.standard_normal((n, m))
    if np.issubdtype(dtype, np.complexfloating):
        X = X + 1j * rng.standard_normal((n, m))
    return np.asfortranarray(X, dtype=dtype)


def _same(a: float, b: float, rtol: float, scale: float) -> bool:
    """a and b are one cluster: |a − b| ≤ rtol·(max(|a|, |b|) + scale), scale = |σ|."""
    return abs(a - b) <= rtol * (max(abs(a), abs(b)) + scale)


def cluster_ranges(lam: np.ndarray, rtol: float, scale: float) -> list[tuple[int, int]]:
    """Index ranges [i, j) of the clusters of the sorted values ``lam``."""
    out, i = [], 0
    while i < lam.size:
        j = i + 1
        while j < lam.size and _same(lam[j - 1], lam[j], rtol, scale):
            j += 1
        out.append((i, j))
        i = j
    return out


def extend_cluster(lam: np.ndarray, k: int, lim: int, rtol: float, scale: float) -> int:
    """Smallest k' ≥ k with λ_{k'} not in the cluster of λ_{k'−1} (k' ≤ lim)."""
    while k < lim and _same(lam[k - 1], lam[k], rtol, scale):
        k += 1
    return k


def _project(X: np.ndarray, V: np.ndarray, BV: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Classical Gram–Schmidt twice in the B inner product (coefficients (BV)ᴴ X):
    X_in = V C + X_out, X_out ⊥_B V."""
    C = np.zeros((V.shape[1], X.shape[1]), dtype=np.result_type(X, V))
    if V.shape[1] == 0:
        return X, C
    BVh = _ct(BV)
    for _ in range(2):
        c = BVh @ X
        X = X - V @ c
        C += c
    return X, C


def _svqb(X: np.ndarray, BX: np.ndarray, drop: float = 1e-14):
    """B-orthonormalise the columns of X (SVQB, Stathopoulos & Wu 2002): with D the column
    B-norms and D⁻¹ G D⁻¹ = U diag(w) Uᴴ, G = Xᴴ B X, Q = X D⁻¹ U w^(-1/2) over the directions
    with w > drop·max w, and X = Q R up to the dropped ones. Returns Q, BQ, R and the
    condition number of the scaled Gram matrix (a second pass is needed above ~1e4)."""
    G = herm(_ct(X) @ BX)
    d = np.sqrt(np.maximum(np.real(np.diag(G)), 0.0))
    d[d == 0] = 1.0
    w, U = np.linalg.eigh(G / np.outer(d, d))
    keep = w > drop * max(float(w.max(initial=0.0)), 1e-300)
    U, w = U[:, keep], w[keep]
    F = (U / d[:, None]) / np.sqrt(w)[None, :]
    R = (np.sqrt(w)[:, None] * _ct(U)) * d[None, :]
    return X @ F, BX @ F, R, float(w.max() / w.min()) if w.size else 1.0


def orth(X: np.ndarray, V: np.ndarray, BV: np.ndarray, B, ref: np.ndarray | None = None,
          drop: float = 1e-12):
    """X = V C + Q R, Q B-orthonormal and B-orthogonal to V: CGS2 + SVQB, then (after strong
    cancellation, and always without ``ref``) one more CGS + SVQB round. ``ref``: column norms
    before the projection; a column whose remainder fell below ``drop``·ref is numerically in
    span V and dropped (its column of R is zero). One product with B. Returns Q, BQ, C, R."""
    m = X.shape[1]
    X, C = _project(X, V, BV)
    keep = np.ones(m, dtype=bool)
    ratio = 0.0
    if ref is not None:
        nrm = np.linalg.norm(X, axis=0)
        keep = nrm > drop * ref
        ratio = float((nrm[keep] / ref[keep]).min(initial=1.0))
    if not keep.any():
        return X[:, :0], X[:, :0], C, np.zeros((0, m), dtype=C.dtype)
    Xk = X[:, keep]
    Q, BQ, R1, cond = _svqb(Xk, B @ Xk)
    again = cond > 1e4
    # SVQB scales the remainder up by ~1/ratio, and with it the round-off left by CGS2:
    # one more projection when the projection cancelled more than two digits
    if V.shape[1] and ratio < 1e-2:
        c2 = _ct(BV) @ Q  # tiny: Q is B-orthogonal to V up to round-off
        Q = Q - V @ c2
        BQ = BQ - BV @ c2
        C[:, keep] += c2 @ R1
        again = True
    if again:
        Q, BQ, R2, _ = _svqb(Q, BQ)
        R1 = R2 @ R1
    R = np.zeros((Q.shape[1], m), dtype=R1.dtype)
    R[:, keep] = R1
    return Q, BQ, C, R


def random_block(rng, n: int, m: int, dtype, V: np.ndarray, BV: np.ndarray, B):
    """m fresh random directions, B-orthonormal and B-orthogonal to V: (Q, BQ)."""
    Q, BQ, _, _ = orth(_rand(rng, n, m, dtype), V, BV, B)
    return Q, BQ


def emerge_steps(gamma: float, n: int) -> int:
    """Smallest d with T_d(1 + 2γ) ≥ 100·√n (T_d the Chebyshev polynomial): after d Krylov
    steps a random vector's component along an eigenvector whose θ exceeds the rest of the
    spectrum by the relative gap γ dominates its other components (tan ∠ ≤ 1/100)."""
    g = max(float(gamma), 1e-3) if math.isfinite(gamma) else 1.0
    return int(math.ceil(math.acosh(100.0 * math.sqrt(n)) / math.acosh(1.0 + 2.0 * g)))


def relative_residuals(A, B, X: np.ndarray, lam: np.ndarray, sigma: float) -> np.ndarray:
    """ρ_i = ‖A x_i − λ_i B x_i‖₂ / ((|λ_i| + |σ|)·‖B x_i‖₂): the convergence measure."""
    BX = B @ X
    R = A @ X - BX * lam[None, :]
    return np.linalg.norm(R, axis=0) / ((np.abs(lam) + abs(sigma)) * np.linalg.norm(BX, axis=0))


#: entries within this relative distance of a column's largest modulus count as tied
PIVOT_RTOL = 1e-10


def phase_pivots(X: np.ndarray) -> np.ndarray:
    """Row of each column's phase pivot: the FIRST entry whose modulus is within
    :data:`PIVOT_RTOL` of the column's largest. Symmetric meshes give exactly tied moduli; a
    plain argmax would then pick among them by round-off (and a unit scaling can move it)."""
    a = np.abs(X)
    return np.argmax(a >= (1.0 - PIVOT_RTOL) * a.max(axis=0, initial=0.0)[None, :], axis=0)


def fix_phase(X: np.ndarray) -> np.ndarray:
    """The phase pivot (:func:`phase_pivots`) of each column real positive."""
    piv = X[phase_pivots(X), np.arange(X.shape[1])]
    return X * (np.abs(piv) / piv)[None, :]


def canonical_clusters(X: np.ndarray, lam: np.ndarray, rtol: float, scale: float,
                        seed: int) -> np.ndarray:
    """In each group of equal values (``rtol``) rotate the B-orthonormal columns to the
    eigenbasis of X_cᴴ diag(d) X_c, d a fixed seeded vector: a basis of the eigenspace that does
    not depend on round-off. (Mixing vectors whose values differ by δ adds ~δ/(|λ| + |σ|) to
    their residuals, so the caller passes rtol ≤ tol/10.)"""
    groups = [(i, j) for i, j in cluster_ranges(lam, rtol, scale) if j - i > 1]
    if not groups:
        return X
    d = np.random.default_rng(seed + 1).random(X.shape[0])
    X = X.copy()
    for i, j in groups:
        Xc = X[:, i:j]
        _, U = np.linalg.eigh(herm(_ct(Xc) @ (d[:, None] * Xc)))
        X[:, i:j] = Xc @ U
    return X


def rayleigh_ritz(A, B, X: np.ndarray, kk_of, sigma: float):
    """Rayleigh–Ritz with A on span X: ascending λ, B-orthonormal vectors; the lowest kk
    (``kk_of(λ)``) pairs and their relative residuals ρ (one product with A and one with B)."""
    AX, BX = A @ X, B @ X
    lam, Y = sla.eigh(herm(_ct(X) @ AX), herm(_ct(X) @ BX))
    kk = kk_of(lam)
    lam, Y = lam[:kk], Y[:, :kk]
    AX, BX = AX @ Y, BX @ Y
    rho = (np.linalg.norm(AX - BX * lam[None, :], axis=0)
           / ((np.abs(lam) + abs(sigma)) * np.linalg.norm(BX, axis=0)))
    return lam, X @ Y, rho
