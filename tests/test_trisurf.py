"""Triangle-surface geometry (core/mesh/trisurf.py): area-weighted vertex normals and the
zero-area test, against closed forms."""

from __future__ import annotations

import numpy as np

from flatbundle.core.mesh.trisurf import vertex_normals

# the regular octahedron with outward (counter-clockwise seen from outside) triangles
OCT_V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
OCT_F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])


def test_octahedron_vertex_normals_are_four_times_the_vertices():
    """Each vertex of the unit octahedron lies in 4 faces (1, ±1, ±1)/√3 of area √3/2, so
    N_i = Σ 2|T| n̂_T = √3 · 4/√3 · e = 4 V_i; reversing the orientation negates it; a
    vertex in no triangle gets 0."""
    assert np.allclose(vertex_normals(OCT_V, OCT_F), 4 * OCT_V, atol=1e-14)
    assert np.allclose(vertex_normals(OCT_V, OCT_F[:, ::-1]), -4 * OCT_V, atol=1e-14)
    V = np.vstack([OCT_V, [[5.0, 5.0, 5.0]]])
    assert np.array_equal(vertex_normals(V, OCT_F)[-1], np.zeros(3))


def test_vertex_normals_sum_in_the_order_of_the_per_corner_loop():
    """On a random mesh the result is the same to the bit as the three per-corner scatter-adds
    it replaced (so the noisy-tube presets' vertices, and their mesh cache keys, are kept)."""
    rng = np.random.default_rng(3)
    V = rng.normal(size=(50, 3))
    F = rng.integers(0, 50, size=(400, 3))
    ref = np.zeros((50, 3))
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    for k in range(3):
        np.add.at(ref, F[:, k], fn)
    assert np.array_equal(vertex_normals(V, F), ref)


def test_flat_triangles_is_relative_to_the_bounding_box():
    """A triangle with its third vertex on the segment of the other two is flat at any scale;
    one whose twice-area is 1e-12 s² (above FLAT_AREA = 1e-14) is not; and the surface check
    names the same triangle that the repair flips (one test serves both)."""
    import pytest

    from flatbundle.core.mesh.tetmesh import MeshError
    from flatbundle.core.mesh.trisurf import flat_triangles
    from flatbundle.core.meshing.surfaces import check_closed_surface

    V = np.vstack([OCT_V, [[0.5, 0.5, 0.0], [0.5, 0.5, 1e-12]]])  # 6 on edge 0–2; 7 just off it
    F = np.vstack([OCT_F, [[0, 2, 6], [0, 2, 7]]])
    for s in (1e-6, 1.0, 1e6):
        assert flat_triangles(s * V, F).tolist() == [8]
    assert flat_triangles(OCT_V, OCT_F).size == 0
    V2 = V.copy()
    V2[6] = [0.5, 0.5, 1e-15]  # twice-area ~1.4e-15 < 1e-14 · 2²: flat too
    assert flat_triangles(V2, F).tolist() == [8]
    with pytest.raises(MeshError, match="1 faces of zero area") as e:
        check_closed_surface(V[:7], np.vstack([OCT_F[1:], [[0, 2, 6], [0, 6, 4]]]))
    assert e.value.detail == "triangle 7"
