"""Solves and seconds of the shift-invert eigensolve against one factorization (issue 13 item 3).

    OMP_NUM_THREADS=1 PYTHONPATH=<parent of the flatbundle package> .venv/bin/python \
        benchmarks/bench_eigensolve.py [--k 10 50] [--cases hopf-B trefoil] [--repeat 1]

The pencils are the ~200k-tet link complements of benchmarks/bench_session.py (gmsh, from the
mesh cache after the first run): ``hopf-B`` the Hopf link with the flip around B (the add-on's
"new class" click), ``trefoil`` the trefoil with its default class. Per case: one CHOLMOD
factorization of A − σB, then the block Krylov–Schur (core/stages/spectrum/blockeig.py, one BLAS
thread as in the spectrum stage) with

* ``columns, block 2``: each column of a block solved alone (``cholmod.solve`` on a dense block
  loops over its columns: the solve before this benchmark), start block 2;
* ``spsolve, block p``: the block through ``cholmod.spsolve`` (four columns per pass over L),
  start block p — p = 4 is the factorization's ``block``, what the spectrum stage uses.

Columns: block solves (steps), solved columns, seconds in the solves, eigensolve seconds (CPU
of this process and wall), and their ratio to the factorization's seconds (target ≤ 1.5 at
k = 10). Every variant must give the same eigenvalues (the largest relative difference to the
first variant is printed).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

CASES = {"hopf-B": ("hopf-link", 0.0126, [0, 1]), "trefoil": ("trefoil", 0.0165, None)}
VARIANTS = [("columns", 2), ("spsolve", 4), ("spsolve", 3), ("spsolve", 8)]


def pencil(case: str):
    """(A, B, σ, tets) of one case, through the Pipeline as the add-on builds it."""
    from flatbundle.core.app.pipeline import Pipeline
    from flatbundle.core.app.presets import build_preset_domain
    from flatbundle.core.meshing.resolution import Resolution

    name, edge, hol = CASES[case]
    res = {"edge_length_fac": edge, "optimize": True, "num_opt_iter": 20, "stop_energy": 10.0}
    dom = build_preset_domain(name, resolution=Resolution.parse(res))
    pl = Pipeline(dom)
    h = pl.resolve(hol)
    prob = pl._problem((h, 1), pl.bundle(h), 1)
    return prob.A, prob.B, prob.sigma, dom.mesh.n_tets


def run(A, B, sigma, fact, k: int, mode: str, block: int) -> dict:
    from flatbundle.core.stages.spectrum.blockeig import block_shift_invert
    from flatbundle.core.stages.spectrum.factorizations import single_blas_thread

    t_solve = [0.0]

    def solve(X):
        t = time.perf_counter()
        if mode == "columns":
            out = np.column_stack([fact.solve(X[:, j]) for j in range(X.shape[1])])
        else:
            out = fact.solve(X)
        t_solve[0] += time.perf_counter() - t
        return out

    with single_blas_thread():
        c0, w0 = time.process_time(), time.perf_counter()
        lam, _, st = block_shift_invert(A, B, k, solve, sigma, block=block, seed=20240917,
                                        rtol_cluster=1e-8)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    return {"lam": lam, "steps": st["block_solves"], "columns": st["columns"],
            "solves": t_solve[0], "cpu": cpu, "wall": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, nargs="+", default=[10, 50])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--repeat", type=int, default=1, help="runs per variant (minimum kept)")
    args = ap.parse_args()

    from flatbundle.core.stages.spectrum.factorizations import make_factorization

    print(f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; seconds: CPU (wall)")
    head = (f"{'case':8} {'k':>3} {'variant':16} {'steps':>5} {'cols':>5} {'solves':>7} "
            f"{'eigensolve':>14} {'/ factor':>14} {'max dλ':>8}")
    for case in args.cases:
        A, B, sigma, tets = pencil(case)
        f_cpu = f_wall = np.inf
        for _ in range(2):  # the first factorization of a process also pays for page faults
            c0, w0 = time.process_time(), time.perf_counter()
            fact = make_factorization(A - sigma * B, "cvxopt-cholmod")
            f_cpu = min(f_cpu, time.process_time() - c0)
            f_wall = min(f_wall, time.perf_counter() - w0)
        print(f"\n{case}: {tets} tets, {A.shape[0]} DOFs; factorization {f_cpu:.2f} s "
              f"({f_wall:.2f} s wall, the better of two)\n{head}\n" + "-" * len(head))
        for k in args.k:
            ref = None
            for mode, block in VARIANTS:
                runs = [run(A, B, sigma, fact, k, mode, block) for _ in range(args.repeat)]
                r = min(runs, key=lambda x: x["cpu"])
                if ref is None:
                    ref = r["lam"]
                m = min(ref.size, r["lam"].size)
                dl = float(np.max(np.abs(r["lam"][:m] - ref[:m]) / np.abs(ref[:m]).max()))
                print(f"{case:8} {k:3d} {f'{mode}, block {block}':16} {r['steps']:5d} "
                      f"{r['columns']:5d} {r['solves']:7.2f} {r['cpu']:7.2f} ({r['wall']:5.2f}) "
                      f"{r['cpu'] / f_cpu:7.2f} ({r['wall'] / f_wall:4.2f}) {dl:8.1e}")


if __name__ == "__main__":
    main()
