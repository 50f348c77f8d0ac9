"""What deciding the near-crossings costs (issue 11), against the raw zero surface it amends.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_crossings.py [--level fine]

For each case (a link preset and a class) on the preset mesh of ``--level``, after the
eigenpairs are solved (the generators' own for a several-flip class too: their solves are the
stage's real extra cost and are printed apart):

* ``raw``: ``zero_surface`` of the eigenfunction (the marching, weld, seam and slivers);
* ``resolve``: ``resolve_section`` as the pipeline calls it (the gradient test; for a
  several-flip class with near-singular cells the product fit, the factors' own near-singular
  tets and a second, seeded pass; per region and side a few χ counts) + the ``zero_surface``
  of the result;
* ``factor solves``: the generators' eigenpairs (a several-flip class only);
* ``smooth``: ``smooth_resolved`` of the resolved surface's display (the pipeline does it when
  a region was resolved), its CPU seconds (one run) and the folds it takes out: the 99th
  percentile of the angle between adjacent display triangles' normals, and the number of
  edges above 45°, over the whole surface, before -> after.

Seconds are process CPU seconds (time.process_time), the minimum of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time

CASES = (("whitehead-link", ("B",)), ("whitehead-link", ("A", "B")),
         ("borromean-rings", ("A", "B", "C")), ("torus-link-2-4", ("A",)))


def _cpu(fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t)
    return best, out


def fold_angles(V, F):
    """Degrees between the normals of the two display triangles at every interior edge."""
    import numpy as np

    from flatbundle.core.mesh.trisurf import face_vectors
    from flatbundle.core.stages.surfaces.surftopo import triangle_edges

    n = face_vectors(V, F)
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    e = triangle_edges(F)
    dots = (n[e.h1 // 3] * n[e.h2 // 3]).sum(1)
    return np.degrees(np.arccos(np.clip(dots, -1.0, 1.0)))


def _folds(V, F) -> str:
    import numpy as np

    a = fold_angles(V, F)
    return f"{np.quantile(a, 0.99):5.1f} {int((a > 45).sum()):>4}"


def case(name: str, pipe, flips: tuple[str, ...], repeat: int) -> str:
    """One line of the table: the raw and resolved extraction of one class on one mesh."""
    from flatbundle.core.stages.surfaces.crossings import resolve_section, smooth_resolved
    from flatbundle.core.stages.surfaces.zeroset import zero_surface

    h = pipe.resolve(flip=list(flips))
    vec = pipe.spectrum(h, 1, 4).eigenvectors[:, 0]
    psi = pipe.bundle(h).psi(1)
    gens = [i for i, x in enumerate(h) if x]
    t0 = time.process_time()
    factors = [(pipe.spectrum(pipe.generator_class(i), 1, 4).eigenvectors[:, 0],
                pipe.bundle(pipe.generator_class(i)).psi(1)) for i in gens] if len(gens) > 1 \
        else []
    t_factors = time.process_time() - t0
    t_raw, raw = _cpu(lambda: zero_surface(pipe.mesh, vec, psi).topology(), repeat)

    def resolved():
        res, _ = resolve_section(pipe.mesh, vec, psi, 1, (lambda: factors) if factors else None)
        return res, zero_surface(pipe.mesh, res.values, psi).topology()

    t_res, (res, top) = _cpu(resolved, repeat)
    surf = zero_surface(pipe.mesh, res.values, psi)
    before = _folds(surf.vertices, surf.triangles)
    t0 = time.process_time()  # one run: the smoothing moves the surface in place
    smooth_resolved(surf, res.region_nodes)
    t_smooth = time.process_time() - t0
    label = f"{name} {'+'.join(flips)}"
    return (f"{label:<30}{pipe.mesh.n_tets:>8} "
            f"{t_raw:>7.3f} {t_res:>10.3f} {t_res / t_raw:>6.2f} {t_factors:>16.2f}  "
            f"{res.resolved:>3}/{res.regions:<3}   {raw['euler_characteristic']:>3} -> "
            f"{top['euler_characteristic']:<4} {t_smooth:>8.3f}  {before} -> "
            f"{_folds(surf.vertices, surf.triangles)}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--level", default="fine")
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args(argv)

    from flatbundle.core.app.source_spec import open_source

    print(f"{'case':<30}{'tets':>8} {'raw s':>7} {'resolve s':>10} {'ratio':>6} "
          f"{'factor solves s':>16}  regions  chi raw -> resolved  smooth s  "
          f"folds q99° >45°: before -> after")
    pipes: dict = {}
    for name, flips in CASES:
        if name not in pipes:
            pipes[name] = open_source(name, a.level).pipeline()
        print(case(name, pipes[name], flips, a.repeat), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
