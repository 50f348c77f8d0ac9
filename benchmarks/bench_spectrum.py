"""Spectrum benchmark: per-stage seconds and peak memory of assembly, factorization and
eigensolve (k = 10, shift-invert), and the ratio eigensolve / one factorization.

Each case runs in its own subprocess (peak RSS = that process's ru_maxrss), with one BLAS
thread. Also prints the accuracy of the unit-cube Neumann eigenvalues π²(l²+m²+n²).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_spectrum.py            # default table
    .venv/bin/python benchmarks/bench_spectrum.py --cases p1:20 p2:32 --solvers superlu-nd
    .venv/bin/python benchmarks/bench_spectrum.py --mesh knot.npz --solvers cvxopt-cholmod

Case ``p1:N`` / ``p2:N`` is the box mesh with N³ cubes (6 N³ tets): N = 20 → 48k, 32 → 197k,
34 → 236k, 55 → 998k tets.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

CUBE = [0, 1, 1, 1, 2, 2, 2, 3, 4, 4]  # unit cube Neumann eigenvalues / π² (lowest 10)

DEFAULT_RUNS = [
    ("p1:20", ["cvxopt-cholmod", "superlu-nd", "lobpcg-amg"]),
    ("p1:34", ["cvxopt-cholmod", "superlu-nd", "lobpcg-amg"]),
    ("p1:55", ["cvxopt-cholmod", "lobpcg-amg"]),
    ("p2:32", ["cvxopt-cholmod"]),
]


def run_one(case: str, solver: str, mesh_path: str | None) -> dict:
    """Run one case in this process and return its numbers."""
    import resource
    import time

    import numpy as np

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # env vars above already ask for one thread
        threadpool_limits = None

    from flatbundle.core.stages.spectrum import spectrum

    for mod in ("cvxopt.cholmod", "sksparse.cholmod", "pyamg"):  # load BLAS pools before limits
        try:
            __import__(mod)
        except ImportError:
            pass
    from flatbundle.core.mesh.structured import box_mesh

    kind, _, n = case.partition(":")
    order = 2 if kind == "p2" else 1
    t = time.perf_counter()
    if mesh_path:
        from flatbundle.core.mesh.files import load_mesh

        mesh = load_mesh(mesh_path)
    else:
        mesh = box_mesh(int(n))
    t_mesh = time.perf_counter() - t
    ctx = threadpool_limits(1) if threadpool_limits else None
    if ctx:
        ctx.__enter__()
    try:
        s = spectrum.compute_spectrum(mesh, order=order, k=10, solver=solver)
    finally:
        if ctx:
            ctx.__exit__(None, None, None)
    out = {"case": case if not mesh_path else f"p{order}:{mesh_path}", "solver": s.solver,
           "tets": mesh.n_tets, "dofs": s.dofs, "mesh_s": t_mesh, **s.timings,
           "total_s": s.seconds, "eigenvalues": s.eigenvalues.tolist(),
           "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    if not mesh_path:
        exact = np.pi**2 * np.array(CUBE, dtype=float)
        err = np.abs(s.eigenvalues[1:] - exact[1:]) / exact[1:]
        out["max_rel_err_lowest3"] = float(err[:3].max())
        out["max_rel_err"] = float(err.max())
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", help="p1:N / p2:N box cases (default table)")
    ap.add_argument("--solvers", nargs="*", help="solver names (default per case)")
    ap.add_argument("--mesh", help="an .npz/.vtu mesh instead of box meshes (e.g. a knot)")
    ap.add_argument("--order", type=int, default=1, help="element order for --mesh")
    ap.add_argument("--json", action="store_true", help="print JSON lines only")
    ap.add_argument("--one", nargs=2, metavar=("CASE", "SOLVER"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_one(args.one[0], args.one[1], args.mesh)))
        return 0
    if args.mesh:
        runs = [(f"p{args.order}:0", args.solvers or ["auto"])]
    elif args.cases:
        runs = [(c, args.solvers or ["auto"]) for c in args.cases]
    else:
        runs = [(c, args.solvers or s) for c, s in DEFAULT_RUNS]
    head = (f"{'case':>8} {'solver':>15} {'tets':>8} {'dofs':>7} {'asm':>6} {'fact':>6} "
            f"{'eig':>6} {'eig/f':>5} {'#sol':>4} {'total':>6} {'MB':>6} {'err3':>8} {'err10':>8}")
    if not args.json:
        print(head)
    for case, solvers in runs:
        for solver in solvers:
            cmd = [sys.executable, __file__, "--one", case, solver]
            if args.mesh:
                cmd += ["--mesh", args.mesh]
            p = subprocess.run(cmd, capture_output=True, text=True)
            if p.returncode != 0:
                last = (p.stderr.strip().splitlines() or ["?"])[-1]
                print(f"{case:>8} {solver:>15} failed: {last}")
                continue
            r = json.loads(p.stdout.strip().splitlines()[-1])
            if args.json:
                print(json.dumps(r))
                continue
            ratio = r["eigensolve"] / max(r["factorization"], 1e-9)
            print(f"{case:>8} {r['solver']:>15} {r['tets']:>8} {r['dofs']:>7} "
                  f"{r['assembly']:6.2f} {r['factorization']:6.2f} {r['eigensolve']:6.2f} "
                  f"{ratio:5.2f} {r['n_solves']:>4} {r['total_s']:6.2f} {r['peak_mb']:6.0f} "
                  f"{r.get('max_rel_err_lowest3', float('nan')):8.1e} "
                  f"{r.get('max_rel_err', float('nan')):8.1e}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
