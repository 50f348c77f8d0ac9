"""Spectra (core/stages/spectrum/spectrum.py) against analytic eigenvalues of the cube and the
3-torus."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from flatbundle.core.mesh.metric import Metric
from flatbundle.core.mesh.structured import box_mesh, torus3_mesh
from flatbundle.core.stages.spectrum import fem, spectrum

PI2 = np.pi**2
#: unit cube Neumann: π²(l²+m²+n²) = 0, 1×3, 2×3, 3, 4×3 (in units of π²)
CUBE = PI2 * np.array([0, 1, 1, 1, 2, 2, 2, 3, 4, 4, 4], dtype=float)


def torus_exact(k: int, shift: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Lowest k values of 4π²|j + shift|², j ∈ Z³ (unit flat torus, quasi-periodic sections)."""
    j = np.array(list(itertools.product(range(-3, 4), repeat=3)), dtype=float)
    return np.sort(4 * PI2 * ((j + np.array(shift)) ** 2).sum(1))[:k]


def twist_psi(mesh, omega: complex, order: int) -> np.ndarray:
    """ψ for the bundle with holonomy ω around the x-generator of the unit torus.

    A section is f(x + e₁) = ω f(x); its global coefficient at a vertex is its value at the
    representative in [0,1)³. Tet corners (and P2 edge midpoints) lying on x = 1 are translated
    copies, so there f_τ = ω f^σ φ_σ, i.e. ψ(U_τ, U_σ) = ω."""
    x = mesh.corners[:, :, 0]
    if order == 2:
        from flatbundle.core.mesh.tetmesh import LOCAL_EDGES

        x = np.hstack([x, mesh.corners[:, LOCAL_EDGES, 0].mean(2)])
    return np.where(x >= 1.0 - 1e-12, omega, 1.0 + 0.0j)


def rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a - b) / np.where(b == 0, 1.0, b)


def test_cube_p1_accuracy_and_rate() -> None:
    errs = []
    for n in (8, 16):
        s = spectrum.compute_spectrum(box_mesh(n), order=1, k=11)
        assert abs(s.eigenvalues[0]) < 1e-8
        errs.append(rel(s.eigenvalues[1:], CUBE[1:]))
    assert errs[1].max() < 0.02 and errs[1][:3].max() < 0.004  # 24.6k tets
    rate = np.log2(errs[0] / errs[1])
    assert np.all((rate > 1.8) & (rate < 2.2)), rate


def test_cube_p2_accuracy_and_rate() -> None:
    errs = []
    for n in (4, 8):
        s = spectrum.compute_spectrum(box_mesh(n), order=2, k=11)
        errs.append(rel(s.eigenvalues[1:], CUBE[1:]))
    assert errs[1][:3].max() < 1e-4  # 0.01 % at 3k tets
    assert errs[1].max() < 1e-3
    rate = np.log2(errs[0] / errs[1])
    assert np.all((rate > 3.5) & (rate < 4.5)), rate


def test_cube_multiplicities_p2() -> None:
    vals = spectrum.compute_spectrum(box_mesh(6), order=2, k=11).eigenvalues
    groups = np.round(vals / PI2).astype(int)
    assert groups.tolist() == [0, 1, 1, 1, 2, 2, 2, 3, 4, 4, 4]


def test_torus_trivial_and_real_twist() -> None:
    mesh = torus3_mesh(6)
    s = spectrum.compute_spectrum(mesh, order=2, k=10)
    assert abs(s.eigenvalues[0]) < 1e-8
    assert rel(s.eigenvalues[1:10], torus_exact(10)[1:]).max() < 4e-3
    psi = twist_psi(mesh, -1.0, order=2)
    st = spectrum.compute_spectrum(mesh, psi, order=2, k=10)
    assert st.eigenvectors.dtype == np.float64
    err = rel(st.eigenvalues[:10], torus_exact(10, (0.5, 0, 0)))
    assert err[:6].max() < 1e-3 and err.max() < 1e-2  # |k+½|² = ¼ (×2), 5/4 (×8)
    # P1 on the same bundle too
    s1 = spectrum.compute_spectrum(mesh, twist_psi(mesh, -1.0, 1), order=1, k=2)
    assert rel(s1.eigenvalues[:2], torus_exact(2, (0.5, 0, 0))).max() < 0.03


def test_torus_complex_twist_hermitian_path() -> None:
    mesh = torus3_mesh(6)
    theta = 0.3
    psi = twist_psi(mesh, np.exp(2j * np.pi * theta), order=2)
    s = spectrum.compute_spectrum(mesh, psi, order=2, k=8)
    assert s.eigenvectors.dtype == np.complex128
    assert rel(s.eigenvalues, torus_exact(8, (theta, 0, 0))).max() < 4e-3
    asm = fem.assemble(mesh, psi, order=2)
    V, lam = s.eigenvectors, s.eigenvalues
    res = asm.A @ V - (asm.B @ V) * lam[None, :]
    assert np.abs(res).max() < 1e-8 * np.abs(asm.A @ V).max()
    assert np.allclose(V.conj().T @ (asm.B @ V), np.eye(8), atol=1e-10)


def test_hermitian_path_equals_real_path() -> None:
    mesh = torus3_mesh(4)
    asm = fem.assemble(mesh, twist_psi(mesh, -1.0, 1))
    vr, xr = spectrum.lowest_eigenpairs(asm.A, asm.B, k=6)
    vc, xc = spectrum.lowest_eigenpairs(asm.A.astype(complex), asm.B.astype(complex), k=6)
    assert xr.dtype == np.float64 and xc.dtype == np.complex128
    assert np.allclose(vr, vc, rtol=1e-10)
    # same eigenspaces: projector onto the span (B-orthonormal bases) agrees
    Pr = xr @ xr.T @ asm.B
    Pc = xc @ xc.conj().T @ asm.B
    assert np.allclose(Pr, Pc, atol=1e-8)


def test_deterministic_and_normalised() -> None:
    mesh = box_mesh(5)
    a = spectrum.compute_spectrum(mesh, order=1, k=6)
    b = spectrum.compute_spectrum(mesh, order=1, k=6)
    assert np.array_equal(a.eigenvalues, b.eigenvalues)
    assert np.array_equal(a.eigenvectors, b.eigenvectors)
    assert np.all(np.diff(a.eigenvalues) >= 0)
    B = fem.assemble(mesh).B
    assert np.allclose(a.eigenvectors.T @ (B @ a.eigenvectors), np.eye(6), atol=1e-10)
    assert a.dofs == mesh.n_vertices and a.order == 1 and a.seconds > 0
    assert a.solver in ("dense", spectrum.resolve_solver("auto"))


@pytest.mark.parametrize("solver", ["superlu-nd", "cvxopt-cholmod"])
def test_solvers_agree(solver: str) -> None:
    """Each factorization solves blocks to round-off, and the sparse shift-invert eigenvalues
    through it equal dense LAPACK's (real and complex Hermitian pencils, > DENSE_MAX DOFs)."""
    from scipy.linalg import eigh

    from flatbundle.core.stages.spectrum import factorizations

    if solver == "cvxopt-cholmod":
        pytest.importorskip("cvxopt")
    asm = fem.assemble(box_mesh(9))
    assert asm.n_dofs > spectrum.DENSE_MAX
    S = asm.A + 0.5 * asm.B
    b = np.random.default_rng(1).standard_normal((asm.n_dofs, 2))
    x = factorizations.make_factorization(S, solver).solve(b)
    assert np.abs(S @ x - b).max() < 1e-10 * np.abs(b).max()
    ref = eigh(asm.A.toarray(), asm.B.toarray(), eigvals_only=True, subset_by_index=[0, 5])
    got, _ = spectrum.lowest_eigenpairs(asm.A, asm.B, k=6, solver=solver)
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-9)
    mesh = torus3_mesh(9)  # complex Hermitian pencil through the same factorization
    c = fem.assemble(mesh, twist_psi(mesh, np.exp(0.6j * np.pi), 1))
    assert c.n_dofs > spectrum.DENSE_MAX
    vc, _ = spectrum.lowest_eigenpairs(c.A, c.B, k=4, solver=solver)
    vr = eigh(c.A.toarray(), c.B.toarray(), eigvals_only=True, subset_by_index=[0, 3])
    assert np.allclose(vc, vr, rtol=1e-9)


def test_cholmod_block_solves_equal_column_solves() -> None:
    """CHOLMOD's block path (cholmod.spsolve, four columns per pass over L) solves every
    column as the one-column path does, for real and complex factors and right-hand sides,
    at every width (1, 2: the dense solve; 3 and more: the sparse block)."""
    pytest.importorskip("cvxopt")
    from flatbundle.core.stages.spectrum import factorizations

    mesh = torus3_mesh(9)
    rng = np.random.default_rng(3)
    for psi in (None, twist_psi(mesh, np.exp(0.6j * np.pi), 1)):
        asm = fem.assemble(mesh, psi)
        S = asm.A + 0.5 * asm.B
        f = factorizations.make_factorization(S, "cvxopt-cholmod")
        assert f.block == 4
        for m in (1, 2, 3, 4, 5, 9):
            b = rng.standard_normal((asm.n_dofs, m)) + 1j * rng.standard_normal((asm.n_dofs, m))
            for rhs in (b.real.copy(), b):
                x = f.solve(rhs)
                assert x.shape == rhs.shape and x.dtype == np.result_type(rhs, S.dtype)
                one = np.column_stack([f.solve(rhs[:, j]) for j in range(m)])
                assert np.abs(x - one).max() <= 1e-12 * np.abs(one).max()
                assert np.abs(S @ x - rhs).max() < 1e-10 * np.abs(rhs).max()


def test_nested_dissection_is_a_permutation() -> None:
    from flatbundle.core.stages.spectrum.factorizations import nested_dissection

    asm = fem.assemble(box_mesh(8))
    p = nested_dissection(asm.A, leaf=16)
    assert np.array_equal(np.sort(p), np.arange(asm.n_dofs))


def test_lobpcg_amg_if_available() -> None:
    pytest.importorskip("pyamg")
    asm = fem.assemble(box_mesh(8))
    ref, _ = spectrum.lowest_eigenpairs(asm.A, asm.B, k=6)
    got, vecs = spectrum.lowest_eigenpairs(asm.A, asm.B, k=6, solver="lobpcg-amg")
    assert np.allclose(got, ref, rtol=1e-6, atol=1e-6)


def test_constant_metric_scales_eigenvalues() -> None:
    class Scaled(Metric):
        def tensor(self, x: np.ndarray) -> np.ndarray:
            return np.broadcast_to(4.0 * np.eye(3), np.shape(x)[:-1] + (3, 3)).copy()

    mesh = box_mesh(4)
    e = spectrum.compute_spectrum(mesh, order=2, k=5).eigenvalues
    g = spectrum.compute_spectrum(dataclasses.replace(mesh, metric=Scaled("c=2")), order=2,
                                  k=5).eigenvalues
    assert np.allclose(g[1:], e[1:] / 4.0, rtol=1e-10)


def test_bad_arguments() -> None:
    asm = fem.assemble(box_mesh(2))
    with pytest.raises(ValueError, match="k must be"):
        spectrum.lowest_eigenpairs(asm.A, asm.B, k=asm.n_dofs + 1)
    with pytest.raises(ValueError, match="unknown solver"):
        spectrum.lowest_eigenpairs(asm.A, asm.B, k=2, solver="nope")
    with pytest.raises(ValueError, match="order"):
        fem.assemble(box_mesh(2), order=3)


def test_eigensolve_runs_with_one_blas_thread():
    """The shift-invert loop limits every BLAS pool to one thread (and restores it after)."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from flatbundle.core.stages.spectrum.factorizations import single_blas_thread

    with single_blas_thread():
        inside = [d["num_threads"] for d in threadpoolctl.threadpool_info()
                  if d["user_api"] == "blas"]
    assert inside and all(n == 1 for n in inside)


def test_tiny_meshes_take_the_dense_path_and_agree_with_arpack():
    """Pencils up to DENSE_MAX DOFs are solved by LAPACK (ARPACK needs k < n - 1): every
    eigenpair of a single tet, and the same numbers as the sparse path just above the limit."""
    one = spectrum.compute_spectrum(box_mesh(1), None, 1, k=20)
    assert one.dofs == 8 and len(one.eigenvalues) == 8 and abs(one.eigenvalues[0]) < 1e-12
    asm = fem.assemble(box_mesh(9))  # 1000 DOFs > DENSE_MAX
    assert asm.n_dofs > spectrum.DENSE_MAX
    sparse_vals, _ = spectrum.lowest_eigenpairs(asm.A, asm.B, k=6)
    from scipy.linalg import eigh

    dense_vals = eigh(asm.A.toarray(), asm.B.toarray(), eigvals_only=True)[:6]
    np.testing.assert_allclose(sparse_vals, dense_vals, rtol=1e-9, atol=1e-9)


def test_progress_reports_the_converged_share_increasing_inside_zero_and_one() -> None:
    """Cube, trivial bundle, k = 10: clusters 0, π² (×3), 2π² (×3), 3π², 4π² (×3). The block
    eigensolver reports ``("spectrum", share)`` after its steps: several values, strictly
    increasing, all in (0, 1); the eigenpairs are those of a run without a callback."""
    from flatbundle.core.stages.spectrum.blockeig import converged_share

    m = box_mesh(10)  # 1331 DOFs: the block solver, not the dense path
    seen: list[tuple[str, float]] = []
    got = spectrum.compute_spectrum(m, k=10, progress=lambda s, f: seen.append((s, f)))
    ref = spectrum.compute_spectrum(m, k=10)
    assert np.array_equal(got.eigenvalues, ref.eigenvalues)
    assert np.array_equal(got.eigenvectors, ref.eigenvectors)
    lam = got.eigenvalues / np.pi**2
    assert len(lam) == 11 and np.allclose(lam[[1, 2, 3]], 1, rtol=0.02)  # several clusters
    fractions = [f for _, f in seen]
    assert {s for s, _ in seen} == {"spectrum"} and len(fractions) >= 3
    assert all(0.0 < f < 1.0 for f in fractions)
    assert all(b > a for a, b in itertools.pairwise(fractions))
    # the share: converged pairs count 1, the others by log ρ / log tol, never 1 in all
    assert converged_share(np.array([1e-12, 1e-12]), 1e-10) == 0.99
    assert converged_share(np.array([1e-12, 1e-5, 2.0]), 1e-10) == pytest.approx(0.5)
    # the dense path (a tiny mesh) has no fraction and reports none
    seen.clear()
    spectrum.compute_spectrum(box_mesh(4), k=4, progress=lambda s, f: seen.append((s, f)))
    assert seen == []
