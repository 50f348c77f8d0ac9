"""One class language: the same --holonomy vector (or --flip names) is the same real line bundle
in `info`, `spectrum`, `surface`, `run`, Python and the add-on's job (issue 8)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flatbundle.core.app.cli import main
from flatbundle.core.app.job import run_job
from flatbundle.core.app.source_spec import open_source

MULTI = ["hopf-link", "borromean-rings", "torus3", "hantzsche-wendt"]


def cli_json(capsys, *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def pipes():
    return {}


def _pipe(pipes, name):
    if name not in pipes:
        pipes[name] = open_source(name, "coarse").pipeline()
    return pipes[name]


@pytest.mark.parametrize("name", MULTI)
def test_every_command_gives_the_same_lambda0_for_the_same_vector(name, capsys, tmp_path, pipes):
    pipe = _pipe(pipes, name)
    g = pipe.basis.n
    assert g >= 2
    info = cli_json(capsys, "info", name, "--resolution", "coarse")
    assert info["generators"] == pipe.generator_names and len(info["generators"]) == g
    assert all(n.startswith("flip around ") for n in info["generators"])
    for i in range(g):
        h = [int(j == i) for j in range(g)]
        vec = ",".join(map(str, h))
        lam = float(pipe.spectrum(tuple(h), 1, 4).eigenvalues[0])
        spec = cli_json(capsys, "spectrum", name, "--resolution", "coarse", "--holonomy", vec,
                        "--k", "4")
        assert spec["holonomy"] == h and spec["class"] == pipe.class_name(tuple(h))
        surf = cli_json(capsys, "surface", name, "--resolution", "coarse", "--holonomy", vec,
                        "--k", "4")
        run = cli_json(capsys, "run", name, "--resolution", "coarse", "--holonomy", vec,
                       "--k", "4", "--eigen", "0", "--order", "1", "--out",
                       str(tmp_path / f"{name}-{i}"))
        summary, _ = run_job({"action": "compute", "source": {"kind": "preset", "name": name},
                              "resolution": "coarse", "holonomy": h, "k": 4, "order": 1})
        assert summary["generators"] == info["generators"] == run["generators"]
        assert run["holonomy"] == summary["holonomy"] == h
        for other in (spec["eigenvalues"][0], surf["eigenvalue"], run["eigenvalue"],
                      summary["eigenvalues"][0]):
            assert other == pytest.approx(lam, rel=1e-9)
        # the same class by name: flip around the loops the vector flips around
        if spec["flip"]:
            by_name = cli_json(capsys, "spectrum", name, "--resolution", "coarse", "--flip",
                               ",".join(spec["flip"]), "--k", "4")
            assert by_name["holonomy"] == h
            assert by_name["eigenvalues"][0] == pytest.approx(lam, rel=1e-9)


def test_flip_around_x_on_the_torus_is_a_single_flip(capsys):
    """Unit 3-torus, holonomy −1 around x only: λ0 = (2π·½)² = π² (one antiperiodic axis);
    a flip around two axes would give 2π²."""
    out = cli_json(capsys, "spectrum", "torus3", "--resolution", "preview", "--flip", "x",
                   "--order", "2", "--k", "2")
    assert out["holonomy"] == [1, 0, 0] and out["class"] == "flip around x"
    assert out["eigenvalues"][0] == pytest.approx(np.pi**2, rel=0.01)
    two = cli_json(capsys, "spectrum", "torus3", "--resolution", "preview", "--holonomy",
                   "1,1,0", "--order", "2", "--k", "2")
    assert two["class"] == "flip around x, y"
    assert two["eigenvalues"][0] == pytest.approx(2 * np.pi**2, rel=0.01)


def test_mesh_without_named_loops_names_its_own_loops(capsys, tmp_path):
    """A bare mesh file: generators "flip around loop i", each loop described by where it runs,
    and --flip "loop 2" is the vector (0, 1)."""
    from flatbundle.core.mesh.files import save_mesh

    pipe = open_source("hopf-link", "coarse").pipeline()
    path = save_mesh(pipe.mesh, tmp_path / "hopf.npz")
    info = cli_json(capsys, "info", str(path))
    assert info["generators"] == ["flip around loop 1", "flip around loop 2"]
    assert len(info["loop_descriptions"]) == 2 and "through (" in info["loop_descriptions"][0]
    spec = cli_json(capsys, "spectrum", str(path), "--flip", "loop 2", "--k", "2")
    assert spec["holonomy"] == [0, 1]


def test_cut_uses_the_same_basis(capsys):
    """`surface --cut --flip A` on the Hopf link: the harmonic cut of "flip around A" is a
    spanning surface of A (one boundary loop on its tube); --generator 0 is the same class."""
    a = cli_json(capsys, "surface", "hopf-link", "--resolution", "coarse", "--cut", "--flip",
                 "A", "--phi", "0.5")
    b = cli_json(capsys, "surface", "hopf-link", "--resolution", "coarse", "--cut",
                 "--generator", "0", "--phi", "0.5")
    assert a["holonomy"] == b["holonomy"] == [1, 0]
    assert a["euler_characteristic"] == b["euler_characteristic"]
    assert a["boundary_loops"] >= 1


@pytest.mark.parametrize("argv, words", [
    (["spectrum", "hopf-link", "--flip", "C"], "unknown loop 'C'"),
    (["spectrum", "hopf-link", "--holonomy", "1"], "needs 2 holonomy entries"),
    (["spectrum", "hopf-link", "--holonomy", "1,0", "--flip", "A"], "not both"),
    (["spectrum", "poincare-sphere", "--resolution", "coarse", "--k", "100000"],
     "at most"),
])
def test_bad_classes_and_k_are_one_line_errors(argv, words, capsys):
    assert main([*argv, "--resolution", "coarse"] if "--resolution" not in argv else argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
