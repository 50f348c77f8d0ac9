"""Reference-element data of the P1 and P2 Lagrange tetrahedra (used by fem and zeroset).

Barycentric coordinates: a point x of a tet τ with corners x_0..x_3 is ``x = Σ_i λ_i x_i`` with
``λ_i ≥ 0``, ``Σ_i λ_i = 1``. Everything here is stated in λ, which an affine map τ̂ → τ leaves
unchanged, so it holds on every tet. The reference tet τ̂ has corners 0, e1, e2, e3 (positively
oriented, volume 1/6).

Local nodes, in the order of every local DOF table (``fem.tet_dofs``, ``Bundle.psi_p2``):

* P1: the 4 vertices; node i sits at λ = e_i.
* P2: the 4 vertices, then the 6 edge midpoints in ``LOCAL_EDGES`` order (01, 02, 03, 12, 13,
  23) of core/mesh/tetmesh.py; node 4 + e sits at λ = (e_i + e_j)/2 for ``LOCAL_EDGES[e] = (i, j)``.

Nodal bases (φ_n(node m) = δ_nm): P1 ``φ_i = λ_i``; P2 ``φ_i = λ_i (2λ_i - 1)`` (vertices) and
``φ_{4+e} = 4 λ_i λ_j`` (midpoints), written as homogeneous quadratic forms ``φ_n = λᵀ Q_n λ``
(using Σλ = 1). Moments: ``∫_τ λ^α dx = 6|τ| α!/(|α|+3)!`` with ``α! = Π_i α_i!``.

P2 sub-tets (for the piecewise-linear interpolant of the 10 nodal values): the midpoints cut a
tet into 4 corner tets (a vertex and the midpoints of its 3 edges) and an inner octahedron whose
vertices are the 6 midpoints; its 3 diagonals join the midpoints of opposite edges (01-23, 02-13,
03-12). Cutting the octahedron along one diagonal gives 4 more tets around it; the shortest
diagonal gives the best-shaped ones. All 8 sub-tets have volume |τ|/8 (Bey's red refinement).
"""

from __future__ import annotations

import itertools
from math import factorial

import numpy as np
from scipy.special import roots_jacobi

from ...mesh.tetmesh import LOCAL_EDGES

__all__ = ["OPPOSITE_EDGES", "P2_QUADRATIC_FORMS", "P2_SUBTETS", "REFERENCE_MATRICES",
           "barycentric_moments", "basis_values", "node_positions", "p2_cells",
           "reference_nodes", "shortest_diagonal", "tet_quadrature"]


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


# ---------------------------------------------------------------------- nodes
def node_positions(corners: np.ndarray, order: int) -> np.ndarray:
    """Positions (..., p, d) of the local nodes of tets with corners (..., 4, d): P1 (p = 4) the
    corners, P2 (p = 10) the corners then the ``LOCAL_EDGES`` midpoints. With ``np.eye(4)`` as
    corners this gives the nodes' barycentric coordinates."""
    corners = np.asarray(corners, dtype=np.float64)
    if order == 1:
        return corners
    if order == 2:
        mid = 0.5 * (corners[..., LOCAL_EDGES[:, 0], :] + corners[..., LOCAL_EDGES[:, 1], :])
        return np.concatenate([corners, mid], axis=-2)
    raise ValueError(f"order must be 1 or 2, not {order!r}")


def reference_nodes(order: int) -> np.ndarray:
    """(p,3) local nodes of the reference tet with corners 0, e1, e2, e3 (see module doc)."""
    return node_positions(np.vstack([np.zeros(3), np.eye(3)]), order)


# ---------------------------------------------------------------------- basis and integrals
def _p2_quadratic_forms() -> np.ndarray:
    """Q (10,4,4) symmetric: φ_n = λᵀ Q_n λ (homogeneous in the barycentrics λ)."""
    Q = np.zeros((10, 4, 4))
    for i in range(4):  # λi(2λi - 1) = 2λi² - λi Σ_l λl
        Q[i, i, i] = 1.0
        for j in range(4):
            if j != i:
                Q[i, i, j] = Q[i, j, i] = -0.5
    for e, (i, j) in enumerate(LOCAL_EDGES):  # 4 λi λj
        Q[4 + e, i, j] = Q[4 + e, j, i] = 2.0
    return Q


#: (10,4,4) the P2 basis as quadratic forms in λ: φ_n = λᵀ Q_n λ
P2_QUADRATIC_FORMS = _frozen(_p2_quadratic_forms())


def basis_values(order: int, lam: np.ndarray) -> np.ndarray:
    """(p,) values of the P1 (p = 4) or P2 (p = 10) basis at the point with barycentrics lam."""
    if order == 1:
        return np.asarray(lam, dtype=np.float64)
    return np.einsum("nab,a,b->n", P2_QUADRATIC_FORMS, lam, lam)


def barycentric_moments(deg: int) -> np.ndarray:
    """E (4,)*deg: E[a,b,...] = (1/|τ|) ∫_τ λ_a λ_b ... (deg indices) = 6 α!/(deg+3)!, α the
    multiplicities of the indices."""
    E = np.zeros((4,) * deg)
    for idx in itertools.product(range(4), repeat=deg):
        alpha = np.bincount(np.array(idx), minlength=4)
        E[idx] = 6.0 * np.prod([factorial(a) for a in alpha]) / factorial(deg + 3)
    return E


def _reference_matrices(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C, D, Mref) with ∇φ_n = Σ_{k,l} C[n,k,l] λ_l ∇λ_k, so that in the Euclidean metric
    ``K^τ_nm = |τ| Σ_kq D[n,m,k,q] ∇λ_k·∇λ_q`` and ``M^τ = |τ| Mref``."""
    E2 = barycentric_moments(2)
    if order == 1:
        C = np.zeros((4, 4, 4))
        for n in range(4):
            C[n, n, :] = 1.0  # ∇λ_n = Σ_l λ_l ∇λ_n
        Mref = E2
    elif order == 2:
        Q = P2_QUADRATIC_FORMS
        C = 2.0 * Q
        Mref = np.einsum("nab,mcd,abcd->nm", Q, Q, barycentric_moments(4))
    else:
        raise ValueError(f"order must be 1 or 2, not {order!r}")
    D = np.einsum("nkl,mqr,lr->nmkq", C, C, E2)
    return _frozen(C), _frozen(D), _frozen(Mref)


#: order -> (C, D, Mref), see :func:`_reference_matrices`
REFERENCE_MATRICES = {1: _reference_matrices(1), 2: _reference_matrices(2)}


def tet_quadrature(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Conical-product (collapsed Gauss–Jacobi, Stroud) rule on a tet, exact for polynomials of
    total degree ≤ ``degree``, positive weights: barycentric points (q,4) and weights (q,)
    summing to 1 (so ∫_τ f ≈ |τ| Σ w f(λ))."""
    n = max(1, (degree + 2) // 2)
    rules = []
    for a in (2, 1, 0):  # weights (1-u)^a du on [0,1]
        x, w = roots_jacobi(n, a, 0)
        rules.append(((1 + x) / 2, w / 2 ** (a + 1)))
    (u1, w1), (u2, w2), (u3, w3) = rules
    U1, U2, U3 = (g.ravel() for g in np.meshgrid(u1, u2, u3, indexing="ij"))
    W = np.einsum("i,j,k->ijk", w1, w2, w3).ravel()
    x1 = U1
    x2 = U2 * (1 - U1)
    x3 = U3 * (1 - U1) * (1 - U2)
    lam = np.stack([1 - x1 - x2 - x3, x1, x2, x3], axis=1)
    return lam, W * 6.0


# ---------------------------------------------------------------------- P2 sub-tets
#: (3,2) the pairs of opposite edges (indices into LOCAL_EDGES): 01-23, 02-13, 03-12; their
#: midpoints (P2 nodes 4 + e) span the 3 diagonals of the inner octahedron
OPPOSITE_EDGES = _frozen(np.array([[0, 5], [1, 4], [2, 3]], dtype=np.int64))


def _p2_subtets() -> np.ndarray:
    """(3,8,4) local P2 node indices of the 8 positively oriented sub-tets, one table per choice
    d of the octahedron's diagonal (midpoints of the edges ``OPPOSITE_EDGES[d]``): first the 4
    corner tets (vertex i with the midpoints of its 3 edges), then the 4 tets around the
    diagonal, each with one edge of the equator (the ring of the other 4 midpoints)."""
    ref = reference_nodes(2)
    corner = [[0, 4, 5, 6], [4, 1, 7, 8], [5, 7, 2, 9], [6, 8, 9, 3]]
    opposite = [tuple(4 + OPPOSITE_EDGES[d]) for d in range(3)]  # (4,9), (5,8), (6,7)
    out = np.zeros((3, 8, 4), dtype=np.int64)
    for d in range(3):
        a, b = opposite[d]
        (p, p2), (q, q2) = [opposite[k] for k in range(3) if k != d]
        ring = [p, q, p2, q2]
        sub = corner + [[a, b, ring[i], ring[(i + 1) % 4]] for i in range(4)]
        for s in sub:
            if np.linalg.det(ref[s[1:]] - ref[s[0]]) < 0:
                s[2], s[3] = s[3], s[2]
        out[d] = sub
    return out


#: (3,8,4) the 8 sub-tets of a P2 tet for each diagonal choice, see :func:`_p2_subtets`
P2_SUBTETS = _frozen(_p2_subtets())


def shortest_diagonal(nodes: np.ndarray) -> np.ndarray:
    """(k,) the diagonal (index into ``OPPOSITE_EDGES`` and ``P2_SUBTETS``) of the inner
    octahedron with the shortest Euclidean length, for P2 node positions (k,10,3); ties go to
    the lower index."""
    mid = nodes[:, 4:]
    diag = np.stack([np.linalg.norm(mid[:, a] - mid[:, b], axis=1) for a, b in OPPOSITE_EDGES],
                    axis=1)
    return np.argmin(diag, axis=1)


def p2_cells(nodes: np.ndarray, *per_node: np.ndarray) -> tuple[np.ndarray, ...]:
    """The linear cells of P2 tets: the 8 sub-tets of each (``P2_SUBTETS`` along its
    :func:`shortest_diagonal`), for local node positions ``nodes`` (k,10,3) and any arrays of
    per-node values (k,10). Returns (positions (8k,4,3), each array as (8k,4), the diagonals
    (k,)); cell 8 i + j is sub-tet j of tet i."""
    d = shortest_diagonal(nodes)
    sub = P2_SUBTETS[d]  # (k,8,4) local node ids
    r = np.arange(len(nodes))[:, None, None]
    return (nodes[r, sub].reshape(-1, 4, nodes.shape[-1]),
            *(a[r, sub].reshape(-1, 4) for a in per_node), d)
