"""The CLI contract (issue 2): JSON keys, exit codes, one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.app.cli import main
from flatbundle.core.mesh.files import load_mesh, save_mesh
from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells, torus3_mesh


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    ring = carve_cells(box_mesh(9), 9, square_ring_cells(2, 6, 4))
    return {
        "ring": str(save_mesh(ring, d / "ring.vtu")),
        "torus": str(save_mesh(torus3_mesh(5), d / "t3.npz")),
        "ball": str(save_mesh(box_mesh(3), d / "ball.msh")),
        "dir": d,
    }


def run_json(capsys, *argv):
    code = main([*argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_info_keys(capsys, files):
    info = run_json(capsys, "info", files["ring"])
    for key in ("tets", "vertices", "boundary_components", "closed", "orientable", "betti",
                "h1", "z2_generators"):
        assert key in info
    assert info["h1"] == {"rank": 1, "torsion": []}
    assert info["betti"] == [1, 1, 1, 0] and info["boundary_components"] == 2
    t3 = run_json(capsys, "info", files["torus"])
    assert t3["h1"]["rank"] == 3 and t3["z2_generators"] == 3 and t3["closed"]


def test_spectrum_keys_and_twist(capsys, files):
    triv = run_json(capsys, "spectrum", files["ring"], "--holonomy", "0", "--k", "4")
    tw = run_json(capsys, "spectrum", files["ring"], "--k", "4")
    for key in ("eigenvalues", "order", "dofs", "holonomy", "seconds"):
        assert key in tw
    assert tw["holonomy"] == [1] and triv["holonomy"] == [0]
    assert abs(triv["eigenvalues"][0]) < 1e-8
    assert tw["eigenvalues"][0] > 0.1


def test_surface_writes_file(capsys, files):
    out = files["dir"] / "s.ply"
    s = run_json(capsys, "surface", files["ring"], "--out", str(out))
    for key in ("eigenvalue", "vertices", "triangles", "area", "euler_characteristic",
                "boundary_loops", "components", "orientable"):
        assert key in s
    assert out.exists() and out.stat().st_size > 100
    assert s["euler_characteristic"] in (0, 1) and s["components"] == 1


def test_ball_has_no_nontrivial_bundle(capsys, files):
    info = run_json(capsys, "info", files["ball"])
    assert info["h1"]["rank"] == 0 and info["z2_generators"] == 0
    code = main(["surface", files["ball"], "--holonomy", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "no nontrivial real line bundle" in err
    code = main(["surface", files["ball"]])
    err = capsys.readouterr().err
    assert code == 2 and "constant" in err and "no nontrivial real line bundle" in err
    code = main(["surface", files["ball"], "--cut"])
    err = capsys.readouterr().err
    assert code == 2 and "H^1(M;Z2) = 0" in err and "no class to cut" in err


@pytest.mark.parametrize("argv, msg", [
    (["info", "missing.vtu"], "not found"),
    (["info", "no-such-thing"], "neither a mesh file"),
    (["spectrum", "RING", "--holonomy", "1,1"], "needs 1 holonomy entries"),
    (["spectrum", "RING", "--holonomy", "x"], "comma-separated"),
    (["surface", "RING", "--eigen", "-1"], "out of range"),
    (["surface", "RING", "--out", "s.stl"], "must end in .ply or .obj"),
    (["spectrum", "RING", "--order", "3"], "invalid choice"),
    (["spectrum", "RING", "--k", "0"], "positive integer"),
    (["spectrum", "RING", "--phases", "nan"], "finite"),
    (["surface", "RING", "--cut", "--phi", "nan"], "finite"),
    (["spectrum", "RING", "--phases", "inf"], "finite"),
    (["info", "torus3", "--resolution", "0"], "unknown resolution '0'"),
    (["mesh", "torus3", "--resolution", "0", "--out", "x.npz"], "unknown resolution '0'"),
    (["mesh", "RING", "--out", "X.foo"], "must end in .npz or .vtu or .msh or .mesh"),
    (["mesh", "RING", "--out", "X.obj"], "must end in .npz"),
    (["mesh", "RING", "--out", "X.xdmf"], "must end in .npz"),
    (["mesh", "RING", "--out", "X.stl"], "must end in .npz"),  # a surface format: no tets
    (["mesh", "RING", "--out", "X.ply"], "must end in .npz"),
    (["mesh", "RING", "--out", "X.off"], "must end in .npz"),
])
def test_errors_exit_2_one_line(capsys, files, argv, msg):
    argv = [files["ring"] if a == "RING" else a for a in argv]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err


def test_console_entry_point_runs(files):
    proc = subprocess.run([sys.executable, "-m", "flatbundle.core", "info", files["ring"],
                           "--json"], capture_output=True, text=True, check=True)
    assert json.loads(proc.stdout)["h1"]["rank"] == 1


def test_bad_mesh_file_exit_2(files):
    bad = files["dir"] / "bad.npz"
    np.savez(bad, points=np.zeros((4, 3)), tets=np.array([[0, 1, 2, 3]]))
    proc = subprocess.run([sys.executable, "-m", "flatbundle.core", "info", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "degenerate" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_tet_mesh_file_names_the_tets_only_with_verbose(capsys, files):
    """A tet-mesh file with 12 flat tets: one line with the file, the count, where and what to
    do; the tet numbers appear only with --verbose."""
    bad = files["dir"] / "flat.npz"
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [2, 2, 0]], float)
    np.savez(bad, points=pts, tets=np.array([[0, 1, 2, 3]] + [[0, 1, 4, 5]] * 12))
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flatbundle: error: mesh file flat.npz: 12 tetrahedra have zero "
                          "volume")
    assert "remesh" in err and "--verbose" in err and "tets 1" not in err
    assert err.count("\n") == 1
    assert main(["info", str(bad), "--verbose"]) == 2
    err = capsys.readouterr().err
    assert "[tets 1, 2, 3, 4, 5, 6, 7, 8 and 4 more]" in err and err.count("\n") == 1


def test_solver_choice_gives_the_same_spectrum(capsys, files):
    """--solver lobpcg-amg (low memory) and the default CHOLMOD shift-invert agree."""
    pytest.importorskip("pyamg")
    ref = run_json(capsys, "spectrum", files["ring"], "--k", "4")
    amg = run_json(capsys, "spectrum", files["ring"], "--k", "4", "--solver", "lobpcg-amg")
    assert amg["solver"] == "lobpcg-amg"
    np.testing.assert_allclose(amg["eigenvalues"], ref["eigenvalues"], rtol=1e-6)
    assert main(["spectrum", files["ring"], "--solver", "nope"]) == 2
    assert "unknown solver" in capsys.readouterr().err


def test_json_into_a_closed_pipe_is_quiet(files):
    """`flatbundle ... --json | head -c 40`: no BrokenPipe traceback, exit 0."""
    import subprocess
    import sys

    cmd = (f"{sys.executable} -m flatbundle.core presets --json | head -c 40 >/dev/null")
    r = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True)
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr


def _damaged(files, name: str) -> str:
    """Damaged copies of the ring mesh: truncated / empty .vtu and .npz, garbage, an .npy."""
    d = files["dir"]
    vtu = open(files["ring"], "rb").read()
    npz_path = save_mesh(load_mesh(files["ring"]), d / "ring_ok.npz")
    npz = npz_path.read_bytes()
    data = {"trunc.vtu": vtu[: len(vtu) // 2], "empty.vtu": b"", "trunc.npz": npz[: len(npz) // 2],
            "empty.npz": b"", "garbage.npz": b"not a mesh at all " * 20}
    path = d / name
    if name == "array.npz":
        with open(path, "wb") as fh:
            np.save(fh, np.zeros(3))
    else:
        path.write_bytes(data[name])
    return str(path)


@pytest.mark.parametrize("name, msg", [
    ("trunc.vtu", "truncated or not a .vtu mesh"),
    ("empty.vtu", "the file is empty"),
    ("trunc.npz", "truncated or damaged"),
    ("empty.npz", "the file is empty"),
    ("garbage.npz", "not a NumPy archive"),
    ("array.npz", "single NumPy array"),
])
def test_damaged_mesh_files_exit_2_one_line(files, name, msg):
    """meshio's sys.exit, BadZipFile, EOFError and numpy's 'pickled data' all become one line
    that says what the file should hold; nothing is printed on stdout."""
    path = _damaged(files, name)
    proc = subprocess.run([sys.executable, "-m", "flatbundle.core", "info", path, "--json"],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert msg in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stdout == ""
    if name.endswith(".npz"):
        assert "'points' (n,3) and 'tets' (m,4)" in proc.stderr


def test_a_killed_mesh_write_leaves_the_old_file(files, monkeypatch):
    """`mesh --out X.npz` killed while writing: X.npz is the old file (or absent), never a
    truncated one, and no temporary file stays."""
    from flatbundle.core.mesh import files as mesh_files

    d = files["dir"] / "atomic"
    d.mkdir()
    ring = load_mesh(files["ring"])
    target = save_mesh(ring, d / "X.npz")
    good = target.read_bytes()

    def killed(path, **_):
        with open(path, "wb") as fh:
            fh.write(good[:100])
        raise KeyboardInterrupt

    monkeypatch.setattr(mesh_files.np, "savez_compressed", killed)
    with pytest.raises(KeyboardInterrupt):
        save_mesh(ring, target)
    with pytest.raises(KeyboardInterrupt):
        save_mesh(ring, d / "new.npz")
    assert target.read_bytes() == good and sorted(p.name for p in d.iterdir()) == ["X.npz"]


def test_a_failed_surface_write_leaves_the_old_file(files, monkeypatch, tmp_path):
    import builtins
    from types import SimpleNamespace

    from flatbundle.core.mesh import surface_io

    surf = SimpleNamespace(vertices=np.eye(3), triangles=np.array([[0, 1, 2]]))
    for name in ("S.ply", "S.obj"):
        target = surface_io.write_surface(tmp_path / name, surf)
        good = target.read_bytes()

        class Full:
            def __init__(self, *a, **k):
                self.fh = builtins.open(*a, **k)

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                self.fh.close()

            def write(self, data):
                self.fh.write(data[:5])
                raise OSError(28, "No space left on device")

        monkeypatch.setattr(surface_io, "open", Full, raising=False)
        monkeypatch.setattr(type(target), "write_text",
                            lambda self, text: Full(self, "w").write(text))
        with pytest.raises(OSError):
            surface_io.write_surface(target, surf)
        monkeypatch.undo()
        assert target.read_bytes() == good
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S.obj", "S.ply"]


def _run_dir(files, name: str) -> Path:
    from flatbundle.core.app.run import run_source

    out = files["dir"] / name
    run_source(files["ring"], out, k=4, holonomy=[1])
    return out


def _no_work(monkeypatch) -> None:
    """Opening a source (loading or meshing: the first work of every command) fails the test."""
    def opened(*_a, **_k):
        raise AssertionError("the source was opened: work began before the check")

    monkeypatch.setattr("flatbundle.core.app.source_spec.SourceSpec.open", opened)


def test_run_out_with_a_folder_in_the_way_fails_before_any_work(files, capsys, monkeypatch):
    out = _run_dir(files, "run-blocked")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "mesh.npz").unlink()
    (out / "mesh.npz").mkdir()
    _no_work(monkeypatch)
    code = main(["run", files["ring"], "--out", str(out), "--eigen", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "is a folder, not a file" in err and err.count("\n") == 1
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == {
        k: v for k, v in before.items() if k != "mesh.npz"}


def test_run_out_commit_failure_never_pairs_a_new_surface_with_an_old_report(files,
                                                                           monkeypatch):
    """A rename failing in the middle of the commit: the folder then has no report.json
    (the old one, of another eigenfunction, is gone first, the new one comes last), so no
    report describes a surface.ply other than the one beside it."""
    import os as os_mod

    from flatbundle.core.app.run import run_source

    out = _run_dir(files, "run-commit")
    old_surface = (out / "surface.ply").read_bytes()
    real, calls = os_mod.replace, []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(5, "Input/output error")
        return real(src, dst)

    monkeypatch.setattr(os_mod, "replace", flaky)
    with pytest.raises(OSError):
        run_source(files["ring"], out, k=4, holonomy=[1], eigen=1)
    monkeypatch.undo()
    names = sorted(p.name for p in out.iterdir())
    surface_is_new = (out / "surface.ply").read_bytes() != old_surface
    if "report.json" in names:  # a report present describes the surface beside it
        report_is_new = json.loads((out / "report.json").read_text())["eigen"] == 1
        assert report_is_new == surface_is_new
    assert not [n for n in names if ".tmp" in n]


@pytest.mark.parametrize("argv, msg", [
    (["surface", "RING", "--out", "FILE/x.ply"], "is a file, so"),
    (["mesh", "RING", "--out", "FILE/x.npz"], "is a file, so"),
    (["mesh", "RING", "--out", "DIR.npz"], "is a folder, not a file"),
    (["run", "RING", "--out", "FILE"], "is a file, not a folder"),
])
def test_output_paths_are_checked_before_any_work(files, capsys, argv, msg, monkeypatch):
    (files["dir"] / "afile").write_text("x")
    (files["dir"] / "adir.npz").mkdir(exist_ok=True)
    subst = {"RING": files["ring"], "FILE/x.ply": str(files["dir"] / "afile" / "x.ply"),
             "FILE/x.npz": str(files["dir"] / "afile" / "x.npz"),
             "DIR.npz": str(files["dir"] / "adir.npz"), "FILE": str(files["dir"] / "afile")}
    _no_work(monkeypatch)
    code = main([subst.get(a, a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2 and msg in err and err.count("\n") == 1, err


def test_nearly_equal_eigenvalues_are_reported(capsys, files):
    """Eigenvalues 2 and 3 of the square ring differ by 0.7 %: the JSON says which one is
    nearly equal and why that matters; the well separated lowest one has no note."""
    s = run_json(capsys, "surface", files["ring"], "--k", "6", "--eigen", "2")
    assert s["eigenvalue_near"] == 3 and 0 < s["eigenvalue_gap"] < 0.01
    assert "arbitrary" in s["eigenvalue_note"] and "eigenfunction 3" in s["eigenvalue_note"]
    s = run_json(capsys, "surface", files["ring"], "--k", "6")
    assert "eigenvalue_near" not in s and "eigenvalue_note" not in s and s["eigenvalue_gap"] > 0.5


def test_verbose_adds_the_developer_detail(capsys, monkeypatch):
    """Messages are in the user's terms; --verbose appends the triangle/edge numbers."""
    from flatbundle.core.app import cli
    from flatbundle.core.mesh.tetmesh import MeshError

    def broken(*_a, **_k):
        raise MeshError("the surface of 'K' intersects itself near [0, 0, 0]",
                        detail="triangles 3 and 17")

    monkeypatch.setattr(cli, "_open", broken)
    assert main(["info", "K"]) == 2
    err = capsys.readouterr().err
    assert "intersects itself" in err and "triangles" not in err
    assert main(["info", "K", "--verbose"]) == 2
    assert "[triangles 3 and 17]" in capsys.readouterr().err


def test_timings_name_every_stage_that_ran(capsys, files):
    """`spectrum` and `surface` JSON carry "timings" with the stage keys (seconds, a stage that
    did not run absent): load, topology, bundle, assembly, factorization, eigensolve, surface."""
    from flatbundle.core.app.cli import STAGE_KEYS

    sp = run_json(capsys, "spectrum", files["ring"], "--k", "4")
    t = sp["timings"]
    assert set(t) <= set(STAGE_KEYS) and all(v > 0 for v in t.values())
    assert {"load", "topology", "bundle", "assembly", "eigensolve"} <= set(t)
    assert ("factorization" in t) == (sp["dofs"] > 600)  # dense below DENSE_MAX
    assert "surface" not in t
    triv = run_json(capsys, "spectrum", files["ring"], "--holonomy", "0", "--k", "4")
    assert "bundle" not in triv["timings"]  # the trivial bundle is not computed
    s = run_json(capsys, "surface", files["ring"])
    assert {"load", "eigensolve", "surface"} <= set(s["timings"]) <= set(STAGE_KEYS)


def test_surface_cocycle_out(capsys, tmp_path):
    """``surface --cocycle-out``: the triangles where the class's cochain is nonzero (paper
    Fig. 5's dual one-form), written as a surface: as many triangles as the cochain's support;
    T³'s class dual to x is a closed surface (χ = 0, no boundary), the unknot's in T³ a disc."""
    from flatbundle.core.app.source_spec import open_source
    from flatbundle.core.mesh.surface_io import read_surface

    ply = tmp_path / "cocycle.ply"
    out = run_json(capsys, "surface", "torus3", "--resolution", "coarse", "--flip", "x",
                   "--cocycle-out", str(ply))
    pipe = open_source("torus3", "coarse").pipeline()
    support = int((pipe.bundle(tuple(out["holonomy"])).phase == 0.5).sum())
    V, F = read_surface(ply)
    assert len(F) == out["cocycle"]["triangles"] == support > 0
    assert (out["cocycle"]["euler_characteristic"], out["cocycle"]["boundary_loops"]) == (0, 0)
    assert out["cocycle"]["orientable"] and out["cocycle"]["file"] == str(ply)
    obj = tmp_path / "disc.obj"
    out = run_json(capsys, "surface", "torus3-unknot", "--resolution", "coarse", "--flip", "K",
                   "--cocycle-out", str(obj))
    c = out["cocycle"]
    assert (c["euler_characteristic"], c["boundary_loops"], c["components"]) == (1, 1, 1)
    assert main(["surface", "torus3", "--cocycle-out", str(tmp_path / "c.stl")]) == 2
    assert "--cocycle-out must end in .ply or .obj" in capsys.readouterr().err
