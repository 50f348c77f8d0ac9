"""Nodal-curve extraction (core/stages/surfaces/nodal.py): seconds on structured boxes, P1 and P2.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_nodal.py

The section F = sin(7.3x + 1.1z) + i sin(6.1y - 0.7z + 0.3) vanishes on 6 straight lines
crossing the unit box (two of them only partly inside); printed: tets, seconds, segments, the
curves found and their lengths (the exact ones: 1.018 twice, 0.582 twice, 0.170 twice).
"""

from __future__ import annotations

import time

import numpy as np

from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.stages.surfaces.nodal import nodal_curves


def main() -> None:
    for n in (20, 40, 60):
        mesh = box_mesh(n)
        _ = mesh.tets, mesh.edges, mesh.tet_neighbors  # incidence is not what is timed
        for order in (1, 2):
            X = mesh.points
            if order == 2:
                X = np.vstack([X, 0.5 * (X[mesh.edges[:, 0]] + X[mesh.edges[:, 1]])])
            F = np.sin(7.3 * X[:, 0] + 1.1 * X[:, 2]) + 1j * np.sin(6.1 * X[:, 1]
                                                                     - 0.7 * X[:, 2] + 0.3)
            t = time.perf_counter()
            nc = nodal_curves(mesh, F, None, order)
            dt = time.perf_counter() - t
            s = nc.summary()
            lens = ", ".join(f"{x:.3f}" for x in s["nodal_arc_lengths"])
            print(f"{mesh.n_tets:>8} tets P{order}: {dt:6.3f} s  {s['nodal_segments']:>5} segments"
                  f"  arcs {s['nodal_arcs']} loops {s['nodal_loops']} defects "
                  f"{s['nodal_defects']}  lengths {lens}")


if __name__ == "__main__":
    main()
