"""The bundle Laplacian's lowest eigenpairs on PETSc/SLEPc under MPI (``--solver slepc``).

Same pencil as :mod:`..stages.spectrum.fem` (paper §7: ``A[σ,μ] += conj(ψ_τσ) ψ_τμ K^τ_σμ``,
likewise B) and the same answer contract as
:class:`..stages.spectrum.spectrum.SpectralProblem`: the lowest k eigenpairs ascending,
B-orthonormal, fixed phase, every copy of the k-th eigenvalue included.

Distribution. Every rank holds the mesh and ψ (computed by the same deterministic code) and the
partition of :func:`.partition.partition` (a Morton curve). It computes, with
:func:`..stages.spectrum.fem.element_matrices`, the element matrices of the tets that touch its DOFs
(its own and a layer of ghosts), keeps its own rows and hands them summed as CSR to MPI AIJ
matrices (``createAIJ(csr=...)``: exact preallocation, no entry crosses ranks).

Complex ψ (a U(1) character): PETSc here is real, so the Hermitian pencil A = A_r + i A_i enters
in its real form ``[[A_r, −A_i], [A_i, A_r]]`` (DOF j → rows 2j, 2j+1), which has every
eigenvalue twice; the gathered vectors z = u + i v span the complex eigenspaces, and one complex
Rayleigh–Ritz step (with A x and B x gathered) returns each eigenvalue once.

Solvers. ``slepc``: Krylov–Schur on the shift-invert operator (A − σB)⁻¹B, σ the shift of
:func:`..stages.spectrum.spectrum.default_shift`, MUMPS Cholesky of A − σB. ``slepc-iterative``:
LOBPCG (a block method, block = all wanted pairs) preconditioned by GAMG on A − σB: no factor, least
memory. Repeated eigenvalues: single-vector Krylov–Schur may miss a copy, so after the solve it
is run again on the B-complement of the found vectors (SLEPc's deflation space) from a fresh
start; an eigenvalue there at or below the k-th cluster is a missing copy and is added, until
none is. Eigenvectors are gathered on every rank (each rank then runs the same surface code;
only rank 0 prints or writes, core/app/cli.py).
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from ..errors import SolverError
from ..mesh.tetmesh import TetMesh
from ..stages.spectrum.borth import fix_phase
from ..stages.spectrum.fem import element_matrices, psi_array, tet_dofs
from ..stages.spectrum.spectrum import (
    CLUSTER_RTOL,
    Spectrum,
    Timer,
    checked_k,
    cluster_end,
    max_eigenpairs,
)
from .partition import partition
from .petsc_env import import_slepc

__all__ = ["SLEPC_SOLVERS", "SlepcProblem"]

#: ``--solver`` names of this backend
SLEPC_SOLVERS = ("slepc", "slepc-iterative")
_SEED = 20240917
_TOL = {"slepc": 1e-10, "slepc-iterative": 1e-9}
#: tolerance of the completeness check (it only decides whether a copy is missing)
_CHECK_TOL = 1e-6


def _real_form(E: np.ndarray) -> np.ndarray:
    """(m,p,p) complex element matrices → (m,2p,2p) real: entry (2a+s, 2b+t) of
    [[Re, −Im], [Im, Re]] for z = u + i v stored as (u_b, v_b) at (2b, 2b+1)."""
    m, p, _ = E.shape
    R = np.empty((m, p, 2, p, 2))
    R[:, :, 0, :, 0] = E.real
    R[:, :, 0, :, 1] = -E.imag
    R[:, :, 1, :, 0] = E.imag
    R[:, :, 1, :, 1] = E.real
    return R.reshape(m, 2 * p, 2 * p)


class SlepcProblem:
    """The distributed pencil of one mesh, bundle and order; :meth:`lowest` as in
    :class:`..stages.spectrum.spectrum.SpectralProblem` (collective: every rank calls it alike)."""

    def __init__(self, mesh: TetMesh, psi=None, order: int = 1, solver: str = "slepc",
                 shift: float | None = None) -> None:
        if solver not in SLEPC_SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; this backend has {SLEPC_SOLVERS}")
        PETSc, self._SLEPc = import_slepc()
        self._PETSc = PETSc
        t0 = time.perf_counter()
        comm = PETSc.COMM_WORLD
        rank, size = comm.getRank(), comm.getSize()
        self.order, self.solver = int(order), solver
        dofs, n = tet_dofs(mesh, self.order)
        ps = psi_array(psi, self.order, mesh.n_tets)
        self.cplx = ps is not None and np.iscomplexobj(ps)
        self.n = int(n)
        part = partition(mesh.corners.mean(axis=1), dofs, self.n, size)
        self._perm = part.perm
        sel = part.touching(dofs, rank)
        view = SimpleNamespace(corners=mesh.corners[sel], metric=mesh.metric, n_tets=len(sel))
        K, M = element_matrices(view, self.order)
        loc = part.perm_inv[dofs[sel]]
        if ps is not None:
            w = np.conj(ps[sel])[:, :, None] * ps[sel][:, None, :]
            K, M = K * w, M * w
        self._w = 2 if self.cplx else 1
        if self.cplx:
            K, M = _real_form(K), _real_form(M)
            loc = (2 * loc[:, :, None] + np.arange(2)).reshape(len(sel), -1)
        lo, hi = (self._w * int(part.dof_start[r]) for r in (rank, rank + 1))
        N = self._w * self.n
        p = loc.shape[1]
        rows = np.repeat(loc, p, axis=1).ravel()
        cols = np.tile(loc, (1, p)).ravel()
        mine = (rows >= lo) & (rows < hi)  # owned rows only: ghosts' rows are another rank's
        rows, cols = rows[mine] - lo, cols[mine]
        self.A, self.B = (self._mat(hi - lo, N, rows, cols, E.ravel()[mine]) for E in (K, M))
        del K, M, rows, cols
        self.range = (lo, hi)
        dA = self._gather(self.A.getDiagonal())
        dB = self._gather(self.B.getDiagonal())
        ok = dB > 0
        s = float(np.median(np.abs(dA[ok]) / np.abs(dB[ok]))) / max(self.n, 1) ** (2.0 / 3.0)
        self.sigma = -0.01 * (s if s > 0 else 1.0) if shift is None else float(shift)
        self.timer = Timer()
        self.assembly_seconds = time.perf_counter() - t0
        self._eps = None
        self._starts = 0
        self._factored = False
        self._vals: np.ndarray | None = None
        self._vecs: np.ndarray | None = None

    # ------------------------------------------------------------------ PETSc helpers
    def _mat(self, nloc: int, N: int, rows, cols, vals):
        """MPI AIJ matrix from this rank's owned rows (local row, global col, value; summed)."""
        import scipy.sparse as sp

        PETSc = self._PETSc
        it = PETSc.IntType
        C = sp.csr_matrix((vals, (rows, cols)), shape=(nloc, N))
        C.sum_duplicates()
        C.sort_indices()
        A = PETSc.Mat().createAIJ(size=((nloc, N), (nloc, N)),
                                  csr=(C.indptr.astype(it), C.indices.astype(it), C.data),
                                  comm=PETSc.COMM_WORLD)
        A.assemble()
        A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        return A

    def _gather(self, v) -> np.ndarray:
        """The whole distributed Vec v on every rank (new DOF order)."""
        PETSc = self._PETSc
        sc, out = PETSc.Scatter.toAll(v)
        sc.scatter(v, out, addv=PETSc.InsertMode.INSERT_VALUES,
                   mode=PETSc.ScatterMode.FORWARD)
        arr = out.getArray().copy()
        sc.destroy()
        out.destroy()
        return arr

    @property
    def dofs(self) -> int:
        return self.n

    # ------------------------------------------------------------------ eigensolve
    def _setup(self):
        if self._eps is not None:
            return self._eps
        PETSc, SLEPc = self._PETSc, self._SLEPc
        t = time.perf_counter()
        eps = SLEPc.EPS().create(comm=PETSc.COMM_WORLD)
        eps.setOperators(self.A, self.B)
        eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
        st = eps.getST()
        ksp = st.getKSP()
        pc = ksp.getPC()
        if self.solver == "slepc":
            eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
            eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_REAL)
            eps.setTarget(self.sigma)
            st.setType(SLEPc.ST.Type.SINVERT)
            st.setMatStructure(PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            ksp.setType(PETSc.KSP.Type.PREONLY)
            pc.setType(PETSc.PC.Type.CHOLESKY)
            pc.setFactorSolverType("mumps")
        else:
            eps.setType(SLEPc.EPS.Type.LOBPCG)
            eps.setWhichEigenpairs(SLEPc.EPS.Which.SMALLEST_REAL)
            eps.setTarget(self.sigma)
            st.setType(SLEPc.ST.Type.PRECOND)
            st.setShift(self.sigma)
            ksp.setType(PETSc.KSP.Type.PREONLY)
            pc.setType(PETSc.PC.Type.GAMG)
        #: Krylov–Schur: ‖r‖ relative to |θ| of the shift-invert operator; LOBPCG: relative to
        #: ‖A‖ + |λ|‖B‖ (relative to |λ| would never converge for the constant section, λ = 0)
        eps.setConvergenceTest(SLEPc.EPS.Conv.REL if self.solver == "slepc"
                               else SLEPc.EPS.Conv.NORM)
        self._eps = eps
        self.timer.factor += time.perf_counter() - t
        return eps

    def _random_start(self, count: int) -> list:
        """``count`` random Vecs from a fixed seed over the global vector (rank-count-free)."""
        self._starts += 1  # a fresh start each solve (a deflated one must not reuse the first)
        rng = np.random.default_rng(_SEED + self._starts)
        lo, hi = self.range
        out = []
        for _ in range(count):
            v = self.A.createVecRight()
            v.setArray(rng.standard_normal(self._w * self.n)[lo:hi])
            out.append(v)
        return out

    def _solve(self, nev: int, deflate: list | None = None, tol: float | None = None
               ) -> tuple[np.ndarray, list]:
        """nev eigenpairs (ascending eigenvalues, distributed Vecs); on the B-complement of
        ``deflate`` when given."""
        eps = self._setup()
        eps.setTolerances(tol or _TOL[self.solver], 2000)
        ncv = min(self._w * self.n - len(deflate or []), max(2 * nev, nev + 16))
        if self.solver == "slepc-iterative":  # a block method: every copy up to the block
            eps.setLOBPCGBlockSize(nev)
            eps.setDimensions(nev, 3 * nev)  # LOBPCG's basis [X, R, P]
        else:
            eps.setDimensions(nev, ncv)
        eps.setDeflationSpace(deflate or [])
        eps.setInitialSpace(self._random_start(1 if self.solver == "slepc" else nev))
        t = time.perf_counter()
        try:
            if not self._factored:  # the ST's KSP factors A - σB (MUMPS) or builds GAMG here
                eps.setUp()
                eps.getST().getKSP().setUp()
                self._factored = True
                self.timer.factor += time.perf_counter() - t
                t = time.perf_counter()
            eps.solve()
        except self._PETSc.Error as exc:
            other = "slepc-iterative" if self.solver == "slepc" else "slepc"
            raise SolverError(f"the {self.solver} eigensolve failed (PETSc error {exc.ierr}, "
                              f"see PETSc's message above): try $solver {other}",
                              field="solver", value=self.solver, allowed=[other]) from exc
        self.timer.solve += time.perf_counter() - t
        self.timer.n_solves += int(eps.getIterationNumber())
        nconv = eps.getConverged()
        if nconv < nev:
            reason = eps.getConvergedReason()
            raise SolverError(f"SLEPc found {nconv} of {nev} eigenpairs (reason {reason}): "
                              "raise the mesh quality or use $solver slepc",
                              field="solver", value=self.solver, allowed=["slepc"])
        vals, vecs = [], []
        for i in range(nconv):
            v = self.A.createVecRight()
            vals.append(eps.getEigenpair(i, v).real)
            vecs.append(v)
        order = np.argsort(vals, kind="stable")
        return np.asarray(vals)[order], [vecs[i] for i in order]

    def _cluster_end(self, vals: np.ndarray, k: int) -> int:
        return cluster_end(vals, k, self.sigma)

    def _complete(self, k: int) -> tuple[np.ndarray, list]:
        """≥ k pairs (real-form count) whose clusters up to the k-th are complete."""
        kmax = max_eigenpairs(self._w * self.n)
        want = min(kmax, k + max(4, k // 2))
        while True:
            vals, vecs = self._solve(want)
            if self._cluster_end(vals, k) < len(vals) or len(vals) >= kmax:
                break
            want = min(kmax, 2 * want)
        while self.solver == "slepc" and len(vals) < kmax:  # copies Krylov–Schur missed
            nev = min(self._w, kmax - len(vals))
            top = vals[self._cluster_end(vals, k) - 1]
            slack = 1e-4 * (abs(float(top)) + abs(self.sigma))
            extra, _ = self._solve(nev, deflate=vecs, tol=_CHECK_TOL)  # cheap look first
            if not (extra <= top + slack).any():
                break
            extra, more = self._solve(nev, deflate=vecs)
            miss = extra <= top + CLUSTER_RTOL * (abs(float(top)) + abs(self.sigma))
            if not miss.any():
                break
            vals = np.concatenate([vals, extra[miss]])
            vecs = vecs + [v for v, m in zip(more, miss, strict=True) if m]
            order = np.argsort(vals, kind="stable")
            vals, vecs = vals[order], [vecs[i] for i in order]
        return vals, vecs

    def _pairs(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Gathered eigenpairs in the original DOF order, B-orthonormal, fixed phase."""
        vals, vecs = self._complete(self._w * k)
        X = np.stack([self._gather(v) for v in vecs], axis=1)
        BX = np.empty_like(X)
        AX = np.empty_like(X)
        tmp = self.A.createVecLeft()
        for j, v in enumerate(vecs):
            self.B.mult(v, tmp)
            BX[:, j] = self._gather(tmp)
            self.A.mult(v, tmp)
            AX[:, j] = self._gather(tmp)
        if self.cplx:  # complex Rayleigh–Ritz on span{u + i v}: each eigenvalue once
            Z, BZ, AZ = (Y[0::2] + 1j * Y[1::2] for Y in (X, BX, AX))
            gb = Z.conj().T @ BZ
            s, U = np.linalg.eigh((gb + gb.conj().T) / 2)
            keep = s > 1e-8 * s.max()
            W = U[:, keep] / np.sqrt(s[keep])
            H = W.conj().T @ (Z.conj().T @ AZ) @ W
            vals, V = np.linalg.eigh((H + H.conj().T) / 2)
            X = Z @ (W @ V)
            BX = BZ @ (W @ V)
        norms = np.sqrt(np.einsum("ij,ij->j", X.conj(), BX).real)
        X = X / norms[None, :]
        out = np.empty_like(X)
        out[self._perm] = X
        return np.asarray(vals), fix_phase(out)

    def lowest(self, k: int, cancel=None, progress=None) -> Spectrum:
        """The lowest k eigenpairs, the k-th eigenvalue's cluster complete (collective).
        ``progress`` is accepted for the serial interface; SLEPc's solve reports no fraction
        (the stage shows its elapsed seconds)."""
        kmax = checked_k(k, self.n, self.order)
        t0 = time.perf_counter()
        have = self._vals
        if have is None or len(have) < k or (self._cluster_end(have, k) >= len(have)
                                             and len(have) < kmax):
            self._vals, self._vecs = self._pairs(k)
        vals = self._vals
        end = self._cluster_end(vals, k) if len(vals) > k else len(vals)
        name = "slepc-mumps" if self.solver == "slepc" else "slepc-lobpcg-gamg"
        return Spectrum(eigenvalues=vals[:end], eigenvectors=self._vecs[:, :end],
                        order=self.order, dofs=self.n, seconds=time.perf_counter() - t0,
                        solver=f"{name} ({self._PETSc.COMM_WORLD.getSize()} ranks)",
                        timings={"assembly": self.assembly_seconds,
                                 "factorization": self.timer.factor,
                                 "solves": self.timer.solve, "n_solves": self.timer.n_solves},
                        shift=self.sigma)
