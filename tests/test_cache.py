"""The mesh cache (issue 9): damaged entries, entries that fail validation, orphaned temporary
files, a folder that cannot be written, the size limit (LRU) and `flatbundle cache --clear`.
Meshing is the gmsh unknot complement at coarse resolution (under a second)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.app.cli import main
from flatbundle.core.atomic import ORPHAN_AGE
from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.meshing import cache as mc
from flatbundle.core.meshing import curves as cv
from flatbundle.core.meshing import domains as dm
from flatbundle.core.meshing.resolution import Resolution

COARSE = Resolution("coarse")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("FLATBUNDLE_CACHE_MAX_MB", raising=False)
    return tmp_path / "cache" / "meshes"


def unknot():
    pytest.importorskip("gmsh")
    return dm.link_complement(cv.unknot(1.0, 96), 0.3, 10, margin_abs=0.6, resolution=COARSE,
                              mesher="gmsh")


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage", "no tets"])
def test_a_damaged_entry_is_removed_and_remeshed_with_one_warning(cache, capfd, damage):
    d = unknot()
    entry = Path(d.info["cache_file"])
    data = entry.read_bytes()
    if damage == "no tets":
        np.savez(entry, points=np.zeros((4, 3)), seconds=1.0)
    else:
        entry.write_bytes({"truncated": data[: len(data) // 2], "empty": b"",
                           "garbage": b"x" * 100}[damage])
    capfd.readouterr()
    d2 = unknot()
    err = capfd.readouterr().err
    assert d2.info["cached"] is False and d2.mesh.n_tets == d.mesh.n_tets
    assert err.count("\n") == 1 and err.startswith("flatbundle: warning: the cached mesh")
    assert "meshed again" in err
    assert unknot().info["cached"] is True  # the entry was written anew
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("wrong", ["cube", "cube, validated", "another domain's"])
def test_an_entry_that_fails_validation_is_replaced_by_the_same_request(cache, capfd, wrong):
    """An entry holding a mesh that fails validation (a plain cube, one boundary component,
    raw or with a valid checksum; another domain's validated entry copied onto this name) is
    the cache's fault, not the mesher's: it is removed with one warning and the domain is
    meshed again with the SAME parameters (no finer retry), and the entry then holds it."""
    d = unknot()
    entry = Path(d.info["cache_file"])
    if wrong == "another domain's":
        other = dm.link_complement(cv.unknot(1.0, 96), 0.25, 10, margin_abs=0.6,
                                   resolution=COARSE, mesher="gmsh")
        entry.write_bytes(Path(other.info["cache_file"]).read_bytes())
    else:
        cube = box_mesh(3)
        extra = ({"validated_checksum": np.array(mc.entry_checksum(cube.points, cube.tets))}
                 if "validated" in wrong else {})
        np.savez(entry, points=cube.points, tets=cube.tets, seconds=1.0, **extra)
    capfd.readouterr()
    d2 = unknot()
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and f"the cached mesh {entry.name}" in err
    assert "meshed again" in err
    assert not d2.info.get("retries") and not d2.info.get("replaces")
    assert d2.info["cached"] is False and np.array_equal(d2.mesh.tets, d.mesh.tets)
    with np.load(entry) as z:
        assert np.array_equal(z["tets"], d.mesh.tets)
    d3 = unknot()
    assert d3.info["cached"] is True and np.array_equal(d3.mesh.tets, d.mesh.tets)
    assert capfd.readouterr().err == ""


def test_a_fresh_mesh_that_fails_is_stored_with_its_error(cache, monkeypatch):
    """The mesher's own output that fails validation is kept with its error: the same request
    fails again at once (then remeshed finer, as before), and the finer mesh serves it."""
    d = unknot()
    entry = Path(d.info["cache_file"])
    entry.unlink()
    real = dm.validate_domain_mesh
    seen = []

    def strict_once(points, tets, *a, **kw):  # the first fresh mesh "fails"
        seen.append(len(tets))
        if len(seen) == 1:
            raise mc.MeshError("the meshed domain has 3 boundary components, expected 2")
        return real(points, tets, *a, **kw)

    monkeypatch.setattr(dm, "validate_domain_mesh", strict_once)
    d2 = unknot()
    assert d2.info["retries"] and d2.info["replaces"] == str(entry)
    with np.load(entry) as z:
        assert len(z["tets"]) == d2.mesh.n_tets and mc.FAILED_KEY not in z.files
    monkeypatch.setattr(dm, "validate_domain_mesh", real)
    d3 = unknot()
    assert d3.info["cached"] is True and d3.mesh.n_tets == d2.mesh.n_tets


def test_orphaned_temporary_files_are_removed(cache):
    d = unknot()
    folder = Path(d.info["cache_file"]).parent
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    key = "0" * 32
    orphans = [folder / f"{key}.tmp{dead.pid}.npz", folder / f".{key}.tmp{dead.pid}.npz",
               folder / f".{'1' * 32}.tmp{os.getppid()}.npz"]
    for p in orphans:
        p.write_bytes(b"half")
    old = time.time() - 2 * ORPHAN_AGE
    os.utime(orphans[2], (old, old))  # a live pid, but far too old for a write in progress
    live = folder / f".{'2' * 32}.tmp{os.getppid()}.npz"
    live.write_bytes(b"being written")
    Path(d.info["cache_file"]).unlink()
    unknot()  # writes the entry again
    assert not any(p.exists() for p in orphans) and live.exists()
    assert mc.cache_stats()["entries"] == 1


def test_a_cache_that_cannot_be_written_is_skipped_with_a_warning(tmp_path, monkeypatch,
                                                                   capfd):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("FLATBUNDLE_CACHE", str(blocker))
    d = unknot()
    err = capfd.readouterr().err
    assert d.mesh.n_tets > 0 and d.info["cached"] is False
    assert err.count("\n") == 1 and "cannot be written" in err and "not cached" in err


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_cache_folder_is_skipped(cache, capfd):
    cache.mkdir(parents=True)
    cache.chmod(0o555)
    try:
        d = unknot()
    finally:
        cache.chmod(0o755)
    assert d.mesh.n_tets > 0 and "cannot be written" in capfd.readouterr().err


def test_size_limit_drops_the_least_recently_used(cache, monkeypatch):
    pts, tets = np.random.default_rng(0).random((3000, 3)), np.zeros((3000, 4), np.int64)
    paths = [cache / f"{i:032x}.npz" for i in range(3)]
    for i, p in enumerate(paths):
        assert mc.store_entry(p, pts, tets, 1.0)
        os.utime(p, (time.time() - 100 + i, time.time() - 100 + i))
    size = paths[0].stat().st_size
    assert mc.load_entry(paths[0]) is not None  # a read makes it the most recent
    monkeypatch.setenv("FLATBUNDLE_CACHE_MAX_MB", str(2.5 * size / 2**20))
    new = cache / f"{3:032x}.npz"
    mc.store_entry(new, pts, tets, 1.0)
    assert [p.exists() for p in paths] == [True, False, False] and new.exists()
    assert mc.cache_stats()["bytes"] <= mc.cache_limit()


def test_cache_command_shows_and_clears(cache, capsys):
    unknot()
    assert main(["cache", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["entries"] == 1 and info["bytes"] > 0 and info["folder"] == str(cache)
    assert main(["cache", "--clear", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["removed"] == 1 and info["entries"] == 0 and not list(cache.glob("*.npz"))


def test_a_validated_entry_loads_without_the_manifold_check_and_a_tampered_one_is_replaced(
        cache, monkeypatch):
    """A fresh entry holds the validated arrays and their checksum: a hit builds the mesh
    without :meth:`TetMesh.from_arrays` or the manifold check (both made to fail here). An
    entry whose arrays no longer match its checksum is validated in full (and would fail on a
    broken mesh), then rewritten with the checksum of the mesh that passed."""
    from flatbundle.core.mesh.files import CHECKSUM_KEY
    from flatbundle.core.mesh.tetmesh import TetMesh

    d = unknot()
    entry = Path(d.info["cache_file"])
    with np.load(entry) as z:
        assert str(z[CHECKSUM_KEY]) == mc.entry_checksum(z["points"], z["tets"])
        assert np.array_equal(z["tets"], d.mesh.tets)
    calls = []
    real_from_arrays = TetMesh.from_arrays.__func__
    real_defects = TetMesh.manifold_defects

    def counting(cls, *a, **kw):
        calls.append("from_arrays")
        return real_from_arrays(cls, *a, **kw)

    def boom(*a, **kw):
        raise AssertionError("a trusted cache entry was validated again")

    monkeypatch.setattr(TetMesh, "from_arrays", classmethod(boom))
    monkeypatch.setattr(TetMesh, "manifold_defects", boom)
    d2 = unknot()
    assert d2.info["cached"] is True and d2.mesh.validated
    assert np.array_equal(d2.mesh.tets, d.mesh.tets)
    assert d2.mesh.n_boundary_components == 2 and d2.mesh.n_components == 1

    with np.load(entry) as z:  # tamper: move one vertex a little, keep the old checksum
        data = {k: z[k] for k in z.files}
    old = str(data[CHECKSUM_KEY])
    data["points"] = data["points"].copy()
    data["points"][0] += 1e-6
    np.savez(entry, **data)
    with pytest.raises(AssertionError, match="validated again"):
        unknot()  # the tampered entry is not trusted: it reaches the (failing) validator
    monkeypatch.setattr(TetMesh, "from_arrays", classmethod(counting))
    monkeypatch.setattr(TetMesh, "manifold_defects", real_defects)
    d3 = unknot()
    assert calls == ["from_arrays"] and d3.info["cached"] is True
    assert np.allclose(d3.mesh.points[0], d.mesh.points[0] + 1e-6)
    with np.load(entry) as z:
        new = str(z[CHECKSUM_KEY])
        assert new != old and new == mc.entry_checksum(z["points"], z["tets"])
    calls.clear()
    assert unknot().info["cached"] is True and calls == []  # trusted again
