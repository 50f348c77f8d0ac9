"""Mean curvature by the cotangent formula against analytic surfaces, and on membranes."""

from __future__ import annotations

import numpy as np
import pytest

from flatbundle.core.stages.surfaces.curvature import (
    cotan_laplacian,
    mean_curvature_stats,
    mixed_areas,
    surface_curvature,
    taubin_smooth,
    vertex_mean_curvature,
)


def icosphere(k: int, r: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Icosahedron subdivided k times, projected to the sphere of radius r (outward faces)."""
    t = (1 + 5**0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7],
                  [9, 8, 1]])
    for _ in range(k):
        e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        ue, inv = np.unique(e, axis=0, return_inverse=True)
        mid = len(V) + inv.reshape(3, -1).T
        V = np.vstack([V, 0.5 * (V[ue[:, 0]] + V[ue[:, 1]])])
        a, b, c = F.T
        ab, bc, ca = mid.T
        F = np.concatenate([np.stack(x, 1) for x in
                            ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    return r * V / np.linalg.norm(V, axis=1, keepdims=True), F


def param_grid(fn, nu: int, nv: int, v0: float, v1: float, periodic_u: bool = True):
    """Triangulated parametric surface x = fn(u, v), u ∈ [0, 2π) periodic, v ∈ [v0, v1]."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(v0, v1, nv)
    U, W = np.meshgrid(u, v, indexing="ij")
    V = fn(U.ravel(), W.ravel())
    i, j = np.meshgrid(np.arange(nu), np.arange(nv - 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    ip = (i + 1) % nu
    a, b, c, d = i * nv + j, ip * nv + j, ip * nv + j + 1, i * nv + j + 1
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F


def cylinder(r, nu, nv, h=2.0):
    return param_grid(lambda u, v: np.stack([r * np.cos(u), r * np.sin(u), v], 1),
                      nu, nv, -h / 2, h / 2)


def catenoid(c, nu, nv, h=1.0):
    return param_grid(lambda u, v: np.stack([c * np.cosh(v / c) * np.cos(u),
                                             c * np.cosh(v / c) * np.sin(u), v], 1),
                      nu, nv, -h, h)


def test_sphere_converges_to_one_over_r():
    r = 2.0
    err = []
    for k in (2, 3, 4):
        V, F = icosphere(k, r)
        H = vertex_mean_curvature(V, F)
        assert np.isfinite(H).all()  # closed: every vertex interior
        assert np.all(H > 0)  # outward orientation: H > 0
        err.append(np.abs(H - 1 / r).max())
        st = mean_curvature_stats(V, F)
        assert st["mean_abs_mean_curvature"] == pytest.approx(1 / r, rel=1e-4)
        assert st["rms_mean_curvature"] >= st["mean_abs_mean_curvature"] - 1e-15
    assert err[0] > 3 * err[1] > 9 * err[2] and err[2] < 1e-5 * r
    # reversing the orientation flips the sign
    V, F = icosphere(2, r)
    assert np.all(vertex_mean_curvature(V, F[:, ::-1]) < 0)
    # mixed areas partition the area; the cot Laplacian annihilates constants
    assert mixed_areas(V, F).sum() == pytest.approx(
        0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]),
                             axis=1).sum(), rel=1e-12)
    assert np.abs(cotan_laplacian(V, F) @ np.ones(len(V))).max() < 1e-12


def test_cylinder_half_over_r_and_boundary_skipped():
    r = 0.5
    errs = []
    for nu in (24, 48):
        V, F = cylinder(r, nu, nu // 2)
        H = np.abs(vertex_mean_curvature(V, F))
        nv = nu // 2
        ends = np.zeros(len(V), dtype=bool)
        ends[np.arange(len(V)) % nv == 0] = True
        ends[np.arange(len(V)) % nv == nv - 1] = True
        assert np.isnan(H[ends]).all() and np.isfinite(H[~ends]).all()
        errs.append(np.nanmax(np.abs(H - 1 / (2 * r))))
    assert max(errs) < 1e-9  # exact for this regular triangulation (vertices on the surface)
    ring1 = vertex_mean_curvature(V, F, exclude_rings=1)
    assert np.isnan(ring1).sum() == 4 * nu


def test_plane_is_zero():
    rng = np.random.default_rng(0)
    from scipy.spatial import Delaunay

    xy = rng.random((400, 2))
    F = Delaunay(xy).simplices
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]  # tilted plane
    V = np.c_[xy, np.zeros(len(xy))] @ R.T + 0.3
    H = vertex_mean_curvature(V, F)
    assert np.isfinite(H).sum() > 300
    assert np.nanmax(np.abs(H)) < 1e-9


def test_catenoid_is_minimal():
    c = 1.0
    vals = []
    for nu in (32, 64):
        V, F = catenoid(c, nu, nu // 2)
        st = mean_curvature_stats(V, F, exclude_rings=1)
        vals.append(st["max_abs_mean_curvature"])
    # principal curvatures ±1/(c cosh²): |H| is a small fraction of them, and converges to 0
    assert vals[1] < 0.3 * vals[0] and vals[1] < 5e-3
    Vc, Fc = cylinder(c, 64, 32)
    assert vals[1] < 0.01 * mean_curvature_stats(Vc, Fc)["mean_abs_mean_curvature"]


def test_smoothing_removes_jitter_keeps_sphere():
    rng = np.random.default_rng(1)
    V, F = icosphere(4, 1.0)
    h = 2 * np.pi / (5 * 2**4)  # ~ edge length
    Vn = V + 0.02 * h * h * rng.normal(size=V.shape) * 50  # O(h²) jitter as in marching tets
    raw = mean_curvature_stats(Vn, F)["mean_abs_mean_curvature"]
    sm = mean_curvature_stats(Vn, F, smooth=10)["mean_abs_mean_curvature"]
    assert abs(raw - 1) > 3 * abs(sm - 1)
    assert sm == pytest.approx(1.0, abs=0.05)
    assert np.array_equal(taubin_smooth(V, F, 0), V)


@pytest.mark.slow
def test_membrane_flatter_in_torus3_than_in_box():
    """Issue 5 / paper Fig. 10: the unknot's membrane is flat in T³ (any tube position), bent in
    a box when the tube is off centre. Measure: area-weighted mean |H| after Taubin smoothing
    (surface_curvature 'mean_abs_mean_curvature'); raw vertex curvature is jitter."""
    from flatbundle.core.manifolds.carving import disc_cocycle
    from flatbundle.core.manifolds.platycosms import torus3_minus_cells, unknot_cells
    from flatbundle.core.mesh.structured import box_mesh, carve_cells
    from flatbundle.core.stages.bundle.bundle import make_bundle
    from flatbundle.core.stages.spectrum.spectrum import compute_spectrum
    from flatbundle.core.stages.surfaces.zeroset import zero_surface

    n, zc = 12, 0.75
    H = {}
    for kind in ("torus", "box"):
        cells = unknot_cells(n, center=(0.5, 0.5, zc))
        m = (torus3_minus_cells(n, cells) if kind == "torus"
             else carve_cells(box_mesh(n), n, cells))
        b = make_bundle(m, disc_cocycle(m, z=zc))
        sp = compute_spectrum(m, b.psi(1), order=1, k=2)
        t = surface_curvature(zero_surface(m, sp.eigenvectors[:, 0], b.psi(1), order=1))
        assert t["max_mean_curvature"] >= t["mean_abs_mean_curvature"] > 0
        H[kind] = t["mean_abs_mean_curvature"]
    assert H["box"] > 10 * H["torus"]
    assert H["torus"] < 0.1  # flat up to the smoothed jitter (1/R = 4 for the tube circle)
