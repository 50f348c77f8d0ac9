"""Stage 1 (topology) against independent truth: known homology of balls, solid tori, link
complements, the flat 3-torus and three other platycosms (glued, two non-orientable), and the
Smith normal form of matrices with known invariants."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from flatbundle.core.mesh.structured import box_mesh, torus3_mesh
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.stages.topology.homology import (
    closedness_defect,
    compute_topology,
    edge_relations,
)
from flatbundle.core.stages.topology.loops import (
    holonomy_along_polyline,
    loop_holonomy,
    loop_polyline,
)
from flatbundle.core.stages.topology.reduction import smith_normal_form

# ---------------------------------------------------------------------- meshes


def carve(n: int, keep) -> TetMesh:
    """Kuhn tets of the n^3 unit-box grid whose cube (i,j,k) satisfies keep(i, j, k)."""
    box = box_mesh(n)
    i, j, k = np.floor(box.corners.mean(1) * n).astype(np.int64).T
    return TetMesh.from_arrays(box.points, box.tets[keep(i, j, k)])


def square_ring(u, v, lo, hi):
    """Border of the square [lo, hi]^2 in the (u, v) cube coordinates."""
    inside = (u >= lo) & (u <= hi) & (v >= lo) & (v <= hi)
    return inside & ((u == lo) | (u == hi) | (v == lo) | (v == hi))


def ring_a(i, j, k):  # horizontal ring, hole = cubes 3..5 x 3..5 in layer k = 4
    return square_ring(i, j, 2, 6) & (k == 4)


def ring_b(i, j, k):  # vertical ring in the plane i = 4, through the hole of ring A
    jj, kk = j - 4, k - 2
    inside = (jj >= 0) & (jj <= 4) & (kk >= 0) & (kk <= 4)
    return (i == 4) & inside & ((jj == 0) | (jj == 4) | (kk == 0) | (kk == 4))


def kuhn_offsets(reflect_x: bool = False) -> np.ndarray:
    out = np.zeros((6, 4, 3), dtype=np.int64)
    for t, p in enumerate(itertools.permutations(range(3))):
        for s in range(3):
            out[t, s + 1] = out[t, s]
            out[t, s + 1, p[s]] += 1
    if reflect_x:
        out[..., 0] = 1 - out[..., 0]
    return out


def platycosm(n: int, kind: str) -> TetMesh:
    """R^3 / <t_x, t_z, g> glued from the box [0,n]^3: x and z faces by translation, the face
    y = n to y = 0 by the glide g = (translation by n in y) ∘ A with
    kind 'torus': A = id (3-torus), 'klein': x -> -x (first amphicosm, Klein bottle x S^1;
    cubes alternate between Kuhn and x-mirrored Kuhn so the y faces match),
    'dicosm': (x, z) -> (-x, -z) (half-turn space), 'swap': x <-> z (second amphicosm)."""
    cells = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    off = np.where((kind == "klein") & (cells[:, 0] % 2 == 1)[:, None, None, None],
                   kuhn_offsets(True)[None], kuhn_offsets()[None])
    corners = (cells[:, None, None, :] + off).reshape(-1, 4, 3)
    i, j, k = corners[..., 0], corners[..., 1], corners[..., 2]
    wrap = j == n
    if kind in ("klein", "dicosm"):
        i = np.where(wrap, -i, i)
    if kind == "dicosm":
        k = np.where(wrap, -k, k)
    if kind == "swap":
        i, k = np.where(wrap, k, i), np.where(wrap, i, k)
    j = np.where(wrap, 0, j)
    vid = ((i % n) * n + j) * n + (k % n)
    grid = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return TetMesh.from_arrays(grid / n, vid, corner_coords=corners / n, name=kind)


def check_cocycles(mesh: TetMesh, top) -> None:
    """Independent checks: closed under the general (star-link) relations, zero on boundary
    triangles, pairing = identity recomputed from the loops, loops closed and adjacent."""
    rel = edge_relations(mesh, general=True)
    g = top.n_z2
    assert top.z2_cocycles.shape == (g, len(mesh.triangles))
    assert top.integer_cocycles.shape == (top.h1_rank, len(mesh.triangles))
    if g:
        assert not closedness_defect(mesh, top.z2_cocycles, 2, rel).any()
        assert not top.z2_cocycles[:, mesh.boundary_triangles].any()
        hol = np.stack([loop_holonomy(mesh, top.z2_cocycles, lp) for lp in top.z2_loops], 1)
        assert np.array_equal(hol, np.eye(g, dtype=np.uint8))
        assert np.array_equal(top.pairing, np.eye(g, dtype=np.uint8))
        for lp in top.z2_loops:
            nxt = np.roll(lp, -1)
            assert (mesh.tet_neighbors[lp] == nxt[:, None]).any(1).all()
    if top.h1_rank:
        assert not closedness_defect(mesh, top.integer_cocycles, 0, rel).any()
        assert not top.integer_cocycles[:, mesh.boundary_triangles].any()


# ---------------------------------------------------------------------- tests


def test_smith_normal_form_known_invariants():
    rng = np.random.default_rng(0)

    def scramble(d: np.ndarray) -> np.ndarray:
        a = d.copy()
        for _ in range(30):  # random unimodular row / column operations
            i, j = rng.choice(a.shape[0], 2, replace=False)
            a[i] += int(rng.integers(-2, 3)) * a[j]
            p, q = rng.choice(a.shape[1], 2, replace=False)
            a[:, p] += int(rng.integers(-2, 3)) * a[:, q]
        return a

    assert smith_normal_form(scramble(np.diag([5, 5, 5]))) == (5, 5, 5)
    assert smith_normal_form(np.array([[2, 4], [6, 8]])) == (2, 4)
    assert smith_normal_form(scramble(np.diag([2, 3, 0, 1]))) == (1, 1, 6)  # Z2+Z3 = Z6
    assert smith_normal_form(scramble(np.diag([4, 6, 10]))) == (2, 2, 60)
    d = np.zeros((3, 5), dtype=np.int64)
    d[0, 0], d[1, 1] = 1, 12
    assert smith_normal_form(scramble(d)) == (1, 12)
    assert smith_normal_form(np.zeros((2, 2), dtype=np.int64)) == ()


def test_single_tet_and_ball_are_trivial():
    tet = TetMesh.from_arrays(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]),
                              np.array([[0, 1, 2, 3]]))
    for mesh in (tet, box_mesh(5)):
        top = compute_topology(mesh)
        assert top.betti == (1, 0, 0, 0)
        assert (top.h1_rank, top.h1_torsion, top.n_z2) == (0, (), 0)
        assert top.orientable and top.z2_cocycles.shape == (0, len(mesh.triangles))
        assert top.z2_loops == () and top.pairing.shape == (0, 0)
        assert top.summary()["h1"] == {"rank": 0, "torsion": []}


def test_flat_three_torus():
    mesh = torus3_mesh(4)
    top = compute_topology(mesh)
    assert top.betti == (1, 3, 3, 1) and top.euler_characteristic == 0
    assert top.orientable and top.closed
    assert (top.h1_rank, top.h1_torsion, top.n_z2) == (3, (), 3)  # 2^3 = 8 real bundles
    check_cocycles(mesh, top)
    # straight loops along the axes (ends glued): integer periods form a unimodular matrix
    y0, z0 = 0.37, 0.41
    t = np.linspace(0.0, 1.0, 200, endpoint=False)
    lines = [np.stack([t, np.full_like(t, y0), np.full_like(t, z0)], 1)[:, perm]
             for perm in ([0, 1, 2], [1, 0, 2], [1, 2, 0])]
    per = np.stack([holonomy_along_polyline(mesh, top.integer_cocycles, p, integer=True,
                                            closed=False) for p in lines], 1)
    assert round(abs(np.linalg.det(per))) == 1
    z2 = np.stack([holonomy_along_polyline(mesh, top.z2_cocycles, p, closed=False)
                   for p in lines], 1)
    assert round(abs(np.linalg.det(z2))) % 2 == 1


def test_solid_torus_and_box_minus_solid_torus():
    n = 6
    ring = lambda i, j, k: square_ring(i, j, 1, 4) & (k == 2)  # noqa: E731
    solid = carve(n, ring)
    top = compute_topology(solid)
    assert top.betti == (1, 1, 0, 0) and top.h1_torsion == () and top.n_z2 == 1
    check_cocycles(solid, top)

    comp = carve(n, lambda i, j, k: ~ring(i, j, k))
    top = compute_topology(comp)
    assert comp.n_boundary_components == 2
    assert top.betti == (1, 1, 1, 0) and top.h1_torsion == () and top.n_z2 == 1
    check_cocycles(comp, top)
    assert np.all(top.tet_orientation == 1)  # embedded meshes are coherently oriented
    # a meridian of the ring (around the cube (1, 2, 2)) links it once; a far circle does not
    h = 1.0 / n
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    circ = np.stack([np.cos(a), np.zeros_like(a), np.sin(a)], 1) * 0.8 * h
    mer = circ + np.array([1.5, 2.5, 2.5]) * h
    assert holonomy_along_polyline(comp, top.z2_cocycles, mer).tolist() == [1]
    assert abs(int(holonomy_along_polyline(comp, top.integer_cocycles, mer,
                                           integer=True)[0])) == 1
    far = circ * 0.5 + np.array([4.5, 4.5, 4.5]) * h
    assert holonomy_along_polyline(comp, top.z2_cocycles, far).tolist() == [0]
    pl = loop_polyline(comp, top.z2_loops[0])
    assert pl.shape == (2 * len(top.z2_loops[0]), 3)
    assert holonomy_along_polyline(comp, top.z2_cocycles, pl).tolist() == [1]


def test_hopf_link_complement_names_components():
    n = 10
    rings = carve(n, lambda i, j, k: ring_a(i, j, k) | ring_b(i, j, k))
    assert rings.n_components == 2
    top = compute_topology(rings)
    assert top.betti == (2, 2, 0, 0)  # two solid tori
    comp = carve(n, lambda i, j, k: ~(ring_a(i, j, k) | ring_b(i, j, k)))
    top = compute_topology(comp)
    assert comp.n_boundary_components == 3
    assert top.betti == (1, 2, 2, 0) and top.h1_torsion == () and top.n_z2 == 2
    check_cocycles(comp, top)
    h = 1.0 / n
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    circ = np.stack([np.cos(a), np.zeros_like(a), np.sin(a)], 1) * 0.8 * h
    mer_a = circ + np.array([2.5, 4.5, 4.5]) * h  # around the cube (2, 4, 4) of ring A
    mer_b = circ + np.array([4.5, 6.5, 2.5]) * h  # around the cube (4, 6, 2) of ring B
    H = np.stack([holonomy_along_polyline(comp, top.z2_cocycles, p) for p in (mer_a, mer_b)], 1)
    assert round(abs(np.linalg.det(H))) % 2 == 1  # the meridians name the 4 classes
    # relabelled tets and vertices: same homology
    rng = np.random.default_rng(1)
    pv = rng.permutation(comp.n_vertices)
    pts = np.empty_like(comp.points)
    pts[pv] = comp.points
    shuffled = TetMesh.from_arrays(pts, pv[comp.tets][rng.permutation(comp.n_tets)])
    top2 = compute_topology(shuffled)
    assert top2.betti == top.betti and top2.n_z2 == 2
    check_cocycles(shuffled, top2)


@pytest.mark.parametrize(
    "kind, orientable, rank, torsion, n_z2, betti",
    [
        ("torus", True, 3, (), 3, (1, 3, 3, 1)),
        ("klein", False, 2, (2,), 3, (1, 2, 1, 0)),  # Klein bottle x S^1
        ("dicosm", True, 1, (2, 2), 3, (1, 1, 1, 1)),  # half-turn space
        ("swap", False, 2, (), 2, (1, 2, 1, 0)),  # second amphicosm
    ],
)
def test_platycosms(kind, orientable, rank, torsion, n_z2, betti):
    mesh = platycosm(4, kind)
    assert mesh.closed
    top = compute_topology(mesh)
    assert top.orientable is orientable
    assert (top.h1_rank, top.h1_torsion, top.n_z2) == (rank, torsion, n_z2)
    assert top.betti == betti and top.euler_characteristic == 0
    assert bool(top.orientation_character.any()) is (not orientable)
    check_cocycles(mesh, top)


def test_fast_and_general_relations_agree():
    """Orientation-based traversal (fast path) equals the star-link traversal up to the sense
    chosen per edge."""
    for mesh in (torus3_mesh(3), carve(5, lambda i, j, k: ~square_ring(i, j, 1, 3) | (k != 2))):
        e1, t1, c1 = edge_relations(mesh)
        e2, t2, c2 = edge_relations(mesh, general=True)
        k1 = np.argsort(e1 * len(mesh.triangles) + t1)
        k2 = np.argsort(e2 * len(mesh.triangles) + t2)
        assert np.array_equal(e1[k1], e2[k2]) and np.array_equal(t1[k1], t2[k2])
        prod = c1[k1] * c2[k2]
        ee = e1[k1]
        lo = np.full(len(mesh.edges), 2)
        hi = np.full(len(mesh.edges), -2)
        np.minimum.at(lo, ee, prod)
        np.maximum.at(hi, ee, prod)
        assert np.array_equal(lo[ee], hi[ee])  # one sense per edge


def test_disjoint_union_adds_betti_numbers():
    mesh = carve(8, lambda i, j, k: (square_ring(i, j, 1, 4) & (k == 2)) | (k == 6))
    top = compute_topology(mesh)
    assert top.betti == (2, 1, 0, 0) and top.n_z2 == 1
    check_cocycles(mesh, top)


def test_primal_edge_cycles_are_closed_edge_paths_with_the_dual_holonomy():
    from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells
    from flatbundle.core.stages.topology.loops import holonomy_along_polyline, primal_edge_cycle

    mesh = carve_cells(box_mesh(9), 9, square_ring_cells(2, 6, 4))
    topo = compute_topology(mesh)
    edges = {tuple(e) for e in mesh.edges.tolist()}
    for j, loop in enumerate(topo.z2_loops):
        cyc = primal_edge_cycle(mesh, loop)
        pairs = np.sort(np.stack([cyc, np.roll(cyc, -1)], 1), 1)
        assert all(tuple(p) in edges for p in pairs.tolist())  # a closed edge path
        # its holonomy, measured independently along the polyline of its vertices
        hol = holonomy_along_polyline(mesh, topo.z2_cocycles, mesh.points[cyc])
        assert np.array_equal(hol, topo.pairing[:, j])
