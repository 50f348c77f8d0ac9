"""Domains: committed fixture meshes (topology, volume), input errors, cache, presets; one
coarse live fTetWild run."""

from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.app import presets as ps
from flatbundle.core.mesh.domain import Domain
from flatbundle.core.mesh.quality import mesh_quality
from flatbundle.core.mesh.tetmesh import MeshError, TetMesh
from flatbundle.core.meshing import curves as cv
from flatbundle.core.meshing import domains as dm
from flatbundle.core.meshing import knots as kn
from flatbundle.core.meshing import surfaces as sf
from flatbundle.core.meshing.resolution import Resolution

COARSE = Resolution("coarse")

FIX = Path(__file__).parent / "fixtures"
FIXTURES = sorted(p.stem for p in FIX.glob("*.npz"))
#: boundary components and H_1 rank of each fixture domain
EXPECT = {"unknot": (2, 1), "unknot-outer": (2, 1), "trefoil": (2, 1), "trefoil-elongated": (2, 1),
          "hopf-link": (3, 2),
          "solid-torus": (1, 1),
          "double-torus-cube": (1, 2), "solid-torus-noisy": (1, 1)}
CONTRACT_PRESETS = ["unknot", "unknot-outer", "trefoil", "trefoil-elongated", "figure-eight",
                    "cinquefoil", "knot-5-2", "hopf-link", "whitehead-link", "borromean-rings",
                    "torus-link-2-4", "solid-torus", "solid-torus-complement",
                    "double-torus-cube"]


def _fixture(name):
    with np.load(FIX / f"{name}.npz") as z:
        return TetMesh.from_arrays(z["points"], z["tets"]), float(z["expected_volume"])


# ---------------------------------------------------------------------- fixtures
def test_fixtures_present_and_small():
    assert set(EXPECT) <= set(FIXTURES)
    for name in FIXTURES:
        assert (FIX / f"{name}.npz").stat().st_size < 1_000_000


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_fixture_topology_and_volume(name):
    mesh, expected = _fixture(name)
    nb, _ = EXPECT[name]
    assert mesh.n_components == 1
    assert mesh.n_boundary_components == nb
    vol = mesh.euclidean_volumes.sum()
    assert abs(vol - expected) / expected < 0.01


def test_fixture_expected_volumes_are_exact():
    """The stored expected volumes are box (or polyhedral ball) minus the tubes' enclosed
    volume, recomputed here from the preset."""
    for name in ("unknot", "trefoil"):
        p = ps.load_preset(name)
        cs = ps.preset_curves(p.domain)
        r, m = p.domain["tube_radius"], p.domain["segments"]
        tubes = [kn.tube_surface(c, r, m) for c in cs]
        from flatbundle.core.meshing.containers import _bounds

        lo, hi = _bounds(tubes)
        mg = p.domain.get("margin_abs", p.domain.get("margin", 0) * (hi - lo).max())
        box = np.prod(hi - lo + 2 * mg)
        exact = box - kn.tube_volume_exact(cs, r, m)
        _, stored = _fixture(name)
        np.testing.assert_allclose(stored, exact, rtol=5e-3)
        mesh, _ = _fixture(name)
        assert abs(mesh.euclidean_volumes.sum() - exact) / exact < 0.01


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_fixture_homology(name):
    from flatbundle.core.stages.topology import homology as topology
    mesh, _ = _fixture(name)
    t = topology.compute_topology(mesh)
    assert t.h1_rank == EXPECT[name][1]
    assert tuple(t.h1_torsion) == ()


def test_fixture_quality_report():
    mesh, _ = _fixture("trefoil")
    q = mesh_quality(mesh)
    assert 0 < q["min_dihedral_deg"] < 70.53 < q["max_dihedral_deg"] < 180
    assert 0 < q["radius_ratio_min"] <= q["radius_ratio_mean"] <= 1


def test_mesh_quality_regular_tet():
    p = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    q = mesh_quality(TetMesh.from_arrays(p, np.array([[0, 1, 2, 3]])))
    np.testing.assert_allclose(q["min_dihedral_deg"], np.degrees(np.arccos(1 / 3)), atol=1e-9)
    np.testing.assert_allclose(q["radius_ratio_min"], 1.0, atol=1e-12)


# ---------------------------------------------------------------------- surfaces
def test_simple_surfaces_closed_with_exact_volume():
    V, F = sf.box_surface([0, 0, 0], [1, 2, 3])
    sf.check_closed_surface(V, F)
    assert kn.enclosed_volume(V, F) == pytest.approx(6.0)
    V, F = sf.sphere_surface([1, 0, 0], 2.0, 3)
    sf.check_closed_surface(V, F)
    assert kn.enclosed_volume(V, F) == pytest.approx(4 / 3 * np.pi * 8, rel=0.02)
    occ, loops = ps.block_with_holes([7, 7, 7], 0.3, [[1, 3, 2, 5], [4, 6, 2, 5]])
    V, F = sf.voxel_surface(occ, 0.3)
    sf.check_closed_surface(V, F)
    assert kn.enclosed_volume(V, F) == pytest.approx(occ.sum() * 0.3**3)
    # genus 2: χ = V − E + F = −2
    assert len(V) - 3 * len(F) // 2 + len(F) == -2
    assert len(loops) == 2


# ---------------------------------------------------------------------- bad input
def test_open_surface_rejected():
    V, F = sf.box_surface([0, 0, 0], [1, 1, 1])
    with pytest.raises(MeshError, match="open"):
        dm.solid_domain(V, F[:-1])


def test_inconsistent_orientation_rejected():
    V, F = sf.box_surface([0, 0, 0], [1, 1, 1])
    F = F.copy()
    F[0] = F[0, [0, 2, 1]]
    with pytest.raises(MeshError, match="consistently oriented"):
        dm.solid_domain(V, F)


def test_nonmanifold_surface_rejected():
    V, F = sf.box_surface([0, 0, 0], [1, 1, 1])
    V2, F2 = sf.box_surface([1, 0, 0], [2, 1, 1])  # shares... nothing by index: glue an edge
    V = np.concatenate([V, V2])
    F = np.concatenate([F, F2 + 8, F[:1]])
    with pytest.raises(MeshError, match="non-manifold|consistently"):
        sf.check_closed_surface(V, F)


def test_self_intersecting_surfaces_rejected():
    a = sf.box_surface([0, 0, 0], [1, 1, 1])
    b = sf.box_surface([0.5, 0.5, 0.5], [1.5, 1.5, 1.5])
    with pytest.raises(MeshError, match="intersect each other or themselves") as err:
        dm.complement_in_box([a, b], name="Cubes")
    assert str(err.value).startswith("the surfaces of 'Cubes' intersect")
    assert "triangle" not in str(err.value) and "triangles" in err.value.detail


def test_tube_radius_too_large_rejected():
    with pytest.raises(MeshError, match="too large"):
        dm.link_complement(cv.hopf_link(), 0.6)


def test_surface_outside_box_rejected():
    s = sf.box_surface([0, 0, 0], [1, 1, 1])
    with pytest.raises(MeshError, match="outside its box"):
        dm.complement_in_box([s], box=([0.1, -1, -1], [2, 2, 2]))
    with pytest.raises(MeshError, match="outside its ball"):
        dm.complement_in_ball([s], radius=0.8, center=[0.5, 0.5, 0.5])


def test_zero_volume_rejected():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    F = np.array([[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]])
    with pytest.raises(MeshError, match="zero volume|consistently|non-manifold"):
        dm.solid_domain(V, F)
    # a fully flattened tetrahedron surface
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 0]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
    with pytest.raises(MeshError, match="zero volume"):
        dm.solid_domain(V, F)


def test_validation_catches_wrong_boundary_count_and_volume():
    mesh, expected = _fixture("unknot")
    with pytest.raises(MeshError, match="boundary components"):
        dm.validate_domain_mesh(mesh.points, mesh.tets, 3, expected)
    with pytest.raises(MeshError, match="volume"):
        dm.validate_domain_mesh(mesh.points, mesh.tets, 2, 1.05 * expected)


def test_bad_resolution_and_params():
    with pytest.raises(MeshError, match="unknown resolution"):
        Resolution.parse("ultra")
    with pytest.raises(MeshError, match="unknown meshing parameters"):
        COARSE.tetwild_params(edgelen=0.1)


# ---------------------------------------------------------------------- presets
def test_contract_presets_exist():
    names = [p.name for p in ps.list_presets()]
    assert set(CONTRACT_PRESETS) <= set(names)
    for p in ps.list_presets():
        assert p.description and p.resolution in dm.RESOLUTIONS
        assert p.order in (1, 2) and p.k > p.eigen_index >= 0


def test_preset_dir_relative_to_package():
    import flatbundle.core as core

    assert ps.PRESET_DIR == Path(core.__file__).resolve().parent.parent / "presets"
    with pytest.raises(MeshError, match="unknown preset"):
        ps.load_preset("no-such-knot")


def test_preset_flip_names_resolve():
    p = ps.load_preset("hopf-link")
    fake = Domain(mesh=None, kind="ball-complement", surfaces=[],
                  loops=[np.zeros((3, 3))] * 2, component_names=["A", "B"])
    assert p.flip_indices(fake) == [0]


# ---------------------------------------------------------------------- live meshing
def test_live_unknot_complement_and_cache(tmp_path, monkeypatch):
    """One coarse fTetWild run (a few seconds): complement volume within 1 % of box − tube,
    2 boundary components; the second call is served from the cache."""
    pytest.importorskip("flatbundle.core.meshing.tetwild")
    from flatbundle.core.meshing.tetwild import tetwild_available

    if not tetwild_available():
        pytest.skip("no fTetWild on this platform")
    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path))
    cs = cv.unknot(1.0, 96)
    d = dm.link_complement(cs, 0.3, 10, margin_abs=0.6, resolution=COARSE, num_threads=2,
                           mesher="tetwild")
    box = np.prod(d.box[1] - d.box[0])
    exact = box - kn.tube_volume_exact(cs, 0.3, 10)
    assert abs(d.mesh.euclidean_volumes.sum() - exact) / exact < 0.01
    assert d.mesh.n_boundary_components == 2
    assert d.info["cached"] is False
    assert len(list((tmp_path / "meshes").glob("*.npz"))) == 1
    d2 = dm.link_complement(cs, 0.3, 10, margin_abs=0.6, resolution=COARSE, num_threads=2,
                            mesher="tetwild")
    assert d2.info["cached"] is True
    np.testing.assert_array_equal(d2.mesh.tets, d.mesh.tets)
    s = d2.summary()
    assert s["mesh"]["boundary_components"] == 2 and s["volume_rel_error"] < 0.01
    assert s["components"] == ["K"] and s["n_loops"] == 1


def test_icosphere_inradius_and_ball_container():
    """The polyhedral ball's inradius is R cos(θ), θ the largest facet's angular radius; a
    surface that fits the sphere but not the polyhedron is rejected."""
    for s in (1, 2, 3):
        r_in = dm.icosphere_inradius(2.0, s)
        V, F = sf.sphere_surface([0, 0, 0], 2.0, s)
        # every vertex is on the sphere, every facet plane at least r_in from the center
        np.testing.assert_allclose(np.linalg.norm(V, axis=1), 2.0)
        assert 2.0 * (1 - 0.5 * (1.3 / 2**s) ** 2) < r_in < 2.0
    box = sf.box_surface([-1, -1, -1], [1, 1, 1])
    c, R = dm.container_ball([box], margin=0.25, subdivisions=2)
    assert R == pytest.approx(1.25 * 3**0.5) and np.allclose(c, 0)
    with pytest.raises(MeshError, match="outside its ball"):
        dm.container_ball([box], radius=1.01 * 3**0.5, subdivisions=1)


def test_remeshing_retries_shrink_then_give_up():
    """A pinched mesh is remeshed with a smaller size; after MESH_RETRIES the error says so."""
    calls, info = [], {}

    def once(size):
        calls.append(size)
        if len(calls) < 2:
            raise MeshError("non-manifold edges 7: pinched")
        return "mesh"

    assert dm._with_retries(once, 1.0, lambda s: 0.8 * s, "smaller sizes", info) == "mesh"
    assert calls == [1.0, 0.8] and info["retries"] == ["non-manifold edges 7"]

    def never(size):
        raise MeshError("too coarse: boundary components")

    with pytest.raises(MeshError, match=f"after {dm.MESH_RETRIES} remeshing attempts"):
        dm._with_retries(never, 1.0, lambda s: 0.8 * s, "smaller sizes", {})


def test_surface_errors_name_the_object_in_user_terms():
    """The add-on names the domain after the object: messages say "the surface of 'Torus'",
    never "surface 0" or triangle numbers (those are in ``detail``, for --verbose)."""
    V, F = sf.box_surface([0, 0, 0], [1, 1, 1])
    with pytest.raises(MeshError) as err:
        dm.complement_in_box([(V, F[1:])], name="Torus")
    msg = str(err.value)
    assert msg.startswith("the surface of 'Torus' is open: ") and "near [" in msg
    assert "surface 0" not in msg and "edge [" not in msg and err.value.detail.startswith("edge")
    a, b = sf.box_surface([0, 0, 0], [1, 1, 1]), sf.box_surface([3, 0, 0], [4, 1, 1])
    with pytest.raises(MeshError) as err:
        dm.complement_in_box([a, (b[0], b[1][1:])], name="Pair")
    assert str(err.value).startswith("surface 2 of 'Pair' is open")
    twisted = (V, np.concatenate([F[:1, [0, 2, 1]], F[1:]]))
    with pytest.raises(MeshError, match="the surface of 'Box' is not consistently oriented"):
        dm.solid_domain(*twisted, name="Box")
