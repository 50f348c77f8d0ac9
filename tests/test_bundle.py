"""Bundle stage: the conditions of paper §6 checked directly on the computed ψ."""

import numpy as np
import pytest

from flatbundle.core.mesh.structured import box_mesh, torus3_mesh
from flatbundle.core.mesh.tetmesh import LOCAL_EDGES
from flatbundle.core.stages.bundle.bundle import BundleError, make_bundle, trivial_bundle, z2_phase


def gluing_phase(mesh, axis: int, turns: float) -> np.ndarray:
    """ω = exp(2πi·turns) across the faces of the fundamental domain glued along ``axis``
    (a cut whose class is dual to the loop around that axis of the 3-torus)."""
    tt = mesh.triangle_tets
    inner = np.flatnonzero(tt[:, 1] >= 0)
    tri = mesh.triangles[inner]
    lo, hi = tt[inner, 0], tt[inner, 1]

    def coords(tets, tri):
        ids = mesh.tets[tets]
        pos = np.argmax(ids[:, None, :] == tri[:, :, None], axis=2)
        return mesh.corners[tets[:, None], pos]  # (k,3,3)

    shift = coords(hi, tri) - coords(lo, tri)
    d = shift[:, 0, axis]  # translation of the face between the two tets' charts
    phase = np.zeros(len(mesh.triangles))
    # crossing lo -> hi picks up +turns when hi's copy is translated by -L (it lies "before" 0)
    phase[inner] = np.where(d < -1e-9, turns, np.where(d > 1e-9, -turns, 0.0))
    return np.mod(phase, 1.0)


def check_section6(mesh, bundle):
    """ψ(U_b,U_σ) = ω ψ(U_a,U_σ) on every star link, gauge 1 at the first tet of each star,
    and ψ(U_e, U_v) = ψ(U_τ,U_v)/ψ(U_τ,U_e) independent of τ (cocycle condition)."""
    w = np.exp(2j * np.pi * bundle.phase)
    for kind, psi, width in (("vertex", bundle.psi_vertex, 4), ("edge", bundle.psi_edge, 6)):
        a, b, tri = mesh.star_links(kind)
        flat = psi.ravel()
        assert np.allclose(flat[b], w[tri] * flat[a], atol=1e-12)
        assert np.allclose(np.abs(flat), 1.0)
        ids = (mesh.tets if kind == "vertex" else mesh.tet_edges).ravel()
        first = np.full(ids.max() + 1, -1)
        order = np.arange(ids.size)[::-1]
        first[ids[order]] = order  # smallest flat index = lowest tet of the star
        assert np.allclose(flat[first[first >= 0]], 1.0)
        assert psi.shape == (mesh.n_tets, width)
    # cocycle: ψ(U_e,U_v) from every tet around e agrees
    rows = np.arange(mesh.n_tets)
    for j, (i0, i1) in enumerate(LOCAL_EDGES):
        lower = np.where(mesh.tets[:, i0] < mesh.tets[:, i1], i0, i1)  # the edge's first vertex
        ratio = bundle.psi_vertex[rows, lower] / bundle.psi_edge[:, j]
        e = mesh.tet_edges[:, j]
        ref = np.zeros(len(mesh.edges), complex)
        ref[e] = ratio
        assert np.allclose(ref[e], ratio, atol=1e-12)


def test_trivial_bundle_is_all_ones():
    mesh = box_mesh(3)
    b = make_bundle(mesh, np.zeros(len(mesh.triangles)))
    assert b.real and b.trivial
    assert np.array_equal(b.psi(2), trivial_bundle(mesh).psi(2))


@pytest.mark.parametrize("turns", [0.5, 0.2])
def test_torus_twist_satisfies_section6(turns):
    mesh = torus3_mesh(4)
    b = make_bundle(mesh, gluing_phase(mesh, 0, turns))
    assert b.real == (turns == 0.5)
    assert not b.trivial
    check_section6(mesh, b)
    if b.real:
        assert set(np.unique(b.psi(1))) == {-1.0, 1.0}


def test_exact_form_gives_gauge_equivalent_bundle():
    """ω = exp(2πi dξ) for a dual 0-form ξ is flat with trivial holonomy: ψ_τσ ∝ e^{2πiξ_τ}."""
    mesh = box_mesh(3)
    rng = np.random.default_rng(0)
    xi = rng.random(mesh.n_tets)
    tt = mesh.triangle_tets
    inner = tt[:, 1] >= 0
    phase = np.zeros(len(tt))
    phase[inner] = xi[tt[inner, 1]] - xi[tt[inner, 0]]
    b = make_bundle(mesh, phase)
    check_section6(mesh, b)
    # f^σ ψ(U_τ,U_σ) = e^{2πiξ_τ}·c_σ: all tets of a star see the same |ratio| pattern
    g = b.psi_vertex * np.exp(-2j * np.pi * xi)[:, None]
    vals = np.zeros(mesh.n_vertices, complex)
    vals[mesh.tets.ravel()] = g.ravel()
    assert np.allclose(vals[mesh.tets], g)


def test_non_closed_form_is_rejected_with_edges_named():
    mesh = box_mesh(3)
    phase = np.zeros(len(mesh.triangles))
    phase[np.flatnonzero(mesh.interior_triangles)[10]] = 0.5
    with pytest.raises(BundleError, match="not flat"):
        make_bundle(mesh, phase)


def test_z2_phase_combines_generators():
    cocycles = np.array([[1, 0, 1, 0], [1, 1, 0, 0]], np.uint8)
    assert np.array_equal(z2_phase(cocycles, [1, 1]), [0.0, 0.5, 0.5, 0.0])
    with pytest.raises(BundleError, match="one entry per Z2 generator"):
        z2_phase(cocycles, [1])
    with pytest.raises(BundleError, match="0 .no flip. or 1"):
        z2_phase(cocycles, [2, 0])


def test_classes_share_one_star_forest_and_match_one_shot_potentials():
    """The forest is built once per mesh; ψ of every class equals the one-shot BFS potentials
    on the vertex stars and on the edge stars (edge values derived from vertex ones)."""
    from flatbundle.core.mesh.structured import carve_cells, square_ring_cells
    from flatbundle.core.stages.bundle.bundle import star_potential
    from flatbundle.core.stages.bundle.stars import mesh_stars
    from flatbundle.core.stages.topology.homology import compute_topology

    mesh = carve_cells(box_mesh(8), 8, square_ring_cells(2, 5, 4))
    topo = compute_topology(mesh)
    stars = mesh_stars(mesh)
    for turns in (0.5, 0.3, 0.77):
        phase = np.mod(turns * topo.integer_cocycles[0].astype(float), 1.0)
        b = make_bundle(mesh, phase)
        check_section6(mesh, b)
        assert mesh_stars(mesh) is stars
        for kind, psi, width in (("vertex", b.psi_vertex, 4), ("edge", b.psi_edge, 6)):
            a, bb, tri = mesh.star_links(kind)
            p, _ = star_potential(width * mesh.n_tets, a, bb, b.phase[tri])
            assert np.allclose(psi.ravel(), np.exp(2j * np.pi * p), atol=1e-13)
    assert b.real is False and make_bundle(mesh, 0.5 * topo.z2_cocycles[0]).real
