"""``surface --phases/--roots`` (nodal curves, their files and JSON keys) and ``sweep`` (λ0(θ)
from the trivial to the twisted bundle against the closed form on the flat 3-torus)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flatbundle.core.app.cli import main
from flatbundle.core.app.pipeline import Pipeline
from flatbundle.core.app.sweep import phase_sweep
from flatbundle.core.manifolds.catalog import glued_domain
from flatbundle.core.mesh.surface_io import read_curves


def run_json(capsys, *argv) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_surface_phases_writes_nodal_curves(capsys, tmp_path, suffix):
    out = run_json(capsys, "surface", "trefoil", "--resolution", "coarse", "--phases", "0.45",
                   "--out", str(tmp_path / f"n{suffix}"))
    for key in ("nodal_loops", "nodal_arcs", "nodal_length", "eigenvalue", "multiplicity",
                "character", "section", "file"):
        assert key in out
    assert out["section"] == "complex" and out["character"]["phase_loops"] == ["K"]
    assert out["nodal_arcs"] >= 1 and out["nodal_loops"] == 0 and out["nodal_length"] > 0
    assert out["nodal_open_curves"] == out["nodal_defects"] == 0 and not out["degenerate"]
    V, E = read_curves(out["file"])
    assert len(E) == out["nodal_segments"]  # one edge per segment (a knot complement: no jumps)
    length = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1).sum()
    assert length == pytest.approx(out["nodal_length"], rel=1e-12)  # float64 vertices
    if suffix == ".obj":
        lines = [ln for ln in (tmp_path / "n.obj").read_text().splitlines() if ln[:2] == "l "]
        assert len(lines) == out["nodal_arcs"]  # one polyline per arc


def test_surface_phase_half_is_the_real_surface(capsys, tmp_path):
    """θ = ½ around the knot is the real twisted bundle: its zero surface, as without
    --phases (--flip K)."""
    half = run_json(capsys, "surface", "trefoil", "--resolution", "coarse", "--phases", "0.5",
                    "--out", str(tmp_path / "s.ply"))
    flip = run_json(capsys, "surface", "trefoil", "--resolution", "coarse", "--flip", "K")
    assert half["section"] == "real"
    for key in ("euler_characteristic", "boundary_loops", "orientable", "components"):
        assert half[key] == flip[key]
    assert half["eigenvalue"] == pytest.approx(flip["eigenvalue"], rel=1e-9)
    assert (tmp_path / "s.ply").stat().st_size > 0


def test_closed_manifold_curves_and_degenerate_note(capsys, tmp_path):
    """Hantzsche–Wendt (H_1 = Z4 + Z4), character (1, 0): eigenvalue 1 is doubly degenerate
    (the JSON says so); the torsion character's nodal set is closed curves."""
    out = run_json(capsys, "surface", "hantzsche-wendt", "--resolution", "coarse", "--roots",
                   "1,0", "--eigen", "1", "--k", "4", "--out", str(tmp_path / "hw.obj"))
    assert out["degenerate"] and out["multiplicity"] == 2 and "not determined" in out["note"]
    assert out["nodal_arcs"] == 0 and out["nodal_loops"] >= 1
    assert out["character"]["torsion_orders"] == [4, 4]
    single = run_json(capsys, "surface", "hantzsche-wendt", "--resolution", "coarse", "--roots",
                      "1,1")
    assert single["multiplicity"] == 1 and "note" not in single


@pytest.mark.parametrize("argv, msg", [
    (["surface", "trefoil", "--phases", "0.3", "--cut"], "without --cut"),
    (["surface", "trefoil", "--phases", "0.3", "--flip", "K"], "without --cut"),
    (["surface", "trefoil", "--phases", "0.1,0.2"], "needs 1 entries"),
    (["surface", "trefoil", "--phases", "0"], "constant"),
    (["sweep", "trefoil", "--phase-range", "0"], "two numbers"),
    (["sweep", "trefoil", "--plot", "x.jpg"], ".png"),
    (["sweep", "trefoil", "--generator", "3"], "out of range"),
])
def test_character_usage_errors(capsys, argv, msg):
    assert main([*argv, "--resolution", "coarse"]) == 2
    err = capsys.readouterr().err
    assert msg in err and len(err.strip().splitlines()) == 1


def test_sweep_torus_against_closed_form():
    """Flat 3-torus of side L = 1, phase θ around x: λ0(θ) = 4π²θ²/L² for 0 ≤ θ ≤ ½ (P2 on a
    6³ grid); no nodal curves on the way; θ = 0 is the trivial bundle (constant ground state),
    θ = ½ the real bundle flipping around x (degenerate: e^{±iπx}; its zero surface)."""
    pipe = Pipeline(glued_domain("torus3", 6))
    res = phase_sweep(pipe, 0.0, 0.5, 6, generator=0, order=2, k=4)
    th = np.array(res["phases"])
    np.testing.assert_allclose(res["lambda0"], 4 * np.pi**2 * th**2, rtol=1e-3, atol=1e-9)
    assert res["section"] == ["trivial"] + ["complex"] * 4 + ["real"]
    assert res["nodal_length"][1:5] == [0.0] * 4
    assert res["multiplicity"][-1] == 2 and res["surface_area"][-1] > 0
    assert res["phase_loop"] == "x" and not pipe._problems  # each step's problem was dropped


def test_sweep_cli_with_plot(capsys, tmp_path):
    pytest.importorskip("matplotlib")
    png = tmp_path / "lam.png"
    out = run_json(capsys, "sweep", "trefoil", "--resolution", "coarse", "--steps", "3",
                   "--plot", str(png), "--out", str(tmp_path / "steps"))
    assert out["phases"] == [0.0, 0.25, 0.5] and len(out["lambda0"]) == 3
    assert out["section"] == ["trivial", "complex", "real"]
    assert out["lambda0"][0] == pytest.approx(0.0, abs=1e-8)
    assert 0 < out["lambda0"][1] < out["lambda0"][2]  # λ0 grows towards the twisted bundle
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out["files"][0] is None and out["files"][2].endswith("_surface.ply")
