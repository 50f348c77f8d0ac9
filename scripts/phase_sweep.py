"""From the trivial to the twisted bundle: λ0(θ) and the nodal set along a family of U(1) phases.

    .venv/bin/python scripts/phase_sweep.py [--out demo_out] [--steps 21] [--knot trefoil]
                                            [--resolution preview] [--order 2]

Writes two PNGs (needs matplotlib, a dev extra) and prints one JSON line per family:

* ``torus3_sweep.png``: the flat 3-torus of side L = 1 with holonomy e^{2πiθ} around x, θ from 0
  to 1: the FEM λ0(θ) against the closed form 4π² min(θ, 1-θ)²/L² (the ground state
  e^{2πi(m+θ)x} with the nearest integer m; for 0 ≤ θ ≤ ½ it is 4π²θ²/L²). No nodal curves.
* ``<knot>_sweep.png``: the knot complement with holonomy e^{2πiθ} around the meridian, θ from 0
  to ½: λ0(θ) and the length of the ground state's nodal curves; at θ = ½ the bundle is real and
  the nodal set is replaced by the spanning surface.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from flatbundle.core.app.pipeline import Pipeline
from flatbundle.core.app.source_spec import open_source
from flatbundle.core.app.sweep import phase_sweep, plot_sweep
from flatbundle.core.manifolds.catalog import glued_domain

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "demo_out"))
    ap.add_argument("--steps", type=int, default=21)
    ap.add_argument("--knot", default="trefoil")
    ap.add_argument("--resolution", default="preview")
    ap.add_argument("--order", type=int, default=2)
    ap.add_argument("--torus-cells", type=int, default=8)
    args = ap.parse_args()
    out = Path(args.out)

    torus = Pipeline(glued_domain("torus3", args.torus_cells))
    res = phase_sweep(torus, 0.0, 1.0, args.steps, order=args.order, k=4)
    th = np.linspace(0, 1, 401)
    exact = 4 * np.pi**2 * np.minimum(th, 1 - th) ** 2
    th_s = np.asarray(res["phases"])
    want = 4 * np.pi**2 * np.minimum(th_s, 1 - th_s) ** 2
    ok = want > 0
    rel = np.abs(np.asarray(res["lambda0"])[ok] - want[ok]) / want[ok]
    png = plot_sweep(res, out / "torus3_sweep.png", analytic=(th, exact),
                     title=f"flat 3-torus (L = 1, {torus.mesh.n_tets} tets, P{args.order}): "
                           "λ0(θ) vs 4π² min(θ,1-θ)²")
    print(json.dumps({"family": "torus3", "png": str(png), "tets": torus.mesh.n_tets,
                      "phases": res["phases"], "lambda0": res["lambda0"],
                      "max_rel_error": float(rel.max(initial=0.0)),
                      "nodal_length": res["nodal_length"]}))

    src = open_source(args.knot, args.resolution)
    pipe = src.pipeline()
    steps = max(2, (args.steps + 1) // 2)
    res = phase_sweep(pipe, 0.0, 0.5, steps, order=args.order, k=4)
    png = plot_sweep(res, out / f"{args.knot}_sweep.png",
                     title=f"{args.knot} complement ({pipe.mesh.n_tets} tets, P{args.order}): "
                           "λ0(θ), nodal length of the ground state")
    print(json.dumps({"family": args.knot, "png": str(png), "tets": pipe.mesh.n_tets,
                      "phases": res["phases"], "lambda0": res["lambda0"],
                      "nodal_length": res["nodal_length"], "nodal_arcs": res["nodal_arcs"],
                      "nodal_loops": res["nodal_loops"], "section": res["section"],
                      "surface_area": res["surface_area"]}))


if __name__ == "__main__":
    main()
