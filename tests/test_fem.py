"""FEM assembly (core/stages/spectrum/fem.py) against closed forms and invariants."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flatbundle.core.mesh.metric import Metric, hyperbolic_klein
from flatbundle.core.mesh.structured import box_mesh, torus3_mesh
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.stages.spectrum import elements, fem


class ScaledMetric(Metric):
    """G = c² I (constant), flagged non-Euclidean so the quadrature path runs."""

    def tensor(self, x: np.ndarray) -> np.ndarray:
        c = self.params[0]
        x = np.asarray(x)
        return np.broadcast_to(c**2 * np.eye(3), x.shape[:-1] + (3, 3)).copy()


def with_metric(mesh: TetMesh, metric: Metric) -> TetMesh:
    return dataclasses.replace(mesh, metric=metric)


def test_p2_reference_mass_closed_form() -> None:
    # classical P2 tet mass matrix (times 420/|τ|): vertex 6, vertex-vertex 1, vertex-adjacent
    # edge -4, vertex-opposite edge -6, edge 32, adjacent edges 16, opposite edges 8
    _, _, M = elements.REFERENCE_MATRICES[2]
    got = np.round(420 * M, 10)
    assert got[0, 0] == 6 and got[0, 1] == 1 and got[0, 4] == -4 and got[0, 9] == -6
    assert got[4, 4] == 32 and got[4, 5] == 16 and got[4, 9] == 8
    assert M.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("degree", [3, 5])
def test_quadrature_exact(degree: int) -> None:
    lam, w = elements.tet_quadrature(degree)
    assert w.sum() == pytest.approx(1.0) and (w > 0).all()
    from math import factorial
    for alpha in [(degree, 0, 0, 0), (1, 1, 1, degree - 3), (2, 1, 0, degree - 3)]:
        exact = 6 * np.prod([factorial(a) for a in alpha]) / factorial(sum(alpha) + 3)
        got = np.sum(w * np.prod(lam ** np.array(alpha), axis=1))
        assert got == pytest.approx(exact, rel=1e-12)


@pytest.mark.parametrize("order", [1, 2])
def test_reference_basis_is_nodal(order: int) -> None:
    """φ_n(node m) = δ_nm at the nodes (vertices, then LOCAL_EDGES midpoints), and Σ φ_n = 1."""
    bary = elements.node_positions(np.eye(4), order)  # barycentrics of the local nodes
    assert np.allclose(elements.node_positions(np.eye(4)[None], order)[0], bary)
    ref = elements.reference_nodes(order)
    assert np.allclose(bary[:, 1:], ref)  # reference tet: x = (λ1, λ2, λ3)
    phi = np.array([elements.basis_values(order, lam) for lam in bary])
    assert np.array_equal(np.round(phi, 14), np.eye(len(bary)))
    lam = np.array([0.1, 0.2, 0.3, 0.4])
    assert elements.basis_values(order, lam).sum() == pytest.approx(1.0, abs=1e-15)


def test_p2_subtets_red_refinement() -> None:
    """For every diagonal the 8 sub-tets are positive, have volume |τ|/8 and tile the tet (each
    face of a sub-tet is shared with another sub-tet or lies on the boundary of the tet)."""
    ref = elements.reference_nodes(2)
    for d, sub in enumerate(elements.P2_SUBTETS):
        vol = np.array([np.linalg.det(ref[s[1:]] - ref[s[0]]) / 6 for s in sub])
        assert np.allclose(vol, 1 / 48, atol=1e-15)
        faces = np.sort(sub[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), 1)
        uf, cnt = np.unique(faces, axis=0, return_counts=True)
        on_boundary = np.isclose(ref[uf].min(1), 0).any(1) | np.isclose(ref[uf].sum(2), 1).all(1)
        assert cnt.max() <= 2 and ((cnt == 2) | on_boundary).all()
        a, b = 4 + elements.OPPOSITE_EDGES[d]
        assert all({a, b} <= set(s) for s in sub[4:])  # the inner 4 share the diagonal
    # diagonal d joins the midpoints of opposite edges: its vector is half a sum of ±corners
    tets = np.array([[[0, 0, 0], [1, 1, 1], [2, 0, 0], [0, 1, 0]],  # |d|² = 2, 6, 10 (/4)
                     [[0, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 1]]], dtype=float)  # 6, 10, 2
    assert elements.shortest_diagonal(elements.node_positions(tets, 2)).tolist() == [0, 2]


class DiagonalMetric(Metric):
    """G = diag(s)² (constant): the pull-back of the Euclidean metric by x ↦ s·x."""

    def tensor(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x)
        return np.broadcast_to(np.diag(np.square(self.params)), x.shape[:-1] + (3, 3)).copy()


@pytest.mark.parametrize("order", [1, 2])
def test_quadrature_path_matches_exact(order: int) -> None:
    """An anisotropic constant metric diag(s)² on the mesh equals the Euclidean metric on the
    mesh stretched by s: catches a G / G⁻¹ swap and a wrong √det G."""
    mesh = box_mesh(2)
    s = np.array([2.0, 1.0, 0.5])
    stretched = TetMesh.from_arrays(mesh.points * s, mesh.tets)
    K, M = fem.element_matrices(stretched, order)
    K2, M2 = fem.element_matrices(with_metric(mesh, DiagonalMetric("diag", tuple(s))), order)
    assert np.allclose(K, K2, atol=1e-12) and np.allclose(M, M2, atol=1e-14)


@pytest.mark.parametrize("order", [1, 2])
def test_trivial_bundle_invariants(order: int) -> None:
    mesh = box_mesh(3, size=(1.0, 2.0, 0.5))
    asm = fem.assemble(mesh, order=order)
    A, B = asm.A.toarray(), asm.B.toarray()
    assert asm.A.dtype == np.float64 and asm.real
    assert asm.n_dofs == (mesh.n_vertices if order == 1 else mesh.n_vertices + len(mesh.edges))
    assert asm.tet_dofs.shape == (mesh.n_tets, 4 if order == 1 else 10)
    assert np.allclose(A, A.T, atol=1e-14) and np.allclose(B, B.T, atol=1e-16)
    assert np.abs(A @ np.ones(asm.n_dofs)).max() < 1e-12  # constants are harmonic
    assert np.ones(asm.n_dofs) @ B @ np.ones(asm.n_dofs) == pytest.approx(1.0)  # volume
    assert np.linalg.eigvalsh(B).min() > 0
    assert np.linalg.eigvalsh(A).min() > -1e-12
    # ∫|∇x|² = volume: the coordinate function is in both spaces
    x = mesh.points[:, 0]
    if order == 2:
        x = np.concatenate([x, mesh.points[mesh.edges].mean(1)[:, 0]])
    assert x @ A @ x == pytest.approx(1.0)


def test_bundle_like_object_and_signs() -> None:
    mesh = torus3_mesh(3)
    sign = np.where(mesh.corners[:, :, 0] >= 1.0 - 1e-12, -1.0, 1.0)

    @dataclasses.dataclass
    class FakeBundle:
        psi_vertex: np.ndarray

        @property
        def psi_p2(self) -> np.ndarray:
            return np.hstack([self.psi_vertex, np.ones((len(self.psi_vertex), 6))])

    a1 = fem.assemble(mesh, sign.astype(np.complex128))  # ±1 stored as complex: real result
    a2 = fem.assemble(mesh, FakeBundle(sign))
    assert a1.A.dtype == np.float64 and (a1.A != a2.A).nnz == 0
    assert np.abs(a1.A @ np.ones(a1.n_dofs)).max() > 1e-3  # constants are no longer sections
    assert fem.assemble(mesh, FakeBundle(sign), order=2).n_dofs == 27 + len(mesh.edges)
    with pytest.raises(ValueError, match="shape"):
        fem.assemble(mesh, sign[:, :3])


def test_complex_hermitian() -> None:
    mesh = torus3_mesh(3)
    psi = np.where(mesh.corners[:, :, 0] >= 1.0 - 1e-12, np.exp(2j * np.pi * 0.3), 1.0)
    asm = fem.assemble(mesh, psi)
    A, B = asm.A.toarray(), asm.B.toarray()
    assert asm.A.dtype == np.complex128 and not asm.real
    assert np.allclose(A, A.conj().T, atol=1e-14) and np.allclose(B, B.conj().T, atol=1e-16)
    assert np.linalg.eigvalsh(B).min() > 0 and np.linalg.eigvalsh(A).min() > 1e-3


def test_volume_constant_metric() -> None:
    mesh = box_mesh(2)
    assert fem.volume(mesh) == pytest.approx(1.0)
    assert fem.volume(with_metric(mesh, ScaledMetric("scaled", (2.0,)))) == pytest.approx(8.0)


def _ball(n: int, r: float) -> TetMesh:
    """Box mesh of [-1,1]³ mapped radially onto the ball of radius r (cube shells → spheres)."""
    box = box_mesh(n, size=2.0, origin=(-1.0, -1.0, -1.0))
    p = box.points
    nrm = np.linalg.norm(p, axis=1)
    s = np.where(nrm > 0, np.abs(p).max(1) / np.where(nrm > 0, nrm, 1.0), 0.0)
    return TetMesh.from_arrays(p * (s * r)[:, None], box.tets)


def test_hyperbolic_ball_volume() -> None:
    # Klein ball of Euclidean radius r = hyperbolic ball of radius ρ = artanh r, volume
    # π(sinh 2ρ − 2ρ). The inscribed polyhedron misses a thin shell at |x| ≈ r where
    # √det G = (1 − r²)^(-2): correct for it with the Euclidean deficit.
    r = 0.5
    rho = np.arctanh(r)
    exact = np.pi * (np.sinh(2 * rho) - 2 * rho)
    errs = []
    for n in (8, 16):
        mesh = _ball(n, r)
        deficit = 4 / 3 * np.pi * r**3 - fem.volume(mesh)
        vh = fem.volume(with_metric(mesh, hyperbolic_klein(1.0)))
        errs.append(abs(vh + deficit / (1 - r**2) ** 2 - exact) / exact)
    assert errs[1] < 2e-4 and errs[1] < errs[0]
