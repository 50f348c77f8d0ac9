"""Load + validate and bundle ψ against their floors (issue 13), on structured rings.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_load_bundle.py [--sizes 20,32,55]

Per ring (box minus a square solid torus, H_1 = Z; 20 → ~50k, 32 → ~200k, 55 → ~1M tets):

* ``np.load``: reading the arrays of the .npz (the floor of a load);
* ``load trusted``: :func:`load_mesh` of an .npz written by :func:`save_mesh` (checksum of a
  validated mesh: no re-validation);
* ``load + validate``: the same arrays without the checksum (full :meth:`TetMesh.from_arrays`);
* ``bundle first``: :func:`make_bundle` of the twisted class on a fresh mesh (builds the
  vertex-star forest, :mod:`core.stages.bundle.stars`); ``bundle next``: another class, forest
  reused.

Seconds are process CPU seconds (time.process_time), which a busy machine inflates less than
wall time; each figure is the minimum of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _cpu(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def run(n: int, repeat: int, folder: Path) -> dict:
    from flatbundle.core.mesh.files import load_mesh, save_mesh
    from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells
    from flatbundle.core.stages.bundle.bundle import make_bundle, u1_phase, z2_phase
    from flatbundle.core.stages.topology.homology import compute_topology

    q = n // 4
    mesh = carve_cells(box_mesh(n), n, square_ring_cells(q, n - 1 - q, n // 2))
    trusted = save_mesh(mesh, folder / f"ring{n}.npz")
    plain = folder / f"ring{n}-plain.npz"
    np.savez_compressed(plain, points=mesh.points, tets=mesh.tets)
    topo = compute_topology(mesh)
    z2 = z2_phase(topo.z2_cocycles, [1] * topo.n_z2)
    u1 = u1_phase(topo.integer_cocycles, [0.3] * topo.integer_cocycles.shape[0])

    def first():
        m = load_mesh(trusted)  # a fresh mesh: nothing cached
        t = time.process_time()
        make_bundle(m, z2)
        return time.process_time() - t

    def np_load():
        with np.load(trusted) as z:
            z["points"], z["tets"]

    row = {"tets": mesh.n_tets,
           "np.load": _cpu(np_load, repeat),
           "load trusted": _cpu(lambda: load_mesh(trusted), repeat),
           "load + validate": _cpu(lambda: load_mesh(plain), repeat),
           "bundle first": min(first() for _ in range(repeat))}
    make_bundle(mesh, z2)
    row["bundle next"] = _cpu(lambda: make_bundle(mesh, u1), repeat)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="20,32")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    keys = ("np.load", "load trusted", "load + validate", "bundle first", "bundle next")
    print(f"{'tets':>9} " + " ".join(f"{k:>16}" for k in keys) + "   [CPU s]")
    with tempfile.TemporaryDirectory() as d:
        for n in (int(s) for s in args.sizes.split(",")):
            r = run(n, args.repeat, Path(d))
            print(f"{r['tets']:>9} " + " ".join(f"{r[k]:>16.3f}" for k in keys), flush=True)


if __name__ == "__main__":
    main()
