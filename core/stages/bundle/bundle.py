"""Flat line bundles from closed dual one-forms: transition values ψ(U_τ, U_σ) (paper §6).

Conventions:

* A flat U(1) connection is a closed discrete dual one-form ω, stored as ``phase`` (nt,) in
  turns on every triangle: ω(*η) = exp(2πi·phase[η]) on the dual edge from the lower tet of η to
  the higher one (boundary triangles carry 0). Real bundles have phase ∈ {0, ½} (ω = ±1).
* Transitions: x_U = ψ(U, V) x_V. Crossing η from tet a (lower) to tet b (higher), the
  conditions of §6 read ψ(U_b, U_σ) = ω(*η) ψ(U_a, U_σ) for every simplex σ ⊂ η.
* Gauge: ψ(U_τ0, U_σ) = 1 at the lowest-index tet τ0 of each star.

ψ(U_·, U_σ) is a potential of ω on the star of σ (a disk for an edge, a ball for a vertex): it
exists iff ω is closed (holonomy 1 around every interior edge). We compute it for all vertex
stars at once: one multi-source BFS forest (``scipy.sparse.csgraph``) over the star-link graph,
built once per mesh (:mod:`.stars`), then the phases summed along tree paths by pointer jumping,
then the links off the tree checked (ω closed iff their residuals vanish). Every edge star lies in
the star of its lower vertex, so the edge values are the vertex ones re-gauged, without a second
traversal (for a real bundle: the half turns added mod 2, exactly).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ...errors import InputError
from ...mesh.tetmesh import TetMesh
from .stars import StarForest, mesh_stars


class BundleError(InputError):
    """The requested connection is not flat / not valid on this mesh (data: :mod:`...errors`)."""


@dataclass(frozen=True, eq=False)
class Bundle:
    """Transition values of a flat line bundle for every tet and its vertices and edges."""

    phase: np.ndarray  #: (nt,) ω per triangle in turns (lower tet -> higher tet)
    psi_vertex: np.ndarray  #: (m,4) complex128, ψ(U_τ, U_v) for local vertex i of tet τ
    psi_edge: np.ndarray  #: (m,6) complex128, ψ(U_τ, U_e) for local edge j (LOCAL_EDGES)
    real: bool  #: every ψ is ±1 (a real line bundle)

    @cached_property
    def psi_p2(self) -> np.ndarray:
        """(m,10) transition values for the P2 local nodes: 4 vertices, then 6 edges."""
        return np.hstack([self.psi_vertex, self.psi_edge])

    def psi(self, order: int = 1) -> np.ndarray:
        """Transition values for the local DOFs of Lagrange elements of ``order`` (1 or 2);
        real (±1, float64) for a real bundle, complex128 otherwise."""
        if order not in (1, 2):
            raise ValueError("element order must be 1 or 2")
        p = self.psi_vertex if order == 1 else self.psi_p2
        return p.real.copy() if self.real else p

    @property
    def trivial(self) -> bool:
        """True when every transition value is 1 (the gauge makes trivial ω give ψ ≡ 1)."""
        return bool(np.all(self.psi_vertex == 1) and np.all(self.psi_edge == 1))


def star_potential(n_nodes: int, a: np.ndarray, b: np.ndarray, w: np.ndarray,
                    wrap: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Potential p (turns) on star nodes with p[b] - p[a] = w on links, gauged to 0 at the
    lowest node of each connected star; returns (p, residual per link mod 1 in [-½, ½)).
    ``wrap=False``: p and the residual are not reduced mod 1 (additive potentials, e.g. of
    integer cochains: exact in float64 for integer w). One-shot form of
    :class:`~.stars.StarForest` (build the forest once to reuse it for many ``w``)."""
    return StarForest(n_nodes, a, b).potential(w, wrap=wrap)


_SIGN = np.array([1.0, -1.0], dtype=np.complex128)


def _psi_from_potential(p: np.ndarray) -> np.ndarray:
    """ψ = e^{2πip} of a U(1) potential in turns (real bundles use the half turns instead)."""
    return np.exp(2j * np.pi * p)


def make_bundle(mesh: TetMesh, phase: np.ndarray, tol: float = 1e-9) -> Bundle:
    """Build the transition values ψ(U_τ, U_σ) for all tets τ and their vertices and edges.

    Raises :class:`BundleError` naming the interior edges around which ω is not closed (its
    holonomy around the edge is not 1), since then no ψ satisfies the conditions of §6.
    """
    phase = np.asarray(phase, dtype=np.float64)
    nt = len(mesh.triangles)
    if phase.shape != (nt,):
        raise BundleError(f"phase must have one value per triangle ({nt}), got {phase.shape}")
    phase = np.where(mesh.interior_triangles, np.mod(phase, 1.0), 0.0)
    real = bool(np.all(np.isin(phase, (0.0, 0.5))))
    m = mesh.n_tets
    stars = mesh_stars(mesh)  # class-independent: built once per mesh
    p_v, res = stars.forest.flat_potential(phase[stars.tri])
    if res > tol:
        _raise_not_flat(mesh, phase, tol)
    # the edge potentials are the vertex ones restricted to each edge star, re-gauged (§6);
    # for a real bundle the half turns add mod 2
    if real:
        half = (np.rint(2.0 * p_v) % 2.0).astype(np.int8)
        psi_v = _SIGN[half]
        psi_e = _SIGN[half[stars.edge_vnode] ^ half[stars.edge_ref]]
    else:
        psi_v = _psi_from_potential(p_v)
        psi_e = _psi_from_potential(np.mod(p_v[stars.edge_vnode] - p_v[stars.edge_ref], 1.0))
    return Bundle(phase=phase, psi_vertex=psi_v.reshape(m, 4), psi_edge=psi_e.reshape(m, 6),
                  real=real)


def _raise_not_flat(mesh: TetMesh, phase: np.ndarray, tol: float) -> None:
    """Name the interior edges around which ω is not closed, from the edge stars (the slow
    path: only when the vertex stars found an inconsistency)."""
    a, b, tri = mesh.star_links("edge")
    _, res = star_potential(6 * mesh.n_tets, a, b, phase[tri])
    bad = np.abs(res) > tol
    if bad.any():
        tets_e = mesh.tet_edges.ravel()
        edges = np.unique(tets_e[a[bad]])
        shown = ", ".join(str(mesh.edges[e].tolist()) for e in edges[:5])
        raise BundleError(
            f"the connection is not flat: its holonomy around {edges.size} interior edge(s) "
            f"is not 1 (e.g. edges {shown}); use a closed cochain (a cohomology class)"
        )
    # cannot happen on a manifold once edges are closed (§6 proof)
    raise BundleError("internal: vertex stars inconsistent although edges are closed")


def trivial_bundle(mesh: TetMesh) -> Bundle:
    """The trivial real line bundle M × R (ψ ≡ 1)."""
    m = mesh.n_tets
    return Bundle(phase=np.zeros(len(mesh.triangles)),
                  psi_vertex=np.ones((m, 4), np.complex128),
                  psi_edge=np.ones((m, 6), np.complex128), real=True)


def z2_phase(cocycles: np.ndarray, holonomy: np.ndarray | list[int]) -> np.ndarray:
    """Phase (turns) of the real bundle Σ h_i γ_i for Z2 cocycles γ_i (g, nt) and h ∈ {0,1}^g:
    ω = (-1)^{Σ h_i γ_i} (paper §8, z ↦ (-1)^z)."""
    h = np.asarray(holonomy, dtype=np.int64).ravel()
    cocycles = np.atleast_2d(cocycles)
    if h.size != cocycles.shape[0]:
        raise BundleError(
            f"holonomy needs one entry per Z2 generator ({cocycles.shape[0]}), got {h.size}"
        )
    if not np.all(np.isin(h, (0, 1))):
        raise BundleError("holonomy entries must be 0 (no flip) or 1 (sign flip)")
    s = (h[:, None] * cocycles.astype(np.int64)).sum(0) % 2
    return 0.5 * s


def u1_phase(cocycles: np.ndarray, angles: np.ndarray | list[float]) -> np.ndarray:
    """Phase (turns) of the U(1) bundle of the class Σ θ_j c_j: ω = exp(2πi Σ θ_j c_j) for
    integer cocycles c_j (r, nt). Its holonomy around a loop γ is exp(2πi Σ θ_j ⟨c_j, γ⟩), i.e.
    exp(2πi θ_j) around loop j when the cocycles are dual to the loops
    (naming.integer_dual_basis)."""
    th = np.asarray(angles, dtype=np.float64).ravel()
    cocycles = np.atleast_2d(cocycles)
    if th.size != cocycles.shape[0]:
        raise BundleError(
            f"need one phase per free generator ({cocycles.shape[0]}), got {th.size}"
        )
    return np.mod(th @ cocycles.astype(np.float64), 1.0)


def character_phase(topology, free: np.ndarray | list[float] | None = None,
                    torsion: np.ndarray | list[int] | None = None,
                    free_cocycles: np.ndarray | None = None) -> np.ndarray:
    """Phase (turns) of the flat U(1) bundle of a character of H_1(M) (paper §8:
    H^1(M;U(1)) = Hom(H_1(M), U(1))): Σ θ_j z_j on the free part (integer cocycles z_j,
    ``free_cocycles`` or ``topology.integer_cocycles``, phases θ_j in turns) plus
    Σ k_i c_i / d_i on the torsion summands Z_{d_i} (``topology.torsion_cocycles``, integers
    k_i): its holonomy around torsion generator i is the root of unity exp(2πi k_i / d_i)."""
    nt = topology.z2_cocycles.shape[1]
    phase = np.zeros(nt)
    if free is not None and len(free):
        z = topology.integer_cocycles if free_cocycles is None else free_cocycles
        phase += u1_phase(z, free)
    if torsion is not None and len(torsion):
        k = np.asarray(torsion, dtype=np.int64).ravel()
        d = np.asarray(topology.torsion_orders, dtype=np.int64)
        if k.size != d.size:
            raise BundleError(
                f"need one integer per torsion summand (orders {tuple(d.tolist())}), "
                f"got {k.size}"
            )
        c = topology.torsion_cocycles.astype(np.float64)
        phase += ((k % d)[:, None] * c / d[:, None]).sum(0)
    return np.mod(phase, 1.0)
