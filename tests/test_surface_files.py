"""Surface files as input (issue 10): readers, the checks as one-line errors, the gmsh fast
path with its fTetWild fallback, and every CLI command on committed small surfaces."""

import json
from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.app.cli import main
from flatbundle.core.mesh.surface_files import read_surface_file
from flatbundle.core.mesh.tetmesh import MeshError
from flatbundle.core.meshing.gmsh_bridge import gmsh_available
from flatbundle.core.meshing.resolution import Resolution
from flatbundle.core.meshing.user_surfaces import surface_domain, winding_number

COARSE = Resolution("coarse")

S = Path(__file__).parent / "fixtures" / "surfaces"
needs_gmsh = pytest.mark.skipif(not gmsh_available(), reason="gmsh does not load here")


def cli(capsys, *argv):
    code = main([*argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def cli_error(capsys, *argv) -> str:
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 2 and not out
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.parametrize("name, euler", [("sphere.obj", 2), ("torus.stl", 0),
                                         ("double-torus.off", -2), ("hopf-tori.ply", 0),
                                         ("ascii-torus.ply", 0)])
def test_readers_give_closed_surfaces(name, euler):
    V, F = read_surface_file(S / name)
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    n_edges = len(np.unique(e, axis=0))
    assert len(V) - n_edges + len(F) == euler


def test_polygons_and_stl_variants(tmp_path):
    (tmp_path / "q.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\nf -4 -2 -1\n")
    V, F = read_surface_file(tmp_path / "q.obj")
    assert F.tolist() == [[0, 1, 2], [0, 2, 3], [0, 2, 3]]
    (tmp_path / "q.off").write_text("OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    assert read_surface_file(tmp_path / "q.off")[1].tolist() == [[0, 1, 2], [0, 2, 3]]
    Vb, Fb = read_surface_file(S / "torus.stl")  # binary STL: shared corners merged
    assert len(Vb) < 3 * len(Fb) / 4
    (tmp_path / "bad.stl").write_bytes(b"\x00" * 90)
    with pytest.raises(MeshError, match="not a readable STL"):
        read_surface_file(tmp_path / "bad.stl")


def test_winding_number():
    V, F = read_surface_file(S / "sphere.obj")
    assert abs(winding_number(V, F, np.zeros(3)) - 1) < 1e-9
    assert abs(winding_number(V, F, np.array([3.0, 0, 0]))) < 1e-9


@needs_gmsh
@pytest.mark.parametrize("name, which, b1, nb", [
    ("sphere.obj", "solid", 0, 1), ("torus.stl", "solid", 1, 1),
    ("double-torus.off", "solid", 2, 1), ("hopf-tori.ply", "box", 2, 3),
    ("torus.stl", "ball", 1, 2)])
def test_mesh_json_fast_path(capsys, tmp_path, name, which, b1, nb):
    out = cli(capsys, "mesh", str(S / name), "--domain", which, "--resolution", "coarse",
              "--out", str(tmp_path / "m.npz"))
    assert out["mesher"] == "gmsh" and out["mesher_reason"].startswith("clean surface")
    assert out["mesh_seconds"] >= 0 and out["betti"][1] == b1
    assert out["boundary_components"] == nb and (tmp_path / "m.npz").exists()


@needs_gmsh
def test_every_command_takes_a_surface(capsys, tmp_path):
    torus = str(S / "torus.stl")
    info = cli(capsys, "info", torus, "--resolution", "coarse")
    assert info["h1"]["rank"] == 1 and info["mesher"] == "gmsh"
    spec = cli(capsys, "spectrum", torus, "--resolution", "coarse", "--k", "3")
    assert spec["eigenvalues"][0] > 0.1  # the flip around the handle: no constant section
    surf = cli(capsys, "surface", torus, "--resolution", "coarse", "--out",
               str(tmp_path / "s.ply"))
    assert surf["boundary_loops"] >= 1 and Path(surf["file"]).exists()
    rep = cli(capsys, "run", torus, "--resolution", "coarse", "--out", str(tmp_path / "run"))
    assert rep["domain"]["mesher"] == "gmsh"
    box = cli(capsys, "info", str(S / "hopf-tori.ply"), "--domain", "box", "--margin", "0.4",
              "--resolution", "coarse")
    assert box["h1"]["rank"] == 2 and box["boundary_components"] == 3


def test_checks_are_one_line_errors(capsys):
    assert "is open" in cli_error(capsys, "info", str(S / "open.obj"))
    assert "intersects itself" in cli_error(capsys, "spectrum", str(S / "crossing.stl"))
    assert "do not nest" in cli_error(capsys, "mesh", str(S / "hopf-tori.ply"), "--out",
                                      "/tmp/never-written.npz")
    assert "surface file not found" in cli_error(capsys, "info", "nowhere.stl")
    assert "apply to surface and curve files" in cli_error(capsys, "info", "trefoil", "--domain",
                                                           "box")
    assert "invalid choice" in cli_error(capsys, "info", str(S / "torus.stl"), "--domain", "x")


def test_fallback_to_tetwild_when_gmsh_fails(monkeypatch):
    """A gmsh failure on a clean surface falls back to fTetWild, and the info says why."""
    from flatbundle.core.meshing import domains

    def broken(*a, **k):
        raise MeshError("gmsh (delaunay) failed to mesh the region: boom")

    monkeypatch.setattr(domains, "_finish_gmsh", broken)
    V, F = read_surface_file(S / "ascii-torus.ply")
    d = surface_domain(V, F, "solid", resolution=COARSE)
    assert d.info["mesher"] == "tetwild"
    assert "gmsh failed" in d.info["mesher_reason"] and "fTetWild" in d.info["mesher_reason"]
    assert d.mesh.n_boundary_components == 1


def test_polyline_files(tmp_path):
    from flatbundle.core.mesh.surface_files import read_polylines

    assert [len(c) for c in read_polylines(S / "hopf.xyz")] == [60, 60]
    assert [len(c) for c in read_polylines(S / "trefoil.txt")] == [120]
    (tmp_path / "bad.txt").write_text("0 0 0\n1 0 0\n")
    with pytest.raises(MeshError, match="at least 3"):
        read_polylines(tmp_path / "bad.txt")


@needs_gmsh
def test_curve_files_are_knot_complements(capsys):
    hopf = cli(capsys, "info", str(S / "hopf.xyz"), "--resolution", "coarse", "--domain", "ball")
    assert hopf["generators"] == ["flip around A", "flip around B"]
    assert hopf["boundary_components"] == 3 and hopf["mesher"] == "gmsh"
    tre = cli(capsys, "spectrum", str(S / "trefoil.txt"), "--resolution", "coarse", "--k", "3")
    assert tre["generators"] == ["flip around K"] and tre["eigenvalues"][0] > 0
    assert "too large" in cli_error(capsys, "info", str(S / "hopf.xyz"), "--tube-radius", "0.6")
    assert "box or ball" in cli_error(capsys, "info", str(S / "hopf.xyz"), "--domain", "solid")
    assert "applies to curve files" in cli_error(capsys, "info", str(S / "torus.stl"),
                                                 "--tube-radius", "0.1")


@needs_gmsh
def test_a_surface_much_finer_than_the_resolution_is_remeshed():
    from flatbundle.core.meshing.surfaces import sphere_surface

    V, F = sphere_surface([0, 0, 0], 1.0, 5)  # 20k triangles; coarse wants ~0.28 edges
    d = surface_domain(V, F, "solid", resolution=COARSE, use_cache=False)
    assert d.info["mesher"] == "gmsh" and d.info["surface_remeshed"] is True
    assert d.info["input_triangles"] == len(F) and d.info["remeshed_triangles"] < len(F) / 5
    assert d.mesh.n_boundary_components == 1
    # gmsh kept the remeshed surface as the boundary: a sphere (χ = 2) of that many triangles
    used, B = np.unique(d.mesh.boundary_faces, return_inverse=True)
    B = B.reshape(-1, 3)
    assert len(B) == d.info["remeshed_triangles"] and _euler(B, len(used)) == 2
    assert abs(d.mesh.euclidean_volumes.sum() - 4 / 3 * np.pi) < 0.03 * 4 / 3 * np.pi
    # (remesh=False would keep the 20k input triangles as the boundary: ~340k tets, 20 s)


@needs_gmsh
def test_a_surface_finer_than_a_third_of_the_edge_is_remeshed_coarser():
    """REMESH_BELOW: a sphere (1280 triangles, median edge m) at an edge length h = m / 0.3 is
    remeshed, to fewer triangles, the same volume (REMESH_VOLUME_RTOL) and a sphere (χ = 2);
    at h = m / 0.4 it is kept as it is (remeshing at h leaves a median edge near 0.38 h)."""
    from flatbundle.core.meshing.knots import enclosed_volume
    from flatbundle.core.meshing.surfaces import sphere_surface
    from flatbundle.core.meshing.user_surfaces import (
        REMESH_BELOW,
        REMESH_VOLUME_RTOL,
        maybe_remesh,
    )

    V, F = sphere_surface([0, 0, 0], 1.0, 3)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    m = float(np.median(np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)))
    assert 0.3 < REMESH_BELOW < 0.4
    info: dict = {}
    V2, F2 = maybe_remesh(V, F, Resolution.parse({"edge_length_abs": m / 0.3}), "sphere",
                          info)
    assert info["surface_remeshed"] and info["remesh_reason"] == "finer than the resolution"
    assert len(F2) < 0.6 * len(F) and _euler(F2, len(V2)) == 2
    assert abs(abs(enclosed_volume(V2, F2)) / abs(enclosed_volume(V, F)) - 1) < REMESH_VOLUME_RTOL
    assert maybe_remesh(V, F, Resolution.parse({"edge_length_abs": m / 0.4}), "sphere", {})[1] is F


@needs_gmsh
def test_remesh_surface_keeps_volume_and_topology_in_capped_patches():
    """The remeshing, with gmsh's parametrization patches capped (REPARAM_MIN_TRIANGLES: the
    speed of classifySurfaces, issue 10), keeps a surface's topology and volume: a fine torus
    (χ = 0, 19k triangles) and a fine sphere (χ = 2, 20k), remeshed at 4 × their edges."""
    from flatbundle.core.meshing.gmsh_bridge import remesh_surface
    from flatbundle.core.meshing.knots import enclosed_volume
    from flatbundle.core.meshing.surfaces import sphere_surface
    from flatbundle.core.meshing.user_surfaces import REMESH_VOLUME_RTOL, check_user_surface

    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 160, endpoint=False),
                       np.linspace(0, 2 * np.pi, 60, endpoint=False), indexing="ij")
    T = np.stack([(1 + 0.35 * np.cos(v)) * np.cos(u), (1 + 0.35 * np.cos(v)) * np.sin(u),
                  0.35 * np.sin(v)], -1).reshape(-1, 3)
    i = np.arange(160)[:, None]
    j = np.arange(60)[None, :]
    a, b = i * 60 + j, ((i + 1) % 160) * 60 + j
    c, e = ((i + 1) % 160) * 60 + (j + 1) % 60, i * 60 + (j + 1) % 60
    TF = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                         np.stack([a, c, e], -1).reshape(-1, 3)])
    for (V, F, chi) in [(T, TF, 0), (*sphere_surface([0, 0, 0], 1.0, 5), 2)]:
        h = 4 * float(np.median(np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1)))
        V2, F2 = remesh_surface(V, F, h)
        F2, n = check_user_surface(V2, F2, "remeshed")
        assert n == 1 and _euler(F2, len(V2)) == chi and len(F2) < len(F) / 4
        assert abs(enclosed_volume(V2, F2) / abs(enclosed_volume(V, F)) - 1) < REMESH_VOLUME_RTOL


@needs_gmsh
def test_the_blender_job_takes_the_fast_path_and_says_so(tmp_path):
    from flatbundle.core.app.job import run_job

    V, F = read_surface_file(S / "ascii-torus.ply")
    np.savez(tmp_path / "t.npz", vertices=V, triangles=F)
    summary, _ = run_job({"action": "analyze", "domain": "solid", "resolution": "coarse",
                          "source": {"kind": "surface", "path": str(tmp_path / "t.npz"),
                                     "name": "Torus"}})
    assert summary["mesh"]["mesher"] == "gmsh"
    assert summary["mesh"]["mesher_reason"].startswith("clean surface")


def _euler(F: np.ndarray, n: int) -> int:
    e = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), 1), axis=0)
    return n - len(e) + len(F)


def test_flat_triangles_are_flipped_away_keeping_the_surface():
    """A tetrahedron whose face (a, b, x) is split at the midpoint c of ab, the flat triangle
    (a, b, c) filling the gap (a closed surface with a zero-area face): one flip gives a
    surface that passes every check, with the same vertices, orientation and volume."""
    from flatbundle.core.meshing.knots import enclosed_volume
    from flatbundle.core.meshing.repair import flip_flat_triangles
    from flatbundle.core.meshing.surfaces import check_closed_surface

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0, 0.0]], float)
    a, b, x, d, c = range(5)  # faces of the tetrahedron (a, b, x, d), outward
    F = np.array([[a, x, b], [a, b, d], [b, x, d], [x, a, d]])
    F = np.concatenate([F[1:], [[a, x, c], [c, x, b], [a, c, b]]])  # split (a, x, b) at c
    # the flat (a, c, b) sits across ab from (a, b, d)
    with pytest.raises(MeshError, match="zero area"):
        check_closed_surface(V, F)
    F2, n = flip_flat_triangles(V, F)
    assert n == 1
    check_closed_surface(V, F2)  # closed, oriented, no zero-area face
    assert np.isclose(enclosed_volume(V, F2), enclosed_volume(V, F)) and enclosed_volume(V, F) > 0
    assert _euler(F2, len(V)) == 2


def test_a_blender_text_object_is_clean_after_the_flips():
    """tests/fixtures/make_text.py: the text "flat" from Blender (extruded, merged by distance)
    has 8 flat triangles where glyph outlines have collinear points; flipped away, it passes the
    fast path's checks: four letters, one with a hole (Euler characteristic 2 + 2 + 0 + 2)."""
    from flatbundle.core.meshing.knots import enclosed_volume
    from flatbundle.core.meshing.repair import flip_flat_triangles
    from flatbundle.core.meshing.user_surfaces import check_user_surface

    V, F = read_surface_file(S / "flat-text.obj")
    with pytest.raises(MeshError, match="zero area"):
        check_user_surface(V, F, "flat")
    F2, n = flip_flat_triangles(V, F)
    assert n == 8
    F3, components = check_user_surface(V, F2, "flat")
    assert components == 4 and _euler(F3, len(V)) == 6
    assert np.isclose(enclosed_volume(V, F3), abs(enclosed_volume(V, F)), rtol=1e-12)


@needs_gmsh
def test_skinny_triangles_are_remeshed_before_gmsh():
    """The text's outline fill leaves long thin triangles (a third below 5°), from which a
    constrained Delaunay mesh grows slivers: the fast path remeshes such a surface first,
    keeping its volume (2 %) and its four letters; the genus-4 model's is left as it is."""
    from flatbundle.core.meshing.knots import enclosed_volume
    from flatbundle.core.meshing.repair import flip_flat_triangles
    from flatbundle.core.meshing.user_surfaces import maybe_remesh, skinny_fraction

    V, F = read_surface_file(S / "flat-text.obj")
    F, _ = flip_flat_triangles(V, F)
    assert skinny_fraction(V, F) > 0.3
    info: dict = {}
    V2, F2 = maybe_remesh(V, F, Resolution("preview"), "flat", info)
    assert info["surface_remeshed"] and info["remesh_reason"].startswith("skinny triangles")
    assert skinny_fraction(V2, F2) < 0.05
    assert abs(enclosed_volume(V2, F2) / enclosed_volume(V, F) - 1) < 0.02
    V, F = read_surface_file(S / "torus.stl")
    assert skinny_fraction(V, F) == 0
    assert maybe_remesh(V, F, Resolution("preview"), "torus", {})[1] is F


@needs_gmsh
def test_a_remeshed_surface_is_meshed_with_netgen_at_once():
    """gmsh's own optimizer leaves a sliver (~2°) in the Blender text's box at coarse, as on
    every remeshed surface measured: the text (remeshed for its skinny triangles) is meshed
    with Netgen's optimizer at once, without a first mesh to throw away, and passes the gate
    (SLIVER_DEGREES); the reason says so; the independent quality measure agrees."""
    from flatbundle.core.mesh.quality import mesh_quality
    from flatbundle.core.meshing.user_surfaces import SLIVER_DEGREES

    V, F = read_surface_file(S / "flat-text.obj")
    d = surface_domain(V, F, "box", resolution=COARSE)
    assert d.info["mesher"] == "gmsh" and d.info["surface_remeshed"]
    assert d.info["mesher_reason"].endswith("remeshed surface, Netgen-optimized")
    assert d.info["gmsh_optimize"] == "netgen" and "sliver_retry" not in d.info
    assert mesh_quality(d.mesh)["min_dihedral_deg"] >= SLIVER_DEGREES
    assert d.info["gmsh_min_dihedral_deg"] >= SLIVER_DEGREES
    assert d.mesh.n_boundary_components == 5  # the box and the four letters


@needs_gmsh
def test_slivers_gmsh_cannot_fix_fall_back_to_tetwild(monkeypatch):
    """A gate no gmsh mesh passes (89°): auto mode falls back to fTetWild and says why;
    ``mesher="gmsh"`` keeps gmsh's better mesh; a real torus passes the real gate untouched."""
    from flatbundle.core.meshing import user_surfaces

    V, F = read_surface_file(S / "ascii-torus.ply")
    d = surface_domain(V, F, "solid", resolution=COARSE)
    assert d.info["mesher"] == "gmsh" and "sliver_retry" not in d.info
    assert d.info["mesher_reason"] == "clean surface: closed, oriented, not self-intersecting"
    monkeypatch.setattr(user_surfaces, "SLIVER_DEGREES", 89.0)
    d = surface_domain(V, F, "solid", resolution=COARSE)
    assert d.info["mesher"] == "tetwild" and d.mesh.n_boundary_components == 1
    assert d.info["mesher_reason"].startswith("gmsh mesh has slivers (min dihedral ")
    assert d.info["mesher_reason"].endswith("Netgen's optimizer): fTetWild")
    g = surface_domain(V, F, "solid", resolution=COARSE, mesher="gmsh")
    assert g.info["mesher"] == "gmsh" and "sliver_retry" in g.info
    # a mesh made with Netgen's optimizer already (a remeshed surface) is not made again
    with pytest.raises(user_surfaces.Slivers, match="with Netgen's optimizer"):
        user_surfaces.sliver_gate(g, None, "auto")
    assert user_surfaces.sliver_gate(g, None, "gmsh") == (g, None)
