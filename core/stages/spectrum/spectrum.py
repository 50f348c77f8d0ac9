"""Lowest eigenpairs of the bundle Laplacian A f = λ B f (paper §7, stage 4).

Shift-invert on the pencil (A, B) with a shift σ < 0 *below* the spectrum, so ``A - σB`` is
positive definite even when A is singular (trivial bundle, Neumann boundary, closed manifold):
σ = -0.01·s with s a cheap estimate of the lowest eigenvalue scale,
``s = median(diag A / diag B) / n^(2/3)`` (DESIGN §4). The eigensolver is the block
Krylov–Schur of :mod:`.blockeig`: a block method finds every copy of a repeated eigenvalue
(single-vector Lanczos finds copies only by round-off, so their number depended on the BLAS
thread count), works on complex Hermitian pencils (U(1) bundles) directly, and completes the
cluster of the k-th eigenvalue. Pencils of at most ``DENSE_MAX`` DOFs are solved densely.

The linear solver decides the speed; it sits behind one small interface
(:mod:`.factorizations`); 'lobpcg-amg' (pyamg) is a low-memory alternative, and for P2
'lobpcg-p1' (:mod:`.twolevel`: LOBPCG with the P1 space as exact coarse space, its factor
~1/8 the size) is low-memory and faster than the P2 factor at small k; 'auto' takes it for
P2 pencils of more than ``P2_TWO_LEVEL_MIN`` DOFs and k ≤ ``P2_TWO_LEVEL_MAX_K``.

Deterministic: fixed seeds, eigenvalues ascending, eigenvectors B-orthonormal with a fixed
phase (the entry of largest modulus is real positive); real pencils give real vectors.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ...errors import InputError
from ...mesh.tetmesh import TetMesh
from ...progress import Progress
from .blockeig import NoConvergence
from .borth import fix_phase
from .factorizations import (
    FACTORIZATIONS,
    make_factorization,
    resolve_solver,
    single_blas_thread,
)
from .fem import assemble, psi_array
from .twolevel import TwoLevelPreconditioner, lobpcg_two_level, p1_prolongation, start_block

__all__ = ["SpectralProblem", "Spectrum", "compute_spectrum", "default_shift",
           "lowest_eigenpairs", "max_eigenpairs"]

_SEED = 20240917


# ---------------------------------------------------------------------- eigensolver
def default_shift(A: sp.spmatrix, B: sp.spmatrix) -> float:
    """σ = -0.01·s, s = median(diag A / diag B) / n^(2/3) ~ the lowest nonzero eigenvalue."""
    dA = np.abs(A.diagonal())
    dB = np.abs(B.diagonal())
    ok = dB > 0
    s = float(np.median(dA[ok] / dB[ok])) / max(A.shape[0], 1) ** (2.0 / 3.0)
    return -0.01 * (s if s > 0 else 1.0)


#: pencils up to this size are solved densely (all eigenpairs, exact)
DENSE_MAX = 600
#: the iterative solvers (LOBPCG: no complete-cluster guarantee, SpectralProblem pads)
LOBPCG_SOLVERS = ("lobpcg-amg", "lobpcg-p1")
#: 'auto' solves P2 pencils above this many DOFs with 'lobpcg-p1': the crossover measured by
#: benchmarks/bench_p2.py (k = 10, one thread): 36k DOFs 3.4 s vs 2.8 s for the P2 CHOLMOD
#: factor, 69k 6.3 vs 7.9 s, 118k 11.7 vs 27 s, 275k 38 vs 116 s (peak 1.5 vs 6.2 GB)
P2_TWO_LEVEL_MIN = 50_000
#: ... and only up to this k (the default --k): at 69k DOFs k = 16 took 311 LOBPCG iterations,
#: 34 s against 9.7 s for the factor, k = 50 143 s against 16 s (LOBPCG's iteration count and
#: its dense Rayleigh–Ritz on 3(k + pad) columns both grow with k)
P2_TWO_LEVEL_MAX_K = 10
#: eigenvalues within CLUSTER_RTOL·(|λ| + |σ|) are copies of one eigenvalue
CLUSTER_RTOL = 1e-8


@dataclass
class Timer:
    factor: float = 0.0
    solve: float = 0.0
    n_solves: int = 0


def _block_solve(A, B, k, sigma, fact, timer, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """Block shift-invert Krylov–Schur (:mod:`.blockeig`): every copy of each eigenvalue, the
    k-th eigenvalue's cluster completed (k' ≥ k pairs); ``progress(share)`` after its steps.
    The start block is the factorization's ``block`` (4 for CHOLMOD, whose block solve costs
    per column less than half a single solve from three columns on)."""
    from .blockeig import block_shift_invert

    def solve(X):
        t = time.perf_counter()
        out = fact.solve(X)
        timer.solve += time.perf_counter() - t
        return out

    vals, vecs, stats = block_shift_invert(A, B, k, solve, sigma, seed=_SEED,
                                           block=fact.block,
                                           rtol_cluster=CLUSTER_RTOL, progress=progress)
    timer.n_solves += int(stats.get("columns", 0))
    return vals, vecs


def _lobpcg_amg(A, B, k, sigma, timer) -> tuple[np.ndarray, np.ndarray]:
    """LOBPCG preconditioned by smoothed-aggregation AMG of A - σB (pyamg)."""
    import pyamg
    from scipy.sparse.linalg import lobpcg

    t = time.perf_counter()
    S = (A - sigma * B).tocsr()
    ml = pyamg.smoothed_aggregation_solver(S)
    prec = ml.aspreconditioner(cycle="V")
    timer.factor = time.perf_counter() - t
    n = A.shape[0]
    m = min(k + max(4, k // 2), n - 1)
    X = start_block(n, m, np.iscomplexobj(A.data), _SEED)
    t = time.perf_counter()
    vals, vecs = lobpcg(S, X, B=B, M=prec, largest=False, tol=1e-8, maxiter=400)
    timer.solve = time.perf_counter() - t
    return vals[:k] + sigma, vecs[:, :k]


def _check_pencil(A: sp.spmatrix, B: sp.spmatrix, solver: str) -> tuple:
    A = sp.csr_matrix(A)
    B = sp.csr_matrix(B)
    if A.shape != B.shape or A.shape[0] != A.shape[1]:
        raise ValueError(f"A and B must be square of the same shape, got {A.shape}, {B.shape}")
    if solver not in LOBPCG_SOLVERS and resolve_solver(solver) not in FACTORIZATIONS:
        raise ValueError(f"unknown solver {solver!r}; use auto, lobpcg-amg, lobpcg-p1 or one "
                         f"of {', '.join(FACTORIZATIONS)}")
    return A, B


def max_eigenpairs(n: int) -> int:
    """How many eigenpairs a pencil of n DOFs gives: all of them densely (n ≤ DENSE_MAX),
    else n - 2 (a shift-invert Krylov basis needs room beyond the wanted pairs)."""
    return n if n <= DENSE_MAX else n - 2


def checked_k(k: int, n: int, order: int) -> int:
    """:func:`max_eigenpairs` of n DOFs, after checking that 1 ≤ k ≤ it (one-line error)."""
    kmax = max_eigenpairs(n)
    if not 1 <= k <= kmax:
        raise InputError(f"k = {k} eigenpairs asked for, but this mesh gives at most {kmax} "
                         f"({n} degrees of freedom at order {order}): lower $k",
                         field="k", value=int(k), limit=kmax)
    return kmax


def cluster_end(vals: np.ndarray, k: int, sigma: float) -> int:
    """Index one past the last copy of vals[k-1] in the ascending vals (len(vals) if the
    cluster may go on): copies lie within CLUSTER_RTOL·(|λ| + |σ|)."""
    tol = CLUSTER_RTOL * (abs(float(vals[k - 1])) + abs(sigma))
    j = k
    while j < len(vals) and vals[j] - vals[k - 1] <= tol:
        j += 1
    return j


def _pairs(A, B, k: int, sigma: float, solver: str, fact, timer: Timer, progress=None
           ) -> tuple[np.ndarray, np.ndarray]:
    """k eigenpairs of a checked pencil, ascending, B-normalized with a fixed phase;
    ``progress(share)``: the block solver's converged share (the dense and LOBPCG paths
    report none)."""
    n = A.shape[0]
    cplx = np.iscomplexobj(A.data) or np.iscomplexobj(B.data)
    if n <= DENSE_MAX:  # tiny meshes: every eigenpair of the dense pencil (LAPACK)
        from scipy.linalg import eigh

        vals, vecs = eigh(A.toarray(), B.toarray())
    elif solver == "lobpcg-amg":
        vals, vecs = _lobpcg_amg(A, B, k, sigma, timer)
    elif solver == "lobpcg-p1":
        with single_blas_thread():
            t = time.perf_counter()
            vals, vecs, its = lobpcg_two_level(A, B, k, sigma, fact, seed=_SEED)
            timer.solve += time.perf_counter() - t
            timer.n_solves += its
    else:
        if cplx:
            A, B = A.astype(np.complex128), B.astype(np.complex128)
        with single_blas_thread():
            vals, vecs = _block_solve(A, B, k, sigma, fact, timer, progress)
    order = np.argsort(vals, kind="stable")
    vals, vecs = np.asarray(vals[order]).real, vecs[:, order]
    norms = np.sqrt(np.einsum("ij,ij->j", vecs.conj(), B @ vecs).real)
    vecs = fix_phase(vecs / norms[None, :])  # ties go to the first entry (phase_pivots)
    if not cplx:
        vecs = vecs.real
    return vals, vecs


def _setup(S: sp.spmatrix, solver: str, prolongation: sp.spmatrix | None):
    """What the solver needs of S = A − σB: the two-level preconditioner ('lobpcg-p1', on the
    coarse space ``prolongation``) or a factorization."""
    if solver == "lobpcg-p1":
        return TwoLevelPreconditioner(S, prolongation, seed=_SEED)
    return make_factorization(S, solver)


def lowest_eigenpairs(A: sp.spmatrix, B: sp.spmatrix, k: int = 10, shift: float | None = None,
                      solver: str = "auto", _timer: Timer | None = None,
                      prolongation: sp.spmatrix | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The k smallest eigenvalues λ of A f = λ B f (A Hermitian ≥ 0, B Hermitian > 0) and
    B-orthonormal eigenvectors (n,k), ascending; real arrays for a real pencil. Exactly k
    pairs (:class:`SpectralProblem` returns the k-th eigenvalue's cluster complete).

    ``shift`` σ < 0 (default :func:`default_shift`); ``solver``: 'auto', a name in
    :data:`FACTORIZATIONS`, 'lobpcg-amg' (needs pyamg) or 'lobpcg-p1' (needs
    ``prolongation``, the coarse space: :func:`.twolevel.p1_prolongation` for P2).
    """
    A, B = _check_pencil(A, B, solver)
    if solver == "lobpcg-p1" and prolongation is None:
        raise ValueError("solver 'lobpcg-p1' needs the prolongation from the P1 space "
                         "(twolevel.p1_prolongation); SpectralProblem builds it for P2")
    n = A.shape[0]
    if not 1 <= k <= max_eigenpairs(n):
        raise ValueError(f"k must be in [1, {max_eigenpairs(n)}] for {n} DOFs, got {k}")
    sigma = default_shift(A, B) if shift is None else float(shift)
    timer = _timer if _timer is not None else Timer()
    fact = None
    if n > DENSE_MAX and solver != "lobpcg-amg":
        t = time.perf_counter()
        fact = _setup(A - sigma * B, solver, prolongation)
        timer.factor = time.perf_counter() - t
    vals, vecs = _pairs(A, B, k, sigma, solver, fact, timer)
    return vals[:k], vecs[:, :k]


@dataclass
class Spectrum:
    """The lowest eigenpairs of one pencil: :meth:`SpectralProblem.lowest`."""

    eigenvalues: np.ndarray  #: (k',) ascending, k' ≥ k: every copy of the k-th eigenvalue
    eigenvectors: np.ndarray  #: (n_dofs, k') B-orthonormal
    order: int
    dofs: int
    seconds: float
    solver: str
    timings: dict = field(default_factory=dict)  #: assembly / factorization / eigensolve [s]
    shift: float = 0.0


class SpectralProblem:
    """The assembled bundle Laplacian (A, B) of one mesh, bundle and order, with its shift and
    factorization of A − σB kept, so a larger k or another eigenvector does not refactor.

    :meth:`lowest` returns the lowest k eigenpairs *and every further copy of the k-th
    eigenvalue* (a cluster of relative width ``CLUSTER_RTOL``). The block eigensolver returns
    complete clusters; the dense path has all pairs; for LOBPCG more pairs are asked for until
    the last cluster is followed by a larger eigenvalue.

    ``solver='lobpcg-p1'`` at order 1 is the factorization path ('auto': the P1 coarse space
    is the whole space); 'auto' at order 2 above ``P2_TWO_LEVEL_MIN`` DOFs is 'lobpcg-p1'
    for k ≤ ``P2_TWO_LEVEL_MAX_K``, the factorization for larger k.
    """

    def __init__(self, mesh: TetMesh, psi=None, order: int = 1, solver: str = "auto",
                 shift: float | None = None) -> None:
        t0 = time.perf_counter()
        self.asm = assemble(mesh, psi=psi, order=order)
        self.order = int(order)
        self.A, self.B = _check_pencil(self.asm.A, self.asm.B, solver)
        if solver == "lobpcg-p1" and self.order == 1:
            solver = "auto"
        #: 'auto' on a large P2 pencil: lobpcg-p1 for k ≤ P2_TWO_LEVEL_MAX_K (chosen per call)
        self._auto_p2 = solver == "auto" and self.order == 2 and self.dofs > P2_TWO_LEVEL_MIN
        self.solver = "lobpcg-p1" if self._auto_p2 else solver
        self._psi = psi
        self._n_vertices = mesh.n_vertices
        self.sigma = default_shift(self.A, self.B) if shift is None else float(shift)
        self.timer = Timer()
        self.assembly_seconds = time.perf_counter() - t0
        #: the setup of each solver used (a factorization or the two-level preconditioner)
        self._setups: dict = {}
        self._vals: np.ndarray | None = None
        self._vecs: np.ndarray | None = None
        self._last_complete = False

    @property
    def dofs(self) -> int:
        return int(self.A.shape[0])

    @property
    def _fact(self):
        """The current solver's setup (None before it is needed)."""
        return self._setups.get(self.solver)

    def _factorization(self):
        if self._fact is None and self.dofs > DENSE_MAX and self.solver != "lobpcg-amg":
            t = time.perf_counter()
            P = None
            if self.solver == "lobpcg-p1":
                dofs = self.asm.tet_dofs
                P = p1_prolongation(dofs, psi_array(self._psi, 2, dofs.shape[0]),
                                    self._n_vertices)
            self._setups[self.solver] = _setup(self.A - self.sigma * self.B, self.solver, P)
            self.timer.factor = time.perf_counter() - t
        return self._fact

    def _cluster_end(self, vals: np.ndarray, k: int) -> int:
        return cluster_end(vals, k, self.sigma)

    def lowest(self, k: int, cancel=None, progress: Progress | None = None) -> Spectrum:
        """The lowest k eigenpairs, the k-th eigenvalue's cluster complete. ``progress``
        receives ``("spectrum", share)`` while the block eigensolver runs: the share of the k'
        wanted pairs that has converged (:func:`.blockeig.converged_share`), increasing, in
        (0, 1); the factorization before it has no fraction (nothing is reported then)."""
        from ...progress import Cancelled

        n, kmax = self.dofs, checked_k(k, self.dofs, self.order)
        t0 = time.perf_counter()
        while True:
            vals = self._vals
            if vals is not None and len(vals) >= k:
                end = self._cluster_end(vals, k)
                if end < len(vals) or self._last_complete or len(vals) >= kmax:
                    break
            if cancel is not None and cancel():
                raise Cancelled("cancelled")
            if self._auto_p2:  # pairs found by either solver stay valid; each keeps its setup
                self.solver = "lobpcg-p1" if k <= P2_TWO_LEVEL_MAX_K else "auto"
            have = 0 if vals is None else len(vals)
            pad = max(4, k // 2) if self.solver in LOBPCG_SOLVERS else 0
            want = min(kmax, max(k + pad, 2 * have if pad else k))
            fact = self._factorization()
            report = None if progress is None else (lambda f: progress("spectrum", f))
            try:
                self._vals, self._vecs = _pairs(self.A, self.B, want, self.sigma, self.solver,
                                                fact, self.timer, report)
            except NoConvergence:  # LOBPCG stalled (a block end splitting a tight cluster)
                if not (self._auto_p2 and self.solver == "lobpcg-p1"):
                    raise
                self._auto_p2, self.solver = False, "auto"
                continue  # 'auto' falls back to the factorization
            #: the block solver completes the last cluster it returns; dense returns all pairs
            self._last_complete = self.solver not in LOBPCG_SOLVERS
        return Spectrum(eigenvalues=vals[:end], eigenvectors=self._vecs[:, :end],
                        order=self.order, dofs=n, seconds=time.perf_counter() - t0,
                        solver=resolve_solver(self.solver) if n > DENSE_MAX else "dense",
                        timings={"assembly": self.assembly_seconds,
                                 "factorization": self.timer.factor,
                                 "solves": self.timer.solve, "n_solves": self.timer.n_solves},
                        shift=self.sigma)


def compute_spectrum(mesh: TetMesh, psi=None, order: int = 1, k: int = 10,
                     solver: str = "auto", shift: float | None = None,
                     progress: Progress | None = None) -> Spectrum:
    """Assemble (fem.assemble) and return the lowest k eigenpairs of the bundle Laplacian
    (every copy of the k-th eigenvalue included; at most :func:`max_eigenpairs`);
    ``progress`` as in :meth:`SpectralProblem.lowest`."""
    prob = SpectralProblem(mesh, psi, order=order, solver=solver, shift=shift)
    return prob.lowest(min(int(k), max_eigenpairs(prob.dofs)), progress=progress)
