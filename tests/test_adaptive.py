"""Adaptive refinement near the zero surface (issue 11 item 2) and the resolution study's rows."""

import json

import numpy as np
import pytest

from flatbundle.core.app.adaptive import (
    GRADING,
    REFINE,
    TOPOLOGY_KEYS,
    adaptive_source,
    local_size,
    size_field,
    stable,
)
from flatbundle.core.app.cli import main
from flatbundle.core.app.study import all_classes, summarize, to_csv, write_study
from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.meshing.gmsh_bridge import box_surface_grid, gmsh_available, mesh_region

needs_gmsh = pytest.mark.skipif(not gmsh_available(), reason="gmsh does not load here")


def test_size_field_is_fine_at_the_surface_and_unchanged_far_away():
    m = box_mesh(8)
    h = local_size(m)
    u = np.linspace(0, 1, 41)
    plane = np.stack(np.meshgrid(u, u, [0.5], indexing="ij"), -1).reshape(-1, 3)
    s = size_field(m, plane, [], 0.0)
    d = np.abs(m.points[:, 2] - 0.5)
    assert (s <= h + 1e-15).all()
    on = d < 1e-9
    assert np.allclose(s[on], REFINE * h[on])
    far = d >= h * (1 + (1 - REFINE) / GRADING) + 1e-12  # past the band and the grading
    assert far.any() and np.allclose(s[far], h[far])
    # a tube: the core circle of radius 0.3 in z = 0.5, tube radius 0.05
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = np.stack([0.5 + 0.3 * np.cos(t), 0.5 + 0.3 * np.sin(t), 0.5 + 0 * t], 1)
    s2 = size_field(m, np.zeros((0, 3)), [circle], 0.05)
    near = np.abs(np.hypot(m.points[:, 0] - 0.5, m.points[:, 1] - 0.5) - 0.3) + d < 0.06
    assert near.any() and np.allclose(s2[near], REFINE * h[near])


@needs_gmsh
def test_gmsh_background_field_refines_where_it_is_small():
    outer = box_surface_grid([0, 0, 0], [1, 1, 1], 0.25)
    pts, tets = mesh_region(outer, [], 0.25, algorithm="delaunay")
    h = np.where(pts[:, 0] < 0.5, 0.08, 0.25)
    p2, t2 = mesh_region(outer, [], 0.25, algorithm="delaunay", background=(pts, tets, h))
    c = p2[t2].mean(1)
    left, right = (c[:, 0] < 0.4).sum(), (c[:, 0] > 0.6).sum()
    assert len(t2) > 3 * len(tets)
    assert left > 5 * right  # the fine half holds the new tets


@needs_gmsh
def test_adaptive_hopf_link_is_stable_and_refined(monkeypatch):
    """Hopf link, flip around A: the spanning annulus (χ 0, 2 boundary loops, orientable, one
    piece); the last two rounds agree and the last mesh is finer than the first. Each round
    extracts its surface once (the caller of the solved pipeline gets the last one again, not
    a new extraction) and computes the mesh's local size and nearest vertices once."""
    from flatbundle.core.app import adaptive
    from flatbundle.core.stages.surfaces import zeroset

    calls = {"surface": 0, "local_size": 0, "nearest": 0}

    def counted(name, fn):
        def wrapper(*a, **kw):
            calls[name] += 1
            return fn(*a, **kw)
        return wrapper

    monkeypatch.setattr(zeroset, "zero_surface", counted("surface", zeroset.zero_surface))
    monkeypatch.setattr(adaptive, "local_size", counted("local_size", adaptive.local_size))
    monkeypatch.setattr(adaptive, "nearest_vertices",
                        counted("nearest", adaptive.nearest_vertices))
    src = adaptive_source("hopf-link", flip=["A"], k=4)
    rounds = src.domain.info["adaptive"]["adaptive_rounds"]
    n = len(rounds)
    # every round but the last remeshes: one local size and one nearest-vertex query each
    assert calls == {"surface": n, "local_size": n - 1, "nearest": n - 1}
    again = src.pipeline().surface(src.pipeline().resolve(flip=["A"]), 1, 4, 0)
    assert calls["surface"] == n and again.topology()["euler_characteristic"] == 0
    assert src.domain.info["adaptive"]["adaptive_converged"]
    assert 2 <= len(rounds) <= 4
    assert stable(rounds[-1], rounds[-2])
    assert rounds[-1]["tets"] > rounds[0]["tets"]
    assert rounds[1]["h_near"] == pytest.approx(REFINE * rounds[0]["h_near"], rel=0.3)
    last = {k: rounds[-1][k] for k in TOPOLOGY_KEYS}
    assert last == {"euler_characteristic": 0, "boundary_loops": 2, "components": 1,
                    "orientable": True}
    pipe = src.pipeline()
    assert pipe.mesh.n_tets == rounds[-1]["tets"]  # the solved pipeline of the last round


@needs_gmsh
def test_cli_adaptive_surface_and_errors(capsys, tmp_path):
    code = main(["surface", "hopf-link", "--resolution", "adaptive", "--flip", "A", "--k", "4",
                 "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    d = json.loads(out)
    assert d["adaptive_converged"] and d["euler_characteristic"] == 0
    assert [r["round"] for r in d["adaptive_rounds"]] == list(range(1, len(d["adaptive_rounds"])
                                                                     + 1))
    for argv, msg in [(["surface", "solid-torus"], "remeshes link presets, curve files"),
                      (["surface", "trefoil", "--phases", "0.5"], "not of a --phases")]:
        assert main([*argv, "--resolution", "adaptive"]) == 2
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1


def test_study_summary_and_files(tmp_path):
    assert all_classes(2) == [(0, 1), (1, 0), (1, 1)]
    base = {"preset": "hopf-link", "order": 1, "class": "A", "holonomy": "1,0", "vertices": 1,
            "dofs": 1, "boundary_loops": 2, "components": 1, "orientable": True, "area": 1.0,
            "lambda0": 0.05, "seconds": 0.1, "rounds": 0, "converged": True, "error": ""}
    rows = [{**base, "resolution": "coarse", "tets": 100, "euler_characteristic": -1},
            {**base, "resolution": "preview", "tets": 200, "euler_characteristic": 0},
            {**base, "resolution": "default", "tets": 400, "euler_characteristic": 0},
            {**base, "resolution": "adaptive", "tets": 100, "euler_characteristic": 0,
             "rounds": 2}]
    (s,) = summarize(rows)
    assert s["reference"] == "default" and s["stable_from"] == "preview"
    assert s["adaptive_matches"] and s["tets_ratio"] == 0.25
    rows[1]["euler_characteristic"] = -1  # only the reference has χ 0: no stable level
    assert summarize(rows)[0]["stable_from"] is None
    rows[1]["euler_characteristic"] = 0
    j = json.loads(write_study(rows, tmp_path / "s.json").read_text())
    assert j["rows"][3]["resolution"] == "adaptive" and j["summary"] == [s]
    csv = write_study(rows, tmp_path / "s.csv").read_text()
    assert csv == to_csv(rows) and csv.splitlines()[0].startswith("preset,resolution,order")
    assert len(csv.splitlines()) == 5


def test_job_spec_adaptive_needs_a_link_preset_and_keys_by_class():
    from flatbundle.core.app.source_spec import SourceSpec
    from flatbundle.core.app.sources import UsageError

    with pytest.raises(UsageError, match="knot or link preset"):
        SourceSpec.from_json({"source": {"kind": "mesh", "path": "x.npz"},
                              "resolution": "adaptive"})
    spec = {"source": {"kind": "preset", "name": "hopf-link"}, "resolution": "adaptive",
            "holonomy": [1, 0], "order": 1, "k": 4, "eigen": 0}

    def key(s: dict) -> tuple:
        return SourceSpec.from_json(s).key()

    assert key(spec) != key({**spec, "holonomy": [0, 1]})
    assert key(spec) == key(dict(spec))


@needs_gmsh
def test_two_flip_class_is_close_to_the_product_of_the_one_flip_classes():
    """Hopf link: f_{A+B} ≈ f_A · f_B (a section of L_A ⊗ L_B = L_{A+B}), so its zero set is
    near Σ_A ∪ Σ_B, singular where they cross; single classes have no product."""
    from flatbundle.core.app.source_spec import open_source
    from flatbundle.core.app.study import product_correlation

    pipe = open_source("hopf-link", "coarse").pipeline()
    assert product_correlation(pipe, (1, 0), 1, 4, 0) is None
    assert product_correlation(pipe, (1, 1), 1, 4, 0) > 0.99


@needs_gmsh
def test_adaptive_stops_at_max_rounds_and_says_when_the_surface_did_not_settle():
    """Hopf link, flip around A and B, raw zero sets: the surface is near the crossing union
    Σ_A ∪ Σ_B, whose χ depends on the mesh. With no area tolerance two rounds on different
    meshes never agree: the loop stops at max_rounds, the report says the surface did not
    settle, lists the rounds' χ and points to --crossings resolve."""
    src = adaptive_source("hopf-link", flip=["A", "B"], k=4, max_rounds=2, area_rtol=0.0,
                          crossings="raw")
    rep = src.domain.info["adaptive"]
    assert len(rep["adaptive_rounds"]) == 2
    a, b = rep["adaptive_rounds"]
    assert b["tets"] != a["tets"] and a["area"] != b["area"]
    assert not rep["adaptive_converged"] and not stable(b, a, 0.0)
    chis = f"χ {a['euler_characteristic']}, {b['euler_characteristic']}"
    assert f"did not settle in 2 rounds ({chis})" in rep["adaptive_note"]
    assert "--crossings resolve" in rep["adaptive_note"]
