"""``--resolution adaptive`` for a user's surface file (issue 11 item 2): gmsh's size field on
the complement of a torus (or the solid it bounds), the remesh step once, the cache, errors."""

import numpy as np
import pytest

from flatbundle.core.app.adaptive import TOPOLOGY_KEYS, adaptive_source, sigma_size
from flatbundle.core.app.cli import main
from flatbundle.core.app.source_spec import open_source
from flatbundle.core.meshing.gmsh_bridge import gmsh_available

pytestmark = pytest.mark.skipif(not gmsh_available(), reason="gmsh does not load here")

SURFACES = "tests/fixtures/surfaces"
TORUS = f"{SURFACES}/torus.stl"  # R = 1, r = 0.35 about the z axis


def _surface(src, flip):
    pipe = src.pipeline()
    return pipe.surface(pipe.resolve(None, flip), 1, 4, 0)


@pytest.mark.parametrize("which, area", [("box", np.pi * 0.65 ** 2),   # the disk in the hole
                                         ("solid", np.pi * 0.35 ** 2)])  # a meridian disk
def test_adaptive_torus_converges_refines_and_matches_the_default_level(which, area):
    """Complement of the torus in a box (H^1 = Z2, the class flipping around its meridian) and
    the solid torus (flipping around the core): the zero surface is a disk (χ 1, one boundary
    loop) of area ≈ π (R − r)² resp. π r²; the rounds agree within 4, the last mesh is finer
    on Σ than the first (the uniform start level's), and the topology is the uniform
    'default' level's."""
    src = adaptive_source(TORUS, flip=["loop 1"], k=4, domain=which)
    rep = src.domain.info["adaptive"]
    rows = rep["adaptive_rounds"]
    assert rep["adaptive_converged"] and 2 <= len(rows) <= 4
    assert src.domain.info["mesher"] == "gmsh" and src.domain.kind != "mesh"
    first = open_source(TORUS, "coarse", domain=which)  # round 1 is the uniform start level
    assert rows[0]["tets"] == first.domain.mesh.n_tets
    assert rows[-1]["h_near"] < rows[0]["h_near"]
    last, start = _surface(src, ["loop 1"]), _surface(first, ["loop 1"])
    assert sigma_size(last) < 0.9 * sigma_size(start)
    assert rows[-1]["h_sigma"] == pytest.approx(sigma_size(last))
    top = last.topology()
    assert {k: top[k] for k in TOPOLOGY_KEYS} == {"euler_characteristic": 1,
                                                 "boundary_loops": 1, "components": 1,
                                                 "orientable": True}
    assert top["area"] == pytest.approx(area, rel=0.06)
    ref = _surface(open_source(TORUS, "default", domain=which), ["loop 1"]).topology()
    assert {k: top[k] for k in TOPOLOGY_KEYS} == {k: ref[k] for k in TOPOLOGY_KEYS}


def test_surface_is_remeshed_once_and_every_round_meshes_it(monkeypatch):
    """The Blender text (skinny triangles: remeshed by gmsh at the start level) in a box: the
    remesh runs in the first round only; every later round gets the first round's remeshed
    surface, with the remesh off and a size field, and reports that it was remeshed."""
    from flatbundle.core.meshing import user_surfaces

    calls: list[dict] = []
    remeshes = {"n": 0}
    surface_domain, maybe_remesh = user_surfaces.surface_domain, user_surfaces.maybe_remesh

    def spy_domain(V, F, *a, **kw):
        d = surface_domain(V, F, *a, **kw)
        calls.append({"V": np.asarray(V), "F": np.asarray(F), "surface": d.surfaces[0],
                      "remesh": kw.get("remesh", True), "field": kw.get("size_field")})
        return d

    def spy_remesh(*a, **kw):
        remeshes["n"] += 1
        return maybe_remesh(*a, **kw)

    monkeypatch.setattr(user_surfaces, "surface_domain", spy_domain)
    monkeypatch.setattr(user_surfaces, "maybe_remesh", spy_remesh)
    src = adaptive_source(f"{SURFACES}/flat-text.obj", domain="box", k=4, max_rounds=2,
                          area_rtol=0.0)
    assert len(calls) == 2 and remeshes["n"] == 1
    assert calls[0]["field"] is None and calls[0]["remesh"]
    remeshed = calls[0]["surface"]
    assert len(remeshed[1]) != len(calls[0]["F"])  # the remesh changed the triangles
    assert not calls[1]["remesh"] and calls[1]["field"] is not None
    assert np.array_equal(calls[1]["V"], remeshed[0])
    assert np.array_equal(calls[1]["F"], remeshed[1])
    assert src.domain.info["surface_remeshed"] is True


def test_size_field_mesh_has_its_own_cache_entry(monkeypatch, tmp_path):
    """A size-field mesh is stored under a key of its own (the field is part of it), never
    under the uniform level's: after the adaptive run the uniform coarse mesh is read back
    from the cache unchanged."""
    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path))
    src = adaptive_source(TORUS, domain="box", k=4, max_rounds=2, area_rtol=0.0)
    rows = src.domain.info["adaptive"]["adaptive_rounds"]
    uni = open_source(TORUS, "coarse", domain="box").domain
    assert uni.info["cached"] and uni.mesh.n_tets == rows[0]["tets"] != rows[1]["tets"]
    assert src.domain.info["cache_file"] != uni.info["cache_file"]
    assert len(list((tmp_path / "meshes").glob("*.npz"))) == 2


def test_later_rounds_name_the_classes_by_the_first_rounds_loops():
    """A double torus in a box (H^1 = Z2², no named loops): the last round's basis is dual to
    the first round's own loops (as polylines), so "loop 2" is the same class in every round:
    the solved class flips around loop 2 and not around loop 1."""
    from flatbundle.core.stages.topology.naming import loop_holonomies

    src = adaptive_source(f"{SURFACES}/double-torus.off", flip=["loop 2"], domain="box", k=4)
    d = src.domain
    assert len(d.loops) == 2 and d.component_names == ["loop 1", "loop 2"]
    pipe = src.pipeline()
    assert pipe.basis.dual and pipe.generator_names == ["flip around loop 1",
                                                        "flip around loop 2"]
    h = pipe.resolve(None, ["loop 2"])
    cocycle = (np.asarray(h, np.uint8) @ pipe.basis.cocycles) % 2
    assert loop_holonomies(pipe.mesh, cocycle[None], d.loops).tolist() == [[0, 1]]


def test_adaptive_surface_errors(capsys, tmp_path, monkeypatch):
    """--mesher tetwild, a mesh file and a glued manifold are one-line errors (exit 2) saying
    what adaptive can remesh; a gmsh failure is one line too, never an fTetWild fallback."""
    from flatbundle.core.mesh.files import save_mesh
    from flatbundle.core.mesh.structured import box_mesh
    from flatbundle.core.meshing import gmsh_bridge, tetwild

    save_mesh(box_mesh(2), tmp_path / "cube.npz")
    cases = [([TORUS, "--domain", "box", "--mesher", "tetwild"], "not tetwild"),
             ([str(tmp_path / "cube.npz")], "surface files (.obj .stl .ply .off)"),
             (["torus3"], "surface files (.obj .stl .ply .off)"),
             ([TORUS, "--tube-radius", "0.1"], "--tube-radius applies to curve files"),
             (["hopf-link", "--domain", "box"], "apply to surface and curve files")]
    for argv, msg in cases:
        assert main(["surface", *argv, "--resolution", "adaptive"]) == 2
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1, err

    def fail(*a, **kw):
        raise AssertionError("fTetWild ran inside an adaptive round")

    def broken(*a, **kw):
        from flatbundle.core.mesh.tetmesh import MeshError

        raise MeshError("gmsh (delaunay) failed to mesh the region: test")

    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path))
    monkeypatch.setattr(tetwild, "tetrahedralize_surface", fail)
    monkeypatch.setattr(gmsh_bridge, "mesh_region", broken)
    assert main(["surface", TORUS, "--domain", "box", "--resolution", "adaptive"]) == 2
    err = capsys.readouterr().err
    assert "meshes with gmsh only" in err and len(err.strip().splitlines()) == 1, err


def test_job_spec_adaptive_surface(tmp_path):
    """The Blender job's surface (an .npz of the mesh object) meshes adaptively like a file;
    a curve object does not (one-line error)."""
    from flatbundle.core.app.source_spec import SourceSpec
    from flatbundle.core.app.sources import UsageError
    from flatbundle.core.mesh.surface_files import read_surface_file

    def source_of(spec: dict):
        return SourceSpec.from_json(spec).open()

    V, F = read_surface_file(TORUS)
    np.savez(tmp_path / "torus.npz", vertices=V, triangles=F)
    spec = {"source": {"kind": "surface", "path": str(tmp_path / "torus.npz"), "name": "T"},
            "domain": "box", "resolution": "adaptive", "holonomy": [1], "k": 4}
    src = source_of(spec)
    rows = src.domain.info["adaptive"]["adaptive_rounds"]
    assert src.domain.info["adaptive"]["adaptive_converged"] and len(rows) >= 2
    assert rows[0]["tets"] == open_source(TORUS, "coarse", domain="box").domain.mesh.n_tets
    with pytest.raises(UsageError, match="for a curve or a mesh file"):
        source_of({**spec, "source": {"kind": "curves", "path": "x.npz"}})
    with pytest.raises(UsageError, match="not tetwild"):
        source_of({**spec, "mesher": "tetwild"})
