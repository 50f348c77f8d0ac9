"""Complex flat bundles from characters of H_1 (paper §8): U(1) phases on the free part and
roots of unity on the torsion part, end to end through topology → ψ → Hermitian FEM."""

import itertools

import numpy as np
import pytest

from flatbundle.core.manifolds.catalog import glued_domain, glued_manifold
from flatbundle.core.stages.bundle.bundle import character_phase, make_bundle, z2_phase
from flatbundle.core.stages.spectrum.spectrum import compute_spectrum
from flatbundle.core.stages.topology.homology import closedness_defect, compute_topology
from flatbundle.core.stages.topology.naming import integer_dual_basis, integer_loop_holonomies


def spectrum(mesh, phase, order=1, k=4):
    b = make_bundle(mesh, phase)  # raises unless the connection is flat
    return compute_spectrum(mesh, b.psi(order), order=order, k=k).eigenvalues[:k]


def test_torus_u1_phases_give_shifted_lattice_spectrum():
    """Flat 3-torus, holonomy exp(2πiθ_j) around axis loop j: λ = 4π²|m + θ|²."""
    dom = glued_domain("torus3", 6)
    mesh, topo = dom.mesh, compute_topology(dom.mesh)
    loops = [lp for lp, name in zip(dom.loops, dom.component_names, strict=True)
             if name in "xyz"]
    H = integer_loop_holonomies(mesh, topo.integer_cocycles, loops)
    dual = integer_dual_basis(topo.integer_cocycles, H)
    assert dual is not None
    theta = np.array([1 / 3, 0.0, 0.125])
    got = spectrum(mesh, character_phase(topo, theta, free_cocycles=dual), order=2, k=4)
    lat = np.array(list(itertools.product(range(-2, 3), repeat=3)), float)
    exact = np.sort(4 * np.pi**2 * ((lat + theta) ** 2).sum(1))[:4]
    np.testing.assert_allclose(got, exact, rtol=2e-3)


@pytest.fixture(scope="module")
def sws():
    mesh = glued_manifold("seifert-weber", "coarse")
    return mesh, compute_topology(mesh)


def test_seifert_weber_torsion_cocycles(sws):
    mesh, topo = sws
    assert topo.torsion_orders == (5, 5, 5) and topo.h1_torsion == (5, 5, 5)
    for c in topo.torsion_cocycles:
        assert not closedness_defect(mesh, c, 5).any()  # closed mod 5
        assert closedness_defect(mesh, c, 0).any()  # but not over Z: genuinely torsion
        assert not c[mesh.boundary_triangles].any()


def test_seifert_weber_fifth_roots_of_unity(sws):
    """No real bundle but 124 complex ones: each nontrivial character has no parallel
    section (λ0 > 0); a character and its conjugate have the same spectrum; characters in
    the same class (k and k + 5) agree."""
    mesh, topo = sws
    triv = spectrum(mesh, character_phase(topo, torsion=[0, 0, 0]))
    assert abs(triv[0]) < 1e-8
    for k in ([1, 0, 0], [0, 2, 0], [1, 1, 3]):
        lam = spectrum(mesh, character_phase(topo, torsion=k))
        assert lam[0] > 1e-2 * triv[1]
        conj = spectrum(mesh, character_phase(topo, torsion=[-x for x in k]))
        np.testing.assert_allclose(lam, conj, rtol=1e-8)
        same = spectrum(mesh, character_phase(topo, torsion=[x + 5 for x in k]))
        np.testing.assert_allclose(lam, same, rtol=1e-10)


def test_z4_characters_of_order_two_are_the_real_bundles():
    """Hantzsche–Wendt, H_1 = Z4 ⊕ Z4: the characters with k ∈ {0, 2}² are real and are
    exactly the 4 real line bundles built from the Z2 cocycles (same spectra); the
    characters of order 4 are complex with λ0 > 0."""
    mesh = glued_manifold("hantzsche-wendt", "coarse")
    topo = compute_topology(mesh)
    assert topo.torsion_orders == (4, 4) and topo.n_z2 == 2
    real = sorted(tuple(np.round(spectrum(mesh, z2_phase(topo.z2_cocycles, h)), 6))
                  for h in itertools.product((0, 1), repeat=2))
    via_z4 = sorted(tuple(np.round(spectrum(mesh, character_phase(topo, torsion=k)), 6))
                    for k in itertools.product((0, 2), repeat=2))
    np.testing.assert_allclose(np.array(real), np.array(via_z4), rtol=1e-6, atol=1e-6)
    lam = spectrum(mesh, character_phase(topo, torsion=[1, 0]))
    assert lam[0] > 1e-2


def test_cli_character_spectrum(tmp_path, capsys):
    import json

    from flatbundle.core.app.cli import main
    from flatbundle.core.mesh.files import save_mesh

    path = str(save_mesh(glued_manifold("seifert-weber", "coarse"), tmp_path / "sw.npz"))
    assert main(["spectrum", path, "--roots", "1,0,0", "--k", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["character"]["torsion_orders"] == [5, 5, 5] and out["eigenvalues"][0] > 0.1
    assert main(["spectrum", path, "--roots", "1,0"]) == 2
    assert "needs 3 integers" in capsys.readouterr().err
    assert main(["info", path, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["torsion_orders"] == [5, 5, 5]
