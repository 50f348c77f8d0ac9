"""P2 eigensolvers at scale: the CHOLMOD factor of the P2 pencil against LOBPCG with AMG and
LOBPCG with the P1 coarse space (issue 13 item 4).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_p2.py [--n 32] [--k 10]
        [--solvers cvxopt-cholmod,lobpcg-p1,lobpcg-amg]

The mesh is bench_pipeline's ring (box of n³ cubes minus a square solid torus; n = 32: 196k
tets, 275k P2 DOFs) with the twisted (±1) bundle. Each solver runs in a fresh child process:
wall and CPU seconds of the spectrum (assembly excluded), the setup (factorization /
preconditioner) share, peak RSS of the child (ru_maxrss: mesh, assembly and solve), the number
of solves (CHOLMOD block columns; LOBPCG iterations), and the largest relative difference of
the k eigenvalues from the first solver's. Prints one row per solver and the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))


def run(n: int, solver: str, k: int) -> dict:
    from bench_pipeline import _ring

    from flatbundle.core.stages.bundle.bundle import make_bundle, z2_phase
    from flatbundle.core.stages.spectrum.spectrum import SpectralProblem
    from flatbundle.core.stages.topology.homology import compute_topology

    mesh = _ring(n)
    topo = compute_topology(mesh)
    bundle = make_bundle(mesh, z2_phase(topo.z2_cocycles, [1] * topo.n_z2))
    prob = SpectralProblem(mesh, bundle.psi(2), order=2, solver=solver)
    c0, t0 = time.process_time(), time.perf_counter()
    spec = prob.lowest(k)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"solver": spec.solver, "tets": mesh.n_tets, "dofs": spec.dofs, "wall": wall,
            "cpu": cpu, "setup": spec.timings["factorization"],
            "solves": spec.timings["n_solves"],
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "eigenvalues": spec.eigenvalues[:k].tolist()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--solvers", default="cvxopt-cholmod,lobpcg-p1,lobpcg-amg")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(run(args.n, args.child, args.k)))
        return
    print(f"load average before: {os.getloadavg()}")
    print("solver | tets | dofs | wall s | cpu s | setup s | solves | peak MB | max rel dλ")
    ref = None
    for solver in args.solvers.split(","):
        proc = subprocess.run([sys.executable, __file__, "--child", solver, "--n", str(args.n),
                               "--k", str(args.k)], capture_output=True, text=True)
        if proc.returncode:
            print(f"{solver} | failed: {proc.stderr.strip().splitlines()[-1:]}")
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        lam = r["eigenvalues"]
        if ref is None:
            ref = lam
        d = max(abs(a - b) / abs(b) for a, b in zip(lam, ref, strict=True))
        print(f"{r['solver']} | {r['tets']} | {r['dofs']} | {r['wall']:.1f} | {r['cpu']:.1f} | "
              f"{r['setup']:.1f} | {r['solves']} | {r['peak_mb']:.0f} | {d:.1e}", flush=True)
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
