"""Zero surfaces (stage 5) against independent truth: planes, spheres, tori, Möbius bands,
and the combinatorial topology routine on hand-made triangle surfaces."""

from __future__ import annotations

import numpy as np
import pytest

from flatbundle.core.mesh.structured import box_mesh, torus3_mesh
from flatbundle.core.mesh.surface_io import read_surface, write_ply, write_surface
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.stages.surfaces.zeroset import surface_topology, zero_surface


# ---------------------------------------------------------------------- helpers
def p2_nodes(mesh: TetMesh) -> np.ndarray:
    """Positions of the P2 DOFs (vertices, then edge midpoints) of an embedded mesh."""
    x = mesh.points
    return np.vstack([x, 0.5 * (x[mesh.edges[:, 0]] + x[mesh.edges[:, 1]])])


def check_common(s, top: dict) -> None:
    """Invariants every zero surface must satisfy."""
    assert top["watertight"]
    assert top["boundary_on_dM"]
    assert top["max_weld_discrepancy"] <= 1e-14
    w = s.welded_triangles
    assert (w[:, 0] != w[:, 1]).all() and (w[:, 1] != w[:, 2]).all()
    assert np.isfinite(s.vertices).all()
    if top["orientable"]:  # globally coherent: every shared edge traversed both ways
        he = np.concatenate([w[:, [0, 1]], w[:, [1, 2]], w[:, [2, 0]]])
        _, cnt = np.unique(he, axis=0, return_counts=True)
        assert cnt.max() == 1


def grid_surface(nx: int, ny: int, wrap_x: str = "", wrap_y: bool = False) -> np.ndarray:
    """Triangles of an nx × ny grid of split squares with identifications: wrap_x = 'p'
    (periodic) or 'f' (glued with a flip j -> ny - j); wrap_y periodic."""
    i, j = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="ij")
    I, J = i.copy(), j.copy()
    if wrap_x:
        right = I == nx
        I[right] = 0
        if wrap_x == "f":
            J[right] = ny - J[right]
    if wrap_y:
        J[J == ny] = 0
    vid = I * (ny + 1) + J
    a, b = vid[:-1, :-1].ravel(), vid[1:, :-1].ravel()
    c, d = vid[1:, 1:].ravel(), vid[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    _, F = np.unique(F, return_inverse=True)
    return F.reshape(-1, 3)


# ---------------------------------------------------------------------- hand-made surfaces
@pytest.mark.parametrize(
    "name, F, expect",
    [
        ("disc", grid_surface(4, 3), dict(euler_characteristic=1, boundary_loops=1,
                                          orientable=True, genus=0)),
        ("annulus", grid_surface(5, 2, "p"), dict(euler_characteristic=0, boundary_loops=2,
                                                  orientable=True, genus=0)),
        ("torus", grid_surface(4, 3, "p", True), dict(euler_characteristic=0, boundary_loops=0,
                                                      orientable=True, genus=1)),
        ("mobius", grid_surface(5, 2, "f"), dict(euler_characteristic=0, boundary_loops=1,
                                                 orientable=False, crosscaps=1)),
        ("klein", grid_surface(4, 4, "f", True), dict(euler_characteristic=0, boundary_loops=0,
                                                      orientable=False, crosscaps=2)),
        ("octahedron", np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                                 [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]),
         dict(euler_characteristic=2, boundary_loops=0, orientable=True, genus=0)),
    ],
)
def test_surface_topology_handmade(name, F, expect):
    top = surface_topology(F)
    for k, v in expect.items():
        assert top[k] == v, (name, k, top)
    assert top["components"] == 1 and top["watertight"]
    # orientation of individual triangles must not matter
    rng = np.random.default_rng(0)
    flip = rng.random(len(F)) < 0.5
    G = np.where(flip[:, None], F[:, ::-1], F)
    assert surface_topology(G) == top


def test_surface_topology_two_components_and_non_manifold():
    F = grid_surface(4, 3, "p", True)
    two = np.concatenate([F, grid_surface(5, 2, "f") + F.max() + 1])
    top = surface_topology(two)
    assert top["components"] == 2 and not top["orientable"]
    assert top["genus"] == 1 and top["crosscaps"] == 1 and top["euler_characteristic"] == 0
    fin = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]])  # an edge in three triangles
    assert not surface_topology(fin)["watertight"]
    bowtie = np.array([[0, 1, 2], [0, 3, 4]])  # two discs pinched at a vertex
    assert not surface_topology(bowtie)["watertight"]
    assert surface_topology(np.zeros((0, 3), int))["components"] == 0


# ---------------------------------------------------------------------- planes
@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("n", [5, 6])  # odd: no vertex on x = 1/2; even: a plane of zeros
def test_plane_is_a_unit_square(order, n):
    m = box_mesh(n)
    X = m.points if order == 1 else p2_nodes(m)
    s = zero_surface(m, X[:, 0] - 0.5, order=order)
    top = s.topology()
    check_common(s, top)
    assert top["euler_characteristic"] == 1 and top["boundary_loops"] == 1
    assert top["components"] == 1 and top["orientable"] and top["genus"] == 0
    assert top["area"] == pytest.approx(1.0, abs=1e-12)
    assert np.abs(s.vertices[:, 0] - 0.5).max() < 1e-12
    # display surface: same topology, normals towards positive f (+x)
    V, F = s.vertices, s.triangles
    dtop = surface_topology(F)
    assert dtop["euler_characteristic"] == 1 and dtop["watertight"]
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert (nrm[:, 0] > 0).all()
    assert 0.5 * np.linalg.norm(nrm, axis=1).sum() == pytest.approx(1.0, abs=1e-12)


def test_plane_on_zero_nodes_drops_degenerate_triangles():
    m = box_mesh(4)  # P1 vertices on x = 1/2: the surface is made of mesh faces
    s = zero_surface(m, m.points[:, 0] - 0.5)
    top = s.topology()
    assert top["dropped_degenerate_triangles"] > 0
    assert top["triangles"] == 2 * 4 * 4  # the 32 mesh faces on x = 1/2
    assert top["vertices"] == 25


def test_p2_quadratic_gives_a_flat_plane():
    """f = (x - 0.3)(x + 1) at P2 nodes: every crossed sub-edge joins node levels x = 1/4 and
    3/8, so the PL sub-tet surface is the flat plane x* of the linear interpolant."""
    m = box_mesh(4)
    X = p2_nodes(m)

    def f(x):
        return (x - 0.3) * (x + 1.0)

    s = zero_surface(m, f(X[:, 0]), order=2)
    top = s.topology()
    check_common(s, top)
    xs = 0.25 + 0.125 * f(0.25) / (f(0.25) - f(0.375))
    assert np.abs(s.vertices[:, 0] - xs).max() < 1e-12
    assert top["area"] == pytest.approx(1.0, abs=1e-12)
    assert top["euler_characteristic"] == 1 and top["dropped_degenerate_triangles"] == 0
    lin = zero_surface(m, X[:, 0] - 0.3, order=2)  # linear f: exactly at 0.3
    assert np.abs(lin.vertices[:, 0] - 0.3).max() < 1e-12


# ---------------------------------------------------------------------- spheres
@pytest.mark.parametrize("order", [1, 2])
def test_sphere_area_converges_quadratically(order):
    r = 0.31
    errs = []
    for n in (8, 16):
        m = box_mesh(n)
        X = m.points if order == 1 else p2_nodes(m)
        s = zero_surface(m, ((X - 0.5) ** 2).sum(1) - r * r, order=order)
        top = s.topology()
        check_common(s, top)
        assert top["euler_characteristic"] == 2 and top["components"] == 1
        assert top["boundary_loops"] == 0 and top["genus"] == 0
        V, F = s.vertices, s.triangles  # outward normals (f > 0 outside)
        nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        assert (np.einsum("ij,ij->i", nrm, V[F].mean(1) - 0.5) > 0).all()
        errs.append(abs(top["area"] - 4 * np.pi * r * r))
    rate = np.log2(errs[0] / errs[1])
    assert 1.7 < rate < 2.3, errs
    assert errs[1] / (4 * np.pi * r * r) < (0.02 if order == 1 else 0.005)


# ---------------------------------------------------------------------- flat 3-torus
@pytest.mark.parametrize("shift", [0.0, 0.13])  # 0.0: zeros exactly on vertex planes
def test_torus3_two_tori(shift):
    m = torus3_mesh(6)
    s = zero_surface(m, np.sin(2 * np.pi * (m.points[:, 0] - shift)))
    top = s.topology()
    check_common(s, top)
    assert top["components"] == 2 and top["euler_characteristic"] == 0
    assert top["orientable"] and top["genus"] == 2 and top["boundary_loops"] == 0
    assert top["area"] == pytest.approx(2.0, abs=1e-12)
    # display duplicates the welded vertices that sit on gluing faces
    assert top["vertices"] > top["welded_vertices"] or shift == 0.0
    V, F = s.vertices, s.triangles
    assert 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]),
                                axis=1).sum() == pytest.approx(2.0, abs=1e-12)
    assert V.min() >= -1e-12 and V.max() <= 1 + 1e-12


def twisted_torus3(n: int):
    """Bundle on T³ with holonomy -1 around x: ω = -1 across the plane x = 0 ≡ 1. The lowest tet
    of the star of a vertex on x = 0 is in the first cell layer (x in [0, h]), so there
    ψ = 1 and ψ = -1 in the last layer, i.e. exactly where the corner's model x is 1."""
    m = torus3_mesh(n)
    psi = np.where(m.corners[:, :, 0] == 1.0, -1.0, 1.0)
    return m, psi


def test_torus3_sign_flip_gives_one_torus():
    m, psi = twisted_torus3(5)
    f = np.cos(np.pi * m.points[:, 0])  # antiperiodic: a section of the twisted bundle
    # the local values are the antiperiodic function at each tet's model corners
    assert np.allclose(psi * f[m.tets], np.cos(np.pi * m.corners[:, :, 0]))
    s = zero_surface(m, f, psi)
    top = s.topology()
    check_common(s, top)
    assert top["components"] == 1 and top["euler_characteristic"] == 0
    assert top["orientable"] and top["genus"] == 1 and top["boundary_loops"] == 0
    assert top["area"] == pytest.approx(1.0, abs=1e-12)
    assert np.abs(s.vertices[:, 0] - 0.5).max() < 0.1
    # the same coefficients read as a function jump at x = 0: a second, spurious torus
    assert zero_surface(m, f).topology()["components"] == 2
    # complex ψ (as Bundle stores it) is accepted
    assert zero_surface(m, f, psi.astype(complex)).topology() == top


@pytest.mark.parametrize("order", [1, 2])
def test_gauge_invariance(order):
    """A change of gauge c_σ = ±1 (f^σ -> c_σ f^σ, ψ_τσ -> ψ_τσ c_σ) is the same section."""
    m, psi = twisted_torus3(5)
    x = m.points[:, 0]
    f = np.cos(np.pi * (x - 0.07))
    if order == 2:
        # midpoint of an edge in its lowest tet's gauge: x of the midpoint there
        e = m.tet_edges.ravel()
        first = np.full(len(m.edges), m.n_tets * 6)
        np.minimum.at(first, e, np.arange(e.size))
        t, j = np.divmod(first, 6)
        from flatbundle.core.mesh.tetmesh import LOCAL_EDGES
        cx = m.corners[:, :, 0]
        xm = 0.5 * (cx[t, LOCAL_EDGES[j, 0]] + cx[t, LOCAL_EDGES[j, 1]])
        pe = np.where((cx[:, LOCAL_EDGES[:, 0]] + cx[:, LOCAL_EDGES[:, 1]]) / 2 - xm[m.tet_edges]
                      > 0.5, -1.0, 1.0)
        pe = np.where((cx[:, LOCAL_EDGES[:, 0]] + cx[:, LOCAL_EDGES[:, 1]]) / 2 - xm[m.tet_edges]
                      < -0.5, -1.0, pe)
        psi = np.hstack([psi, pe])
        f = np.concatenate([f, np.cos(np.pi * (xm - 0.07))])
    s0 = zero_surface(m, f, psi, order=order)
    top0 = s0.topology()
    check_common(s0, top0)
    assert top0["components"] == 1 and top0["genus"] == 1
    nodes = m.tets if order == 1 else np.hstack([m.tets, m.n_vertices + m.tet_edges])
    c = np.where(np.random.default_rng(1).random(len(f)) < 0.5, -1.0, 1.0)
    s1 = zero_surface(m, c * f, psi * c[nodes], order=order)
    top1 = s1.topology()
    assert top1 == top0
    assert np.allclose(np.sort(s1.triangle_areas), np.sort(s0.triangle_areas), atol=1e-15)


# ---------------------------------------------------------------------- Möbius band
def half_turn_solid_torus(n: int = 3, nz: int = 4, L: float = 1.0):
    """[0,1]² × [0,L] with (x, y, L) glued to (1-x, 1-y, 0): an orientable solid torus (mapping
    torus of a half-turn). Returns the mesh and ψ of the bundle with holonomy -1 around the core:
    ψ = -1 at corners on the top face z = L of vertices whose representative is on z = 0."""
    box = box_mesh((n, n, nz), size=(1.0, 1.0, L))
    C = box.corners
    h = np.array([1.0 / n, 1.0 / n, L / nz])
    ijk = np.rint(C / h).astype(np.int64)
    top = ijk[..., 2] == nz
    i = np.where(top, n - ijk[..., 0], ijk[..., 0])
    j = np.where(top, n - ijk[..., 1], ijk[..., 1])
    k = np.where(top, 0, ijk[..., 2])
    vid = (i * (n + 1) + j) * nz + k
    g = np.stack(np.meshgrid(np.arange(n + 1), np.arange(n + 1), np.arange(nz), indexing="ij"),
                 -1).reshape(-1, 3)
    mesh = TetMesh.from_arrays(g * h, vid, corner_coords=C, name="half-turn solid torus")
    psi = np.where(mesh.corners[:, :, 2] == L, -1.0, 1.0)
    return mesh, psi


def test_mobius_band_from_twisted_section():
    m, psi = half_turn_solid_torus()
    assert not m.closed and m.n_boundary_components == 1
    f = m.points[:, 0] - 0.5  # antiperiodic under the half-turn: a twisted section
    assert np.allclose(psi * f[m.tets], m.corners[:, :, 0] - 0.5)
    s = zero_surface(m, f, psi)
    top = s.topology()
    check_common(s, top)
    assert top["components"] == 1 and top["euler_characteristic"] == 0
    assert top["boundary_loops"] == 1 and not top["orientable"] and top["crosscaps"] == 1
    assert top["area"] == pytest.approx(1.0, abs=1e-12)


def test_half_turn_torus_function_gives_an_annulus():
    m, _ = half_turn_solid_torus(n=5)
    x, y = m.points[:, 0] - 0.5, m.points[:, 1] - 0.5
    s = zero_surface(m, x * y - 0.01)  # invariant under the half-turn: a function
    top = s.topology()
    check_common(s, top)
    assert top["components"] == 1 and top["euler_characteristic"] == 0
    assert top["boundary_loops"] == 2 and top["orientable"] and top["genus"] == 0


# ---------------------------------------------------------------------- misc
def test_empty_and_bad_input():
    m = box_mesh(3)
    s = zero_surface(m, np.ones(m.n_vertices))
    top = s.topology()
    assert top["triangles"] == 0 and top["components"] == 0 and top["area"] == 0.0
    assert s.vertices.shape == (0, 3) and s.triangles.shape == (0, 3)
    with pytest.raises(ValueError, match="shape"):
        zero_surface(m, np.ones(3))
    with pytest.raises(ValueError, match="psi"):
        zero_surface(m, np.ones(m.n_vertices), np.ones((2, 4)))
    with pytest.raises(ValueError, match="±1"):
        zero_surface(m, np.ones(m.n_vertices), 0.5 * np.ones((m.n_tets, 4)))
    with pytest.raises(ValueError, match="NaN"):
        zero_surface(m, np.full(m.n_vertices, np.nan))


def test_surface_files_round_trip(tmp_path):
    m = box_mesh(6)
    s = zero_surface(m, ((m.points - 0.5) ** 2).sum(1) - 0.09)
    for suffix in (".ply", ".obj"):
        path = write_surface(tmp_path / f"s{suffix}", s)
        V, F = read_surface(path)
        assert np.array_equal(F, s.triangles)
        assert np.array_equal(V, s.vertices)  # float64, exactly (PLY double, OBJ %.17g)
    data = (tmp_path / "s.ply").read_bytes()
    assert b"binary_little_endian" in data[:80] and b"property double x" in data[:200]
    assert len(data) - data.index(b"end_header\n") - 11 == 24 * len(V) + 13 * len(F)
    write_ply(tmp_path / "empty.ply", np.zeros((0, 3)), np.zeros((0, 3), int))
    assert read_surface(tmp_path / "empty.ply")[1].shape == (0, 3)
    with pytest.raises(ValueError, match="ply"):
        write_surface(tmp_path / "s.stl", s)


def test_area_in_hyperbolic_metric():
    """The plane x = 0 of the Klein model is totally geodesic with induced metric the 2D Klein
    metric: area element (1 - y² - z²)^(-3/2) dy dz."""
    from scipy.integrate import dblquad

    from flatbundle.core.mesh.metric import hyperbolic_klein

    a = 0.3
    exact = dblquad(lambda z, y: (1 - y * y - z * z) ** -1.5, -a, a, -a, a)[0]
    errs = []
    for n in (5, 11):  # odd: no vertex on x = 0
        box = box_mesh(n, size=2 * a, origin=(-a, -a, -a))
        m = TetMesh.from_arrays(box.points, box.tets, metric=hyperbolic_klein())
        s = zero_surface(m, m.points[:, 0])
        top = s.topology()
        check_common(s, top)
        errs.append(abs(top["area"] - exact) / exact)
    assert errs[1] < errs[0] / 3 and errs[1] < 1e-3, errs


@pytest.mark.parametrize("order", [1, 2])
def test_twisted_torus3_with_make_bundle(order):
    """End to end with core.bundle: ω = -1 across the plane x = 0 ≡ 1 of T³; the coefficients
    of the antiperiodic cos(π(x - 0.07)) are read off in any tet, f^σ = ψ_τσ F(x_τσ) (ψ = ±1),
    and must agree across the star: the bundle's gauge then drives the marching."""
    bundle = pytest.importorskip("flatbundle.core.stages.bundle.bundle")
    from flatbundle.core.mesh.tetmesh import LOCAL_EDGES

    m = torus3_mesh(5)
    on_plane = (m.points[m.triangles, 0] == 0.0).all(1)
    b = bundle.make_bundle(m, np.where(on_plane, 0.5, 0.0))
    psi = np.real(b.psi(order))
    C = m.corners
    if order == 2:
        C = np.concatenate([C, 0.5 * (C[:, LOCAL_EDGES[:, 0]] + C[:, LOCAL_EDGES[:, 1]])], 1)
        nodes = np.hstack([m.tets, m.n_vertices + m.tet_edges])
    else:
        nodes = m.tets
    local = np.cos(np.pi * (C[:, :, 0] - 0.07))
    coef = np.zeros(nodes.max() + 1)
    coef[nodes.ravel()] = (psi * local).ravel()
    assert np.allclose(psi * coef[nodes], local)  # a genuine section in the bundle's gauge
    s = zero_surface(m, coef, b.psi(order), order=order)
    top = s.topology()
    check_common(s, top)
    assert top["components"] == 1 and top["euler_characteristic"] == 0 and top["genus"] == 1
    assert top["area"] == pytest.approx(1.0, abs=1e-12)


def test_first_twisted_eigenfunction_of_a_thin_half_turn_torus_is_a_mobius_band():
    """End to end (bundle + spectrum): on the thin half-turn solid torus the lowest twisted mode
    is ≈ π² (a line through the axis × z, antiperiodic under the half-turn): a Möbius band."""
    bundle = pytest.importorskip("flatbundle.core.stages.bundle.bundle")
    spectrum = pytest.importorskip("flatbundle.core.stages.spectrum.spectrum")
    m, psi = half_turn_solid_torus(n=6, nz=5, L=0.3)
    on = (m.points[m.triangles, 2] == 0).all(1) & m.interior_triangles
    b = bundle.make_bundle(m, np.where(on, 0.5, 0.0))
    sp = spectrum.compute_spectrum(m, b.psi(1), order=1, k=2)
    assert sp.eigenvalues[0] == pytest.approx(np.pi**2, rel=0.05)
    s = zero_surface(m, np.asarray(sp.eigenvectors[:, 0]).real, b.psi(1))
    top = s.topology()
    check_common(s, top)
    assert top["components"] == 1 and top["euler_characteristic"] == 0
    assert top["boundary_loops"] == 1 and not top["orientable"] and top["crosscaps"] == 1


@pytest.mark.parametrize("order", [1, 2])
def test_display_surface_has_no_stray_vertex_on_exact_zeros(order):
    """Values in {-1, 0, 1}: many crossings merge into zero nodes and their zero-area triangles
    are dropped; a vertex only those used is not kept (files and the report count used ones)."""
    m = box_mesh(5)
    rng = np.random.default_rng(0)
    ndof = m.n_vertices + (len(m.edges) if order == 2 else 0)
    for _ in range(10):
        s = zero_surface(m, rng.integers(-1, 2, ndof).astype(float), order=order)
        top = s.topology()
        assert len(np.unique(s.triangles)) == len(s.vertices) == top["vertices"]
        assert top["triangles"] == len(s.triangles)
