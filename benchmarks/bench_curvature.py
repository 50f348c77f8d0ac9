"""Mean curvature of zero surfaces: convergence on analytic level sets and flat membranes.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_curvature.py [--quick]``

1. Level sets with known H = (κ1+κ2)/2 — the sphere |x - c| = 0.3 of f = |x - c|² − r² and of
   f = |x - c| − r (H = 1/r), the cylinder (H = 1/(2r)) — marched in a jittered structured box
   (n³ cubes, interior vertices moved by up to 15 % of h): the section estimate
   (:mod:`flatbundle.core.stages.surfaces.sectioncurv`, P1 recovered / P2 per tet) and the cotan
   estimate of the display surface
   (:func:`flatbundle.core.stages.surfaces.curvature.surface_curvature`),
   error of the area-weighted mean H and L1 error ∫|H − H_exact|/A, with the observed rates.
2. Flat membranes (exact H = 0): the torus3 plane and the unknot membranes in T³ (structured and
   gmsh), P1 and P2: area-weighted mean |H| and its quantiles from both estimates, and the
   vertex-level cotan value (rings = 0, the previous default) for comparison.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.stages.spectrum.elements import node_positions
from flatbundle.core.stages.spectrum.fem import tet_dofs
from flatbundle.core.stages.surfaces.curvature import mean_curvature_stats, surface_curvature
from flatbundle.core.stages.surfaces.sectioncurv import section_mean_curvature
from flatbundle.core.stages.surfaces.zeroset import zero_surface

R = 0.3
CASES = {
    "sphere |x|²-r²": (lambda X: ((X - 0.5) ** 2).sum(1) - R * R, 1 / R),
    "sphere |x|-r": (lambda X: np.sqrt(((X - 0.5) ** 2).sum(1)) - R, 1 / R),
    "cylinder": (lambda X: np.sqrt(((X[:, :2] - 0.5) ** 2).sum(1)) - R, 0.5 / R),
}


def jittered_box(n: int, jitter: float = 0.15) -> TetMesh:
    m = box_mesh(n)
    rng = np.random.default_rng(0)
    move = ~m.boundary_vertex_mask[:, None]
    return TetMesh.from_arrays(m.points + jitter / n * rng.uniform(-1, 1, m.points.shape) * move,
                               m.tets)


def level_sets(ns: tuple[int, ...]) -> None:
    print("level sets in a jittered box: error of mean H, L1 error; rate = log2(e_n / e_2n)")
    print(f"{'case':16s} {'P':>2s} {'n':>4s} {'mean err':>10s} {'L1 err':>10s} "
          f"{'cotan err':>10s} {'s':>6s}")
    for name, (fn, exact) in CASES.items():
        for order in (1, 2):
            rows = []
            for n in ns:
                m = jittered_box(n)
                nodes, ndof = tet_dofs(m, order)
                f = np.zeros(ndof)
                f[nodes.ravel()] = fn(node_positions(m.corners, order).reshape(-1, 3))
                s = zero_surface(m, f, None, order)
                P = s.vertices[s.triangles]
                a = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
                t0 = time.perf_counter()
                H = section_mean_curvature(m, f, None, order, P.mean(1),
                                           s.triangle_tets[s.display_index])
                dt = time.perf_counter() - t0
                me = abs((a * H).sum() / a.sum() - exact)
                l1 = (a * np.abs(H - exact)).sum() / a.sum()
                ce = abs(surface_curvature(s)["mean_abs_mean_curvature"] - exact)
                rows.append((me, l1, ce))
                print(f"{name:16s} {order:2d} {n:4d} {me:10.3e} {l1:10.3e} {ce:10.3e} {dt:6.2f}")
            e = np.array(rows)
            rates = np.log2(e[:-1] / e[1:])
            for k, r in enumerate(rates):
                print(f"{'':19s} rate {ns[k]}->{ns[k + 1]}: mean {r[0]:.2f}, "
                      f"L1 {r[1]:.2f}, cotan {r[2]:.2f}")


def membranes(cases: list[tuple[str, str]]) -> None:
    from flatbundle.core.app.source_spec import open_source

    print("\nflat membranes (exact H = 0): area-weighted mean |H| [q50 q90 q99]")
    for name, res in cases:
        pipe = open_source(name, res).pipeline()
        for order in (1, 2):
            s = pipe.surface(pipe.default_class, order, 4, 0)
            k = surface_curvature(s)
            old = mean_curvature_stats(s.vertices, s.triangles, exclude_rings=1, smooth=10)
            q = " ".join(f"{x:.3g}" for x in k["section_mean_curvature_quantiles"])
            qc = " ".join(f"{x:.3g}" for x in k["mean_curvature_quantiles"])
            print(f"{name:22s} {res:8s} P{order} section {k['section_mean_abs_mean_curvature']:.4f}"
                  f" [{q}]  cotan {k['mean_abs_mean_curvature']:.4f} [{qc}]  "
                  f"vertex cotan (rings 0) {old['mean_abs_mean_curvature']:.4f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller meshes, fewer membranes")
    args = ap.parse_args()
    level_sets((8, 16) if args.quick else (8, 16, 32))
    cases = [("torus3", "default"), ("torus3-unknot", "default")]
    if not args.quick:
        cases += [("torus3-unknot", "fine"), ("torus3-unknot-smooth", "default")]
    membranes(cases)


if __name__ == "__main__":
    main()
