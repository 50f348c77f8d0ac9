"""Harmonic cuts (paper §10.3): harmonic multivalued potentials of integer classes, level sets."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.mesh.files import load_mesh
from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.stages.surfaces.curvature import surface_curvature
from flatbundle.core.stages.surfaces.cuts import (
    CutError,
    cut_surface,
    harmonic_potential,
    harmonic_potentials,
)
from flatbundle.core.stages.topology.homology import compute_topology
from flatbundle.core.stages.topology.loops import loop_holonomy

FIXTURES = Path(__file__).parent / "fixtures"


def _ring_meshes(n: int = 8):
    ring = square_ring_cells(2, 5, 3)
    complement = carve_cells(box_mesh(n), n, ring)
    b = box_mesh(n)
    cell = np.floor(b.corners.mean(1) * n).astype(np.int64)
    code = lambda c: (c[:, 0] * n + c[:, 1]) * n + c[:, 2]  # noqa: E731
    solid = TetMesh.from_arrays(b.points, b.tets[np.isin(code(cell), code(ring))])
    return complement, solid


def shell_mesh(a: float = 1.0, b: float = 2.0, h: float = 0.5, nr: int = 4, nt: int = 32,
               nz: int = 2) -> TetMesh:
    """Kuhn-split grid on the cylindrical shell a ≤ ρ ≤ b, 0 ≤ z ≤ h, periodic in θ."""
    perms = list(itertools.permutations(range(3)))
    off = np.zeros((6, 4, 3), dtype=np.int64)
    for k, p in enumerate(perms):
        for s in range(3):
            off[k, s + 1] = off[k, s]
            off[k, s + 1, p[s]] += 1
    cells = np.stack(np.meshgrid(np.arange(nr), np.arange(nt), np.arange(nz), indexing="ij"),
                     -1).reshape(-1, 3)
    c = (cells[:, None, None] + off[None]).reshape(-1, 4, 3)
    c[..., 1] %= nt
    vid = (c[..., 0] * nt + c[..., 1]) * (nz + 1) + c[..., 2]
    g = np.stack(np.meshgrid(np.arange(nr + 1), np.arange(nt), np.arange(nz + 1),
                             indexing="ij"), -1).reshape(-1, 3).astype(np.float64)
    rho, th = a + (b - a) * g[:, 0] / nr, 2 * np.pi * g[:, 1] / nt
    pts = np.stack([rho * np.cos(th), rho * np.sin(th), h * g[:, 2] / nz], 1)
    return TetMesh.from_arrays(pts, vid)


@pytest.fixture(scope="module")
def ring():
    complement, solid = _ring_meshes()
    out = {}
    for name, mesh in (("complement", complement), ("solid", solid)):
        top = compute_topology(mesh)
        assert top.h1_rank == 1
        out[name] = (mesh, top, harmonic_potential(mesh, top.integer_cocycles[0]))
    return out


@pytest.mark.parametrize("name", ["complement", "solid"])
def test_harmonic_closed_coclosed_period(ring, name):
    mesh, top, hc = ring[name]
    # co-closed: the weak equation Σ_τ ∫ ∇u_τ·∇φ_σ = 0 at every vertex, to round-off
    assert hc.residual < 1e-12
    # closed with the class's periods: jumps -c across faces, ∮ du = <c, γ> on the dual loop
    assert np.allclose(hc.face_jumps(), -hc.cocycle, atol=1e-12)
    hol = loop_holonomy(mesh, top.integer_cocycles, top.z2_loops[0], integer=True)[0]
    assert abs(hol) == 1
    assert hc.loop_period(top.z2_loops[0]) == pytest.approx(hol, abs=1e-12)
    # the Dirichlet energy is minimal: any single-valued perturbation raises it
    from flatbundle.core.stages.spectrum.fem import element_matrices

    K, _ = element_matrices(mesh, 1)
    rng = np.random.default_rng(0)
    for _ in range(3):
        d = rng.normal(size=mesh.n_vertices)[mesh.tets] * 1e-3
        w = hc.local_values + d
        assert np.einsum("ti,tij,tj->", w, K, w) > hc.energy
    # the gradient is the P1 gradient of the local values
    assert hc.gradient.shape == (mesh.n_tets, 3)


def test_cuts_box_minus_ring(ring):
    mesh, _, hc = ring["complement"]
    surfs = {}
    for phi in (0.0, 0.25, 0.5, 0.9):
        s = cut_surface(mesh, hc, phi)
        t = s.topology()
        assert t["components"] == 1 and t["orientable"] and t["watertight"]
        assert t["boundary_on_dM"] and t["max_weld_discrepancy"] == 0.0
        # a disc spanning the tube, or an annulus from the tube to the box
        assert (t["euler_characteristic"], t["boundary_loops"]) in ((1, 1), (0, 2))
        surfs[phi] = s
    # disjoint: no point shared by two different levels
    keys = [set(map(tuple, np.round(s.vertices, 9))) for s in surfs.values()]
    for i, j in itertools.combinations(range(len(keys)), 2):
        assert not keys[i] & keys[j]
    # phi is taken mod 1
    assert cut_surface(mesh, hc, 1.25).area == pytest.approx(surfs[0.25].area, rel=1e-12)


def test_cut_of_solid_torus_is_meridian_disc(ring):
    mesh, _, hc = ring["solid"]
    for phi in (0.0, 0.3, 0.7):
        t = cut_surface(mesh, hc, phi).topology()
        assert (t["components"], t["euler_characteristic"], t["boundary_loops"]) == (1, 1, 1)
        assert t["orientable"] and t["watertight"] and t["boundary_on_dM"]


def test_shell_analytic_angle_potential():
    """On the shell a ≤ ρ ≤ b the harmonic form is dθ/2π (Neumann on every face): energy
    h ln(b/a) / 2π, cuts are the half-planes θ = 2πφ."""
    a, b, h = 1.0, 2.0, 0.5
    errs = []
    for nt in (24, 48):
        mesh = shell_mesh(a, b, h, nr=nt // 8, nt=nt)
        top = compute_topology(mesh)
        assert top.h1_rank == 1
        hc = harmonic_potential(mesh, top.integer_cocycles[0])
        exact = h * np.log(b / a) / (2 * np.pi)
        errs.append(abs(hc.energy / exact - 1))
        s = cut_surface(mesh, hc, 0.3)
        t = s.topology()
        assert (t["components"], t["euler_characteristic"], t["boundary_loops"]) == (1, 1, 1)
        ang = np.arctan2(s.vertices[:, 1], s.vertices[:, 0])
        phi0 = ang[0]
        assert np.abs(np.angle(np.exp(1j * (ang - phi0)))).max() < 0.5 * 2 * np.pi / nt
        assert s.area == pytest.approx((b - a) * h, rel=0.02)  # a flat rectangle
    assert errs[1] < 0.5 * errs[0] and errs[1] < 0.01


def test_double_torus_fixture_fig9():
    mesh = load_mesh(FIXTURES / "double-torus-cube.npz")
    top = compute_topology(mesh)
    assert top.h1_rank == 2
    pots = harmonic_potentials(mesh, top)
    per = np.array([[p.loop_period(lp) for lp in top.z2_loops] for p in pots])
    hol = np.stack([loop_holonomy(mesh, top.integer_cocycles, lp, integer=True)
                    for lp in top.z2_loops], 1)
    assert np.allclose(per, hol, atol=1e-10) and abs(round(np.linalg.det(hol))) == 1
    for p in pots:
        assert p.residual < 1e-12
        for phi in (0.0, 0.25, 0.5, 0.75):
            t = cut_surface(mesh, p, phi).topology()
            # meridian discs of the handles (possibly with a separating disc): all discs
            assert t["components"] >= 1 and t["orientable"] and t["watertight"]
            assert t["euler_characteristic"] == t["components"] == t["boundary_loops"]
            assert t["boundary_on_dM"]


def test_rejects_non_cocycle():
    mesh, _ = _ring_meshes(6)
    bad = np.zeros(len(mesh.triangles), dtype=np.int64)
    bad[np.flatnonzero(mesh.interior_triangles)[0]] = 1
    with pytest.raises(CutError, match="not closed"):
        harmonic_potential(mesh, bad)
    with pytest.raises(CutError):
        harmonic_potential(mesh, bad[:-1])


def test_torus3_cuts_are_flat_tori():
    """Closed glued manifold: the harmonic forms of T³ are constant, du = the integer vector of
    the class (energy |v|² vol), and every cut is a flat 2-torus of area |v| (unit cube)."""
    from flatbundle.core.mesh.structured import torus3_mesh

    mesh = torus3_mesh(4)
    top = compute_topology(mesh)
    for p in harmonic_potentials(mesh, top):
        g = p.gradient
        v = g.mean(0)
        assert np.allclose(g, v, atol=1e-12) and np.allclose(v, np.rint(v), atol=1e-12)
        assert p.energy == pytest.approx(v @ v, rel=1e-12)
        for phi in (0.1, 0.6):
            s = cut_surface(mesh, p, phi)
            t = s.topology()
            assert (t["components"], t["euler_characteristic"], t["boundary_loops"]) == (1, 0, 0)
            assert t["orientable"] and t["watertight"]
            assert s.area == pytest.approx(np.linalg.norm(v), rel=1e-12)
            assert surface_curvature(s)["max_mean_curvature"] < 1e-9


def test_cli_surface_cut(tmp_path, capsys):
    import json

    from flatbundle.core.app.cli import main

    out = tmp_path / "cut.ply"
    code = main(["surface", str(FIXTURES / "solid-torus.npz"), "--cut", "--phi", "0.25",
                 "--out", str(out), "--json"])
    assert code == 0 and out.exists()
    rep = json.loads(capsys.readouterr().out)
    assert rep["cut"] is True and rep["phi"] == 0.25 and rep["harmonic_residual"] < 1e-12
    assert (rep["components"], rep["euler_characteristic"], rep["boundary_loops"]) == (1, 1, 1)
