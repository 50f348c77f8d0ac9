"""Topology of a tetrahedral 3-manifold from its dual complex (stage 1, paper §8).

The interior dual complex D of a mesh of M (dual vertices = tets, dual edges = interior
triangles, dual 2-cells = interior edges) is a deformation retract of M, so

* π1/H_1(M;Z) is presented by generators = dual edges outside a dual spanning forest
  (``cotree`` triangles) and one relation per interior edge: the cycle of tets around it,
  where a cotree triangle enters with +1 when the traversal crosses it from its lower tet to
  its higher tet (the dual-edge orientation of core/mesh/tetmesh.py) and -1 otherwise;
* a cochain c on triangles (0 on tree and boundary triangles) is a cocycle iff it satisfies
  every relation: Σ ±c(η) = 0 around every interior edge (mod 2 for Z2);
* χ(M) = V - E + F - T, b0 = components, b3 = closed orientable components, b1 = rank H_1,
  b2 = χ - b0 + b1 + b3.

The relation matrix R (interior edges x cotree triangles) is reduced by Tietze moves, all
vectorized: *peeling* (a relation with one remaining generator, coefficient ±1, kills it) and
*contraction* (relations x_a = ±x_b identify generators along a spanning forest of their graph,
with signs from a doubled-graph 2-colouring; the substituted relations are re-summed, so a
generator met twice gets coefficient 0 or ±2). What remains is small and goes to an exact
Smith normal form: H_1 = Z^r ⊕ ⊕ Z/d_i. Every original generator maps to ±(one surviving
generator) or 0, so cocycles of the reduced presentation lift exactly; the lift is verified
to be closed on the full mesh.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

from ...mesh.tetmesh import LOCAL_EDGES, LOCAL_FACES, TetMesh
from .loops import loop_holonomy, tree_loops
from .reduction import (
    TopologyError,
    canonical_matrix,
    contract_relations,
    diagonalize,
    invariant_factors,
    peel,
    rref_gf2,
    two_colour,
)

#: for local edge j (LOCAL_EDGES order), the two other local vertices (c, d), c < d
_OTHER = np.array([[2, 3], [1, 3], [1, 2], [0, 3], [0, 2], [0, 1]], dtype=np.int64)
#: parity of the permutation (a, b, c, d) of (0, 1, 2, 3) for local edge j = (a, b)
_PAR = np.array([1, -1, 1, 1, -1, 1], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class Topology:
    """Homology of M and explicit (co)cycles on the dual complex.

    ``z2_cocycles[i]`` and ``integer_cocycles[i]`` are (nt,) dual 1-cochains on triangles
    (value on the dual edge oriented lower tet → higher tet; 0 on boundary triangles),
    closed around every interior edge. ``z2_loops[j]`` is a closed dual loop (tet ids,
    consecutive tets share a triangle, last adjacent to first) and ``pairing[i, j]`` the Z2
    holonomy of cocycle i around loop j (the identity matrix).
    """

    betti: tuple[int, int, int, int]
    euler_characteristic: int
    orientable: bool
    h1_rank: int
    h1_torsion: tuple[int, ...]
    n_z2: int
    z2_cocycles: np.ndarray  #: (g, nt) uint8
    z2_loops: tuple[np.ndarray, ...]  #: g arrays of tet ids
    pairing: np.ndarray  #: (g, g) uint8, holonomy of cocycle i around loop j
    integer_cocycles: np.ndarray  #: (r, nt) int64, basis of Hom(H_1, Z)
    orientation_character: np.ndarray  #: (nt,) uint8, w1: 1 where the tet orientations clash
    tet_orientation: np.ndarray  #: (m,) int8 ±1, a coherent orientation where one exists
    n_components: int
    n_boundary_components: int
    closed: bool
    stats: dict = field(default_factory=dict)  #: reduction sizes and per-step seconds
    #: (t, nt) int64: cochains c_i closed mod torsion_orders[i], one per cyclic torsion summand
    #: Z_{d_i} of H_1; exp(2πi k c_i / d_i) is a flat U(1) connection with holonomy a d_i-th
    #: root of unity (a character of the torsion subgroup)
    torsion_cocycles: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    torsion_orders: tuple[int, ...] = ()

    @property
    def z2_generators(self) -> int:
        return self.n_z2

    def summary(self) -> dict:
        """JSON-ready summary (keys of the CLI contract)."""
        return {
            "orientable": bool(self.orientable),
            "betti": [int(b) for b in self.betti],
            "euler_characteristic": int(self.euler_characteristic),
            "h1": {"rank": int(self.h1_rank), "torsion": [int(t) for t in self.h1_torsion]},
            "z2_generators": int(self.n_z2),
            "components": int(self.n_components),
            "boundary_components": int(self.n_boundary_components),
            "closed": bool(self.closed),
            "loop_lengths": [int(len(lp)) for lp in self.z2_loops],
        }


# ---------------------------------------------------------------------- helpers
def _face_signs(mesh: TetMesh) -> np.ndarray:
    """(m,4) ±1: orientation induced by the positive tet on local face i, relative to the
    sorted vertex order of the triangle (∂[v0..v3] = Σ (-1)^i [.. v̂_i ..])."""
    ids = mesh.tets[:, LOCAL_FACES]  # (m,4,3)
    x, y, z = ids[..., 0], ids[..., 1], ids[..., 2]
    par = np.sign((y - x) * (z - x) * (z - y))
    return par * np.array([1, -1, 1, -1], dtype=np.int64)


# ---------------------------------------------------------------------- dual tree, orientation
def _dual_forest(mesh: TetMesh) -> tuple[np.ndarray, np.ndarray]:
    """BFS spanning forest of the dual graph: parent tet (m,) (-1 at roots) and the triangle
    to the parent (m,) (-1 at roots)."""
    m = mesh.n_tets
    tt = mesh.triangle_tets[mesh.interior_triangles]
    _, roots = np.unique(mesh.tet_component_labels, return_index=True)
    r = np.concatenate([tt[:, 0], np.full(roots.size, m)])
    c = np.concatenate([tt[:, 1], roots])
    g = coo_matrix((np.ones(r.size, dtype=np.int8), (r, c)), shape=(m + 1, m + 1)).tocsr()
    _, pred = breadth_first_order(g, m, directed=False, return_predecessors=True)
    pred = pred[:m].astype(np.int64)
    pred[pred == m] = -1
    if np.any(pred < -1):
        raise TopologyError("dual BFS did not reach every tet")
    kids = np.flatnonzero(pred >= 0)
    hit = mesh.tet_neighbors[kids] == pred[kids, None]
    loc = np.argmax(hit, axis=1)
    ptri = np.full(m, -1, dtype=np.int64)
    ptri[kids] = mesh.tet_triangles[kids, loc]
    return pred, ptri


def _orientation(mesh: TetMesh, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tet signs ε (m,) coherent along the dual forest and the orientation character
    w1 (nt,) uint8: 1 on interior triangles whose two tets induce the same vertex order
    (after applying ε). M (a component) is orientable iff w1 vanishes (on it)."""
    m = mesh.n_tets
    sig = _face_signs(mesh)
    kids = np.flatnonzero(pred >= 0)
    par = pred[kids]
    loc = np.argmax(mesh.tet_neighbors[kids] == par[:, None], axis=1)
    loc_p = mesh.tet_face_local[kids, loc]
    same = sig[kids, loc] == sig[par, loc_p]  # same induced order -> opposite ε needed
    bits = two_colour(m, kids, par, same)
    eps = 1 - 2 * bits
    lab = mesh.tet_component_labels
    _, first = np.unique(lab, return_index=True)
    eps = eps * eps[first][lab]  # lowest tet of each component keeps its orientation
    t, i = np.nonzero(mesh.tet_neighbors > np.arange(m)[:, None])
    nb = mesh.tet_neighbors[t, i]
    j = mesh.tet_face_local[t, i]
    w1 = np.zeros(len(mesh.triangles), dtype=np.uint8)
    w1[mesh.tet_triangles[t, i]] = (eps[t] * sig[t, i] == eps[nb] * sig[nb, j])
    return eps.astype(np.int8), w1


def _exit_table(mesh: TetMesh, eps: np.ndarray) -> np.ndarray:
    """(m,6): for tet τ and its local edge j = (a,b), the triangle through which a
    positive-sense traversal around the edge (oriented low id → high id) leaves τ. With the
    tet's sign ε, (a,b,c,d) of parity π is positive iff ε·π·[id_a<id_b] > 0, and then the
    traversal leaves through the face opposite c; otherwise through the one opposite d."""
    ids = mesh.tets
    dirsign = np.where(ids[:, LOCAL_EDGES[:, 0]] < ids[:, LOCAL_EDGES[:, 1]], 1, -1)
    rot = eps.astype(np.int64)[:, None] * _PAR[None, :] * dirsign
    loc = np.where(rot > 0, _OTHER[None, :, 0], _OTHER[None, :, 1])
    return np.take_along_axis(mesh.tet_triangles, loc, axis=1)


def edge_relations(mesh: TetMesh, eps: np.ndarray | None = None,
                   w1: np.ndarray | None = None, general: bool = False
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boundaries of the dual 2-cells: for every interior edge e and triangle η around it,
    ``(edge, triangle, coefficient ±1)`` with coefficient +1 when a consistent traversal of the
    cycle of tets around e crosses η from its lower tet to its higher tet.

    A cochain c is closed iff Σ coefficient·c(η) = 0 for every interior edge.

    Fast path (coherently oriented mesh, w1 = 0): every tet around e is left through exactly
    one of its two faces on e (the rotation sense of the oriented tet), so the entries are one
    per (tet, interior local edge). Otherwise (``general``, or w1 ≠ 0) the cycles are followed
    through the star links and their traversal senses fixed by a 2-colouring."""
    if eps is None or w1 is None:
        eps, w1 = _orientation(mesh, _dual_forest(mesh)[0])
    eps = eps.astype(np.int64)
    if not general and not w1.any():
        tri = _exit_table(mesh, eps).ravel()
        e = mesh.tet_edges.ravel()
        inner = np.flatnonzero(~mesh.boundary_edge_mask[e])
        tri, e = tri[inner], e[inner]
        coef = np.where(mesh.triangle_tets[tri, 0] == inner // 6, 1, -1).astype(np.int64)
        return e, tri, coef
    a, b, tri = mesh.star_links("edge")
    e = mesh.tet_edges.ravel()[a]
    inner = ~mesh.boundary_edge_mask[e]
    a, b, tri, e = a[inner], b[inner], tri[inner], e[inner]
    exits = _exit_table(mesh, eps).ravel()
    out_a = exits[a] == tri
    out_b = exits[b] == tri
    mism = out_a == out_b  # both leave or both enter: orientation clash across tri
    if mism.any():
        sel = np.flatnonzero(np.isin(e, np.unique(e[mism])))
        nodes, inv = np.unique(np.concatenate([a[sel], b[sel]]), return_inverse=True)
        ia, ib = inv[: sel.size], inv[sel.size:]
        flipn = two_colour(nodes.size, ia, ib, mism[sel]).astype(bool)
        out_a[sel] ^= flipn[ia]
        out_b[sel] ^= flipn[ib]
        if np.any(out_a == out_b):
            raise TopologyError("could not orient the cycles of tets around interior edges")
    return e, tri, np.where(out_a, 1, -1).astype(np.int64)


def closedness_defect(mesh: TetMesh, cochains: np.ndarray, modulus: int = 0,
                      relations: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                      ) -> np.ndarray:
    """Per cochain, the number of interior edges around which Σ ±c(η) ≠ 0 (mod ``modulus``
    when it is > 0). All zeros means every cochain is closed."""
    e, tri, coef = relations if relations is not None else edge_relations(mesh)
    ne, nt = len(mesh.edges), len(mesh.triangles)
    c = np.atleast_2d(np.asarray(cochains, dtype=np.int64))
    B = coo_matrix((coef, (e, tri)), shape=(ne, nt)).tocsr()  # signed: exact mod any n
    s = B @ c.T
    if modulus:
        s = s % modulus
    return np.count_nonzero(s, axis=0)


# ---------------------------------------------------------------------- main
def compute_topology(mesh: TetMesh) -> Topology:
    """H_1(M;Z), Betti numbers, orientability and explicit bases of H^1(M;Z2) and of
    Hom(H_1(M),Z) as closed dual cochains, with dual loops paired to the Z2 basis."""
    tm: dict[str, float] = {}
    t0 = time.perf_counter()
    m, nt = mesh.n_tets, len(mesh.triangles)
    interior = mesh.interior_triangles
    pred, ptri = _dual_forest(mesh)
    tm["tree"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    eps, w1 = _orientation(mesh, pred)
    lab = mesh.tet_component_labels
    ncomp = mesh.n_components
    bad_comp = np.zeros(ncomp, dtype=bool)
    bad_comp[lab[mesh.triangle_tets[w1.astype(bool), 0]]] = True
    open_comp = np.zeros(ncomp, dtype=bool)
    open_comp[lab[mesh.triangle_tets[mesh.boundary_triangles, 0]]] = True
    tm["orientation"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    rel = edge_relations(mesh, eps, w1)
    e, tri, coef = rel
    tm["relations"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    is_tree = np.zeros(nt, dtype=bool)
    is_tree[ptri[ptri >= 0]] = True
    gen_tri = np.flatnonzero(interior & ~is_tree)
    G = gen_tri.size
    gen_of = np.full(nt, -1, dtype=np.int64)
    gen_of[gen_tri] = np.arange(G)
    ne = len(mesh.edges)
    sel = gen_of[tri] >= 0
    rows, cols, vals = canonical_matrix(e[sel], gen_of[tri[sel]], coef[sel], (ne, G))
    alive = np.ones(G, dtype=bool)
    peeled = np.zeros(G, dtype=bool)
    rep = np.arange(G, dtype=np.int64)
    sgn = np.ones(G, dtype=np.int64)
    peel_rounds, contractions = 0, 0
    while True:
        rows, cols, vals, r = peel(rows, cols, vals, ne, alive, peeled)
        peel_rounds += r
        out = contract_relations(rows, cols, vals, ne, alive, rep, sgn)
        if out is None:
            break
        contractions += 1
        rows, cols, vals = out
    final = np.flatnonzero(alive)
    col_of = np.full(G, -1, dtype=np.int64)
    col_of[final] = np.arange(final.size)
    urows, rinv = np.unique(rows, return_inverse=True)
    R = np.zeros((urows.size, final.size), dtype=np.int64)
    np.add.at(R, (rinv, col_of[cols]), vals)
    tm["reduce"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    diag, V = diagonalize(R) if R.size else ([], np.identity(final.size, dtype=object))
    rank_R = len(diag)
    h1_rank = final.size - rank_R
    torsion = tuple(d for d in invariant_factors(diag) if d > 1)
    z2_cols = [j for j, d in enumerate(diag) if d % 2 == 0] + list(range(rank_R, final.size))
    N = (np.array(V[:, z2_cols] % 2, dtype=np.int64) if z2_cols
         else np.zeros((final.size, 0), dtype=np.int64))
    K = np.array(V[:, rank_R:], dtype=object)
    tor_idx = [j for j, d in enumerate(diag) if abs(d) > 1]
    tor_orders = tuple(abs(int(diag[j])) for j in tor_idx)
    T = np.array([[int(x) % d for x in V[:, j]] for j, d in zip(tor_idx, tor_orders,
                                                                   strict=True)],
                 dtype=np.int64).reshape(len(tor_idx), final.size)  # (t, final), reduced mod d
    tm["smith"] = time.perf_counter() - t1

    # ---- lift to triangles: generator x -> sgn[x]·(surviving rep[x]) or 0 if rep[x] peeled
    t1 = time.perf_counter()
    live = ~peeled[rep]
    src_col = col_of[rep]
    g = N.shape[1]
    z2 = np.zeros((g, nt), dtype=np.uint8)
    if g:
        nf, piv = rref_gf2(N.T)  # rows = new basis, identity on pivot generators
        if piv.size < g:
            raise TopologyError("Z2 cocycles are not independent")
        vals2 = np.zeros((g, G), dtype=np.uint8)
        vals2[:, live] = nf[:, src_col[live]]
        z2[:, gen_tri] = vals2
        loop_gens = final[piv]
        loops = tree_loops(pred, mesh.triangle_tets[gen_tri[loop_gens], 0],
                            mesh.triangle_tets[gen_tri[loop_gens], 1])
    else:
        loops = []
    r = K.shape[1]
    zi = np.zeros((r, nt), dtype=np.int64)
    if r:
        if np.max(np.abs(K)) >= 2**62:
            raise TopologyError("integer cocycle coefficients overflow int64")
        Ki = K.astype(np.int64)
        vi = np.zeros((r, G), dtype=np.int64)
        vi[:, live] = Ki[src_col[live]].T * sgn[live]
        zi[:, gen_tri] = vi
    zt = np.zeros((len(tor_orders), nt), dtype=np.int64)
    if tor_orders:
        vt = np.zeros((len(tor_orders), G), dtype=np.int64)
        vt[:, live] = T[:, src_col[live]] * sgn[live]
        zt[:, gen_tri] = vt % np.array(tor_orders)[:, None]
    pairing = (np.stack([loop_holonomy(mesh, z2, lp) for lp in loops], axis=1)
               if g else np.zeros((0, 0), dtype=np.uint8))
    tm["lift"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    if g and closedness_defect(mesh, z2, 2, rel).any():
        raise TopologyError("a Z2 cocycle is not closed (internal error)")
    if r and closedness_defect(mesh, zi, 0, rel).any():
        raise TopologyError("an integer cocycle is not closed (internal error)")
    for c, d in zip(zt, tor_orders, strict=True):
        if closedness_defect(mesh, c, d, rel).any():
            raise TopologyError(f"a Z{d} torsion cocycle is not closed (internal error)")
    if g and not np.array_equal(pairing, np.eye(g, dtype=np.uint8)):
        raise TopologyError("cocycle/loop pairing is not the identity (internal error)")
    tm["verify"] = time.perf_counter() - t1

    chi = mesh.n_vertices - len(mesh.edges) + nt - m
    b0 = ncomp
    b3 = int(np.count_nonzero(~open_comp & ~bad_comp))
    b1 = h1_rank
    b2 = chi - b0 + b1 + b3
    tm["total"] = time.perf_counter() - t0
    stats = {
        "generators": int(G), "relations": int(np.count_nonzero(~mesh.boundary_edge_mask)),
        "reduced_shape": tuple(int(x) for x in R.shape), "peel_rounds": int(peel_rounds),
        "contractions": int(contractions), "seconds": tm,
    }
    return Topology(
        betti=(int(b0), int(b1), int(b2), int(b3)),
        euler_characteristic=int(chi),
        orientable=not bad_comp.any(),
        h1_rank=int(h1_rank),
        h1_torsion=torsion,
        n_z2=int(g),
        z2_cocycles=z2,
        z2_loops=tuple(loops),
        pairing=pairing.astype(np.uint8),
        integer_cocycles=zi,
        orientation_character=w1,
        tet_orientation=eps,
        n_components=int(ncomp),
        n_boundary_components=int(mesh.n_boundary_components),
        closed=bool(mesh.closed),
        stats=stats,
        torsion_cocycles=zt,
        torsion_orders=tor_orders,
    )
