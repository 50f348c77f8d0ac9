"""The core leaves the process as it found it (issue 22): importing it does not touch numpy's
huge-page switch (that waits for the first large arrays), and no mesher call changes the
working folder, neither through the child nor where the call runs in-process."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from flatbundle.core.meshing import isolated
from flatbundle.core.meshing.surfaces import sphere_surface
from flatbundle.core.meshing.tetwild import tetrahedralize_surface, tetwild_available

TRACE = """
import sys
seen = []
def trace(frame, event, arg):
    if event == "call" and frame.f_code.co_name == "avoid_compaction_stalls":
        seen.append(len(seen))
sys.settrace(trace)
import flatbundle.core, flatbundle.core.app.cli, flatbundle.core.app.job
at_import = len(seen)
from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.mesh.tetmesh import TetMesh
m = box_mesh(2)
TetMesh.from_arrays(m.points, m.tets)
sys.settrace(None)
print(at_import, len(seen))
"""


def test_importing_the_core_leaves_numpys_hugepage_switch_alone():
    out = subprocess.run([sys.executable, "-c", TRACE], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out == ["0", "1"]  # not at import; once, at the first mesh


def _recording_chdir(monkeypatch) -> list:
    calls: list = []
    real = os.chdir
    monkeypatch.setattr(os, "chdir", lambda p: (calls.append(p), real(p)))
    return calls


@pytest.mark.skipif(not tetwild_available(), reason="needs fTetWild")
@pytest.mark.parametrize("where", ["child", "in-process"])
def test_a_mesher_call_never_changes_the_working_folder(monkeypatch, tmp_path, where):
    monkeypatch.chdir(tmp_path)
    calls = _recording_chdir(monkeypatch)
    if where == "in-process":  # no Python to start (an embedded interpreter)
        def no_python(*args, **kwargs):
            raise OSError("no python here")
        monkeypatch.setattr(isolated.subprocess, "Popen", no_python)
    V, F = sphere_surface((0.0, 0.0, 0.0), 1.0, 1)
    pts, tets = tetrahedralize_surface(V, F, edge_length_fac=0.5, optimize=False,
                                       num_threads=1)
    assert len(tets) > 0
    assert calls == [] and Path.cwd() == tmp_path
