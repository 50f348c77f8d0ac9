"""Block shift-invert Krylov–Schur (core/blockeig.py) against independent references: dense
LAPACK (scipy.linalg.eigh), ARPACK with a large basis, and the analytic torus spectra.

The module is loaded from its file (the package is installed editable from another tree);
the pencils come from the package (manifolds, fem, bundle), the factorization from factorizations.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.sparse.linalg import LinearOperator, eigsh
from threadpoolctl import threadpool_limits

from flatbundle.core.manifolds.catalog import glued_domain, glued_manifold
from flatbundle.core.mesh import load_mesh
from flatbundle.core.stages.bundle.bundle import character_phase, make_bundle
from flatbundle.core.stages.spectrum import blockeig, factorizations, spectrum
from flatbundle.core.stages.spectrum.borth import phase_pivots
from flatbundle.core.stages.spectrum.fem import assemble
from flatbundle.core.stages.topology.homology import compute_topology
from flatbundle.core.stages.topology.naming import integer_dual_basis, integer_loop_holonomies

TOL = 1e-10
FIXTURES = Path(__file__).parent / "fixtures"
SOLVER = ("cvxopt-cholmod" if "cvxopt-cholmod" in factorizations.available_solvers()
          else "superlu-nd")


class Pencil:
    """A, B, the default shift and one factorization of A − σB (built once per pencil)."""

    def __init__(self, A, B, solver: str = SOLVER) -> None:
        self.A, self.B = A.tocsr(), B.tocsr()
        self.n = A.shape[0]
        self.sigma = spectrum.default_shift(A, B)
        self.fact = factorizations.make_factorization(A - self.sigma * B, solver)
        self._dense = None
        self._arpack: dict[int, np.ndarray] = {}

    def solve(self, k: int, threads: int = 1, **kw):
        with threadpool_limits(limits=threads, user_api="blas"):
            return blockeig.block_shift_invert(self.A, self.B, k, self.fact.solve, self.sigma,
                                               **kw)

    def dense(self, m: int = 40) -> np.ndarray:
        """Independent reference: the m lowest eigenvalues by LAPACK on the dense pencil."""
        if self._dense is None:
            with threadpool_limits(limits=1, user_api="blas"):  # 2 threads on a busy box: 8x
                self._dense = sla.eigh(self.A.toarray(), self.B.toarray(), eigvals_only=True,
                                       subset_by_index=[0, m - 1])
        return self._dense

    def arpack(self, k: int) -> np.ndarray:
        """Independent reference: ARPACK shift-invert, a large basis, machine precision."""
        if k in self._arpack:
            return self._arpack[k]
        op = LinearOperator(self.A.shape, matvec=lambda b: self.fact.solve(np.ravel(b)),
                            dtype=np.float64)
        v0 = np.random.default_rng(7).standard_normal(self.n)
        with threadpool_limits(limits=1, user_api="blas"):
            vals = eigsh(self.A, k=k, M=self.B, sigma=self.sigma, which="LM", OPinv=op,
                         v0=v0, ncv=3 * k, tol=0, return_eigenvectors=False)
        self._arpack[k] = np.sort(vals)
        return self._arpack[k]


def same(a: float, b: float, sigma: float, rtol: float = 1e-8) -> bool:
    return abs(a - b) <= rtol * (max(abs(a), abs(b)) + abs(sigma))


def complete_count(ref: np.ndarray, k: int, sigma: float) -> int:
    """k extended to the end of the k-th eigenvalue's cluster in the reference."""
    while same(ref[k - 1], ref[k], sigma):
        k += 1
    assert k < ref.size, "reference too short to see the end of the cluster"
    return k


def cluster_sizes(lam: np.ndarray, sigma: float) -> list[int]:
    out, i = [], 0
    while i < lam.size:
        j = i + 1
        while j < lam.size and same(lam[j - 1], lam[j], sigma):
            j += 1
        out.append(j - i)
        i = j
    return out


def close(a: np.ndarray, b: np.ndarray, sigma: float, rtol: float = 1e-10) -> bool:
    """Relative agreement. An eigenvalue near 0 (the constant section) is compared on the
    spectrum's scale, max(a tenth of the largest, 100·|σ| ≈ the lowest nonzero eigenvalue):
    LAPACK's own error there is ~1e-13 absolute."""
    scale = np.maximum(np.abs(b), max(0.1 * np.abs(b).max(), 100 * abs(sigma)))
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= rtol * scale))


def check_pairs(P: Pencil, lam: np.ndarray, X: np.ndarray, tol: float = TOL) -> None:
    """Residuals (recomputed here) and B-orthonormality of the returned pairs."""
    BX = P.B @ X
    R = P.A @ X - BX * lam[None, :]
    rho = np.linalg.norm(R, axis=0) / ((np.abs(lam) + abs(P.sigma)) * np.linalg.norm(BX, axis=0))
    assert rho.max() <= tol, rho.max()
    G = X.conj().T @ BX
    assert np.abs(G - np.eye(lam.size)).max() < 1e-12
    assert np.all(np.diff(lam) >= 0)


def check_against(P: Pencil, k: int, ref: np.ndarray, **kw):
    """Solve with 1 and 2 BLAS threads; compare with ``ref``; return the 1-thread result."""
    lam, X, st = P.solve(k, threads=1, **kw)
    kk = complete_count(ref, k, P.sigma)
    assert lam.size == kk == st["k_returned"], (lam.size, kk)
    assert close(lam, ref[:kk], P.sigma), np.abs(lam - ref[:kk]).max()
    assert cluster_sizes(lam, P.sigma) == cluster_sizes(ref[:kk], P.sigma)
    check_pairs(P, lam, X)
    lam2, X2, _ = P.solve(k, threads=2, **kw)
    assert close(lam2, lam, P.sigma), np.abs(lam2 - lam).max()
    check_pairs(P, lam2, X2)
    return lam, X, st


# ---------------------------------------------------------------------- pencils
@pytest.fixture(scope="module")
def poincare_p2():
    """Poincaré sphere, default mesh, P2 (5136 DOFs): 0, then 168 × 13 split into exactly
    degenerate sub-clusters 5, 1, 4, 3 (the mesh keeps part of the binary icosahedral
    symmetry), then 442 × ... (sizes from a dense eigh of this pencil, run once offline)."""
    asm = assemble(glued_manifold("poincare-sphere"), psi=None, order=2)
    return Pencil(asm.A, asm.B)


@pytest.fixture(scope="module")
def poincare_preview_p2():
    asm = assemble(glued_manifold("poincare-sphere", "preview"), psi=None, order=2)
    return Pencil(asm.A, asm.B)


@pytest.fixture(scope="module")
def torus_p2():
    """Flat 3-torus, side 1, default mesh (6 cells per axis), trivial bundle, P2."""
    asm = assemble(glued_manifold("torus3"), psi=None, order=2)
    return Pencil(asm.A, asm.B)


@pytest.fixture(scope="module")
def torus_p1():
    asm = assemble(glued_manifold("torus3", 10), psi=None, order=1)
    return Pencil(asm.A, asm.B)


THETA = np.array([0.3, 0.0, 0.0])


@pytest.fixture(scope="module")
def torus_u1_p2():
    """The U(1) bundle with holonomy exp(2πiθ_j) around axis loop j of the unit 3-torus:
    λ = 4π²|m + θ|², m ∈ Z³ (complex Hermitian pencil)."""
    dom = glued_domain("torus3", 5)
    mesh, topo = dom.mesh, compute_topology(dom.mesh)
    loops = [lp for lp, name in zip(dom.loops, dom.component_names, strict=True)
             if name in "xyz"]
    dual = integer_dual_basis(topo.integer_cocycles,
                              integer_loop_holonomies(mesh, topo.integer_cocycles, loops))
    bundle = make_bundle(mesh, character_phase(topo, THETA, free_cocycles=dual))
    asm = assemble(mesh, psi=bundle.psi(2), order=2)
    assert np.iscomplexobj(asm.A.data)
    return Pencil(asm.A, asm.B)


@pytest.fixture(scope="module")
def trefoil_p1():
    """The trefoil complement fixture (a generic mesh: simple eigenvalues)."""
    asm = assemble(load_mesh(FIXTURES / "trefoil.npz"), psi=None, order=1)
    return Pencil(asm.A, asm.B)


# ---------------------------------------------------------------------- tests
@pytest.mark.parametrize("k, sizes", [(7, [1, 5, 1]), (10, [1, 5, 1, 4]),
                                      (14, [1, 5, 1, 4, 3])])
def test_poincare_p2_complete_subclusters(poincare_p2, k, sizes):
    """The motivating case: ARPACK returns four or five copies of 168.127 depending on the
    BLAS thread count; here every copy of each sub-cluster, the same with 1 and 2 threads,
    and k = 10 is extended to 11 to complete the 4-fold 168.141."""
    P = poincare_p2
    ref = P.arpack(20)
    assert cluster_sizes(ref[:14], P.sigma) == [1, 5, 1, 4, 3]  # the reference is complete
    lam, _, st = check_against(P, k, ref)
    assert cluster_sizes(lam, P.sigma) == sizes
    assert abs(lam[0]) < 1e-9 and np.all(np.abs(lam[1:] - 168.14) < 0.05)
    assert st["columns"] >= st["block_solves"] >= 1 and st["seconds"] > 0


def test_poincare_preview_p2_against_dense(poincare_preview_p2):
    P = poincare_preview_p2
    ref = P.dense()
    assert cluster_sizes(ref[:14], P.sigma) == [1, 5, 1, 4, 3]
    for k in (6, 10, 16):
        check_against(P, k, ref)


def test_torus_p2_shells(torus_p2):
    """4π²|m|² with multiplicities 1, 6, 12, 8 (L = 1); the mesh splits 12 = 6 + 6 and
    8 = 6 + 2 into exactly degenerate discrete clusters, whose sizes must match dense eigh."""
    P = torus_p2
    ref = P.dense(60)
    lam, X, st = check_against(P, 27, ref)
    assert cluster_sizes(lam, P.sigma) == [1, 6, 6, 6, 6, 2]
    shells = np.rint(lam / (4 * np.pi**2)).astype(int)  # P2 error < 7 % on this mesh
    assert [int(np.sum(shells == s)) for s in range(4)] == [1, 6, 12, 8]
    assert np.all(np.abs(lam[1:] / (4 * np.pi**2 * shells[1:]) - 1) < 0.07)
    assert X.dtype == np.float64


def test_torus_p1_against_dense(torus_p1):
    P = torus_p1
    ref = P.dense()
    for k in (1, 7, 10):
        check_against(P, k, ref)


def test_cluster_completed_at_the_boundary(torus_p2):
    """k inside a 6-fold cluster returns the whole cluster (k' > k); k at a cluster's end
    returns exactly k."""
    P = torus_p2
    for k, kk in ((2, 7), (7, 7), (8, 13), (13, 13), (14, 19)):
        lam, _, st = P.solve(k)
        assert lam.size == st["k_returned"] == kk, (k, lam.size)
        assert not same(lam[-1], P.dense()[kk], P.sigma)  # the next one is really different


def test_multiplicity_larger_than_the_block(torus_p2):
    """A start block of 1 or 2 cannot hold a 6-fold eigenspace; the block grows (fresh
    random directions) until it exceeds the largest cluster, and every copy is found."""
    P = torus_p2
    ref = P.dense()
    for block in (1, 2, 3):
        lam, X, st = P.solve(10, block=block)
        assert st["injections"] >= 1 and st["random_directions"] >= 7
        assert close(lam, ref[:13], P.sigma)
        check_pairs(P, lam, X)


def test_complex_hermitian_pencil(torus_u1_p2):
    """U(1) bundle: solved in complex arithmetic (no 2n real form); complex eigenvectors;
    dense complex eigh; the analytic 4π²|m + θ|² ordering."""
    P = torus_u1_p2
    ref = P.dense()
    lam, X, st = check_against(P, 10, ref)
    assert X.dtype == np.complex128 and np.abs(X.imag).max() > 0.1
    m = np.array(list(itertools.product(range(-3, 4), repeat=3)), dtype=float)
    exact = np.sort(4 * np.pi**2 * ((m + THETA) ** 2).sum(1))[:lam.size]
    np.testing.assert_allclose(lam, exact, rtol=2.5e-2)  # P2 on 5 cells per axis
    assert cluster_sizes(lam, P.sigma)[:3] == [1, 1, 2]  # |m+θ|² = 0.09, 0.49, 1.09 (×4)
    # phase rule: the (first, up to round-off) entry of largest modulus is real positive
    piv = X[phase_pivots(X), np.arange(lam.size)]
    assert np.all(piv.real > 0) and np.abs(piv.imag).max() < 1e-14


def test_generic_mesh_simple_spectrum(trefoil_p1):
    """Trefoil complement: simple eigenvalues, the block stays at 2, fewer than 80 columns
    (reference: ARPACK, reliable for simple eigenvalues)."""
    P = trefoil_p1
    lam, X, st = check_against(P, 10, P.arpack(16))
    assert st["injections"] == 0 and st["block"] == 2 and st["columns"] < 80
    assert cluster_sizes(lam, P.sigma) == [1] * 10


def test_superlu_block_solves(poincare_preview_p2):
    """Another factorization behind ``solve``: SuperLU with 2-D right-hand sides."""
    P0 = poincare_preview_p2
    P = Pencil(P0.A, P0.B, solver="superlu-nd")
    lam, X, _ = P.solve(10)
    assert close(lam, P0.dense()[:11], P.sigma)
    check_pairs(P, lam, X)


def test_deterministic_phase_and_basis(torus_p2):
    P = torus_p2
    a = P.solve(13)
    b = P.solve(13)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    X = a[1]
    piv = X[phase_pivots(X), np.arange(X.shape[1])]
    assert np.all(piv > 0)
    # the basis of a degenerate cluster does not depend on round-off (2 threads): the same
    # eigenspace gives the same rotated basis up to the eigenvector accuracy
    lam2, X2, _ = P.solve(13, threads=2)
    assert np.abs(np.abs(X2.T @ (P.B @ X)) - np.eye(13)).max() < 1e-6


def test_errors_and_small_pencils(torus_p1):
    P = torus_p1
    for k in (0, P.n, P.n + 1):
        with pytest.raises(ValueError, match="1 <= k < n"):
            P.solve(k)
    with pytest.raises(ValueError, match="tol"):
        P.solve(3, tol=0.0)
    with pytest.raises(ValueError, match="square"):
        blockeig.block_shift_invert(P.A, P.B[:10, :10], 3, P.fact.solve, P.sigma)
    # most of the space wanted: the dense path, same conventions
    lam, X, st = P.solve(200)
    assert st["dense"] and lam.size >= 200
    assert close(lam[:40], P.dense()[:40], P.sigma)
    check_pairs(P, lam, X)
