"""Per-stage seconds and peak memory of the whole pipeline (issue 2 benchmark).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_pipeline.py [--cases ring50k,...]
        [--solver auto] [--trefoil-edge 0.0155]

Columns (seconds, wall): ``mesh`` makes the mesh (ring: built and validated; trefoil: the
mesh cache read and checked); ``load`` reads it back from an .npz without a checksum (full
validation, :meth:`TetMesh.from_arrays`), ``trusted`` from one written by :func:`save_mesh`
(checksum, no re-validation), ``np.load`` the plain array read (the floor of a load);
``eigensolve`` is the spectrum minus its factorization, with ``solves`` the number of
solves with the factor.

Cases: structured boxes minus a square solid torus (deterministic, H_1 = Z) of ~50k, ~200k and
~1M tets with P1, ~200k tets with P2, and a fTetWild trefoil complement (~230k tets, cached
after the first run) with P1, k = 10 — the case of the 5 s target. Each case runs in a fresh
child process so that peak memory (ru_maxrss) is its own. Prints a table, and the ratio of the
eigensolve to one factorization of the shifted matrix (target ≤ 3).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

CASES = {
    "ring50k": ("ring", 20, 1),
    "ring200k": ("ring", 32, 1),
    "ring1M": ("ring", 55, 1),
    "ring200k-p2": ("ring", 32, 2),
    "trefoil230k": ("trefoil", 0, 1),
}


def _ring(n: int):
    from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells

    q = n // 4
    return carve_cells(box_mesh(n), n, square_ring_cells(q, n - 1 - q, n // 2))


def _trefoil(edge: float):
    from flatbundle.core.app.presets import build_preset_domain
    from flatbundle.core.meshing.resolution import Resolution

    res = {"edge_length_fac": edge, "optimize": True, "num_opt_iter": 20, "stop_energy": 10.0}
    return build_preset_domain("trefoil", resolution=Resolution.parse(res)).mesh


def _loads(mesh) -> dict:
    import tempfile
    from pathlib import Path

    import numpy as np

    from flatbundle.core.mesh.files import load_mesh, save_mesh

    out = {}
    with tempfile.TemporaryDirectory() as folder:
        plain, trusted = Path(folder) / "plain.npz", Path(folder) / "trusted.npz"
        np.savez(plain, points=mesh.points, tets=mesh.tets)
        save_mesh(mesh, trusted)
        for key, fn in (("np.load", lambda: [np.load(plain)[k] for k in ("points", "tets")]),
                        ("load", lambda: load_mesh(plain)),
                        ("trusted", lambda: load_mesh(trusted))):
            t0 = time.perf_counter()
            fn()
            out[key] = time.perf_counter() - t0
    return out


def run_case(name: str, solver: str, k: int, edge: float) -> dict:
    from flatbundle.core.stages.bundle.bundle import make_bundle, z2_phase
    from flatbundle.core.stages.spectrum.spectrum import compute_spectrum
    from flatbundle.core.stages.surfaces.zeroset import zero_surface
    from flatbundle.core.stages.topology.homology import compute_topology

    kind, n, order = CASES[name]
    t = {}
    t0 = time.perf_counter()
    mesh = _ring(n) if kind == "ring" else _trefoil(edge)
    t["mesh"] = time.perf_counter() - t0
    t.update(_loads(mesh))
    t0 = time.perf_counter()
    topo = compute_topology(mesh)
    t["topology"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    bundle = make_bundle(mesh, z2_phase(topo.z2_cocycles, [1] * topo.n_z2))
    t["bundle"] = time.perf_counter() - t0
    spec = compute_spectrum(mesh, bundle.psi(order), order=order, k=k, solver=solver)
    t.update({key: spec.timings.get(key, float("nan")) for key in ("assembly", "factorization")})
    t["spectrum"] = spec.seconds
    t["eigensolve"] = spec.seconds - t["factorization"]
    t["solves"] = spec.timings.get("n_solves", 0)
    t0 = time.perf_counter()
    surf = zero_surface(mesh, spec.eigenvectors[:, 0], bundle.psi(order), order=order)
    topo_s = surf.topology()
    t["surface"] = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"case": name, "tets": mesh.n_tets, "order": order, "dofs": spec.dofs,
            "solver": spec.solver, "h1": topo.h1_rank, "lambda0": float(spec.eigenvalues[0]),
            "chi": topo_s["euler_characteristic"], "peak_mb": peak, **t}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--solver", default="auto")
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--trefoil-edge", type=float, default=0.0159,
                    help="fTetWild relative edge length of the trefoil case (~230k tets)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(run_case(args.child, args.solver, args.k, args.trefoil_edge)))
        return
    cols = ["case", "tets", "order", "dofs", "mesh", "np.load", "load", "trusted", "topology",
            "bundle", "assembly", "factorization", "eigensolve", "solves", "spectrum", "surface",
            "peak_mb", "ratio"]
    print(" | ".join(cols))
    for name in args.cases.split(","):
        proc = subprocess.run([sys.executable, __file__, "--child", name, "--solver",
                               args.solver, "--k", str(args.k), "--trefoil-edge",
                               str(args.trefoil_edge)], capture_output=True, text=True)
        if proc.returncode:
            print(f"{name} | failed: {proc.stderr.strip().splitlines()[-1:]}")
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        r["ratio"] = r["eigensolve"] / r["factorization"] if r["factorization"] else float("nan")
        print(" | ".join(f"{r[c]:.2f}" if isinstance(r[c], float) else str(r[c]) for c in cols),
              f"| solver {r['solver']}, lambda0 {r['lambda0']:.5g}, surface chi {r['chi']}",
              flush=True)


if __name__ == "__main__":
    main()
