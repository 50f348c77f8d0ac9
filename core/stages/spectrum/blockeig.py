r"""Lowest eigenpairs of A x = λ B x by block shift-invert Krylov–Schur, with complete clusters.

Setting. A is Hermitian ≥ 0 and B Hermitian > 0 (sparse, n x n, real symmetric or complex
Hermitian); σ is a real shift below the spectrum, so M = A − σB > 0. The caller factors M and
passes ``solve(X) = M⁻¹ X`` for an (n, m) block (real or complex). Nothing here imports the rest
of the package; the factorization (CHOLMOD, SuperLU, ...) belongs to the caller.

Operator. S = M⁻¹B is self-adjoint and positive definite in the B inner product
⟨x, y⟩_B = xᴴ B y, since ⟨Sx, y⟩_B = xᴴ B M⁻¹ B y = ⟨x, Sy⟩_B. S x = θ x ⇔ A x = λ B x with
θ = 1/(λ − σ): the lowest λ are the largest θ, and θ_i/θ_j = (λ_j − σ)/(λ_i − σ) separates
them well. A complex Hermitian pencil is iterated in complex arithmetic directly (no real
2n x 2n form, hence no doubled eigenvalues and no recovery step); a real pencil stays real.

Iteration (block Krylov–Schur: Stewart 2001; Zhou & Saad 2008 for blocks). We keep a
B-orthonormal basis V_a (applied: S V_a is known) and a pending block V_n with the relation

    S V_a = V_a T + V_n G,        T = V_aᴴ B S V_a  (Hermitian),  V_n ⊥_B V_a.

One step solves W = solve(B V_n) = S V_n (one block solve of p columns), orthogonalises W
against [V_a, V_n] by classical Gram–Schmidt twice in the B inner product (full
reorthogonalisation; the coefficients are the new column block of T), B-orthonormalises the
remainder by SVQB (rank-revealing; directions already in span V are dropped and replaced by
fresh random ones) and makes it the new pending block (its R factor is the new G). Ritz pairs:
T = U Θ Uᴴ, y_i = V_a u_i, λ̃_i = σ + 1/θ_i. The relation gives every residual without a solve:
S y − θ y = V_n G u, hence

    A y − λ̃ B y = −(λ̃ − σ)·M·V_n·(G u).

Convergence measure (the norm, stated): ρ_i = ‖A x_i − λ_i B x_i‖₂ / ((|λ_i| + |σ|)·‖B x_i‖₂),
Euclidean norms of the residual and of B x_i, relative to |λ_i − σ| (for λ ≈ 0, the constant
section, relative to |σ|). The iteration stops on the relation's estimate; then the returned
pairs are checked explicitly (``stats['residual']`` = max ρ_i ≤ ``tol``). Below ~ε·cond(A − σB)
the explicit residual cannot follow the estimate (round-off in the solves): if two more steps
do not halve it, the pairs are returned with a RuntimeWarning when ρ ≤ √tol, else
:class:`NoConvergence` is raised (also when the estimates stagnate for 20 steps). For the
default shift of spectrum.py (σ = −0.01·λ_1-scale) the floor is ~1e-11 on the meshes tested.
``stats['residual_si']`` is the shift-invert (ARPACK-style) measure max ‖S x − θ x‖_B / θ.
The pencil is Hermitian, so eigenvalue errors are quadratic in the residual: eigenvalues are
accurate far beyond ``tol`` and agree between BLAS thread counts to ~1e-14.

Thick restart. When the basis reaches its cap, keep the q largest-θ Ritz vectors:
V_a ← V_a U_q, T ← Θ_q, G ← G U_q. The relation holds exactly for the kept vectors and V_n stays
the next block, so no solve is lost. A restart never cuts between nearly equal Ritz values.
Ritz extraction is for S (T) during the iteration, because only eigenvectors of T keep the
Krylov–Schur relation through a restart; at the end one Rayleigh–Ritz step with A on the
converged target space, H = Xᴴ A X, Xᴴ B X, gives the eigenvalues as A-Rayleigh quotients and
exactly B-orthonormal vectors.

Why a block finds every copy, and what happens when a multiplicity exceeds it. Let E_λ be an
eigenspace and P_λ the B-orthogonal projector onto it. P_λ commutes with S and S = θ I on E_λ,
so P_λ K_d(S, X₀) = span P_λ X₀: a Krylov space of a p-column random start contains exactly
min(p, mult λ) directions of E_λ, however long it runs (single-vector Lanczos, p = 1, sees one
copy and relies on round-off for the others: that is the ARPACK bug). Restarts only take
subspaces, and random directions added later (SVQB refills, growth) enlarge this to
min(r, mult λ), r = the number of random directions introduced so far. Hence, in exact
arithmetic with a generic start: a cluster found with c < r copies is complete (mult = c);
a cluster with c ≥ r copies is *saturated* and may lack copies. Then r is raised to c + 2 by
injecting fresh random directions, B-orthogonal to everything, into the pending block (the
block grows and stays grown), and the iteration goes on. A missing copy is then the dominant
direction of S on the complement; its start component is ~1/√n and its θ exceeds the rest by
the relative gap γ = θ_λ/θ_next − 1, so by the Chebyshev bound it dominates after d steps with
T_d(1 + 2γ) ≥ 100·√n; we accept no result earlier than d steps after an injection. Saturation
is tested early (pairs with ρ ≤ 1e-4, values equal to 1e-6, where copies already agree to ~ρ²)
and finally with ``rtol_cluster``. Round-off may supply extra copies, as in ARPACK, but is never
relied on.

Clusters at the boundary and near-clusters. k' ≥ k: if the k-th eigenvalue's cluster (values
equal to ``rtol_cluster``·(|λ| + |σ|)) continues past k, all its copies are returned. When the
Ritz values just past λ_{k'} are nearly equal to it (no usable gap) the wanted invariant subspace
converges at the rate of that tiny gap and stalls; so the *target* set that must converge is
extended from k' up to the first usable gap (θ_w < 0.99 θ_{w−1}), restarts keep it, and the
basis cap grows with it (4·(target + block)). Only the k' lowest pairs are returned.

Deterministic output: a fixed-seed start block, ascending eigenvalues, inside each group of
copies (values equal to min(rtol_cluster, tol/10) relative: exactly degenerate eigenvalues agree
to ~1e-14) the basis that diagonalises X_cᴴ diag(d) X_c for a fixed seeded vector d, so the
basis of a degenerate eigenspace depends only on the eigenspace, not on round-off; then the
entry of largest modulus of each vector made real positive. (Ties in that modulus, common on
symmetric meshes, can still flip a sign between runs that differ in round-off.)

Cost. Every step is one block solve of the pending block (p columns) plus O(n·m·p) dense work
for the reorthogonalisation (m = basis size). The default start block is 2: the cheapest when
a block costs as much per column as single solves, and the growth rule above handles
multiplicities. The spectrum stage passes the factorization's own ``block`` instead: CHOLMOD
(core/stages/spectrum/factorizations.py) solves four columns per pass over L, so a block of 4 costs
about 1.6 single solves, and it takes fewer steps *and* less time than a block of 2 at every k
measured
(benchmarks/bench_eigensolve.py: 26 steps instead of 38 at k = 10, 60 instead of 101 at k = 50,
~200k tets); blocks of 3 or 8 take longer. At k = 50 the CGS2 reorthogonalisation against the
basis (four passes over an n x m array per step, m ≲ 240) costs about as much as the solves.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ...errors import Phrased
from .borth import (
    canonical_clusters,
    cluster_ranges,
    emerge_steps,
    extend_cluster,
    fix_phase,
    herm,
    orth,
    random_block,
    rayleigh_ritz,
    relative_residuals,
)

__all__ = ["NoConvergence", "block_shift_invert", "converged_share", "relative_residuals"]

_EPS = float(np.finfo(np.float64).eps)

#: Tunables (module level for experiments, not API). Chosen on the Poincaré sphere, flat
#: 3-torus and trefoil complement pencils, P1 and P2, real and complex.
_OPTS = {
    "block": 2,            # default start block size
    "gap": 0.01,           # relative θ-gap that ends the target set (a "usable gap")
    "near": 1e-3,          # a restart never cuts between Ritz values this close (relative θ)
    "drop": 1e-12,         # remainder / pre-projection norm below which a column is in span V
    "early_rho": 1e-4,     # pairs this converged are grouped early ...
    "early_rtol": 1e-6,    # ... with this relative tolerance, to detect saturated clusters
    "grow_add": 2,         # a saturated cluster of c copies raises the random directions to c+2
    "dim_factor": 4,       # basis cap: dim_factor·(target + block), at least dim_min
    "dim_min": 40,
}


class NoConvergence(Phrased, RuntimeError):
    """``max_restarts`` thick restarts were not enough; ``stats`` says how far it got (the
    message may name a setting as ``$field``, :mod:`...errors`)."""

    def __init__(self, msg: str, stats: dict, **data: Any) -> None:
        super().__init__(msg, **data)
        self.stats = stats


# ---------------------------------------------------------------------- the solver
def block_shift_invert(A, B, k: int, solve: Callable[[np.ndarray], np.ndarray], sigma: float,
                       *, block: int | None = None, tol: float = 1e-10,
                       max_restarts: int = 50, seed: int = 20240917,
                       rtol_cluster: float = 1e-8, max_dim: int | None = None,
                       verbose: bool = False, progress: Callable[[float], None] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, dict]:
    """The lowest eigenpairs of A x = λ B x with every copy of each returned eigenvalue.

    A: Hermitian ≥ 0, B: Hermitian > 0 (sparse or dense, n x n; real symmetric or complex
    Hermitian). ``solve(X)`` returns (A − σB)⁻¹ X for an (n, m) block X of the pencil's dtype
    (real or complex); ``sigma`` < λ_min (real). ``k`` ≥ 1 wanted pairs, k < n.

    Returns ``(lam, X, stats)``:

    * ``lam`` (k',) real, ascending; k' ≥ k: when the k-th eigenvalue's cluster (values within
      ``rtol_cluster``·(|λ| + |σ|)) continues past k, every copy of it is returned;
    * ``X`` (n, k') B-orthonormal eigenvectors (Xᴴ B X = I), real for a real pencil, complex
      for a complex one; each column's entry of largest modulus is real positive; inside a
      cluster the basis is the fixed rotation described in the module docstring;
    * ``stats``: ``block_solves`` (calls of ``solve``), ``columns`` (columns solved in all),
      ``restarts``, ``seconds``, ``injections`` (block growths), ``block`` (final block size),
      ``random_directions``, ``max_dim`` (basis cap), ``steps``, ``k_returned`` = k',
      ``residual`` = max ρ_i of the returned pairs (the norm: module docstring),
      ``residual_si``, ``converged`` (False: returned at the round-off floor, with a
      warning), ``dense`` (True: solved by LAPACK, ``solve`` unused).

    ``block``: start block size (default 2; it grows when a cluster saturates it). ``tol``:
    bound on every returned ρ_i. ``max_dim``: cap on the basis size (default 4·(target +
    block), at least 40; never below target + 3·block). ``seed``: the start block and every
    injected direction. ``verbose``: one line per step on stdout. ``progress``: called
    after a step with the share of the work done, :func:`converged_share` of the k' wanted
    pairs (converged pairs count 1 each, the others by how far their residual has come on a
    log scale), only when it grew, and always in (0, 1). When the
    wanted set would need a basis of more than half the space (n < 8·(target + block)) the
    pencil is solved densely by LAPACK instead (``stats['dense']``). Raises ValueError on bad
    input, :class:`NoConvergence` after ``max_restarts`` restarts or when the residuals stall
    above √tol. Memory: two (n, basis cap) arrays of the pencil's dtype (V and B V).
    """
    t_start = time.perf_counter()
    if sp.issparse(A):
        A = sp.csr_matrix(A)
    else:
        A = np.asarray(A)
    if sp.issparse(B):
        B = sp.csr_matrix(B)
    else:
        B = np.asarray(B)
    n = A.shape[0]
    if A.ndim != 2 or A.shape != (n, n) or B.shape != (n, n):
        raise ValueError(f"A and B must be square of the same shape, got {A.shape}, {B.shape}")
    k = int(k)
    if not 1 <= k < n:
        raise ValueError(f"k = {k} eigenpairs of an n = {n} pencil: need 1 <= k < n (for "
                         "k >= n, or small n, use scipy.linalg.eigh on the dense pencil)")
    sigma = float(sigma)
    if not math.isfinite(sigma):
        raise ValueError(f"sigma must be finite, got {sigma}")
    if not tol > 0:
        raise ValueError(f"tol must be positive, got {tol}")
    p = int(_OPTS["block"] if block is None else block)
    if p < 1:
        raise ValueError(f"block must be >= 1, got {block}")
    data = [M.data if sp.issparse(M) else M for M in (A, B)]
    cplx = bool(np.iscomplexobj(data[0]) or np.iscomplexobj(data[1]))
    dtype = np.complex128 if cplx else np.float64
    scale = abs(sigma)
    stats = {"block_solves": 0, "columns": 0, "restarts": 0, "injections": 0, "steps": 0,
             "dense": False}

    def too_big(w: int) -> bool:  # the basis would span more than half the space
        return 2 * _OPTS["dim_factor"] * (w + p) > n

    if too_big(k):
        return _dense(A, B, k, sigma, rtol_cluster, seed, cplx, stats, t_start)

    rng = np.random.default_rng(seed)

    def auto_dim(w: int) -> int:
        if max_dim is not None:
            return max(int(max_dim), w + 3 * p)
        return max(_OPTS["dim_factor"] * (w + p), int(_OPTS["dim_min"]))

    m_max = min(auto_dim(k), n)
    cap = m_max + 2 * p + 8
    V = np.zeros((n, cap), dtype=dtype, order="F")
    BV = np.zeros((n, cap), dtype=dtype, order="F")
    T = np.zeros((cap, cap), dtype=dtype)

    def ensure(size: int) -> None:
        nonlocal V, BV, T, cap
        if size <= cap:
            return
        new = max(size, cap + cap // 2)
        V2 = np.zeros((n, new), dtype=dtype, order="F")
        BV2 = np.zeros((n, new), dtype=dtype, order="F")
        T2 = np.zeros((new, new), dtype=dtype)
        V2[:, :cap], BV2[:, :cap], T2[:cap, :cap] = V, BV, T
        V, BV, T, cap = V2, BV2, T2, new

    Q, BQ = random_block(rng, n, p, dtype, V[:, :0], BV[:, :0], B)
    r_rank = Q.shape[1]  # random directions introduced so far (start, refills, growth)
    na, pn = 0, Q.shape[1]  # V[:, :na] applied (S V known), V[:, na:na+pn] pending
    V[:, :pn], BV[:, :pn] = Q, BQ

    steps = last_inject = d_after = 0
    best_explicit, stalls, floor_hit = np.inf, 0, False
    stag_key, stag_best, stag_step = None, np.inf, 0
    bx, bx_step = None, 0
    reported = 0.0  # the largest share passed to progress
    while True:
        # ---------------------------------------- expand: S applied to the pending block
        m = na + pn
        W = np.asarray(solve(BV[:, na:m]))
        if W.size != n * pn:
            raise ValueError(f"solve returned shape {W.shape} for a block of shape {(n, pn)}")
        W = W.reshape(n, pn)
        if W.dtype != dtype:
            W = W.astype(dtype)
        stats["block_solves"] += 1
        stats["columns"] += pn
        steps += 1
        Q, BQ, C, R = orth(W, V[:, :m], BV[:, :m], B, ref=np.linalg.norm(W, axis=0),
                            drop=_OPTS["drop"])
        if Q.shape[1] < p:  # rank-deficient remainder: refill with random directions
            Z, BZ = random_block(rng, n, p - Q.shape[1], dtype, np.hstack([V[:, :m], Q]),
                                  np.hstack([BV[:, :m], BQ]), B)
            r_rank += Z.shape[1]
            R = np.vstack([R, np.zeros((Z.shape[1], pn), dtype=R.dtype)])
            Q, BQ = np.hstack([Q, Z]), np.hstack([BQ, BZ])
        pnew = Q.shape[1]
        ensure(m + pnew + p + 4)
        T[:m, na:m] = C
        T[m:m + pnew, :] = 0
        T[m:m + pnew, na:m] = R
        V[:, m:m + pnew], BV[:, m:m + pnew] = Q, BQ
        na, pn = m, pnew

        # ---------------------------------------- Ritz pairs of S on span V[:, :na]
        theta, U = np.linalg.eigh(herm(T[:na, :na]))
        # descending; a positive-stride copy, else every product with U (restarts, ‖B y‖, the
        # final Ritz vectors) leaves BLAS for numpy's loop: 6x slower at n = 40k
        theta, U = theta[::-1], np.ascontiguousarray(U[:, ::-1])
        lim = max(0, na - pn)  # Ritz values trusted for decisions
        lam = np.full(na, np.inf)
        pos = theta > 0
        lam[pos] = sigma + 1.0 / theta[pos]
        kk = extend_cluster(lam, k, lim, rtol_cluster, scale)
        w = kk  # target: extend to a usable gap
        while w < min(lim, 2 * kk + p) and theta[w] >= (1 - _OPTS["gap"]) * theta[w - 1]:
            w += 1
        if too_big(w):
            return _dense(A, B, k, sigma, rtol_cluster, seed, cplx, stats, t_start)
        m_max = min(max(m_max, auto_dim(w)), n)
        if w < lim:
            # residuals from the relation. Shift-invert measure, free: ‖S y − θ y‖_B / θ =
            # ‖G u‖/θ; near convergence the stated one, A y − λ B y = −(λ − σ)(A − σB) V_n G u
            G = T[na:na + pn, :na] @ U[:, :w]
            rho_si = np.linalg.norm(G, axis=0) / theta[:w]
            rho = np.full(w, np.inf)
            if rho_si.max() <= 100 * tol:
                MVn = A @ V[:, na:na + pn] - sigma * BV[:, na:na + pn]
                res = np.linalg.norm(MVn @ G, axis=0) * np.abs(lam[:w] - sigma)
                if bx is None or bx.size != w or steps - bx_step >= 8:  # ‖B y‖ varies slowly
                    bx, bx_step = np.linalg.norm(BV[:, :na] @ U[:, :w], axis=0), steps
                rho = res / ((np.abs(lam[:w]) + scale) * bx)
            if verbose:
                print(f"step {steps:3d} basis {na:4d} block {pn:2d} k' {kk} target {w} "
                      f"max rho_si {rho_si.max():.1e} rho {rho.max():.1e} random {r_rank}")
            # completeness: a cluster with as many copies as random directions may lack some
            sat = None
            unsettled = np.flatnonzero(rho_si > _OPTS["early_rho"])
            ns = int(unsettled[0]) if unsettled.size else w
            for i, j in cluster_ranges(lam[:ns], _OPTS["early_rtol"], scale):
                if j - i >= r_rank:
                    sat = (j - i, i)
            converged = bool((rho <= tol).all())
            if progress is not None:
                share = converged_share(np.where(np.isfinite(rho), rho, rho_si)[:kk], tol)
                if share > reported:
                    reported = share
                    progress(share)
            # stagnation guard: no halving of the worst residual in 20 steps although the
            # target and the block stayed the same
            worst = float(rho.max() if np.isfinite(rho).all() else rho_si.max())
            if (kk, w, r_rank) != stag_key or worst < 0.5 * stag_best:
                stag_key, stag_best, stag_step = (kk, w, r_rank), worst, steps
            elif steps - stag_step >= 20 and not converged:  # (converged: only waiting)
                stats.update(seconds=time.perf_counter() - t_start, steps=steps)
                raise NoConvergence(f"residuals stagnate at {worst:.1e} after {steps} "
                                    "steps (round-off: A − σB too ill-conditioned?)", stats)
            if sat is None and converged:
                for i, j in cluster_ranges(lam[:kk], rtol_cluster, scale):
                    if j - i >= r_rank:
                        sat = (j - i, i)
            if sat is not None:  # grow: fresh random directions into the pending block
                c, i = sat
                add = max(c + int(_OPTS["grow_add"]) - r_rank, 1)
                Z, BZ = random_block(rng, n, add, dtype, V[:, :na + pn], BV[:, :na + pn], B)
                ensure(na + pn + Z.shape[1] + p + 4)
                V[:, na + pn:na + pn + Z.shape[1]] = Z
                BV[:, na + pn:na + pn + Z.shape[1]] = BZ
                T[na + pn:na + pn + Z.shape[1], :] = 0
                pn += Z.shape[1]
                p += Z.shape[1]
                r_rank += Z.shape[1]
                stats["injections"] += 1
                last_inject = steps
                d_after = emerge_steps(theta[i] / theta[w] - 1.0, n)
                m_max = min(max(m_max, auto_dim(w)), n)
                if verbose:
                    print(f"    cluster of {c} at {lam[i]:.10g} saturates the random "
                          f"directions: +{Z.shape[1]}, >= {d_after} more steps")
            elif converged and steps - last_inject >= d_after:
                lam_f, X, rho_f = rayleigh_ritz(
                    A, B, V[:, :na] @ U[:, :w], sigma=sigma,
                    kk_of=lambda x: extend_cluster(x, k, x.size, rtol_cluster, scale))
                kk = lam_f.size
                if rho_f.max() <= tol:
                    break
                # the explicit residual is above tol although the relation says converged:
                # round-off (the shift-invert floor ~ eps·cond(A − σB)). Iterate on; once two
                # more checks bring no halving, that is the floor: return with a warning.
                if rho_f.max() < 0.5 * best_explicit:
                    best_explicit, stalls = float(rho_f.max()), 0
                else:
                    stalls += 1
                if stalls >= 2:
                    if rho_f.max() > math.sqrt(tol):
                        stats.update(seconds=time.perf_counter() - t_start, steps=steps)
                        raise NoConvergence(f"relative residual stuck at {rho_f.max():.1e} "
                                            "(round-off: A − σB too ill-conditioned?)", stats)
                    floor_hit = True
                    break
                if verbose:
                    print(f"    explicit residual {rho_f.max():.1e} > tol: iterate on")
        # ---------------------------------------- thick restart (Krylov–Schur)
        if na + pn + p > m_max:
            if stats["restarts"] >= max_restarts:
                stats.update(seconds=time.perf_counter() - t_start, steps=steps)
                raise NoConvergence(f"no convergence after {max_restarts} restarts "
                                    f"({stats['columns']} solved columns)", stats)
            stats["restarts"] += 1
            q = _restart_size(theta, w, na, pn, p, m_max)
            m_max = min(max(m_max, q + pn + 2 * p), n)
            Uq = U[:, :q]
            Gq = T[na:na + pn, :na] @ Uq
            Vn, BVn = V[:, na:na + pn].copy(), BV[:, na:na + pn].copy()
            V[:, :q] = V[:, :na] @ Uq
            BV[:, :q] = BV[:, :na] @ Uq
            V[:, q:q + pn], BV[:, q:q + pn] = Vn, BVn
            T[:, :] = 0
            T[:q, :q] = np.diag(theta[:q])
            T[q:q + pn, :q] = Gq
            na = q
            bx = None

    if floor_hit:
        warnings.warn(f"block_shift_invert: relative residual {rho_f.max():.1e} > tol = {tol:g}"
                      " is the round-off floor of this pencil and shift (eps·cond(A − σB)); "
                      "eigenvalues are still accurate to about its square", RuntimeWarning,
                      stacklevel=2)
    X = fix_phase(canonical_clusters(X, lam_f, min(rtol_cluster, tol / 10), scale, seed))
    if not cplx:
        X = np.ascontiguousarray(X.real)
    rho_f = relative_residuals(A, B, X, lam_f, sigma)  # of the vectors returned
    stats.update(seconds=time.perf_counter() - t_start, block=p, max_dim=m_max, steps=steps,
                 random_directions=r_rank, residual=float(rho_f.max()),
                 residual_si=float(rho_si[:kk].max()),
                 k_returned=int(kk), converged=not floor_hit)
    return lam_f, X, stats


def converged_share(rho: np.ndarray, tol: float) -> float:
    """The share of the wanted pairs that has converged, for progress reports: the mean over
    them of min(1, log ρ_i / log tol) (0 while ρ_i ≥ 1, 1 once ρ_i ≤ tol), below 1 (at most
    0.99) because the final Rayleigh–Ritz step and checks remain."""
    if rho.size == 0 or not 0.0 < tol < 1.0:
        return 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.log(np.maximum(rho, 1e-300)) / math.log(tol)
    return min(float(np.clip(np.nan_to_num(c, nan=0.0), 0.0, 1.0).mean()), 0.99)


def _restart_size(theta: np.ndarray, w: int, na: int, pn: int, p: int, m_max: int) -> int:
    """How many Ritz vectors a thick restart keeps: the target w plus half the free room
    (at least one block), moved down, else up, so as not to cut between nearly equal θ."""
    def near(j: int) -> bool:
        return j < na and theta[j] >= (1 - _OPTS["near"]) * theta[j - 1]

    q = min(w + max(p, (m_max - pn - w) // 2), max(w, min(m_max - pn - p, na)))
    q0 = q
    while q > w and near(q):
        q -= 1
    if near(q):
        q = q0
        while near(q):
            q += 1
    return q


def _dense(A, B, k, sigma, rtol, seed, cplx, stats, t_start):
    """Small pencils: LAPACK on the dense matrices, same output conventions."""
    Ad = A.toarray() if sp.issparse(A) else np.array(A)
    Bd = B.toarray() if sp.issparse(B) else np.array(B)
    lam, X = sla.eigh(herm(Ad), herm(Bd))
    kk = extend_cluster(lam, k, lam.size, rtol, abs(sigma))
    lam, X = lam[:kk], X[:, :kk]
    X = fix_phase(canonical_clusters(X, lam, min(rtol, 1e-11), abs(sigma), seed))
    if not cplx:
        X = np.ascontiguousarray(X.real)
    rho = relative_residuals(A, B, X, lam, sigma)
    stats.update(seconds=time.perf_counter() - t_start, block=0, max_dim=0,
                 random_directions=0, residual=float(rho.max()), k_returned=int(kk),
                 dense=True)
    return lam, X, stats
