"""One source spec, one query value, one surface report (issue 22, part B): the CLI's argument
and the job's ``"source"`` become one :class:`SourceSpec` (its key tells meshes apart), a
:class:`Query` settles k once, and the CLI, the job and ``run`` report one surface."""

import json
from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.app.cli import main
from flatbundle.core.app.job import run_job
from flatbundle.core.app.query import Query, settled_k
from flatbundle.core.app.run import run_source
from flatbundle.core.app.source_spec import SourceSpec
from flatbundle.core.app.sources import UsageError
from flatbundle.core.mesh.tetmesh import MeshError

FIXTURES = Path(__file__).parent / "fixtures"
MESH = str(FIXTURES / "unknot.npz")
TORUS = str(FIXTURES / "surfaces" / "torus.stl")
HOPF = str(FIXTURES / "surfaces" / "hopf.xyz")


def test_args_name_each_kind_and_refuse_what_does_not_apply():
    assert SourceSpec.from_args("hopf-link", "coarse") == SourceSpec(
        "preset", name="hopf-link", resolution="coarse")
    assert SourceSpec.from_args(MESH) == SourceSpec("mesh", path=MESH)
    assert SourceSpec.from_args(TORUS, "coarse", domain="box", margin=0.5) == SourceSpec(
        "surface-file", path=TORUS, domain="box", margin=0.5, resolution="coarse")
    assert SourceSpec.from_args(HOPF, tube_radius=0.1).kind == "curve-file"
    with pytest.raises(UsageError, match="is a mesh already"):
        SourceSpec.from_args(MESH, "coarse")
    with pytest.raises(UsageError, match="apply to surface and curve files"):
        SourceSpec.from_args("hopf-link", domain="box")
    with pytest.raises(UsageError, match="applies to curve files"):
        SourceSpec.from_args(TORUS, tube_radius=0.1)
    with pytest.raises(MeshError, match="surface file not found"):
        SourceSpec.from_args("missing.obj")
    with pytest.raises(UsageError, match="neither a mesh file nor a known domain name"):
        SourceSpec.from_args("no-such-name")


def test_json_is_todays_wire_format(tmp_path):
    spec = SourceSpec.from_json({"source": {"kind": "preset", "name": "unknot"},
                                 "resolution": "coarse", "k": 4})
    assert spec == SourceSpec("preset", name="unknot", resolution="coarse")
    # a mesh file has its own resolution: the job's is ignored, in the spec and in its key
    assert SourceSpec.from_json({"source": {"kind": "mesh", "path": MESH},
                                 "resolution": "fine"}) == SourceSpec("mesh", path=MESH)
    curves = SourceSpec.from_json({"source": {"kind": "curves", "path": "c.npz",
                                              "tube_radius": 0.2, "names": ["A"]},
                                   "domain": "ball"})
    assert (curves.kind, curves.name, curves.names, curves.tube_radius, curves.domain) == (
        "curves", "curve", ("A",), 0.2, "ball")
    surf = SourceSpec.from_json({"source": {"kind": "surface", "path": "s.npz"}})
    assert (surf.name, surf.domain, surf.query) == ("surface", "box", None)
    with pytest.raises(UsageError, match="for a curve or a mesh file"):
        SourceSpec.from_json({"source": {"kind": "curves", "path": "c.npz"},
                              "resolution": "adaptive"})
    with pytest.raises(UsageError, match="names no source"):
        SourceSpec.from_json({})


def test_keys_equal_for_equal_specs_and_differ_for_different_meshes(tmp_path):
    def key(**kw):
        return SourceSpec.from_json({"source": {"kind": "preset", "name": "unknot"}, **kw}).key()

    assert key(resolution="coarse") == key(resolution="coarse", k=7, holonomy=[0])
    assert key(resolution="coarse") != key(resolution="preview")
    assert key(resolution={"edge_length_fac": 0.1}) == key(resolution={"edge_length_fac": 0.1})
    assert key(resolution={"edge_length_fac": 0.1}) != key(resolution={"edge_length_fac": 0.2})
    # the same file named by the CLI and by the job is one source
    assert SourceSpec.from_args(MESH).key() == SourceSpec.from_json(
        {"source": {"kind": "mesh", "path": MESH}}).key()
    # the same arrays written twice are one surface; the mesher that meshes it is part of it
    v, f = np.random.default_rng(0).random((4, 3)), np.array([[0, 1, 2], [0, 2, 3]])
    paths = []
    for i in range(2):
        np.savez(tmp_path / f"s{i}.npz", vertices=v, triangles=f)
        paths.append(str(tmp_path / f"s{i}.npz"))

    def skey(path, **kw):
        return SourceSpec.from_json({"source": {"kind": "surface", "path": path}, **kw}).key()

    assert skey(paths[0]) == skey(paths[1])
    assert skey(paths[0], mesher="gmsh") != skey(paths[0], mesher="tetwild")
    assert skey(paths[0], domain="box") != skey(paths[0], domain="ball")
    # an adaptive mesh follows the query's zero surface: its class and crossings mode
    ad = {"source": {"kind": "preset", "name": "hopf-link"}, "resolution": "adaptive",
          "holonomy": [1, 0], "k": 4}
    akey = SourceSpec.from_json(ad).key()
    assert akey == SourceSpec.from_json(dict(ad)).key()
    assert akey != SourceSpec.from_json({**ad, "holonomy": [0, 1]}).key()
    assert akey != SourceSpec.from_json({**ad, "crossings": "raw"}).key()


def test_args_and_json_open_the_same_mesh():
    a = SourceSpec.from_args(MESH).open()
    b = SourceSpec.from_json({"source": {"kind": "mesh", "path": MESH}}).open()
    assert np.array_equal(a.domain.mesh.tets, b.domain.mesh.tets)
    assert np.array_equal(a.domain.mesh.points, b.domain.mesh.points)


def test_query_settles_k_once():
    assert settled_k(4, 0) == 4 and settled_k(4, 6) == 7 and settled_k(1, 0) == 1
    # counting λ_eigen's multiplicity needs the next eigenvalue, where the mesh has it
    assert settled_k(1, 0, beyond=1, kmax=50) == 2 and settled_k(1, 9, beyond=1, kmax=10) == 10
    assert Query(k=4, eigen=6).k == 7 and Query(k=10, eigen=2).k == 10
    assert Query(k=4).k == 4  # no eigen index: nothing to settle against

    class Preset:
        order, k, eigen_index = 2, 3, 5

    q = Query(flip=["A"]).settle(Preset())
    assert (q.order, q.k, q.eigen, q.flip) == (2, 6, 5, ("A",))
    q = Query(order=1, k=8, eigen=0).settle(Preset())
    assert (q.order, q.k, q.eigen) == (1, 8, 0)
    assert Query().settle() == Query(order=1, k=10, eigen=0)
    j = Query.from_json({"holonomy": [1, 0], "k": 2, "eigen": 3})
    assert (j.holonomy, j.order, j.k, j.eigen, j.crossings) == ((1, 0), 1, 4, 3, "resolve")


def test_cli_job_and_run_report_one_surface(capsys, tmp_path):
    """The same mesh, class and eigenfunction give the same surface keys and values whichever
    front end asks (the CLI's JSON, the job's ``"surface"``, ``run``'s report.json)."""
    assert main(["surface", MESH, "--k", "3", "--eigen", "1", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    summary, _ = run_job({"source": {"kind": "mesh", "path": MESH}, "k": 3, "eigen": 1})
    job = json.loads(json.dumps(summary))["surface"]
    run = json.loads(json.dumps(run_source(MESH, tmp_path, k=3, eigen=1,
                                           write=False)))["surface"]
    assert {"euler_characteristic", "welded_area", "mean_abs_mean_curvature"} <= set(job)
    assert {key: cli[key] for key in job} == job == run
