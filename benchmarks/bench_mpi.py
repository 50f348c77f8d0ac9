"""The spectrum on PETSc/SLEPc under MPI against the serial CHOLMOD path (issue 15 benchmark).

    bash setup.sh --mpi
    OMP_NUM_THREADS=1 .venv-mpi/bin/python benchmarks/bench_mpi.py [--cases ring200k,...]
        [--ranks 1,2] [--k 10]

Cases: structured boxes minus a square solid torus (H_1 = Z, the twisted bundle) of ~200k and
~1M tets with P1, and ~200k tets with P2 (slepc-iterative: LOBPCG + GAMG, no factor). Every run
is a fresh process (serial: ``.venv-mpi``'s python, solver auto = CHOLMOD; MPI: ``mpirun -n R``
with ``--solver slepc`` / ``slepc-iterative``), so peak memory (ru_maxrss) is its own; MPI runs
report the largest rank's. Printed per run: seconds of assembly + factorization + eigensolve
(the stage the backend replaces; mesh and topology are the same code on every rank), peak MB
per rank, the ratio to the serial path, and the eigenvalues' largest relative difference.

Projection. Per rank (Linux VmRSS/VmHWM, the peak reset before the solve): ``base`` (interpreter
and libraries), the mesh + topology peak P(T) (every rank computes them), what it holds after
them, and the solve's increment ``G(T) + D(T)/r`` over r ranks: G replicated (partition, the
gathered eigenvectors), D distributed (matrices, MUMPS factor); from 1 and 2 ranks at one size
D = 2(s1 − s2), G = s2 − D/2, and growth exponents in T from two sizes. A node of 128 GB with c
ranks holds ``c·(base + max(P, held + G)) + D/N`` for N nodes; the largest T with that ≤ 128 GB
is printed for N = 8 and 64 (c = 1 and 16), and which part limits it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

CASES = {  # name: (box cells per side, order, MPI solver)
    "ring50k": (20, 1, "slepc"),  # a quick check of the script, not in the default list
    "ring200k": (32, 1, "slepc"),
    "ring1M": (55, 1, "slepc"),
    "ring200k-p2": (32, 2, "slepc-iterative"),
}
ROOT = Path(__file__).resolve().parents[1]
NODE_MB = 128 * 1024


def _ring(n: int):
    from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells

    q = n // 4
    return carve_cells(box_mesh(n), n, square_ring_cells(q, n - 1 - q, n // 2))


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _status_mb(key: str) -> float:
    """VmRSS (now) or VmHWM (peak since the last reset) of this process, MB (Linux)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _reset_peak() -> None:
    """Reset VmHWM to the current RSS (Linux ≥ 4.0: ``5 > /proc/self/clear_refs``)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def run_case(name: str, solver: str, k: int) -> dict | None:
    """One run in this process (under mpirun for slepc): rank 0 returns the record."""
    from flatbundle.core.stages.bundle.bundle import make_bundle, z2_phase
    from flatbundle.core.stages.topology.homology import compute_topology

    base = _status_mb("VmRSS")
    n, order, _ = CASES[name]
    mesh = _ring(n)
    topo = compute_topology(mesh)
    psi = make_bundle(mesh, z2_phase(topo.z2_cocycles, [1] * topo.n_z2)).psi(order)
    mesh_peak, held = _status_mb("VmHWM"), _status_mb("VmRSS")
    _reset_peak()
    t0 = time.perf_counter()
    if solver.startswith("slepc"):
        from mpi4py import MPI

        from flatbundle.core.parallel.slepc_solver import SlepcProblem

        MPI.COMM_WORLD.Barrier()
        t0 = time.perf_counter()
        prob = SlepcProblem(mesh, psi, order=order, solver=solver)
        spec = prob.lowest(k)
        MPI.COMM_WORLD.Barrier()
        seconds = time.perf_counter() - t0
        mem = MPI.COMM_WORLD.gather((_maxrss_mb(), base, mesh_peak, held, _status_mb("VmHWM")),
                                    root=0)
        if MPI.COMM_WORLD.Get_rank() != 0:
            return None
        ranks = MPI.COMM_WORLD.Get_size()
        peak, base, mesh_peak, held, solve_peak = (max(col) for col in zip(*mem, strict=True))
    else:
        from flatbundle.core.stages.spectrum.spectrum import compute_spectrum

        spec = compute_spectrum(mesh, psi, order=order, k=k, solver=solver)
        seconds = time.perf_counter() - t0
        ranks, peak, solve_peak = 0, _maxrss_mb(), _status_mb("VmHWM")
    t = spec.timings
    return {"case": name, "tets": mesh.n_tets, "order": order, "dofs": spec.dofs,
            "ranks": ranks, "solver": spec.solver, "seconds": seconds,
            "assembly": t.get("assembly"), "factorization": t.get("factorization"),
            "solves": t.get("solves"), "peak_mb": peak, "base_mb": base,
            "mesh_topology_peak_mb": mesh_peak, "held_mb": held,
            "solve_mb": solve_peak - held,
            "eigenvalues": [float(x) for x in spec.eigenvalues]}


def _launch(name: str, solver: str, ranks: int, k: int) -> dict:
    cmd = [sys.executable, __file__, "--child", name, "--solver", solver, "--k", str(k)]
    if ranks:
        cmd = [shutil.which("mpirun") or "mpirun", "-n", str(ranks), *cmd]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OMPI_ALLOW_RUN_AS_ROOT": "1",
           "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1", "OMPI_MCA_rmaps_base_oversubscribe": "1",
           "OMPI_MCA_mpi_yield_when_idle": "1"}  # waiting ranks yield: shared cores
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    if proc.returncode:
        raise RuntimeError(f"{name} ({solver}, {ranks} ranks) failed: "
                           f"{(proc.stderr.strip().splitlines() or ['?'])[-1]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _fit(records: dict) -> None:
    """The memory model of the module doc from the slepc P1 runs, and the projection."""
    pts: dict = {}
    for (case, ranks), r in records.items():
        if r["order"] == 1 and ranks in (1, 2):
            pts.setdefault(case, {})[ranks] = r
    sizes = []
    for runs in pts.values():
        if 1 in runs and 2 in runs:
            s1, s2 = runs[1]["solve_mb"], runs[2]["solve_mb"]
            D = max(2 * (s1 - s2), 1.0)
            G = max(s2 - D / 2, 1.0)
            r1 = runs[1]
            sizes.append((r1["tets"], r1["held_mb"] - r1["base_mb"] + G, D,
                          r1["mesh_topology_peak_mb"] - r1["base_mb"], r1["base_mb"]))
            print(f"memory per rank at {r1['tets']} tets: base {r1['base_mb']:.0f} MB, mesh + "
                  f"topology peak {r1['mesh_topology_peak_mb']:.0f} MB, held afterwards "
                  f"{r1['held_mb']:.0f} MB; solve: replicated {G:.0f} MB + distributed "
                  f"{D:.0f} MB / ranks", flush=True)
    if not sizes:
        return
    sizes.sort()
    (T0, R0, D0, P0, base), (T1, R1, D1, P1, _) = sizes[0], sizes[-1]
    span = math.log(T1 / T0) if T1 > T0 else 0.0
    a, b, c_ = ((math.log(R1 / R0) / span, math.log(D1 / D0) / span,
                 math.log(P1 / P0) / span) if span else (1.0, 1.0, 1.0))
    print(f"growth with tets: replicated ~ T^{a:.2f}, distributed ~ T^{b:.2f}, mesh + topology "
          f"peak ~ T^{c_:.2f}")
    for nodes in (8, 64):
        for c in (1, 16):
            lo, hi = T0, T0 * 1e6
            for _ in range(200):  # bisection in log T
                T = math.sqrt(lo * hi)
                per_rank = base + max(P0 * (T / T0) ** c_, R0 * (T / T0) ** a)
                need = c * per_rank + D0 * (T / T0) ** b / nodes
                lo, hi = (T, hi) if need <= NODE_MB else (lo, T)
            T = lo
            which = ("mesh + topology on every rank" if P0 * (T / T0) ** c_ > R0 * (T / T0) ** a
                     else "replicated solve data")
            dist = D0 * (T / T0) ** b / nodes / 1024
            print(f"projection: {nodes} nodes x 128 GB, {c} rank(s)/node: ~{T / 1e6:.0f}M tets "
                  f"P1 (per node: {c} x replicated + {dist:.0f} GB distributed; the replicated "
                  f"part is {which})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="ring200k,ring1M,ring200k-p2")
    ap.add_argument("--ranks", default="1,2")
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--solver", default="auto")
    ap.add_argument("--save", default=None,
                    help="append every run's record to this JSON-lines file")
    ap.add_argument("--fit", default=None,
                    help="no runs: print the memory model and projection of saved records")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.fit:
        rows = [json.loads(line) for line in Path(args.fit).read_text().splitlines() if line]
        _fit({(r["case"], r["ranks"]): r for r in rows})
        return
    if args.child:
        rec = run_case(args.child, args.solver, args.k)
        if rec is not None:
            print(json.dumps(rec))
        return
    cols = ["case", "tets", "order", "dofs", "ranks", "seconds", "peak_mb", "time_ratio",
            "mem_ratio", "max_rel_diff"]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores", flush=True)
    print(" | ".join(cols), flush=True)
    records = {}
    for name in args.cases.split(","):
        try:
            ref = _launch(name, "auto", 0, args.k)
        except RuntimeError as exc:
            print(exc, flush=True)
            continue
        runs = [ref]
        for ranks in (int(x) for x in args.ranks.split(",")):
            try:
                runs.append(_launch(name, CASES[name][2], ranks, args.k))
            except RuntimeError as exc:
                print(exc, flush=True)
        for r in runs:
            records[(name, r["ranks"])] = r
            if args.save:
                with open(args.save, "a") as f:
                    f.write(json.dumps(r) + "\n")
            lam, lam0 = r["eigenvalues"], ref["eigenvalues"]
            m = min(len(lam), len(lam0))
            r["max_rel_diff"] = max(abs(x - y) / abs(y) for x, y in zip(lam[:m], lam0[:m],
                                                                         strict=True))
            r["time_ratio"] = r["seconds"] / ref["seconds"]
            r["mem_ratio"] = r["peak_mb"] / ref["peak_mb"]
            print(" | ".join(f"{r[c]:.3g}" if isinstance(r[c], float) else str(r[c])
                             for c in cols),
                  f"| {r['solver']} (assembly {r['assembly']:.2f}, factor "
                  f"{r['factorization']:.2f}, solves {r['solves']:.2f} s)", flush=True)
    _fit(records)


if __name__ == "__main__":
    main()
