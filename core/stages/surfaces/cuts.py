"""Kotiuga cuts: level sets of harmonic circle-valued potentials (paper §10.3, Fig. 9).

For an integer cocycle c (dual 1-cochain on triangles, value on the dual edge lower tet → higher
tet, closed around interior edges; ``topology.integer_cocycles``) we seek a *multivalued*
potential u whose local functions in the tets are P1,

    u_τ = Σ_{σ∈τ} (u^σ + q_τσ) φ_σ,     q_τσ = -p_τσ ∈ Z,

with p_·σ the additive integer potential of c on the star of vertex σ (p_bσ - p_aσ = c(η)
crossing η from the lower tet a to the higher tet b; gauge 0 at the lowest tet of the star:
:class:`stars.StarForest` with ``wrap=False``). Across η the local functions differ by the
constant u_b - u_a = -c(η), so du is a well-defined closed 1-form whose period along a closed dual
loop γ is ⟨c, γ⟩ (e^{2πiu} is a single-valued map M → S¹ of degree c). Minimizing the Dirichlet
energy Σ_τ ∫_τ |∇u_τ|² over the single-valued part u^σ gives

    A u = -b,    A = Σ_τ K^τ (the P1 stiffness, fem.element_matrices),  b_σ = Σ_τ (K^τ q_τ)_σ,

(A is singular on constants: one vertex per component of M is pinned to 0). du is then the
discrete harmonic representative of the class: closed by construction and co-closed in the weak
sense Σ_τ ∫_τ ∇u_τ·∇φ_σ = 0 for every vertex σ (natural Neumann condition on ∂M).

The cut S_φ = {u ≡ φ mod 1} is, in each tet, the union of the planes u_τ = φ + n (n ∈ Z) of the
linear function u_τ. It is marched by :func:`zeroset.march_tets` on *virtual nodes* (σ, k): the
value of sheet k of vertex σ is u^σ - φ - k, and in tet τ at level n vertex σ sits on sheet
k = n - q_τσ. Around an edge the offsets of its two vertices change by the same integer from tet
to tet, so (σ_a, k_a, σ_b, k_b) is a global key and the crossing parameter is computed from the
same two floats in every tet: the surface welds exactly, as the zero sets of real sections do.
Different φ give disjoint surfaces (parallel planes in every tet).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ...mesh.tetmesh import LOCAL_FACES, TetMesh
from ..bundle.stars import mesh_stars
from ..spectrum.fem import element_matrices, grads_and_volumes
from ..topology.loops import step_triangles
from .zeroset import ZeroSurface, march_tets

__all__ = ["HarmonicCut", "cut_surface", "harmonic_potential", "harmonic_potentials"]


class CutError(ValueError):
    """The cochain is not an integer cocycle on this mesh."""


@dataclass(frozen=True, eq=False)
class HarmonicCut:
    """A discrete harmonic multivalued potential u of an integer class (see module doc)."""

    mesh: TetMesh
    cocycle: np.ndarray  #: (nt,) int64 integer cocycle c
    u: np.ndarray  #: (n,) single-valued part u^σ (pinned to 0 at one vertex per component)
    offsets: np.ndarray  #: (m,4) int64 q_τσ = -p_τσ: u_τ has nodal values u^σ + q_τσ
    residual: float  #: max |A u + b| over all vertices (co-closedness defect)
    energy: float  #: Σ_τ ∫_τ |∇u_τ|² = ‖du‖² in L²

    @cached_property
    def local_values(self) -> np.ndarray:
        """(m,4) nodal values of the local linear functions u_τ."""
        return self.u[self.mesh.tets] + self.offsets

    @cached_property
    def gradient(self) -> np.ndarray:
        """(m,3) du in every tet (model coordinates): the harmonic one-form."""
        g, _ = grads_and_volumes(self.mesh.corners)
        return np.einsum("ti,tid->td", self.local_values, g)

    def face_jumps(self) -> np.ndarray:
        """(nt,) u_b - u_a on every interior triangle (a lower, b higher tet; 0 on ∂M),
        read off the local values: equals -c exactly."""
        mesh = self.mesh
        tt = mesh.triangle_tets
        out = np.zeros(len(tt))
        it = np.flatnonzero(tt[:, 1] >= 0)
        w = self.local_values
        va = _face_value(mesh, w, tt[it, 0], it)
        vb = _face_value(mesh, w, tt[it, 1], it)
        out[it] = vb - va
        return out

    def loop_period(self, loop: np.ndarray) -> float:
        """∮_γ du along the closed dual loop γ (tet ids, consecutive tets adjacent) through the
        shared-face barycentres: Σ_τ u_τ(exit face) - u_τ(entry face); equals ⟨c, γ⟩."""
        loop = np.asarray(loop, dtype=np.int64)
        mesh = self.mesh
        nxt, prv = np.roll(loop, -1), np.roll(loop, 1)
        tri_out = step_triangles(mesh, loop, nxt)
        tri_in = step_triangles(mesh, loop, prv)
        w = self.local_values
        return float((_face_value(mesh, w, loop, tri_out) - _face_value(mesh, w, loop, tri_in))
                     .sum())


def _face_value(mesh: TetMesh, w: np.ndarray, tets: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Mean of the local values of tet ``tets`` at the 3 vertices of its face ``tri``."""
    loc = np.argmax(mesh.tet_triangles[tets] == tri[:, None], axis=1)
    return w[tets[:, None], LOCAL_FACES[loc]].mean(1)


def _offsets(mesh: TetMesh, cocycle: np.ndarray) -> np.ndarray:
    stars = mesh_stars(mesh)  # the forest of make_bundle, reused
    p, res = stars.forest.potential(cocycle[stars.tri].astype(np.float64), wrap=False)
    if np.abs(res).max(initial=0.0) != 0.0:
        raise CutError("the cochain is not closed (not a cocycle): its sum around some "
                       "interior edge is not 0; use topology.integer_cocycles")
    return -np.rint(p).astype(np.int64).reshape(-1, 4)


def _solve(A: sp.csr_matrix, rhs: np.ndarray, free: np.ndarray) -> np.ndarray:
    from ..spectrum.factorizations import SuperLUFactorization

    Af = A[free][:, free].tocsc()
    lu = SuperLUFactorization(Af)
    x = lu.solve(rhs[free])
    x += lu.solve(rhs[free] - Af @ x)  # one step of iterative refinement
    return x


def harmonic_potential(mesh: TetMesh, cocycle: np.ndarray) -> HarmonicCut:
    """The harmonic multivalued potential of the integer class ``cocycle`` (nt,): P1
    minimizer of Σ_τ ∫_τ |∇u_τ|² (in ``mesh.metric``), u^σ pinned to 0 at the lowest vertex of
    each component of M. Raises :class:`CutError` if the cochain is not closed."""
    c = np.asarray(cocycle)
    nt = len(mesh.triangles)
    if c.shape != (nt,):
        raise CutError(f"cocycle must have one value per triangle ({nt}), got {c.shape}")
    if not np.all(np.rint(c) == c):
        raise CutError("cocycle values must be integers")
    c = np.where(mesh.interior_triangles, np.rint(c), 0).astype(np.int64)
    q = _offsets(mesh, c)
    K, _ = element_matrices(mesh, 1)
    n, tets = mesh.n_vertices, mesh.tets
    rows = np.repeat(tets, 4, axis=1).ravel()
    cols = np.tile(tets, (1, 4)).ravel()
    A = sp.coo_matrix((K.ravel(), (rows, cols)), shape=(n, n)).tocsr()
    b = np.bincount(tets.ravel(), weights=np.einsum("tij,tj->ti", K, q).ravel(), minlength=n)
    vc = np.zeros(n, dtype=np.int64)
    vc[tets.ravel()] = np.repeat(mesh.tet_component_labels, 4)
    _, pins = np.unique(vc, return_index=True)
    free = np.ones(n, dtype=bool)
    free[pins] = False
    u = np.zeros(n)
    if free.any():
        u[free] = _solve(A, -b, free)
    w = u[tets] + q
    r = np.bincount(tets.ravel(), weights=np.einsum("tij,tj->ti", K, w).ravel(), minlength=n)
    energy = float(np.einsum("ti,tij,tj->", w, K, w))
    return HarmonicCut(mesh=mesh, cocycle=c, u=u, offsets=q, residual=float(np.abs(r).max()),
                       energy=energy)


def harmonic_potentials(mesh: TetMesh, topology=None) -> list[HarmonicCut]:
    """One harmonic potential per integer generator (``topology.integer_cocycles``)."""
    if topology is None:
        from ..topology.homology import compute_topology

        topology = compute_topology(mesh)
    return [harmonic_potential(mesh, c) for c in topology.integer_cocycles]


def cut_surface(mesh: TetMesh, potential: HarmonicCut, phi: float = 0.0) -> ZeroSurface:
    """The cut S_φ = {u ≡ φ (mod 1)} as a :class:`zeroset.ZeroSurface` (welded topology,
    display geometry, areas). ``welded_keys`` hold the *vertex* pairs of the crossed edges
    (sheets dropped) so that ``topology()['boundary_on_dM']`` works as for zero sets.
    Exact hits of a level (u^σ - φ - k == 0) are perturbed symbolically to the positive side."""
    if potential.mesh is not mesh:
        if potential.mesh.n_tets != mesh.n_tets or not np.array_equal(potential.mesh.tets,
                                                                      mesh.tets):
            raise ValueError("the potential was computed on a different mesh")
    phi = float(np.mod(phi, 1.0))
    q, u = potential.offsets, potential.u
    w = potential.local_values - phi
    n_lo = np.floor(w.min(1)).astype(np.int64)
    n_hi = np.ceil(w.max(1)).astype(np.int64)
    cnt = n_hi - n_lo + 1
    tet = np.repeat(np.arange(mesh.n_tets), cnt)
    start = np.repeat(np.cumsum(cnt) - cnt, cnt)
    lev = n_lo[tet] + (np.arange(tet.size) - start)
    sheet = lev[:, None] - q[tet]  # (k,4) sheet of each corner
    verts = mesh.tets[tet]
    v = (u[verts] - phi) - sheet  # same float for a virtual node in every tet
    s = np.where(v == 0.0, np.finfo(np.float64).tiny, v)
    pos = s > 0
    keep = np.flatnonzero(pos.any(1) & ~pos.all(1))
    tet, verts, sheet, v, s = tet[keep], verts[keep], sheet[keep], v[keep], s[keep]
    if tet.size == 0:
        return _empty(mesh)
    kmin = int(sheet.min())
    code = verts * np.int64(int(sheet.max()) - kmin + 1) + (sheet - kmin)
    ucode, vid = np.unique(code.ravel(), return_inverse=True)
    vid = vid.reshape(-1, 4).astype(np.int64)
    vertex_of = verts.ravel()[np.unique(vid.ravel(), return_index=True)[1]]
    surf = march_tets(mesh, vid, v, s, mesh.corners[tet], tet, len(ucode), 1)
    surf.welded_keys = np.sort(vertex_of[surf.welded_keys], axis=1)
    return surf


def _empty(mesh: TetMesh) -> ZeroSurface:
    z3 = np.zeros((0, 3), dtype=np.int64)
    return ZeroSurface(vertices=np.zeros((0, 3)), triangles=z3, welded_triangles=z3,
                       welded_keys=np.zeros((0, 2), dtype=np.int64),
                       triangle_tets=np.zeros(0, dtype=np.int64), triangle_areas=np.zeros(0),
                       mesh=mesh)


def integer_lift(mesh: TetMesh, topology, basis, h: tuple[int, ...] | list[int]) -> np.ndarray:
    """An integer cocycle c whose reduction mod 2 is the Z2 class Σ h_j γ_j of ``basis``
    (:class:`..topology.naming.ClassBasis`), for its harmonic cut (§10.3). Raises :class:`CutError`
    when there is none (a class with nonzero Bockstein: H_1 has even torsion it sees).

    When the basis is dual to its loops and the integer periods around them are unimodular, c
    is the integer class with period h_j ∈ {0, 1} around loop j (the cut of "flip around A" is
    the Seifert surface of A). Otherwise c = Σ a_k c_k over ``topology.integer_cocycles`` with
    a solved over Z2 from the holonomies around the topology's own dual loops, which detect
    H^1(M;Z2)."""
    from ..topology.naming import integer_dual_basis, loop_periods
    from ..topology.reduction import solve_gf2

    h = np.asarray(h, dtype=np.int64)
    if not h.any():
        raise CutError("the trivial class has no cut: choose a class that flips somewhere")
    Z = np.atleast_2d(np.asarray(topology.integer_cocycles, dtype=np.int64))
    if Z.shape[0] == 0 or Z.shape[1] == 0:
        raise CutError("H_1 of this domain is all torsion, so no class lifts to an integer "
                       "class and there is no harmonic cut")
    if basis.dual and len(basis.loops) == len(h):
        try:
            C = integer_dual_basis(Z, loop_periods(mesh, Z, list(basis.loops), integer=True))
        except ValueError:  # a loop leaves the mesh
            C = None
        if C is not None:
            return h @ C
    own = [np.asarray(lp, dtype=np.int64) for lp in topology.z2_loops]
    cls = (h @ basis.cocycles.astype(np.int64)) % 2
    t = loop_periods(mesh, cls[None, :], own)[0].astype(np.uint8)
    Hint = loop_periods(mesh, Z, own, integer=True)
    a = solve_gf2((Hint % 2).T.astype(np.uint8), t)
    if a is None:
        torsion = ", ".join(f"Z{x}" for x in topology.h1_torsion) or "torsion"
        raise CutError(f"the chosen class does not lift to an integer class (H_1 has "
                       f"{torsion}), so it has no harmonic cut")
    return a.astype(np.int64) @ Z
