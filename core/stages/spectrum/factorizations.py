"""Sparse Hermitian positive definite factorizations for the shift-invert eigensolve.

One small interface, :class:`Factorization` (``factor(M)`` in the constructor, ``solve(b)`` for
a vector or an (n, m) block), chosen by name in :data:`FACTORIZATIONS`. ``solver="auto"``:
supernodal CHOLMOD from the cvxopt wheel (every platform the extension ships), else scipy SuperLU
on a nested-dissection pre-ordering (``superlu-nd``, scipy only). Measured in
benchmarks/bench_spectrum.py; DESIGN §4 has the table.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

__all__ = ["FACTORIZATIONS", "Factorization", "available_solvers", "make_factorization",
           "resolve_solver", "single_blas_thread"]


class Factorization:
    """Factor a sparse Hermitian positive definite matrix once; ``solve(b)`` many times.

    ``block``: the number of right-hand sides one ``solve`` of a block handles best (the block
    size the eigensolver starts with)."""

    name = "base"
    block = 2

    def __init__(self, M: sp.spmatrix) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def solve(self, b: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class SuperLUFactorization(Factorization):
    """scipy SuperLU. ``symmetric``: symmetric mode (ordering of A+Aᵀ, diagonal pivots), which
    is valid for positive definite matrices and halves the fill of the unsymmetric default.
    ``perm``: optional symmetric pre-permutation ('nd', :func:`nested_dissection`) applied
    before a NATURAL ordering."""

    def __init__(self, M: sp.spmatrix, permc_spec: str = "MMD_AT_PLUS_A",
                 symmetric: bool = True, perm: str | None = None) -> None:
        self.name = f"superlu-{permc_spec.lower()}" + ("-sym" if symmetric else "")
        M = sp.csc_matrix(M)
        self.p = None
        if perm is not None:
            if perm == "nd":
                self.p = nested_dissection(M)
            else:
                raise ValueError(f"unknown pre-permutation {perm!r}")
            M = M[self.p][:, self.p].tocsc()
            permc_spec = "NATURAL"
            self.name = f"superlu-{perm}"
        kw: dict = {"permc_spec": permc_spec}
        if symmetric:
            kw.update(diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self.lu = splu(M, **kw)
        self.nnz = int(self.lu.L.nnz + self.lu.U.nnz)

    def solve(self, b: np.ndarray) -> np.ndarray:
        if self.p is None:
            return self.lu.solve(b)
        y = self.lu.solve(b[self.p])
        x = np.empty_like(y)
        x[self.p] = y
        return x


class CvxoptCholmodFactorization(Factorization):
    """Supernodal CHOLMOD (L Lᴴ, AMD ordering, bundled OpenBLAS) from the cvxopt wheel, which
    exists for windows-x64, macos-arm64 and linux-x64. Real symmetric or complex Hermitian.

    A block of right-hand sides goes through ``cholmod.spsolve`` (the block as a sparse
    matrix): CHOLMOD's ``cholmod_spsolve`` solves it four columns at a time with the
    supernodal BLAS-3 kernels (dtrsm/dgemm), one pass over L per four columns, while
    ``cholmod.solve`` loops over the columns of a dense block (one pass over L each).
    Measured at 38,658 DOFs (nnz L = 20.8M, one BLAS thread): 37 ms for one column either way,
    55–68 ms for four columns through ``spsolve`` against 150 ms through ``solve`` (and two
    columns cost as two single ones through either, hence ``block`` = 4)."""

    name = "cvxopt-cholmod"
    block = 4

    def __init__(self, M: sp.spmatrix) -> None:
        import cvxopt
        import cvxopt.cholmod

        self._cvx, self._chol = cvxopt, cvxopt.cholmod
        L = sp.tril(sp.csr_matrix(M)).tocoo()
        self.cplx = np.iscomplexobj(L.data)
        vals = L.data.astype(np.complex128 if self.cplx else np.float64)
        Ac = cvxopt.spmatrix(cvxopt.matrix(vals), cvxopt.matrix(L.row.astype(np.int64)),
                             cvxopt.matrix(L.col.astype(np.int64)), L.shape)
        self.F = cvxopt.cholmod.symbolic(Ac, uplo="L")
        cvxopt.cholmod.numeric(Ac, self.F)

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b)
        dt = np.complex128 if (self.cplx or np.iscomplexobj(b)) else np.float64
        if dt == np.complex128 and not self.cplx:  # real factor, complex rhs: one block
            m = b.reshape(b.shape[0], -1).shape[1]
            y = self.solve(np.hstack([b.real.reshape(-1, m), b.imag.reshape(-1, m)]))
            return (y[:, :m] + 1j * y[:, m:]).reshape(b.shape)
        B = np.asfortranarray(b.reshape(b.shape[0], -1), dtype=dt)
        if B.shape[1] < 3:  # one or two columns: the dense solve is as fast, no conversion
            X = self._cvx.matrix(B)
            self._chol.solve(self.F, X)
            return np.array(X).reshape(b.shape)
        X = self._chol.spsolve(self.F, self._cvx.sparse(self._cvx.matrix(B)))
        return np.array(self._cvx.matrix(X)).reshape(b.shape)


def nested_dissection(M: sp.spmatrix, leaf: int = 128) -> np.ndarray:
    """A fill-reducing symmetric ordering by recursive level-set bisection (George–Liu).

    Each part is split by the median breadth-first level from a pseudo-peripheral node: that
    level set is the separator (numbered last), the nearer and farther nodes are recursed on.
    Parts of at most ``leaf`` nodes are numbered as they are. Returns perm with
    ``M[perm][:, perm]`` the reordered matrix. Loops over parts, never over single nodes."""
    from scipy.sparse.csgraph import dijkstra

    G = sp.csr_matrix(M, copy=True)
    G.data = np.ones_like(G.data, dtype=np.float64)
    n = G.shape[0]
    out = np.empty(n, dtype=np.int64)
    stack = [(np.arange(n), 0)]  # (node ids, first output slot)
    while stack:
        idx, pos = stack.pop()
        if idx.size <= leaf:
            out[pos:pos + idx.size] = idx
            continue
        sub = G[idx][:, idx]
        d = dijkstra(sub, unweighted=True, indices=0)
        reach = np.isfinite(d)
        if not reach.all():  # several components: recurse on the first and the rest
            a, b = idx[reach], idx[~reach]
            stack += [(a, pos), (b, pos + a.size)]
            continue
        far = int(np.argmax(d))
        d = dijkstra(sub, unweighted=True, indices=far)
        level = int(np.median(d))
        left, sep, right = idx[d < level], idx[d == level], idx[d > level]
        if left.size == 0 or right.size == 0:
            out[pos:pos + idx.size] = idx
            continue
        out[pos + left.size + right.size:pos + idx.size] = sep
        stack += [(left, pos), (right, pos + left.size)]
    return out


FACTORIZATIONS: dict[str, Callable[[sp.spmatrix], Factorization]] = {
    "superlu-nd": lambda M: SuperLUFactorization(M, perm="nd"),
    "cvxopt-cholmod": lambda M: CvxoptCholmodFactorization(M),
}

#: scipy-only default (measured, benchmarks/bench_spectrum.py: 236k-tet box, factor 4.4 s vs
#: 9.3 s for MMD_AT_PLUS_A and ~20 s for the COLAMD default); cvxopt-cholmod wins when present
DEFAULT_FACTORIZATION = "superlu-nd"


def _has_cvxopt() -> bool:
    try:
        import cvxopt.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_solver(name: str = "auto") -> str:
    """'auto' → 'cvxopt-cholmod' when cvxopt imports, else the scipy-only default."""
    if name != "auto":
        return name
    return "cvxopt-cholmod" if _has_cvxopt() else DEFAULT_FACTORIZATION


def make_factorization(M: sp.spmatrix, name: str = "auto") -> Factorization:
    """Factor ``M`` with the named solver ('auto': see :func:`resolve_solver`)."""
    name = resolve_solver(name)
    if name not in FACTORIZATIONS:
        raise ValueError(f"unknown solver {name!r}; choose one of {sorted(FACTORIZATIONS)}")
    return FACTORIZATIONS[name](M)


def available_solvers() -> list[str]:
    """Solver names usable here (factorizations that import, 'lobpcg-p1' (P2; any
    factorization factors its coarse P1 pencil), plus 'lobpcg-amg' with pyamg)."""
    out = [n for n in FACTORIZATIONS if n != "cvxopt-cholmod"]
    if _has_cvxopt():
        out.append("cvxopt-cholmod")
    out.append("lobpcg-p1")
    try:
        import pyamg  # noqa: F401

        out.append("lobpcg-amg")
    except ImportError:
        pass
    return out



def single_blas_thread() -> contextlib.AbstractContextManager:
    """Limit every loaded BLAS (numpy's, scipy's, cvxopt's OpenBLAS) to one thread.

    The shift-invert iteration is ~80 triangular solves with a few right-hand sides: BLAS
    threads only add synchronisation, and competing pools made the eigensolve 3-4x slower on
    2 cores (benchmarks/bench_pipeline.py: 1.16 s with one thread, 4.18 s with two, 143k-tet
    trefoil complement). Uses threadpoolctl when installed, else does nothing."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a pinned dependency
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


