"""P2 eigensolve without the P2 factor: LOBPCG with a two-level (P1-coarse) preconditioner.

Coarse space. Every P1 section is a P2 section, so the prolongation P (n2 × n1) is exact: in
tet τ's chart a P1 section is ``f_τ = Σ_a ψ(τ,a) f^a λ_a``; its P2 nodal values are
``ψ(τ,a) f^a`` at the vertices and the mean of the two endpoint values at an edge midpoint, and
``f_τ(e) = ψ(τ,e) f^e`` (fem's CONTRACT) gives the P2 coefficients

    f^a (vertex DOF a, unchanged),    f^e = conj(ψ(τ,e)) (ψ(τ,a) f^a + ψ(τ,b) f^b) / 2

for the edge e = ab (|ψ| = 1; independent of τ ⊃ e by flatness, §6). Hence
``Pᴴ A2 P = A1`` and ``Pᴴ B2 P = B1`` whenever the element integrals are exact (Euclidean
metric): the Galerkin coarse matrix of S = A − σB is the P1 pencil matrix, ~1/8 of the DOFs and
a far sparser factor (CHOLMOD, :mod:`.factorizations`).

Preconditioner (≈ S⁻¹, Hermitian positive definite): the symmetric two-level V-cycle
``ν`` damped-Jacobi steps (ω D⁻¹, D = diag S, ω = 1/λ_max(D⁻¹S) from a power iteration),
the exact coarse correction ``P (PᴴSP)⁻¹ Pᴴ``, then the same ``ν`` steps again. A symmetric
cycle with a convergent smoother (ω λ_max < 2) is SPD, as LOBPCG needs.

Eigensolver: scipy's LOBPCG on ``S x = μ B x``, μ = λ − σ, a block of k + pad columns from a
fixed seed; the relative residuals ``ρ = ‖S x − μ B x‖ / (μ ‖B x‖)`` are checked after it:
above 10·rtol a RuntimeWarning, above √rtol a RuntimeError (never a silently wrong spectrum).
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp

from ...mesh.local import LOCAL_EDGES
from .blockeig import NoConvergence
from .borth import relative_residuals
from .factorizations import make_factorization

__all__ = ["TwoLevelPreconditioner", "lobpcg_two_level", "p1_prolongation", "start_block"]

#: relative residual ρ of every returned eigenpair (blockeig's measure; eigenvalue error ~ ρ²).
#: Measured at 69k P2 DOFs (bench_p2 mesh, k = 10): 33 / 44 / 55 / 57 iterations for
#: 1e-5 / 1e-7 / 1e-9 / 1e-10, 5.9 / 6.8 / 8.2 / 8.4 s; eigenvalues equal CHOLMOD's to 1e-13
RTOL = 1e-9
#: LOBPCG iterations before giving up (k = 10 takes 41–57 on the bench_p2 meshes)
MAXITER = 500


def start_block(n: int, m: int, cplx: bool, seed: int) -> np.ndarray:
    """The fixed (n, m) LOBPCG start block: standard normal from ``seed``, plus i times one from
    ``seed + 1`` for a complex pencil."""
    X = np.random.default_rng(seed).standard_normal((n, m))
    if cplx:
        X = X + 1j * np.random.default_rng(seed + 1).standard_normal((n, m))
    return X


def p1_prolongation(tet_dofs: np.ndarray, psi: np.ndarray | None, n1: int) -> sp.csr_matrix:
    """P (n2 × n1), the P1 sections as P2 coefficient vectors (module doc).

    ``tet_dofs`` (m,10) are the P2 DOFs of each tet (fem.tet_dofs: the vertices, which are the
    P1 DOFs 0..n1-1, then ``n1 + edge id``); ``psi`` (m,10) the P2 transition values
    (Bundle.psi_p2 layout) or None for the trivial bundle."""
    tet_dofs = np.asarray(tet_dofs)
    m = tet_dofs.shape[0]
    n2 = int(tet_dofs.max()) + 1
    # one tet per edge DOF: its first occurrence in the (m,6) table
    flat = tet_dofs[:, 4:].ravel()
    edof, first = np.unique(flat, return_index=True)
    t, j = np.divmod(first, 6)
    ia, ib = LOCAL_EDGES[j, 0], LOCAL_EDGES[j, 1]
    va, vb = tet_dofs[t, ia], tet_dofs[t, ib]
    if psi is None:
        wa = wb = np.full(edof.size, 0.5)
    else:
        psi = np.asarray(psi)
        if psi.shape != (m, 10):
            raise ValueError(f"psi must have shape (n_tets, 10) = {(m, 10)}, got {psi.shape}")
        ce = np.conj(psi[t, 4 + j])
        wa, wb = 0.5 * ce * psi[t, ia], 0.5 * ce * psi[t, ib]
    rows = np.concatenate([np.arange(n1), edof, edof])
    cols = np.concatenate([np.arange(n1), va, vb])
    data = np.concatenate([np.ones(n1, dtype=np.result_type(wa, float)), wa, wb])
    return sp.csr_matrix((data, (rows, cols)), shape=(n2, n1))


class TwoLevelPreconditioner:
    """The symmetric V-cycle of the module doc for S (n2 × n2) and the prolongation P;
    ``apply(R)`` for a vector or an (n2, m) block, also as ``__call__``."""

    name = "lobpcg-p1"

    def __init__(self, S: sp.spmatrix, P: sp.spmatrix, nu: int = 2, coarse: str = "auto",
                 seed: int = 0) -> None:
        self.S = sp.csr_matrix(S)
        self.P = sp.csr_matrix(P)
        self.PH = self.P.conj().T.tocsr()
        self.nu = int(nu)
        d = self.S.diagonal().real
        if np.any(d <= 0):
            raise ValueError("A - σB must have a positive diagonal (σ below the spectrum)")
        self.dinv = 1.0 / d
        self.omega = 1.0 / self._lambda_max(seed)
        self.coarse = make_factorization(self.PH @ self.S @ self.P, coarse)

    def _lambda_max(self, seed: int, steps: int = 12) -> float:
        """λ_max(D⁻¹S) by power iteration from a fixed seed, times 1.1 (a safe upper bound
        in practice: ω λ_max stays < 2 and the cycle SPD)."""
        x = np.random.default_rng(seed).standard_normal(self.S.shape[0])
        lam = 1.0
        for _ in range(steps):
            y = self.dinv * (self.S @ x)
            lam = float(np.linalg.norm(y) / np.linalg.norm(x))
            x = y / np.linalg.norm(y)
        return 1.1 * lam

    def apply(self, R: np.ndarray) -> np.ndarray:
        R = np.asarray(R)
        vec = R.ndim == 1
        R2 = R.reshape(R.shape[0], -1)
        w = (self.omega * self.dinv)[:, None]
        X = w * R2
        for _ in range(self.nu - 1):
            X += w * (R2 - self.S @ X)
        X += self.P @ self.coarse.solve(self.PH @ (R2 - self.S @ X))
        for _ in range(self.nu):
            X += w * (R2 - self.S @ X)
        return X.ravel() if vec else X

    __call__ = apply


def lobpcg_two_level(A: sp.spmatrix, B: sp.spmatrix, k: int, sigma: float,
                     prec: TwoLevelPreconditioner, seed: int, rtol: float | None = None,
                     maxiter: int | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """The k lowest eigenpairs (λ, B-orthonormal X) of A x = λ B x by LOBPCG on
    S = A − σB with ``prec``; returns (λ, X, iterations). k is the block size."""
    from scipy.sparse.linalg import LinearOperator, lobpcg

    rtol = RTOL if rtol is None else rtol
    maxiter = MAXITER if maxiter is None else maxiter
    S = prec.S
    n = S.shape[0]
    cplx = np.iscomplexobj(S.data) or np.iscomplexobj(B.data) or np.iscomplexobj(prec.P.data)
    X = start_block(n, k, cplx, seed)
    dt = np.complex128 if cplx else np.float64
    M = LinearOperator((n, n), matvec=prec.apply, matmat=prec.apply, dtype=dt)
    # scipy's tolerance is absolute on ‖S x − μ B x‖ (x B-normalized, ‖Bx‖ ~ √diag B): scale
    # it by the lowest μ ~ -σ/0.01·… (default_shift) so ``rtol`` is relative; checked below
    scale = 100.0 * abs(sigma) * np.sqrt(np.median(np.abs(B.diagonal())))
    vals, vecs, hist = lobpcg(S, X, B=B, M=M, largest=False, tol=rtol * scale,
                              maxiter=maxiter, retResidualNormsHistory=True)
    vals = np.asarray(vals).real + sigma
    rel = relative_residuals(A, B, vecs, vals, sigma)  # |λ| + |σ| = |μ| (σ < 0 < λ)
    if not np.all(rel <= 10 * rtol):  # a round-off floor: accept up to √rtol with a warning
        msg = (f"lobpcg-p1 did not converge in {maxiter} iterations (largest relative "
               f"residual {rel.max():.1e} > {10 * rtol:.0e})")
        if not np.all(rel <= np.sqrt(rtol)):
            raise NoConvergence(msg + "; use $solver cvxopt-cholmod",
                                {"iterations": len(hist)}, field="solver", value="lobpcg-p1")
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    return vals, vecs, len(hist)
