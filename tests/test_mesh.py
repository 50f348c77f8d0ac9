"""Mesh stage: validation errors, orientation, incidence and file round trips."""

import itertools

import numpy as np
import pytest

from flatbundle.core.mesh.files import load_mesh, save_mesh
from flatbundle.core.mesh.structured import box_mesh, torus3_mesh
from flatbundle.core.mesh.tetmesh import MeshError, TetMesh, signed_volumes

P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1],
              [1, 1, 1], [2, 2, 2], [3, 2, 2], [2, 3, 2], [2, 2, 3]], float)


def test_single_tet_incidence():
    m = TetMesh.from_arrays(P[:4], [[0, 1, 2, 3]])
    assert (m.n_tets, len(m.triangles), len(m.edges), m.n_vertices) == (1, 4, 6, 4)
    assert m.n_boundary_components == 1 and not m.closed
    # outward normals: boundary faces enclose the tet with positive volume
    f = m.points[m.boundary_faces]
    vol = np.einsum("ij,ij->i", f[:, 0], np.cross(f[:, 1], f[:, 2])).sum() / 6
    assert vol == pytest.approx(1 / 6)


def test_inverted_tets_are_reoriented():
    m = TetMesh.from_arrays(P[:4], [[0, 2, 1, 3]])
    assert signed_volumes(m.corners)[0] > 0


@pytest.mark.parametrize(
    "tets, match",
    [
        ([[0, 1, 2, 2]], "repeats a vertex"),
        ([[0, 1, 2, 3], [3, 2, 1, 0]], "duplicate"),
        ([[0, 1, 2, 3], [0, 1, 2, 4], [0, 1, 2, 5]], "more than two tetrahedra"),
        ([[0, 1, 2, 3], [0, 1, 5, 9]], "non-manifold at 1 edge:"),
        ([[0, 1, 2, 3], [0, 6, 7, 8]], "non-manifold at 1 vertex:"),
        ([[0, 1, 2, 10]], "out of range"),
        (np.zeros((0, 4), int), "no tetrahedra"),
    ],
)
def test_bad_inputs_name_the_problem(tets, match):
    with pytest.raises(MeshError, match=match):
        TetMesh.from_arrays(P, np.asarray(tets, dtype=np.int64).reshape(-1, 4))


def test_degenerate_tet_is_counted_and_located():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    with pytest.raises(MeshError, match="1 tetrahedron has zero volume") as err:
        TetMesh.from_arrays(pts, [[0, 1, 2, 3]])
    assert "near [0.5, 0.5, 0.0]" in str(err.value) and err.value.detail == "tets 0"


TET_DEFECTS = [  # (points, tets, words of the message, the numbers --verbose shows)
    (P, [[0, 1, 2, 3], [5, 6, 7, 7], [5, 6, 8, 8]], "2 tetrahedra repeat a vertex", "tets 1, 2"),
    (P, [[0, 1, 2, 3], [3, 2, 1, 0]], "2 tetrahedra are duplicates", "tets 0, 1"),
    (P, [[0, 1, 2, 3], [0, 1, 2, 4], [0, 1, 2, 5]], "non-manifold at 1 triangle:", "triangles 0"),
    (P, [[0, 1, 2, 3], [0, 1, 5, 9]], "non-manifold at 1 edge:", "edges 0"),
    (P, [[0, 1, 2, 3], [0, 6, 7, 8]], "non-manifold at 1 vertex:", "vertices 0"),
    (P, [[0, 1, 2, 3], [4, 5, 6, 10], [4, 5, 6, 12]], "2 tetrahedra use vertex numbers out of "
     "range (there are 10 points", "tets 1, 2"),
    (np.vstack([P, [[1, 1, 0], [2, 2, 0], [3, 3, 0]]]),
     [[0, 1, 2, 3]] + [list(c) for c in itertools.combinations([0, 1, 2, 10, 11, 12], 4)][:12],
     "12 tetrahedra have zero volume", "tets 1, 2, 3"),
]


@pytest.mark.parametrize("pts, tets, words, detail", TET_DEFECTS)
def test_tet_mesh_errors_say_what_and_where_without_numbers(pts, tets, words, detail):
    """Each defect of a tet mesh is one message in the user's terms (how many, where, what to
    do) with no tet, triangle, edge or vertex numbers; the numbers are in ``detail``."""
    with pytest.raises(MeshError) as err:
        TetMesh.from_arrays(pts, np.asarray(tets).reshape(-1, 4))
    msg = str(err.value)
    assert words in msg and "\n" not in msg, msg
    assert not any(w in msg for w in ("tets ", "triangles ", "edges ", "vertices ")), msg
    assert ("remesh" in msg or "export it again" in msg), msg  # what to do
    assert err.value.detail.startswith(detail), err.value.detail


def test_nan_and_shape_errors():
    with pytest.raises(MeshError, match="NaN"):
        TetMesh.from_arrays(np.full((4, 3), np.nan), [[0, 1, 2, 3]])
    with pytest.raises(MeshError, match=r"shape \(m, 4\)"):
        TetMesh.from_arrays(P, [[0, 1, 2]])


def test_disconnected_pieces_are_reported():
    m = TetMesh.from_arrays(P, [[0, 1, 2, 3], [6, 7, 8, 9]])
    assert m.n_components == 2 and m.n_boundary_components == 2
    assert m.n_vertices == 8  # unused vertices dropped


def test_box_counts_and_euler_characteristic():
    n = 4
    m = box_mesh(n)
    chi = m.n_vertices - len(m.edges) + len(m.triangles) - m.n_tets
    assert chi == 1  # a ball
    assert m.boundary_triangles.size == 6 * 2 * n * n
    assert m.euclidean_volumes.sum() == pytest.approx(1.0)
    assert m.n_boundary_components == 1


def test_torus3_is_closed_glued_with_chi_zero():
    m = torus3_mesh(3)
    assert m.closed and m.glued and m.n_vertices == 27
    chi = m.n_vertices - len(m.edges) + len(m.triangles) - m.n_tets
    assert chi == 0
    assert m.euclidean_volumes.sum() == pytest.approx(1.0)


def test_box_minus_cube_has_two_boundary_components():
    m = box_mesh(3)
    c = m.corners.mean(1)
    keep = np.any(np.abs(c - 0.5) > 1 / 6, axis=1)
    hollow = TetMesh.from_arrays(m.points, m.tets[keep])
    assert hollow.n_boundary_components == 2


@pytest.mark.parametrize("suffix", [".npz", ".vtu", ".msh"])
def test_file_round_trip(tmp_path, suffix):
    m = box_mesh(2)
    path = save_mesh(m, tmp_path / f"m{suffix}")
    back = load_mesh(path)
    assert back.n_tets == m.n_tets
    assert np.allclose(np.sort(back.euclidean_volumes), np.sort(m.euclidean_volumes))


def test_glued_round_trip_keeps_corners(tmp_path):
    m = torus3_mesh(3)
    back = load_mesh(save_mesh(m, tmp_path / "t.npz"))
    assert back.glued and np.allclose(back.corners, m.corners)
    with pytest.raises(MeshError, match="save it as .npz"):
        save_mesh(m, tmp_path / "t.vtu")


def test_missing_and_surface_only_files(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        load_mesh(tmp_path / "nope.vtu")
    import meshio

    meshio.write(tmp_path / "s.vtu", meshio.Mesh(P[:3], [("triangle", np.array([[0, 1, 2]]))]))
    with pytest.raises(MeshError, match="no tetrahedra"):
        load_mesh(tmp_path / "s.vtu")


def test_small_tets_far_apart_are_not_degenerate():
    """Degeneracy is relative to each tet's own size, not to the mesh's extent."""
    unit = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    pts = np.vstack([unit, 1e4 + 0.1 * unit])
    m = TetMesh.from_arrays(pts, [[0, 1, 2, 3], [4, 5, 6, 7]])
    assert m.n_components == 2


def test_npz_of_a_validated_mesh_loads_without_revalidation(tmp_path, monkeypatch):
    from flatbundle.core.mesh import files

    m = torus3_mesh(3)
    assert m.validated
    path = save_mesh(m, tmp_path / "t.npz")
    with np.load(path) as z:
        assert files.CHECKSUM_KEY in z.files

    def no_validation(*a, **k):
        raise AssertionError("validated again")

    monkeypatch.setattr(files.TetMesh, "from_arrays", classmethod(no_validation))
    back = load_mesh(path)
    assert back.validated and back.glued
    assert np.array_equal(back.tets, m.tets) and np.array_equal(back.corners, m.corners)
    assert back.metric == m.metric


def test_npz_whose_arrays_changed_is_validated_again(tmp_path):
    m = box_mesh(2)
    path = save_mesh(m, tmp_path / "b.npz")
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    data["tets"] = np.vstack([data["tets"], data["tets"][:1]])  # a duplicate tet: stale checksum
    np.savez(path, **data)
    with pytest.raises(MeshError, match="duplicate"):
        load_mesh(path)


def test_unvalidated_mesh_is_saved_without_checksum(tmp_path):
    from flatbundle.core.mesh import files

    m = box_mesh(2)
    raw = TetMesh.from_arrays(m.points, m.tets, check_manifold=False)
    assert not raw.validated
    with np.load(save_mesh(raw, tmp_path / "r.npz")) as z:
        assert files.CHECKSUM_KEY not in z.files
    assert load_mesh(tmp_path / "r.npz").validated


@pytest.mark.parametrize("n", [50, 10**5, 3 * 10**6])
def test_unique_rows_matches_numpy_with_and_without_packing(n):
    """unique_rows (one packed key when n**width < 2**62, else a rank of the leading columns
    packed with the last) gives np.unique(axis=0)'s rows and inverse; group_keys gives
    np.unique's, and its order groups equal keys with their input order kept."""
    from flatbundle.core.mesh.tetmesh import group_keys, unique_rows

    rng = np.random.default_rng(1)
    for w in (2, 3, 4):
        a = rng.integers(0, n, size=(4000, w))
        a = np.concatenate([a, a[rng.integers(0, 4000, 500)]])  # duplicate rows
        uniq, inv = unique_rows(a, n)
        ref, ref_inv = np.unique(a, axis=0, return_inverse=True)
        assert np.array_equal(uniq, ref) and np.array_equal(inv, ref_inv.ravel())
    key = rng.integers(0, 300, 5000)
    ukey, inv, order, starts = group_keys(key)
    ref, ref_inv = np.unique(key, return_inverse=True)
    assert np.array_equal(ukey, ref) and np.array_equal(inv, ref_inv)
    assert np.array_equal(order, np.argsort(key, kind="stable"))
    assert np.array_equal(key[order[starts]], ukey)


def test_group_rows_without_packing_matches_packed():
    """group_rows (the triangles of a mesh) gives the same rows, inverse, order and starts
    when the key cannot be packed (forced here by a tiny limit; > 2M vertices in use)."""
    from flatbundle.core.mesh.tetmesh import LOCAL_FACES, group_rows, sorted_columns

    mesh = box_mesh(3)
    cols = sorted_columns([mesh.tets[:, LOCAL_FACES[:, j]] for j in range(3)])
    packed = group_rows(cols, mesh.n_vertices)
    ranked = group_rows(cols, mesh.n_vertices, limit=1.0)
    assert all(np.array_equal(a, b) for a, b in zip(packed, ranked, strict=True))
    assert np.array_equal(packed[0], mesh.triangles)
