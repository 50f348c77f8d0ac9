"""Zero-surface timings (stage 5): P1 on ~1M tets, P2 on ~200k tets (box meshes, a sphere and a
wavy level set), plus the topology analysis. Run: OMP_NUM_THREADS=1 python bench_zeroset.py"""

from __future__ import annotations

import time

import numpy as np

from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.stages.surfaces.zeroset import zero_surface


def run(n: int, order: int) -> None:
    t0 = time.perf_counter()
    m = box_mesh(n)
    x = m.points if order == 1 else np.vstack(
        [m.points, 0.5 * (m.points[m.edges[:, 0]] + m.points[m.edges[:, 1]])])
    t_mesh = time.perf_counter() - t0
    for name, f in [("sphere", ((x - 0.5) ** 2).sum(1) - 0.31**2),
                    ("wavy", np.sin(7 * x[:, 0]) * np.cos(5 * x[:, 1]) + np.sin(6 * x[:, 2]))]:
        t1 = time.perf_counter()
        s = zero_surface(m, f, order=order)
        t2 = time.perf_counter()
        top = s.topology()
        t3 = time.perf_counter()
        chi = top["euler_characteristic"]
        print(f"P{order} {m.n_tets:>8} tets  {name:<6}  march {t2 - t1:6.2f} s  topology "
              f"{t3 - t2:6.2f} s  triangles {top['triangles']:>8}  chi {chi}"
              f"  components {top['components']}  (mesh build {t_mesh:.1f} s)")


if __name__ == "__main__":
    run(55, 1)
    run(32, 2)
