"""The manifold check traverses only the vertex stars (core/mesh/manifold.py): its bad edges and
vertices equal those of following every edge fan, on meshes pinched in many ways."""

import numpy as np
import pytest

from flatbundle.core.mesh.manifold import components_per_group
from flatbundle.core.mesh.structured import box_mesh, torus3_mesh
from flatbundle.core.mesh.tetmesh import TetMesh


def every_fan_followed(mesh):
    """The definition, edge by edge and vertex by vertex (all fans traversed)."""
    ne, nv, m = len(mesh.edges), mesh.n_vertices, mesh.n_tets
    a, b, _ = mesh.star_links("edge")
    n_comp = components_per_group(6 * m, a, b, mesh.tet_edges.ravel(), ne)
    bd = np.bincount(mesh.triangle_edges[~mesh.interior_triangles].ravel(), minlength=ne)
    bad_e = np.flatnonzero((n_comp != 1) | ((bd != 0) & (bd != 2)))
    a, b, _ = mesh.star_links("vertex")
    n_comp = components_per_group(4 * m, a, b, mesh.tets.ravel(), nv)
    chi = (np.bincount(mesh.edges.ravel(), minlength=nv)
           - np.bincount(mesh.triangles.ravel(), minlength=nv)
           + np.bincount(mesh.tets.ravel(), minlength=nv))
    bad_v = np.flatnonzero((n_comp != 1) | (chi != np.where(mesh.boundary_vertex_mask, 1, 2)))
    return bad_e, bad_v


@pytest.mark.parametrize("make", [lambda: box_mesh(4), lambda: torus3_mesh(4)])
def test_vertex_stars_find_the_same_defects_as_every_fan(make):
    full = make()
    rng = np.random.default_rng(7)
    seen_e = seen_v = 0
    for keep in (0.97, 0.9, 0.75, 0.5, 0.3):
        for _ in range(6):
            sel = np.flatnonzero(rng.random(full.n_tets) < keep)
            mesh = TetMesh.from_arrays(full.points, full.tets[sel],
                                       corner_coords=None if full.corner_coords is None
                                       else full.corner_coords[sel], check_manifold=False)
            bad_e, bad_v = mesh.manifold_defects()
            ref_e, ref_v = every_fan_followed(mesh)
            assert np.array_equal(bad_v, ref_v) and np.array_equal(bad_e, ref_e)
            seen_e += bad_e.size > 0
            seen_v += bad_v.size > bad_e.size
    assert seen_e > 5 and seen_v > 5  # pinched edges and pinched vertices both occurred


def test_good_meshes_have_no_defects():
    for mesh in (box_mesh(3), torus3_mesh(3)):
        bad_e, bad_v = mesh.manifold_defects()
        assert bad_e.size == 0 and bad_v.size == 0



def test_duplicates_are_found_across_triangles_and_among_triples():
    """Two copies share their triangles (found without sorting the rows); three copies put a
    triangle in three tets, and are still reported as duplicates (first), not as that."""
    from flatbundle.core.mesh.tetmesh import MeshError

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [9, 9, 9.0]])
    for tets, detail in (([[0, 1, 2, 3], [1, 2, 3, 4], [3, 2, 1, 0]], "tets 0, 2"),
                         ([[0, 1, 2, 3], [0, 2, 1, 3], [1, 2, 3, 4], [3, 2, 1, 0]],
                          "tets 0, 1, 3")):
        for check in (True, False):
            with pytest.raises(MeshError, match="tetrahedra are duplicates") as e:
                TetMesh.from_arrays(pts, tets, check_manifold=check)
            assert e.value.detail == detail


def test_vertex_star_table_matches_the_link_list():
    """Each link a -> b sits in a's and b's table slot of the face crossed; the other slots are
    boundary faces (self loops, no link)."""
    from flatbundle.core.mesh.structured import carve_cells, square_ring_cells

    mesh = carve_cells(box_mesh(6), 6, square_ring_cells(1, 4, 3))
    vs = mesh.vertex_stars
    k = np.arange(vs.a.size)
    for node, other in ((vs.a, vs.b), (vs.b, vs.a)):
        col = np.argmax(vs.lid[node] == k[:, None], axis=1)
        assert np.array_equal(vs.lid[node, col], k) and np.array_equal(vs.nbr[node, col], other)
    free = vs.lid < 0
    assert free.sum() == 3 * len(mesh.boundary_triangles)  # 3 corners per boundary face
    assert np.array_equal(vs.nbr[free], np.nonzero(free)[0])
    v = mesh.tets.ravel()
    assert np.array_equal(v[vs.nbr], np.repeat(v, 3).reshape(-1, 3))  # same vertex across
