"""The vertex-star forest read from the star table (core/stages/bundle/stars.py) against the general
BFS forest over the link list."""

import numpy as np

from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.stages.bundle.stars import StarForest


def _exact(mesh, rng):
    """Link values of an exact form on the vertex stars: w = x[b] - x[a] for a node field x."""
    a, b, _ = mesh.star_links("vertex")
    x = rng.random(4 * mesh.n_tets)
    return x, x[b] - x[a]


def test_table_forest_gives_the_potentials_of_the_general_forest():
    mesh = carve_cells(box_mesh(6), 6, square_ring_cells(1, 4, 3))
    vs = mesh.vertex_stars
    fast = StarForest.of_vertex_stars(vs)
    general = StarForest(4 * mesh.n_tets, vs.a, vs.b)
    x, w = _exact(mesh, np.random.default_rng(3))
    p1, r1 = fast.potential(w, wrap=False)
    p2, _ = general.potential(w, wrap=False)
    assert np.allclose(p1, p2, atol=1e-12) and np.abs(r1).max() < 1e-12
    # gauge: 0 at the lowest node of every vertex star
    v = mesh.tets.ravel()
    first = np.full(mesh.n_vertices, v.size)
    np.minimum.at(first, v, np.arange(v.size))
    assert np.all(p1[first] == 0.0)
    assert np.allclose(p1, x - x[first[v]], atol=1e-12)
    # the residual off the tree sees a link value that is not exact
    w[np.flatnonzero(~np.isin(np.arange(w.size), fast._fwd[1]) &
                     ~np.isin(np.arange(w.size), fast._bwd[1]))[0]] += 0.25
    assert fast.flat_potential(w)[1] > 0.2


def test_stars_in_pieces_fall_back_to_one_root_per_piece():
    full = box_mesh(4)
    sel = np.flatnonzero(np.random.default_rng(5).random(full.n_tets) < 0.5)
    mesh = TetMesh.from_arrays(full.points, full.tets[sel], check_manifold=False)
    assert mesh.manifold_defects()[1].size  # pinched vertices: stars in several pieces
    vs = mesh.vertex_stars
    fast = StarForest.of_vertex_stars(vs)
    _, w = _exact(mesh, np.random.default_rng(4))
    p1, _ = fast.potential(w, wrap=False)
    p2, _ = StarForest(4 * mesh.n_tets, vs.a, vs.b).potential(w, wrap=False)
    assert np.array_equal(p1, p2)
