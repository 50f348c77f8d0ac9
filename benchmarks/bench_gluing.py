"""Glued closed manifolds: build time, size, quality, volume and spectral convergence.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_gluing.py [--max-m 5] [--quick]``

Prints, per preset and resolution: tets, vertices, build seconds, min dihedral angle and radius
ratio (model coordinates), the Riemannian volume and its error against the exact value; then the
Poincaré sphere spectrum (round S³/I* of radius 1: 0, 168 ×13, 440 ×21, ...) for P1 and P2 with
the relative error of the 168-cluster; Seifert–Weber eigenvalue convergence; and the flatness
of the unknot-tube zero surface in the 3-torus against a box (paper Fig. 10).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flatbundle.core.manifolds.catalog import glued_manifold
from flatbundle.core.mesh.quality import mesh_quality
from flatbundle.core.stages.spectrum import fem
from flatbundle.core.stages.spectrum.spectrum import compute_spectrum

EXACT_VOLUME = {"torus3": 1.0, "halfturn": 1.0, "quarterturn": 1.0, "hantzsche-wendt": 1.0,
                "poincare-sphere": 2 * np.pi**2 / 120, "seifert-weber": 11.199036,
                "rp3": (15 + 7 * np.sqrt(5)) / 4 * (2.0 / np.sqrt((25 + 11 * np.sqrt(5)) / 10))**3}
RES = {"torus3": (4, 8, 16), "halfturn": (4, 8, 16), "quarterturn": (4, 8),
       "hantzsche-wendt": (6, 8), "poincare-sphere": (2, 4, 8), "seifert-weber": (3, 4, 8),
       "rp3": (2, 4, 8)}


def build_table(quick: bool) -> None:
    print(f"{'name':<16}{'res':>4}{'tets':>9}{'verts':>8}{'build s':>9}{'min dih':>9}"
          f"{'min rho':>9}{'volume':>12}{'rel err':>10}")
    for name, res in RES.items():
        for r in res[:2] if quick else res:
            t0 = time.perf_counter()
            m = glued_manifold(name, r)
            dt = time.perf_counter() - t0
            q = mesh_quality(m)
            v = fem.volume(m)
            print(f"{name:<16}{r:>4}{m.n_tets:>9}{m.n_vertices:>8}{dt:>9.3f}"
                  f"{q['min_dihedral_deg']:>9.2f}{q['radius_ratio_min']:>9.3f}{v:>12.6f}"
                  f"{v / EXACT_VOLUME[name] - 1:>10.1e}")


def poincare_spectrum(max_m: int) -> None:
    print("\nPoincaré sphere, radius 1: λ1..λ13 should be 168, λ14 = 440")
    print(f"{'m':>3}{'order':>6}{'dofs':>8}{'seconds':>9}{'λ1':>10}{'λ13':>10}{'max err':>10}"
          f"{'λ14':>10}")
    for m in range(2, max_m + 1):
        mesh = glued_manifold("poincare-sphere", m)
        for order in (1, 2):
            sp = compute_spectrum(mesh, order=order, k=15)
            lam = np.sort(sp.eigenvalues)
            err = np.abs(lam[1:14] / 168 - 1).max()
            print(f"{m:>3}{order:>6}{sp.dofs:>8}{sp.seconds:>9.2f}{lam[1]:>10.3f}{lam[13]:>10.3f}"
                  f"{err:>10.2e}{lam[14]:>10.2f}")


def seifert_weber_spectrum(max_m: int) -> None:
    print("\nSeifert-Weber: lowest nonzero eigenvalues (no closed form; P1/P2 convergence)")
    for m in range(3, max_m + 1):
        mesh = glued_manifold("seifert-weber", m)
        for order in (1, 2):
            sp = compute_spectrum(mesh, order=order, k=6)
            print(f"  m={m} P{order} dofs={sp.dofs:>6} {sp.seconds:6.2f} s  "
                  f"λ1..5 = {np.round(np.sort(sp.eigenvalues)[1:6], 4)}")


def membrane_flatness(n: int = 16) -> None:
    from flatbundle.core.manifolds.carving import disc_cocycle
    from flatbundle.core.manifolds.platycosms import torus3_minus_cells, unknot_cells
    from flatbundle.core.mesh.structured import box_mesh, carve_cells
    from flatbundle.core.stages.bundle.bundle import make_bundle
    from flatbundle.core.stages.surfaces.zeroset import zero_surface

    print(f"\nUnknot tube (R 0.25, r 0.09, n = {n}): zero surface height deviation, P1 and P2")
    for kind, zc in (("torus", 0.5), ("torus", 0.75), ("box", 0.5), ("box", 0.75)):
        cells = unknot_cells(n, center=(0.5, 0.5, zc))
        m = torus3_minus_cells(n, cells) if kind == "torus" else carve_cells(box_mesh(n), n, cells)
        b = make_bundle(m, disc_cocycle(m, z=zc))
        for order in (1, 2):
            sp = compute_spectrum(m, b.psi(order), order=order, k=2)
            zs = zero_surface(m, sp.eigenvectors[:, 0], b.psi(order), order=order)
            t = zs.topology()
            print(f"  {kind:<6} z={zc:<5} P{order} λ0={sp.eigenvalues[0]:.4f} "
                  f"max|z-zc|={np.abs(zs.vertices[:, 2] - zc).max():.2e} area={zs.area:.4f} "
                  f"χ={t['euler_characteristic']} loops={t['boundary_loops']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--max-m", type=int, default=5, help="finest Poincaré sphere subdivision")
    ap.add_argument("--quick", action="store_true", help="two resolutions per preset")
    args = ap.parse_args()
    build_table(args.quick)
    poincare_spectrum(args.max_m)
    seifert_weber_spectrum(min(args.max_m, 5))
    membrane_flatness()


if __name__ == "__main__":
    main()
