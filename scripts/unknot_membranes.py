"""An off-centre unknot bends its membrane in a box but not in the flat 3-torus (paper Fig. 10
left and middle).

The same smooth solid torus (core circle of radius R = 0.25 in the plane z = z0 = 0.8, about
(1/2, 1/2, z0), tube radius r = 0.09; :func:`.levelset.carve_levelset` on the n³ Kuhn grid) is
carved out of the unit box and out of T³ = R³/Z³. The first eigenfunction of the class that
flips around the knot only (holonomy −1 around the meridian K, +1 around the torus cycles) has a
zero surface spanning the unknot: in T³ it is the flat disc z = z0 (the reflection z ↦ 2 z0 − z
is an isometry of T³ preserving the tube), in the box (Neumann walls) it bows toward the nearer
lid z = 1 (at n = 16 its centre lies 0.05 above z0, its rim 0.025). Prints the membrane's
topology, its deviation max |z − z0| and its centre's offset; writes ``OUT.png`` (numpy
rasterizer of scripts/torus3_membrane.py, seen nearly from the side: membrane red, the back half
of the tube grey (the front half cut away), the cube's edges black).

Run: ``OMP_NUM_THREADS=1 .venv/bin/python scripts/unknot_membranes.py --where box|torus3
[--n 20] [--out unknot_box]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torus3_membrane as tm  # noqa: E402

from flatbundle.core.app.pipeline import Pipeline  # noqa: E402
from flatbundle.core.app.plots import write_png  # noqa: E402
from flatbundle.core.manifolds.catalog import _axis_loops  # noqa: E402
from flatbundle.core.manifolds.levelset import carve_levelset, tube_distance  # noqa: E402
from flatbundle.core.manifolds.platycosms import platycosm  # noqa: E402
from flatbundle.core.mesh.domain import Domain  # noqa: E402
from flatbundle.core.mesh.structured import box_mesh  # noqa: E402
from flatbundle.core.stages.surfaces.zeroset import TOPOLOGY_KEYS  # noqa: E402

R, r, Z0 = 0.25, 0.09, 0.8
ELEV, AZIM = 4.0, -20.0  # nearly from the side: the membrane's bend is its silhouette


def unknot_domain(where: str, n: int) -> Domain:
    """The unit box or T³ minus the smooth unknot tube, with the meridian loop K (and the
    axis loops x, y, z of T³)."""
    phi = 2 * np.pi * np.arange(256) / 256
    core = np.stack([0.5 + R * np.cos(phi), 0.5 + R * np.sin(phi), np.full(256, Z0)], 1)
    base = platycosm("torus3", n) if where == "torus3" else box_mesh(n)
    mesh = carve_levelset(base, tube_distance([core], r), name=f"{where}-unknot-offcentre")
    t = 2 * np.pi * np.arange(64) / 64  # meridian: circle of radius 2r about the core point
    meridian = np.stack([0.5 + R + 2 * r * np.cos(t), np.full(64, 0.5), Z0 + 2 * r * np.sin(t)],
                        1)
    box = (np.zeros(3), np.ones(3))
    loops = ([*_axis_loops(*box), meridian] if where == "torus3" else [meridian])
    names = ["x", "y", "z", "K"] if where == "torus3" else ["K"]
    bf = mesh.boundary_faces
    P = mesh.points[bf]
    wall = ((P < 1e-9).all(1) | (P > 1 - 1e-9).all(1)).any(1)  # all 3 corners on one wall
    tube = bf[~wall]
    used, F = np.unique(tube, return_inverse=True)
    return Domain(mesh=mesh, kind="glued" if where == "torus3" else "box-complement",
                  surfaces=[(mesh.points[used], F.reshape(-1, 3))], curves=[core],
                  tube_radius=r, box=box, loops=loops, component_names=names,
                  expected_volume=1 - 2 * np.pi ** 2 * R * r * r)


def membrane(where: str, n: int, out: Path, size: int = 800) -> dict:
    """Compute the membrane, render ``out`` (PNG) and return the figure's report row."""
    dom = unknot_domain(where, n)
    res = Pipeline(dom).run(flip=["K"], k=2, eigen=0)
    V, F = np.asarray(res.surface.vertices), np.asarray(res.surface.triangles)
    topo = res.surface.topology()
    dev = float(np.abs(V[:, 2] - Z0).max())
    centre = float(V[np.hypot(V[:, 0] - 0.5, V[:, 1] - 0.5) < 0.05, 2].mean() - Z0)
    TV, TF = dom.surfaces[0]
    rot = tm.view_rotation(ELEV, AZIM)
    back = (TV[TF].mean(1) @ rot.T)[:, 2] < (np.array([0.5, 0.5, Z0]) @ rot.T)[2]
    parts = [(V, F, (220, 40, 40)), (TV, TF[back], (175, 175, 175))]  # front half cut away
    write_png(out, tm.render(parts, tm.cube_edges(*dom.box), size=size, elev=ELEV, azim=AZIM))
    return {"class": ["K"], "holonomy": list(res.holonomy), "tets": dom.mesh.n_tets,
            "eigenvalue": float(res.eigenvalues[0]), "deviation": dev,
            "centre_offset": centre,
            **{k: topo[k] for k in (*TOPOLOGY_KEYS, "area")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--where", choices=("box", "torus3"), default="box")
    ap.add_argument("--n", type=int, default=20, help="grid cubes per axis")
    ap.add_argument("--size", type=int, default=800)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out = (args.out or Path(f"unknot_{args.where}")).with_suffix(".png")
    rep = membrane(args.where, args.n, out, args.size)
    print(rep)
    print(f"wrote {out}: max |z - {Z0}| = {rep['deviation']:.4f} ({rep['deviation'] * args.n:.2f}"
          " grid cells)")


if __name__ == "__main__":
    main()
