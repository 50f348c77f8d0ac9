"""Benchmark: compute_topology on box meshes minus a ring of cubes (b1 = 1).

Usage: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_topology.py [n ...] [dN ...]
(n: cubes per axis, 6 n^3 tets before carving; defaults ~50k, ~200k, ~1M tets;
dN: unstructured Delaunay ball of N random points, ~6.7 N tets, e.g. d150000 ~ 1M tets).
Prints mesh-construction and topology seconds, H_1, and peak RSS (resource.getrusage).
"""

from __future__ import annotations

import resource
import sys
import time

import numpy as np

from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.stages.topology.homology import compute_topology


def box_minus_ring(n: int) -> TetMesh:
    """n^3 grid of Kuhn cubes minus a square ring of cubes in the middle layer (solid torus)."""
    box = box_mesh(n)
    cube = np.floor(box.corners.mean(1) * n).astype(np.int64)
    i, j, k = cube.T
    a, b = n // 4, n - 1 - n // 4  # ring: border of the square [a, b]^2 in layer n // 2
    inside = (i >= a) & (i <= b) & (j >= a) & (j <= b)
    border = inside & ((i == a) | (i == b) | (j == a) | (j == b))
    ring = border & (k == n // 2)
    return TetMesh.from_arrays(box.points, box.tets[~ring], name=f"box{n}-ring")


def delaunay_ball(n_points: int) -> TetMesh:
    """Delaunay tetrahedralization of random points in the unit cube (a ball, H_1 = 0)."""
    from scipy.spatial import Delaunay

    p = np.random.default_rng(0).random((n_points, 3))
    return TetMesh.from_arrays(p, Delaunay(p).simplices, name=f"delaunay{n_points}")


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(sizes: list[str]) -> None:
    print(f"{'tets':>9} {'mesh s':>7} {'topo s':>7} {'H1':>10} {'reduced':>9} {'peak MB':>8}")
    for n in sizes:
        t0 = time.perf_counter()
        mesh = delaunay_ball(int(n[1:])) if n.startswith("d") else box_minus_ring(int(n))
        _ = mesh.triangle_tets, mesh.tet_neighbors, mesh.tet_edges  # incidence (stage 0)
        t1 = time.perf_counter()
        top = compute_topology(mesh)
        t2 = time.perf_counter()
        h1 = f"Z^{top.h1_rank}" + "".join(f"+Z{d}" for d in top.h1_torsion)
        print(f"{mesh.n_tets:>9} {t1 - t0:>7.2f} {t2 - t1:>7.2f} {h1:>10} "
              f"{str(top.stats['reduced_shape']):>9} {peak_mb():>8.0f}")
        steps = ", ".join(f"{k} {v:.2f}" for k, v in top.stats["seconds"].items())
        print(f"          steps: {steps}; peel rounds {top.stats['peel_rounds']}, "
              f"contractions {top.stats['contractions']}")


if __name__ == "__main__":
    main(sys.argv[1:] or ["20", "32", "55"])
