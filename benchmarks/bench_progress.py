"""What progress reporting costs, and in which stage a fraction is worth showing (issue 9).

1. Eigensolve (k = 10, box meshes, trivial bundle) with and without a progress callback
   (``throttled``, as the child sends it), the factorization done before timing: seconds
   (best of 5, interleaved), ratio, and how many fractions the solver reported.
2. Zero surface: the stage's seconds on big meshes, and the cost of its one pass over *all*
   tets (the sign classification; the marching itself only sees the cut tets and ends in a
   global weld) done in chunks of ``--chunk`` tets, as a fraction would need:
   ``(chunked − whole) / stage``.

    OMP_NUM_THREADS=1 python benchmarks/bench_progress.py [--chunk 65536]
"""

from __future__ import annotations

import argparse
import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from flatbundle.core.mesh.structured import box_mesh  # noqa: E402
from flatbundle.core.progress import throttled  # noqa: E402
from flatbundle.core.stages.spectrum.fem import tet_dofs  # noqa: E402
from flatbundle.core.stages.spectrum.spectrum import SpectralProblem  # noqa: E402
from flatbundle.core.stages.surfaces.zeroset import zero_surface  # noqa: E402


def best(fn, repeat: int = 3) -> float:
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out)


def eigensolve(n: int) -> None:
    prob = SpectralProblem(box_mesh(n), order=1)
    prob._factorization()
    count = [0]

    def solve(progress) -> None:
        prob._vals = None  # solve again (the factorization is kept)
        prob.lowest(10, progress=progress)

    def counted(stage: str, fraction: float) -> None:
        count[0] += 1

    bare, with_cb = np.inf, np.inf
    for _ in range(5):  # interleaved, best of 5 each: the machine's load drifts
        bare = min(bare, best(lambda: solve(None), 1))
        with_cb = min(with_cb, best(lambda: solve(throttled(counted)), 1))
    raw = [0]
    solve(lambda s, f: raw.__setitem__(0, raw[0] + 1))
    print(f"eigensolve P1 N={n:>2} ({prob.dofs:>6} DOFs): {bare:6.3f} s bare, {with_cb:6.3f} s "
          f"with progress, ratio {with_cb / bare:.3f}; {raw[0]} fractions reported by the solver")


def classify(nodes: np.ndarray, f_sign: np.ndarray) -> np.ndarray:
    """zeroset.zero_surface's pass over all tets: the tets whose local values change sign."""
    pos = f_sign[nodes] > 0
    return np.flatnonzero(pos.any(1) & ~pos.all(1))


def surface(n: int, order: int, chunk: int) -> None:
    m = box_mesh(n)
    x = m.points if order == 1 else np.vstack(
        [m.points, 0.5 * (m.points[m.edges[:, 0]] + m.points[m.edges[:, 1]])])
    f = np.sin(7 * x[:, 0]) * np.cos(5 * x[:, 1]) + np.sin(6 * x[:, 2])
    stage = best(lambda: zero_surface(m, f, order=order))
    nodes, _ = tet_dofs(m, order)
    f_sign = np.where(f == 0.0, np.finfo(np.float64).tiny, f)
    whole = best(lambda: classify(nodes, f_sign), 5)

    def chunked() -> np.ndarray:
        return np.concatenate([classify(nodes[i:i + chunk], f_sign) + i
                               for i in range(0, len(nodes), chunk)])

    assert np.array_equal(chunked(), classify(nodes, f_sign))
    parts = best(chunked, 5)
    print(f"zero surface P{order} {m.n_tets:>7} tets: stage {stage:6.3f} s (at 10 reports/s: "
          f"{int(10 * stage)} updates); all-tets pass {whole:6.3f} s whole, {parts:6.3f} s in "
          f"chunks of {chunk} -> {100 * (parts - whole) / stage:+.1f} % of the stage")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunk", type=int, default=65536)
    args = ap.parse_args()
    for n in (16, 24):
        eigensolve(n)
    surface(40, 1, args.chunk)
    surface(24, 2, args.chunk)


if __name__ == "__main__":
    main()
