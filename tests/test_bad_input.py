"""Bad input through the real entry points (issue 21, "wrong or misleading answers"): exit code
2 and one line that names the real cause — never a library warning, a traceback, or a flag the
user did not give; outputs are checked before any work; a saved mesh keeps its loop names."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.app import job
from flatbundle.core.app.cli import main
from flatbundle.core.manifolds.catalog import glued_manifold
from flatbundle.core.meshing.surfaces import sphere_surface

SURFACES = Path(__file__).parent / "fixtures" / "surfaces"


def fails(capsys, *argv: str) -> str:
    """The one stderr line of a CLI run that must exit with code 2."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (code, out, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err and "Warning" not in err
    return lines[0]


def run_json(capsys, *argv: str) -> dict:
    code = main([str(a) for a in argv] + ["--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def _write_obj(path: Path, V: np.ndarray, F: np.ndarray) -> Path:
    V = np.asarray(V, float).tolist()  # Python floats: numpy 2's repr is 'np.float64(...)'
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in V] + [f"f {a} {b} {c}" for a, b, c in F + 1]
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------------- the real cause
def test_huge_margin_names_the_margin_not_the_resolution(capsys):
    line = fails(capsys, "info", SURFACES / "sphere.obj", "--domain", "box", "--margin", "1e9")
    assert "margin 1e+09 is too large" in line and "at most 100" in line
    assert "resolution" not in line
    assert "margin 1000 is too large" in fails(capsys, "info", SURFACES / "trefoil.txt",
                                                "--margin", "1e3")


def test_nested_outward_shells_name_the_orientation(capsys, tmp_path):
    V1, F1 = sphere_surface([0.0, 0.0, 0.0], 1.0, 1)
    V2, F2 = sphere_surface([0.0, 0.0, 0.0], 0.5, 1)
    path = _write_obj(tmp_path / "nested.obj", np.vstack([V1, V2]), np.vstack([F1, F2 + len(V1)]))
    line = fails(capsys, "info", path, "--resolution", "coarse")
    assert "inside 1 other shell, faces outward" in line and "flip that shell's normals" in line
    assert "coarse" not in line


def test_truncated_binary_stl_with_solid_header(capsys, tmp_path):
    rec = np.zeros(4, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    rec["v"] = np.arange(36, dtype=np.float32).reshape(4, 3, 3)
    data = b"solid exported by a CAD tool".ljust(80) + np.uint32(4).tobytes() + rec.tobytes()
    (tmp_path / "cut.stl").write_bytes(data[:-30])
    line = fails(capsys, "info", tmp_path / "cut.stl")
    assert "truncated" in line and "254 bytes" in line and "284 bytes for its 4 triangles" in line
    assert "no faces" not in line


def test_inf_vertex_and_nan_metric_give_one_line_no_warning(capsys, tmp_path):
    V, F = sphere_surface([0.0, 0.0, 0.0], 1.0, 1)
    V[3, 2] = np.inf
    line = fails(capsys, "info", _write_obj(tmp_path / "inf.obj", V, F))
    assert "1 vertex has a coordinate that is not a finite number" in line and "inf" in line
    m = glued_manifold("torus3", "coarse")
    np.savez(tmp_path / "sphere-nan.npz", points=m.points, tets=m.tets,
             metric=np.array("spherical-gnomonic"), metric_params=np.array([np.nan]))
    line = fails(capsys, "info", tmp_path / "sphere-nan.npz")
    assert "spherical-gnomonic metric's radius must be a finite positive number, got nan" in line


def test_identical_points_blame_the_curve_not_the_tube_radius(capsys, tmp_path):
    (tmp_path / "same.txt").write_text("1 2 3\n" * 5)
    line = fails(capsys, "info", tmp_path / "same.txt")
    assert "5 points, 1 of them distinct" in line and "at least 3 distinct points" in line
    assert "tube" not in line


# ---------------------------------------------------------------------- silently accepted
def test_resolution_on_a_mesh_file_and_empty_phases_are_refused(capsys, tmp_path):
    run_json(capsys, "mesh", "torus3", "--resolution", "coarse", "--out", tmp_path / "t3.npz")
    line = fails(capsys, "info", tmp_path / "t3.npz", "--resolution", "preview")
    assert "is a mesh already" in line and "'preview'" in line
    line = fails(capsys, "info", tmp_path / "t3.npz", "--resolution", "bogus")
    assert "unknown resolution 'bogus'" in line  # refused where it is parsed, at the edge
    line = fails(capsys, "info", tmp_path / "t3.npz", "--resolution", "adaptive")
    assert "meshed already" in line and "use coarse" not in line
    assert "empty" in fails(capsys, "spectrum", "torus3", "--resolution", "coarse",
                            "--phases", "")
    assert "empty" in fails(capsys, "sweep", "torus3", "--resolution", "coarse", "--roots", "")


def test_non_congruent_glued_faces_are_refused(capsys, tmp_path):
    m = glued_manifold("torus3", "coarse")
    c = m.corner_coords.copy()
    c[..., 1] *= 1 + 0.3 * c[..., 0]  # the x = 1 face is 1.3x taller than the x = 0 face
    np.savez(tmp_path / "sheared.npz", points=m.points, tets=m.tets, corner_coords=c)
    line = fails(capsys, "info", tmp_path / "sheared.npz")
    assert "not congruent" in line and "not an isometry" in line
    _, mismatch = m.glued_face_mismatch()
    assert mismatch.max() < 1e-12  # the real gluing is congruent to round-off


@pytest.mark.parametrize("name", ["halfturn", "poincare-sphere", "seifert-weber", "rp3"])
def test_glued_presets_are_congruent_in_their_metric(name):
    _, mismatch = glued_manifold(name, "coarse").glued_face_mismatch()
    assert mismatch.max() < 1e-12


# ---------------------------------------------------------------------- wording, outputs
def test_eigen_index_names_the_index_and_the_limit(capsys):
    line = fails(capsys, "surface", "torus3", "--resolution", "coarse", "--eigen", "500")
    assert "eigen index 500 is out of range" in line and "0 to 26" in line
    assert "--k" not in line
    line = fails(capsys, "surface", "torus3", "--resolution", "coarse", "--phases", "0.5,0,0",
                 "--eigen", "27")
    assert "eigen index 27 is out of range" in line
    top = run_json(capsys, "surface", "torus3", "--resolution", "coarse", "--phases", "0.5,0,0",
                   "--eigen", "26")  # the last index there is: no room for a spare pair
    assert len(top["eigenvalues"]) == 27


def test_no_subcommand_points_at_the_top_level_help(capsys):
    line = fails(capsys)
    assert "(see flatbundle --help)" in line and "flatbundle flatbundle" not in line
    assert "(see flatbundle info --help)" in fails(capsys, "info")


def test_sweep_outputs_are_checked_before_any_work(capsys, tmp_path, monkeypatch):
    import flatbundle.core.app.cli as cli

    def no_work(*a, **k):
        raise AssertionError("the source was opened before the outputs were checked")

    monkeypatch.setattr(cli, "_open", no_work)
    (tmp_path / "taken").write_text("")
    line = fails(capsys, "sweep", "torus3", "--out", tmp_path / "taken")
    assert "is a file, not a folder" in line
    line = fails(capsys, "sweep", "torus3", "--plot", tmp_path / "taken" / "p.png")
    assert "--plot" in line and "cannot be made" in line


@pytest.mark.parametrize("argv", [
    ("info", "torus3", "--margin", "inf"),
    ("info", SURFACES / "sphere.obj", "--domain", "box", "--margin", "nan"),
    ("info", SURFACES / "trefoil.txt", "--tube-radius", "nan"),
    ("info", SURFACES / "trefoil.txt", "--tube-radius=-inf"),
    ("surface", "torus3", "--cut", "--phi", "inf"),
    ("sweep", "torus3", "--phase-range", "0,inf"),
    ("spectrum", "torus3", "--phases", "nan,0,0"),
])
def test_non_finite_numbers_are_refused_at_the_edge(capsys, argv):
    line = fails(capsys, *argv)
    assert "finite" in line


@pytest.mark.parametrize("clash", ["folder", "file"])
def test_a_name_without_suffix_is_a_name_first(capsys, tmp_path, monkeypatch, clash):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "torus3").mkdir() if clash == "folder" else (tmp_path / "torus3").write_text("")
    info = run_json(capsys, "info", "torus3", "--resolution", "coarse")
    assert info["loops"] == ["x", "y", "z"]


# ---------------------------------------------------------------------- saved meshes
def test_saved_mesh_keeps_loop_names_and_the_preset_class(capsys, tmp_path):
    path = tmp_path / "t3.npz"
    run_json(capsys, "mesh", "torus3", "--resolution", "coarse", "--out", path)
    saved = run_json(capsys, "spectrum", path, "--k", "4")
    preset = run_json(capsys, "spectrum", "torus3", "--resolution", "coarse", "--k", "4")
    assert saved["holonomy"] == preset["holonomy"] == [1, 0, 0]
    assert saved["class"] == preset["class"] == "flip around x"
    assert saved["eigenvalues"] == preset["eigenvalues"]
    flip = run_json(capsys, "spectrum", path, "--k", "4", "--flip", "y")
    assert flip["holonomy"] == [0, 1, 0] and flip["generators"][1] == "flip around y"
    assert run_json(capsys, "info", path)["loops"] == ["x", "y", "z"]


# ---------------------------------------------------------------------- job specs
@pytest.mark.parametrize(("spec", "field"), [
    ([{"kind": "preset", "name": "torus3"}], "JSON object"),
    ({"source": "torus3"}, "'source'"),
    ({"source": {"kind": "preset", "name": "torus3"}, "k": None}, "'k'"),
    ({"source": {"kind": "preset", "name": "torus3"}, "k": 0}, "'k'"),
    ({"source": {"kind": "preset", "name": "torus3"}, "phases": 0.3}, "'phases'"),
    ({"source": {"kind": "preset", "name": "torus3"}, "cut_phi": math.inf}, "'cut_phi'"),
    ({"source": {"kind": "preset", "name": "torus3"}, "holonomy": [2]}, "'holonomy'"),
    ({"source": {"kind": "curves", "path": "c.npz", "tube_radius": "0.1"}},
     "'source.tube_radius'"),
])
def test_job_spec_types_are_checked_at_the_door(capsys, tmp_path, spec, field):
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    code = job.main([str(tmp_path / "spec.json"), str(tmp_path / "out")])
    out, err = capsys.readouterr()
    lines = out.strip().splitlines()
    assert code == 2 and err == "" and len(lines) == 1, (code, out, err)
    assert field in json.loads(lines[0])["error"]


def test_job_output_folder_that_cannot_be_made(capsys, tmp_path):
    (tmp_path / "spec.json").write_text(json.dumps({"source": {"kind": "preset",
                                                               "name": "torus3"}}))
    (tmp_path / "file").write_text("")
    code = job.main([str(tmp_path / "spec.json"), str(tmp_path / "file" / "out")])
    out, err = capsys.readouterr()
    assert code == 2 and err == ""
    assert "output folder cannot be written" in json.loads(out.strip())["error"]


def test_job_curve_with_a_nan_point(capsys, tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 1]], float)
    np.savez(tmp_path / "c.npz", points=pts, counts=np.array([4]))
    spec = {"source": {"kind": "curves", "path": str(tmp_path / "c.npz"), "name": "K",
                       "tube_radius": 0.1}, "domain": "box", "resolution": "coarse"}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    code = job.main([str(tmp_path / "spec.json"), str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert code == 2 and err == ""
    assert "not a finite number" in json.loads(out.strip().splitlines()[-1])["error"]


def test_mesher_on_a_preset_is_refused(capsys):
    line = fails(capsys, "info", "torus3", "--mesher", "gmsh")
    assert "--mesher apply to surface and curve files" in line and "'torus3'" in line
