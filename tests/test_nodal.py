"""Nodal lines of complex sections (stage 5 for U(1) characters) against independent truth.

The truth: sections whose zeros are known in closed form (a straight line, a circle) in trivial
and in gauge-transformed bundles; the phase of the section evaluated along loops with the
connection (``stages.bundle.sections``, which knows nothing of the extraction): W(∂D) is the signed
number of nodal curves through a disc D ⊂ M, and around a meridian γ of a knot W(γ) + hol(γ)
is an integer that changes exactly where nodal arcs cross the tube swept by γ; on the 3-torus
with phase θ the first eigenfunction e^{2πi(m+θ)·x} has no zeros and W = -θ along the axis.
"""

from __future__ import annotations

import numpy as np
import pytest

from flatbundle.core.app.pipeline import Pipeline
from flatbundle.core.app.source_spec import open_source
from flatbundle.core.manifolds.catalog import glued_domain
from flatbundle.core.mesh.locate import locate_points
from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.meshing.knots import parallel_frames
from flatbundle.core.stages.bundle.bundle import make_bundle
from flatbundle.core.stages.bundle.sections import phase_winding
from flatbundle.core.stages.surfaces.nodal import nodal_curves
from flatbundle.core.stages.topology.naming import integer_loop_holonomies


# ---------------------------------------------------------------------- helpers
def p2_points(mesh) -> np.ndarray:
    x = mesh.points
    return np.vstack([x, 0.5 * (x[mesh.edges[:, 0]] + x[mesh.edges[:, 1]])])


def gauge_bundle(mesh, seed: int = 0):
    """A trivial bundle in a random gauge: ω = d g for random g on tets (ψ far from 1) and the
    factor e^{2πi g(τ0(σ))} that turns a function F into coefficients f^σ of the same section
    (u_τ = e^{2πi g(τ)} F in every tet τ), for P1 and P2 DOFs."""
    g = np.random.default_rng(seed).random(mesh.n_tets)
    tt = mesh.triangle_tets
    inner = tt[:, 1] >= 0
    phase = np.zeros(len(tt))
    phase[inner] = g[tt[inner, 1]] - g[tt[inner, 0]]
    b = make_bundle(mesh, phase)
    m = mesh.n_tets
    first = np.full(mesh.n_vertices + len(mesh.edges), m)
    np.minimum.at(first, mesh.tets.ravel(), np.repeat(np.arange(m), 4))
    np.minimum.at(first, mesh.n_vertices + mesh.tet_edges.ravel(), np.repeat(np.arange(m), 6))
    return b, np.exp(2j * np.pi * g[first])


def disc_loop(c, n, r, k=96):
    n = n / np.linalg.norm(n)
    e1 = np.cross(n, [0.3, 0.5, 0.7])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)  # (e1, e2, n) right-handed: the loop turns positively about n
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    return c + r * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)


def disc_crossings(curves, c, n, r) -> int:
    """Signed number of nodal segments through the disc (centre c, normal n, radius r)."""
    n = n / np.linalg.norm(n)
    P = curves.segment_points
    d0, d1 = (P[:, 0] - c) @ n, (P[:, 1] - c) @ n
    hit = np.flatnonzero(d0 * d1 < 0)
    t = d0[hit] / (d0[hit] - d1[hit])
    x = P[hit, 0] + t[:, None] * (P[hit, 1] - P[hit, 0])
    inside = np.linalg.norm(x - c, axis=1) < r
    return int(np.sign(d1[hit] - d0[hit])[inside].sum())


def check_discs(mesh, res, order, radii, min_ok, seed=0):
    """Discs centred on nodal segments (normal along them) and discs at random offsets: the
    winding around each boundary equals the signed crossings through it."""
    curves, f, psi = res.curves, res.vector, res.bundle.psi(order)
    P = curves.segment_points
    rng = np.random.default_rng(seed)
    long = np.flatnonzero(np.linalg.norm(P[:, 1] - P[:, 0], axis=1) > 0)  # a normal to stand on
    pick = rng.choice(long, size=min(len(long), 24), replace=False)
    ok, nonzero = 0, 0
    for j in pick:
        c0 = P[j].mean(0)
        d = P[j, 1] - P[j, 0]
        for r in radii:
            for c, n in ((c0, d), (c0 + r * rng.normal(size=3), rng.normal(size=3))):
                loop = disc_loop(c, n, r)
                try:
                    w = phase_winding(mesh, f, psi, order, loop)
                except ValueError:  # leaves the (fundamental) domain, or meets a zero
                    continue
                near = np.linalg.norm(P.mean(1) - c, axis=1)
                if np.abs(near - r).min() < 0.05 * r:  # a crossing too close to the rim
                    continue
                assert w.turns == pytest.approx(round(w.turns), abs=1e-6)
                assert round(w.turns) == disc_crossings(curves, c, n, r)
                ok += 1
                nonzero += round(w.turns) != 0
    assert ok >= min_ok and nonzero >= min_ok // 3


# ---------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("order", [1, 2])
def test_straight_line_in_any_gauge(order):
    """F = (x - a) + i(y - b) vanishes on a vertical line: one arc from the bottom to the top
    of the box, oriented +z (winding +1 right-handed about it). In a random gauge of the
    trivial bundle (ψ far from 1) the same curve comes out, crossing for crossing."""
    mesh = box_mesh(5, 1.0)
    X = mesh.points if order == 1 else p2_points(mesh)
    a, b = 0.4137, 0.5821
    F = (X[:, 0] - a) + 1j * (X[:, 1] - b)
    plain = nodal_curves(mesh, F, None, order)
    s = plain.summary()
    assert (s["nodal_arcs"], s["nodal_loops"], s["nodal_open_curves"], s["nodal_defects"]) \
        == (1, 0, 0, 0)
    assert s["nodal_length"] == pytest.approx(1.0, abs=1e-12)
    pts = plain.segment_points.reshape(-1, 3)
    np.testing.assert_allclose(pts[:, :2], np.broadcast_to([a, b], (len(pts), 2)), atol=1e-12)
    d = plain.segment_points[:, 1] - plain.segment_points[:, 0]
    assert (d[:, 2] > 0).all() and plain.oriented()
    assert plain.node_boundary.sum() == 2
    bundle, factor = gauge_bundle(mesh)
    assert np.abs(bundle.psi(order) - 1).max() > 1.0
    f = factor[: len(F)] * F
    gauged = nodal_curves(mesh, f, bundle.psi(order), order)
    g = gauged.summary()
    assert g.pop("nodal_length") == pytest.approx(s.pop("nodal_length"), abs=1e-12)
    assert g.pop("nodal_arc_lengths") == pytest.approx(s.pop("nodal_arc_lengths"), abs=1e-12)
    assert g == s
    np.testing.assert_array_equal(gauged.node_keys, plain.node_keys)
    np.testing.assert_allclose(np.sort(gauged.segment_points, axis=0),
                               np.sort(plain.segment_points, axis=0), atol=1e-12)
    # a global phase or a real rescaling changes nothing
    again = nodal_curves(mesh, -2.5j * f, bundle.psi(order), order)
    np.testing.assert_array_equal(again.segment_nodes, gauged.segment_nodes)


@pytest.mark.parametrize("order", [1, 2])
def test_circle_is_a_loop_with_winding_one(order):
    """F = (ρ² - R²) + i z vanishes on the circle ρ = R, z = 0: one loop of length ≈ 2πR,
    oriented along -e_φ (F ≈ 2R(ρ-R) + iz turns positively from e_ρ to e_z), and small loops
    about it wind +1, about the opposite orientation -1."""
    mesh = box_mesh(12, 2.0, origin=(-1.0, -1.0, -1.0))
    X = mesh.points if order == 1 else p2_points(mesh)
    R = 0.55
    F = (X[:, 0] ** 2 + X[:, 1] ** 2 - R**2) + 1j * (X[:, 2] + 0.0123)
    nc = nodal_curves(mesh, F, None, order)
    s = nc.summary()
    assert (s["nodal_loops"], s["nodal_arcs"], s["nodal_defects"]) == (1, 0, 0)
    h = 2.0 / 12
    assert s["nodal_length"] == pytest.approx(2 * np.pi * R, rel=0.05 if order == 1 else 0.01)
    v, pieces, closed = nc.polylines()
    assert len(pieces) == 1 and closed[0]
    ring = v[pieces[0]]
    area = 0.5 * np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1)
                        * ring[:, 1])
    assert area < 0  # clockwise seen from +z: along -e_φ
    assert np.abs(np.hypot(ring[:, 0], ring[:, 1]) - R).max() < 0.2 * h
    for k in range(0, len(ring), max(1, len(ring) // 8)):
        c = ring[k]
        t = ring[(k + 1) % len(ring)] - ring[k - 1]
        for r, sign in ((0.3 * h, 1), (1.5 * h, 1), (1.5 * h, -1)):
            w = phase_winding(mesh, F, None, order, disc_loop(c, sign * t, r))
            assert w.turns == pytest.approx(sign, abs=1e-9)


def test_real_and_zero_free_sections_have_no_curves():
    mesh = box_mesh(4)
    X = mesh.points
    real = (X[:, 0] - 0.37).astype(np.complex128) * np.exp(0.7j)  # a real section, rotated
    assert nodal_curves(mesh, real).summary()["nodal_segments"] == 0
    assert nodal_curves(mesh, np.exp(1j * X[:, 0])).summary()["nodal_length"] == 0
    with pytest.raises(ValueError, match="shape"):
        nodal_curves(mesh, np.ones(3))


# ---------------------------------------------------------------------- closed manifolds
@pytest.fixture(scope="module")
def torus():
    return Pipeline(glued_domain("torus3", 6))


@pytest.mark.parametrize("order", [1, 2])
def test_torus_ground_state_has_no_zeros_and_winds_theta(torus, order):
    """Flat 3-torus (side 1), holonomy e^{2πiθ} around x: λ0 = 4π²θ², the ground state
    (e^{-2πiθx} in a chart where transport across x = 1 ~ 0 multiplies by e^{2πiθ}) has no
    zeros, and winds with the connection by W = -θ along x (W + hol ∈ Z, and no nodal curve
    to change the integer: |W| is the smallest possible) and by 0 along y and z."""
    theta = 0.3
    res = torus.character_section([theta, 0, 0], [], order, 4)
    assert res.curves is not None and res.multiplicity == 1
    assert res.curves.summary()["nodal_segments"] == 0
    lam = res.spectrum.eigenvalues[0]
    assert lam == pytest.approx(4 * np.pi**2 * theta**2, rel=0.02 if order == 1 else 1e-3)
    loops = dict(zip(torus.domain.component_names, torus.domain.loops, strict=False))
    for name, want in (("x", -theta), ("y", 0.0), ("z", 0.0)):
        pts, closed = loops[name]
        axis = np.abs(pts[-1] - pts[0]) > 0.5  # off the mesh's grid planes, along the axis
        w = phase_winding(torus.mesh, res.vector, res.bundle.psi(order), order,
                          pts + np.where(axis, 0.0, 0.0137), closed=closed)
        assert w.turns == pytest.approx(want, abs=1e-6)


@pytest.fixture(scope="module")
def seifert_weber():
    return open_source("seifert-weber", "coarse").pipeline()


@pytest.mark.parametrize("order", [1, 2])
def test_torsion_character_on_seifert_weber(seifert_weber, order):
    """Seifert–Weber space (hyperbolic, glued), the character with holonomy e^{2πi/5} on the
    first Z5: a nondegenerate ground state whose nodal set is closed curves only (welded
    across the gluing faces), and every disc's boundary winds by its crossing number."""
    res = seifert_weber.character_section([], [1, 0, 0], order, 4)
    assert res.multiplicity == 1 and res.curves is not None
    s = res.curves.summary()
    assert s["nodal_loops"] >= 1 and s["nodal_arcs"] == s["nodal_open_curves"] == 0
    assert s["nodal_defects"] == 0 and s["nodal_oriented"]
    h = float(np.mean(seifert_weber.mesh.euclidean_volumes) * 6) ** (1 / 3)
    check_discs(seifert_weber.mesh, res, order, (0.2 * h,), min_ok=6)
    # display pieces: cut where the loop passes a gluing face, never jumping across the domain
    v, pieces, closed = res.curves.polylines()
    assert len(pieces) > s["nodal_loops"] and not closed.any()
    steps = np.concatenate([np.linalg.norm(np.diff(v[p], axis=0), axis=1) for p in pieces])
    assert steps.max() < 3 * h and sum(len(p) - 1 for p in pieces) == s["nodal_segments"]
    # the same character from a cohomologous cocycle: the same nodal set
    mesh = seifert_weber.mesh
    from flatbundle.core.stages.bundle.bundle import character_phase

    g = np.random.default_rng(3).random(mesh.n_tets)
    tt = mesh.triangle_tets
    inner = tt[:, 1] >= 0
    phase = character_phase(seifert_weber.topology, [], [1, 0, 0])
    phase[inner] += g[tt[inner, 1]] - g[tt[inner, 0]]
    from flatbundle.core.stages.spectrum.spectrum import compute_spectrum

    b2 = make_bundle(mesh, phase)
    spec = compute_spectrum(mesh, b2.psi(order), order=order, k=2)
    other = nodal_curves(mesh, spec.eigenvectors[:, 0], b2.psi(order), order).summary()
    assert other["nodal_length"] == pytest.approx(s["nodal_length"], rel=1e-6)
    assert other["nodal_loops"] == s["nodal_loops"]


# ---------------------------------------------------------------------- knot complement
@pytest.fixture(scope="module")
def trefoil():
    src = open_source("trefoil", "coarse")
    return src.domain, src.pipeline()


def strip_crossings(P: np.ndarray, rings: np.ndarray) -> np.ndarray:
    """For the surface swept by closed polygons rings (n,k,3) (ring i to ring i+1, cyclic in
    i), the signed crossings (n,) of segments P (s,2,3) through each band, the band oriented by
    ∂_i × ∂_φ (Möller–Trumbore on all segment × triangle pairs)."""
    n, k = rings.shape[:2]
    i, j = np.meshgrid(np.arange(n), np.arange(k), indexing="ij")
    a, b = rings[i, j], rings[(i + 1) % n, j]
    c, d = rings[(i + 1) % n, (j + 1) % k], rings[i, (j + 1) % k]
    tri = np.concatenate([np.stack([a, b, c], 2), np.stack([a, c, d], 2)], 1)  # (n,2k,3,3)
    band = np.repeat(np.arange(n), 2 * k)
    tri = tri.reshape(-1, 3, 3)
    o, e = P[:, 0], P[:, 1] - P[:, 0]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pv = np.cross(e[:, None], e2[None])  # (s,t,3)
    det = np.einsum("tc,stc->st", e1, pv)
    tv = o[:, None] - tri[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.einsum("stc,stc->st", tv, pv) / det
        qv = np.cross(tv, e1[None])
        v = np.einsum("sc,stc->st", e, qv) / det
        t = np.einsum("tc,stc->st", e2, qv) / det
    hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t < 1) & (det != 0)
    sign = np.sign(np.einsum("sc,tc->st", e, np.cross(e1, e2)))
    return np.bincount(band[np.nonzero(hit)[1]], weights=sign[hit], minlength=n).astype(int)


@pytest.mark.parametrize("order", [1, 2])
def test_trefoil_nodal_arcs_and_meridian_windings(trefoil, order):
    """Trefoil complement in a box, holonomy e^{2πiθ} (θ = 0.45) around the meridian.

    * the nodal set is arcs ending on ∂M, no defects; discs wind by their crossing numbers;
    * around each meridian circle γ_i (radius ρ, normal plane at knot point i, right-handed
      about the knot's tangent) the winding with the connection is minus the holonomy phase
      plus an integer, W(γ_i) + θ⟨z, γ_i⟩ = n_i ∈ Z (sections.py), and n changes between two
      meridians by the signed number of nodal arcs crossing the tube of radius ρ between them
      (the tube swept by the meridian polygons, triangulated; inward normal, so that
      ∂(tube piece) = γ_j - γ_i): the integer is the intersection number of the nodal curves
      with that tube — the linking of the meridians with the nodal curves."""
    domain, pipe = trefoil
    theta = 0.45
    res = pipe.character_section([theta], [], order, 4)
    s = res.curves.summary()
    assert s["nodal_arcs"] >= 1 and s["nodal_open_curves"] == s["nodal_loops"] == 0
    assert s["nodal_defects"] == 0 and s["nodal_oriented"]
    h = float(np.mean(pipe.mesh.euclidean_volumes) * 6) ** (1 / 3)
    check_discs(pipe.mesh, res, order, (0.15 * h, 0.4 * h), min_ok=8)

    K = domain.curves[0]
    T, N, B = parallel_frames(K)
    rho = 1.25 * domain.tube_radius
    a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    rings = K[:, None] + rho * (np.cos(a)[None, :, None] * N[:, None]
                                + np.sin(a)[None, :, None] * B[:, None])
    inside = (locate_points(pipe.mesh, rings.reshape(-1, 3)) >= 0).reshape(len(K), -1).all(1)
    assert inside.all()  # the swept tube lies in M: Stokes applies band by band
    band = strip_crossings(res.curves.segment_points, rings)
    assert np.abs(band).sum() >= 1  # nodal arcs do cross the swept tube
    W = []
    for i in range(0, len(K), 8):
        w = phase_winding(pipe.mesh, res.vector, res.bundle.psi(order), order, rings[i])
        period = integer_loop_holonomies(pipe.mesh, pipe.free_cocycles, [rings[i]])[0, 0]
        assert abs(period) == 1
        n_int = w.turns + theta * period
        assert n_int == pytest.approx(round(n_int), abs=1e-6)
        W.append(round(n_int))
    W = np.array(W)
    assert len(set(W.tolist())) > 1  # the integer does change along the knot
    # band i joins ring i to ring i+1 with normal ∂_i × ∂_φ (inward): ∂ = ring i+1 - ring i
    per = np.add.reduceat(band, np.arange(0, len(K), 8))
    np.testing.assert_array_equal(np.roll(W, -1) - W, per)
