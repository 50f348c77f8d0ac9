"""Nothing may hang (issue 21): every mesher call has a time limit and runs where it can be
stopped, the next mesher is tried and the user is told; geometry far from the origin meshes."""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.app.cli import main
from flatbundle.core.atomic import ORPHAN_AGE
from flatbundle.core.mesh.errors import MesherTimeout
from flatbundle.core.mesh.surface_files import read_surface_file
from flatbundle.core.meshing import isolated
from flatbundle.core.meshing import knots as kn
from flatbundle.core.meshing.gmsh_bridge import gmsh_available, remesh_surface
from flatbundle.core.meshing.resolution import Resolution
from flatbundle.core.meshing.surfaces import sphere_surface
from flatbundle.core.meshing.tetwild import tetwild_available
from flatbundle.core.meshing.user_surfaces import surface_domain

COARSE = Resolution("coarse")

FIXTURES = Path(__file__).parent / "fixtures"
S = FIXTURES / "surfaces"
needs_gmsh = pytest.mark.skipif(not gmsh_available(), reason="gmsh does not load here")
needs_tetwild = pytest.mark.skipif(not tetwild_available(), reason="no fTetWild here")


@needs_gmsh
def test_a_remeshing_that_never_returns_is_stopped_at_its_limit(monkeypatch):
    """gmsh's classifySurfaces does not return on the Blender union of two tori."""
    V, F = read_surface_file(S / "genus2-union.obj")
    monkeypatch.setenv(isolated.ENV_LIMIT, "1.5")
    t0 = time.perf_counter()
    with pytest.raises(MesherTimeout, match=r"remeshing of 2972 triangles did not finish "
                                            r"within 1\.5 s"):
        remesh_surface(V, F, 0.4)
    assert time.perf_counter() - t0 < 6
    assert not list(Path(tempfile.gettempdir()).glob(f"{isolated.FOLDER_PREFIX}{os.getpid()}-*"))


@needs_gmsh
@needs_tetwild
def test_the_genus2_union_meshes_and_the_report_says_what_was_stopped(monkeypatch, capsys):
    """The remeshing is stopped (its limit made 2 s here), the surface is meshed as it is, and
    the reason and one warning line say so."""
    from flatbundle.core.mesh.trisurf import FLAT_AREA
    from flatbundle.core.meshing import user_surfaces

    V, F = read_surface_file(S / "genus2-union.obj")
    monkeypatch.setattr(user_surfaces, "REMESH_NEAR_FLAT", FLAT_AREA)  # the seam as it is
    monkeypatch.delenv(isolated.ENV_LIMIT, raising=False)
    monkeypatch.setattr(isolated, "REMESH_BASE_SECONDS", 2.0)
    monkeypatch.setattr(isolated, "PER_TRIANGLE", 0.0)
    d = surface_domain(V, F, "solid", resolution=COARSE, use_cache=False)
    err = capsys.readouterr().err
    assert d.info["remesh_timed_out"] and d.mesh.n_tets > 0
    assert "remeshing of 2972 triangles did not finish within 2 s" in d.info["mesher_reason"]
    assert err.count("warning:") == 1 and "did not finish within 2 s" in err


@needs_gmsh
def test_the_union_seam_is_flipped_before_remeshing_so_it_does_not_hang(monkeypatch):
    """The cause on the Boolean union: 290 nearly flat triangles along its seam; flipped in the
    remeshing's input, gmsh's reparametrization returns (0.5 s) instead of never."""
    from flatbundle.core.meshing.user_surfaces import maybe_remesh

    V, F = read_surface_file(S / "genus2-union.obj")
    monkeypatch.setenv(isolated.ENV_LIMIT, "15")
    info: dict = {}
    maybe_remesh(V, F, COARSE, "union", info)
    assert info["near_flat_flipped"] > 250 and not info.get("remesh_timed_out")  # 290, 293


def test_the_limit_scales_with_the_input_and_can_be_set(monkeypatch):
    monkeypatch.delenv(isolated.ENV_LIMIT, raising=False)
    small, large = isolated.time_limit(1000, 1e4), isolated.time_limit(1e5, 1e6)
    assert isolated.BASE_SECONDS < small < large
    monkeypatch.setenv(isolated.ENV_LIMIT, "2.5")
    assert isolated.time_limit(1e5, 1e6) == 2.5


@needs_gmsh
@needs_tetwild
def test_every_mesher_stopped_is_one_line_that_says_what_to_try(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv(isolated.ENV_LIMIT, "0.05")
    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path / "cache"))
    code = main(["mesh", str(S / "sphere.obj"), "--resolution", "coarse",
                 "--out", str(tmp_path / "m.npz")])
    out, err = capsys.readouterr()
    lines = [ln for ln in err.strip().splitlines() if "warning:" not in ln]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err
    assert "gmsh" in lines[0] and "fTetWild" in lines[0]
    assert "did not finish" in lines[0] and "coarser resolution" in lines[0]


def test_enclosed_volume_far_from_the_origin():
    V, F = sphere_surface((0, 0, 0), 1.0, 3)
    for shift in (1e9, 1e13):
        s = np.array([shift, -shift, 0.5 * shift])
        W = V + s  # W - s is exact (Sterbenz): the same polyhedron near the origin
        assert kn.enclosed_volume(W, F) == pytest.approx(kn.enclosed_volume(W - s, F),
                                                         rel=1e-12)


@pytest.mark.parametrize("mesher", [
    pytest.param("tetwild", marks=needs_tetwild), pytest.param("gmsh", marks=needs_gmsh)])
def test_a_sphere_far_from_the_origin_meshes(mesher, monkeypatch):
    """fTetWild never returned on a sphere 1e9 from the origin."""
    monkeypatch.setenv(isolated.ENV_LIMIT, "30")
    V, F = sphere_surface((1e9, 0, 0), 1.0, 3)
    d = surface_domain(V, F, "solid", resolution=COARSE, mesher=mesher, use_cache=False)
    assert d.info["mesher"] == mesher
    assert d.mesh.euclidean_volumes.sum() == pytest.approx(4 / 3 * np.pi, rel=0.02)
    assert np.abs(d.mesh.points.mean(axis=0) - [1e9, 0, 0]).max() < 0.2


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_temporary_files_of_killed_writes_go_at_the_next_write(tmp_path, capsys):
    """Only our pattern (``.<stem>.tmp<pid><suffix>``) of a process that is gone is removed;
    a live process's file (even an old one: not our folder) and a user's look-alike stay."""
    dead = _dead_pid()
    stale = [tmp_path / f".surface.tmp{dead}.ply", tmp_path / f".report.tmp{dead}.json",
             tmp_path / f".mesh.tmp{dead}"]
    for p in stale:
        p.write_bytes(b"half")
    keep = [tmp_path / f".live.tmp{os.getppid()}.ply", tmp_path / f"notes.tmp{dead}.txt",
            tmp_path / f".dir.tmp{dead}.ply", tmp_path / f".old.tmp{os.getppid()}.obj"]
    keep[0].write_bytes(b"being written")
    keep[1].write_bytes(b"a user's file")
    keep[2].mkdir()
    keep[3].write_bytes(b"old")
    old = time.time() - 2 * ORPHAN_AGE
    os.utime(keep[3], (old, old))
    code = main(["mesh", str(FIXTURES / "solid-torus.npz"), "--out", str(tmp_path / "m.npz")])
    capsys.readouterr()
    assert code == 0 and (tmp_path / "m.npz").exists()
    assert not any(p.exists() for p in stale) and all(p.exists() for p in keep)


def test_folders_of_killed_mesher_runs_are_removed(tmp_path):
    dead = _dead_pid()
    gone = tmp_path / f"{isolated.FOLDER_PREFIX}{dead}-abc"
    (gone / "flatbundle-tetwild-x").mkdir(parents=True)
    (gone / "in.npz").write_bytes(b"x")
    empty_old = tmp_path / "flatbundle-tetwild-old"
    empty_old.mkdir()
    old = time.time() - 2 * ORPHAN_AGE
    os.utime(empty_old, (old, old))
    keep = [tmp_path / f"{isolated.FOLDER_PREFIX}{os.getpid()}-live",
            tmp_path / "flatbundle-tetwild-fresh", tmp_path / "flatbundle-tetwild-full"]
    for p in keep:
        p.mkdir()
    (keep[2] / "a.msh").write_bytes(b"x")
    os.utime(keep[2], (old, old))
    assert sorted(isolated.remove_stale_folders(tmp_path)) == sorted([gone, empty_old])
    assert all(p.exists() for p in keep) and not gone.exists() and not empty_old.exists()


def _one_line_error(capsys, *argv) -> str:
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 2 and not out, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
@pytest.mark.parametrize("suffix", [".vtu", ".npz", ".stl", ".txt"])
def test_a_fifo_is_refused_before_it_is_opened(tmp_path, capsys, suffix):
    fifo = tmp_path / f"pipe{suffix}"
    os.mkfifo(fifo)
    err = _one_line_error(capsys, "mesh", str(fifo), "--out", str(tmp_path / "m.npz"))
    assert "is a FIFO (named pipe), not a" in err and "regular file" in err


@pytest.mark.skipif(not Path("/dev/urandom").exists(), reason="no /dev/urandom")
def test_a_device_named_stl_is_refused(tmp_path, capsys):
    dev = tmp_path / "random.stl"
    dev.symlink_to("/dev/urandom")
    err = _one_line_error(capsys, "mesh", str(dev), "--out", str(tmp_path / "m.npz"))
    assert "is a character device, not a surface file" in err


def test_a_folder_named_like_a_mesh_is_refused(tmp_path, capsys):
    (tmp_path / "thing.obj").mkdir()
    err = _one_line_error(capsys, "mesh", str(tmp_path / "thing.obj"), "--out",
                          str(tmp_path / "m.npz"))
    assert "is a folder, not a surface file" in err


def test_a_file_larger_than_its_kind_allows_is_refused(tmp_path, capsys, monkeypatch):
    from flatbundle.core.mesh import inputs

    monkeypatch.setitem(inputs.MAX_BYTES, "surface", 1000)
    err = _one_line_error(capsys, "mesh", str(S / "sphere.obj"), "--out",
                          str(tmp_path / "m.npz"))
    size = (S / "sphere.obj").stat().st_size
    assert f"the surface file is {size / 1024:.3g} KB, larger than the limit of 1000 bytes" in err


def test_a_vertex_that_is_not_finite_is_named(tmp_path, capsys):
    text = (S / "sphere.obj").read_text().splitlines()
    k = next(i for i, ln in enumerate(text) if ln.startswith("v "))
    text[k + 2] = "v 0 inf 1"
    bad = tmp_path / "inf.obj"
    bad.write_text("\n".join(text) + "\n")
    err = _one_line_error(capsys, "mesh", str(bad), "--out", str(tmp_path / "m.npz"))
    assert "1 vertex has a coordinate that is not a finite number (the first: vertex 3" in err


@needs_tetwild
@needs_gmsh
def test_a_preset_whose_gmsh_call_is_stopped_is_meshed_by_ftetwild(monkeypatch, capsys,
                                                                    tmp_path):
    """Generated surfaces (knot tubes) in auto mode: gmsh stopped -> fTetWild, not a finer
    gmsh retry; the reason and one warning line say so."""
    from flatbundle.core.meshing import curves as cv
    from flatbundle.core.meshing import domains as dm
    from flatbundle.core.meshing import gmsh_bridge

    calls = []

    def stopped(*a, **kw):
        calls.append(1)
        raise MesherTimeout("gmsh (delaunay) on 2000 boundary triangles did not finish "
                            "within 1 s and was stopped", seconds=1.0)

    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path))
    monkeypatch.setattr(gmsh_bridge, "mesh_region", stopped)
    d = dm.link_complement(cv.unknot(1.0, 96), 0.3, 10, margin_abs=0.6, resolution=COARSE)
    err = capsys.readouterr().err
    assert calls == [1] and d.info["mesher"] == "tetwild" and not d.info.get("retries")
    assert d.info["mesher_reason"].startswith("gmsh (delaunay) on 2000 boundary triangles did "
                                              "not finish within 1 s")
    assert d.info["mesher_reason"].endswith("fTetWild fallback")
    assert err.count("warning:") == 1 and "fTetWild fallback" in err


def test_the_mesher_child_loads_little_and_crashes_are_errors(monkeypatch):
    """The child loads no bpy and no package __init__ (nor scipy): a small overhead per call;
    a child that dies is one MeshError, a sleeping one is stopped at the limit."""
    monkeypatch.delenv(isolated.ENV_LIMIT, raising=False)
    t0 = time.perf_counter()
    out = isolated.call("isolated", "_probe", {}, {}, 30, "the probe")
    assert time.perf_counter() - t0 < 5
    assert list(out["loaded"]) == []
    with pytest.raises(isolated.MeshError, match=r"the probe crashed after .* \(exit code 3\)"):
        isolated.call("isolated", "_probe", {}, {"exit_code": 3}, 30, "the probe")
    t0 = time.perf_counter()
    with pytest.raises(MesherTimeout, match="the probe did not finish within 0.5 s"):
        isolated.call("isolated", "_probe", {}, {"sleep": 30.0}, 0.5, "the probe")
    assert time.perf_counter() - t0 < 5


@needs_gmsh
@needs_tetwild
@pytest.mark.parametrize("domain", ["box", "ball"])
def test_a_complement_with_every_mesher_stopped_names_both(monkeypatch, domain):
    monkeypatch.setenv(isolated.ENV_LIMIT, "0.05")
    V, F = sphere_surface((0, 0, 0), 1.0, 2)
    with pytest.raises(isolated.MeshError) as info:
        surface_domain(V, F, domain, resolution=COARSE, use_cache=False)
    msg = str(info.value)
    assert msg.startswith("gmsh (delaunay) on") and "; then fTetWild on" in msg
    assert msg.count("try a coarser resolution") == 1


@pytest.mark.skipif(not hasattr(__import__("signal"), "setitimer"), reason="POSIX only")
def test_a_mesher_child_whose_parent_is_gone_ends_itself(tmp_path):
    """Nobody kills it (as when its parent died on macOS): it ends at its own deadline."""
    import json

    np.savez(tmp_path / "in.npz")
    (tmp_path / "call.json").write_text(json.dumps(
        {"module": "isolated", "function": "_probe", "options": {"sleep": 60.0}}))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", isolated._BOOT, str(isolated._ROOT),
                           isolated._PRIVATE, json.dumps(sys.path), "1.0", str(tmp_path)],
                          timeout=30, capture_output=True)
    assert proc.returncode != 0 and time.perf_counter() - t0 < 10
    assert not (tmp_path / "out.npz").exists()
