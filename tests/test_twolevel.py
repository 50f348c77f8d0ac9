"""The P1-coarse two-level LOBPCG for P2 (core/stages/spectrum/twolevel.py, solver 'lobpcg-p1').

Checked against independent facts: P1 sections are P2 sections (the prolongation reproduces the
P1 pencil exactly, Pᴴ S2 P = S1, and keeps a P1 eigenvector's Rayleigh quotient), and the P2
eigenvalues equal those of the CHOLMOD shift-invert path for a trivial, a twisted (±1) and a
complex U(1) bundle on the committed solid-torus fixture (H_1 = Z)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.mesh import load_mesh
from flatbundle.core.stages.bundle.bundle import character_phase, make_bundle, z2_phase
from flatbundle.core.stages.spectrum import spectrum
from flatbundle.core.stages.spectrum.fem import assemble
from flatbundle.core.stages.spectrum.twolevel import TwoLevelPreconditioner, p1_prolongation
from flatbundle.core.stages.topology.homology import compute_topology

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(scope="module")
def torus():
    mesh = load_mesh(FIXTURES / "solid-torus.npz")
    topo = compute_topology(mesh)
    assert topo.h1_rank == 1
    return mesh, topo


def _bundle(mesh, topo, kind: str):
    if kind == "trivial":
        return make_bundle(mesh, np.zeros(len(mesh.triangles)))
    if kind == "twisted":
        return make_bundle(mesh, z2_phase(topo.z2_cocycles, [1]))
    return make_bundle(mesh, character_phase(topo, [0.3]))


KINDS = ("trivial", "twisted", "u1")


@pytest.mark.parametrize("kind", KINDS)
def test_galerkin_identity_and_rayleigh_quotient(torus, kind):
    """Pᴴ (A2 − σB2) P = A1 − σB1 to round-off, and P x keeps a P1 eigenvector's λ."""
    mesh, topo = torus
    b = _bundle(mesh, topo, kind)
    a1, a2 = assemble(mesh, b.psi(1), order=1), assemble(mesh, b.psi(2), order=2)
    assert np.iscomplexobj(a2.A.data) == (kind == "u1")
    P = p1_prolongation(a2.tet_dofs, b.psi(2), a1.n_dofs)
    assert P.shape == (a2.n_dofs, a1.n_dofs)
    PH = P.conj().T
    for M1, M2 in ((a1.A, a2.A), (a1.B, a2.B)):
        assert abs(PH @ M2 @ P - M1).max() <= 1e-12 * abs(M1).max()
    # not a tautology of the identity above: a wrong ψ on the edges breaks it
    if kind != "trivial":
        Pt = p1_prolongation(a2.tet_dofs, None, a1.n_dofs)
        assert abs(Pt.conj().T @ a2.A @ Pt - a1.A).max() > 1e-3 * abs(a1.A).max()
    vals, vecs = spectrum.lowest_eigenpairs(a1.A, a1.B, k=3)
    y = P @ vecs[:, 2]
    rq = (y.conj() @ (a2.A @ y)).real / (y.conj() @ (a2.B @ y)).real
    np.testing.assert_allclose(rq, vals[2], rtol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_p2_eigenvalues_equal_the_cholmod_ones(torus, kind):
    mesh, topo = torus
    psi = _bundle(mesh, topo, kind).psi(2)
    ref = spectrum.SpectralProblem(mesh, psi, order=2).lowest(8)
    got = spectrum.SpectralProblem(mesh, psi, order=2, solver="lobpcg-p1").lowest(8)
    assert got.solver == "lobpcg-p1" and got.timings["n_solves"] > 0
    n = min(len(ref.eigenvalues), len(got.eigenvalues))
    assert n >= 8
    # rtol 1e-8; the trivial bundle's λ0 = 0 is round-off in both (atol at the spectrum's scale)
    np.testing.assert_allclose(got.eigenvalues[:n], ref.eigenvalues[:n], rtol=1e-8,
                               atol=1e-12 * ref.eigenvalues[n - 1])
    # eigenvectors: B-orthonormal, and eigenvectors (residual at the eigenvalue's scale)
    prob = spectrum.SpectralProblem(mesh, psi, order=2)
    X, lam = got.eigenvectors[:, :n], got.eigenvalues[:n]
    G = X.conj().T @ (prob.B @ X)
    np.testing.assert_allclose(G, np.eye(n), atol=1e-8)
    R = prob.A @ X - (prob.B @ X) * lam[None, :]
    assert np.linalg.norm(R, axis=0).max() <= 1e-5 * np.linalg.norm(prob.A @ X, axis=0).max()


def test_preconditioner_is_hermitian_positive_definite(torus):
    """LOBPCG needs M Hermitian > 0: the symmetric cycle gives it (checked on a dense probe)."""
    mesh, topo = torus
    b = _bundle(mesh, topo, "u1")
    a2 = assemble(mesh, b.psi(2), order=2)
    sigma = spectrum.default_shift(a2.A, a2.B)
    S = a2.A - sigma * a2.B
    P = p1_prolongation(a2.tet_dofs, b.psi(2), int(a2.tet_dofs[:, :4].max()) + 1)
    M = TwoLevelPreconditioner(S, P, seed=1)
    V = np.random.default_rng(0).standard_normal((S.shape[0], 12)) * (1 + 0.5j)
    G = V.conj().T @ M(V)
    np.testing.assert_allclose(G, G.conj().T, atol=1e-10 * abs(G).max())
    assert np.linalg.eigvalsh(0.5 * (G + G.conj().T)).min() > 0
    np.testing.assert_allclose(M(V[:, 0]), M(V)[:, 0], rtol=1e-12)


def test_lobpcg_p1_needs_a_prolongation_and_is_the_factorization_at_p1(torus):
    mesh, _ = torus
    asm = assemble(mesh, None, order=2)
    with pytest.raises(ValueError, match="prolongation"):
        spectrum.lowest_eigenpairs(asm.A, asm.B, k=4, solver="lobpcg-p1")
    p1 = spectrum.SpectralProblem(mesh, None, order=1, solver="lobpcg-p1").lowest(4)
    assert p1.solver != "lobpcg-p1"


def test_unconverged_lobpcg_raises(torus):
    """Too few iterations: the explicit residual check refuses the pairs."""
    from flatbundle.core.stages.spectrum.twolevel import lobpcg_two_level

    mesh, topo = torus
    b = _bundle(mesh, topo, "twisted")
    a2 = assemble(mesh, b.psi(2), order=2)
    sigma = spectrum.default_shift(a2.A, a2.B)
    P = p1_prolongation(a2.tet_dofs, b.psi(2), int(a2.tet_dofs[:, :4].max()) + 1)
    M = TwoLevelPreconditioner(a2.A - sigma * a2.B, P, seed=1)
    with pytest.warns(UserWarning), pytest.raises(RuntimeError, match="did not converge"):
        lobpcg_two_level(a2.A, a2.B, 8, sigma, M, seed=1, maxiter=2)


def test_auto_takes_lobpcg_p1_for_large_p2_at_small_k(torus, monkeypatch):
    """'auto' at P2 above P2_TWO_LEVEL_MIN DOFs: lobpcg-p1 for k ≤ P2_TWO_LEVEL_MAX_K, the
    factorization beyond; both give the same eigenvalues on one problem."""
    mesh, topo = torus
    monkeypatch.setattr(spectrum, "P2_TWO_LEVEL_MIN", 0)
    monkeypatch.setattr(spectrum, "P2_TWO_LEVEL_MAX_K", 6)
    psi = _bundle(mesh, topo, "twisted").psi(2)
    prob = spectrum.SpectralProblem(mesh, psi, order=2)
    small = prob.lowest(5)
    assert small.solver == "lobpcg-p1"
    large = prob.lowest(9)
    assert large.solver == spectrum.resolve_solver("auto")
    np.testing.assert_allclose(large.eigenvalues[:5], small.eigenvalues[:5], rtol=1e-8)
    assert spectrum.SpectralProblem(mesh, None, order=1).solver == "auto"


def test_auto_falls_back_to_the_factorization_when_lobpcg_stalls(torus, monkeypatch):
    """'auto' never fails where the factorization would not: a stalled LOBPCG (here: 2
    iterations allowed) hands over to it; an explicit 'lobpcg-p1' raises instead."""
    from flatbundle.core.stages.spectrum import twolevel

    mesh, topo = torus
    monkeypatch.setattr(spectrum, "P2_TWO_LEVEL_MIN", 0)
    monkeypatch.setattr(twolevel, "MAXITER", 2)
    psi = _bundle(mesh, topo, "twisted").psi(2)
    ref = spectrum.SpectralProblem(mesh, psi, order=2, solver=spectrum.resolve_solver("auto"))
    with pytest.warns(UserWarning):
        got = spectrum.SpectralProblem(mesh, psi, order=2).lowest(6)
    assert got.solver == spectrum.resolve_solver("auto")
    np.testing.assert_allclose(got.eigenvalues, ref.lowest(6).eigenvalues, rtol=1e-10)
    with pytest.warns(UserWarning), pytest.raises(RuntimeError, match="did not converge"):
        spectrum.SpectralProblem(mesh, psi, order=2, solver="lobpcg-p1").lowest(6)
