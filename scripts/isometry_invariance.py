"""Isometry invariance of complements in the flat 3-torus (paper §10.4, Fig. 11).

An object O (a knotted-free loop of 10 blocks of 2³ grid cubes, with no symmetry) is carved out
of the cubical 3-torus R³/Z³ at two positions that differ by a rotation by 90° about the z-axis
and a translation: an isometry of T³, so the two complements are isometric and have the same
spectrum. The rotation does not preserve the Kuhn triangulation, so the two meshes differ and
so do their discretization errors. The script computes the lowest eigenvalues (trivial bundle,
natural boundary conditions) with P1 and P2 on both and writes a PNG:

* left panel: λ_i against i — P1 position 1 (blue), P1 position 2 (light blue), P2 position 1
  (red), P2 position 2 (orange), with axes, labels and a legend (matplotlib, core/app/plots.py);
* right panel: (λ_i(position 2) − λ_i(position 1)) / λ_i(position 1) for P1 and P2, grey zero
  line (λ_0 = 0 left out).

Run: ``OMP_NUM_THREADS=1 .venv/bin/python scripts/isometry_invariance.py [--n 12] [--k 40]
[--out isometry_invariance.png]`` (about 15 s at the defaults).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from flatbundle.core.app.plots import spectrum_plot
from flatbundle.core.manifolds.platycosms import torus3_minus_cells
from flatbundle.core.stages.spectrum.spectrum import compute_spectrum

LOOP = np.array([(0, 0, 0), (1, 0, 0), (2, 0, 0), (2, 1, 0), (2, 1, 1), (2, 2, 1), (1, 2, 1),
                 (0, 2, 1), (0, 2, 0), (0, 1, 0)])
ROT_Z = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])


def object_cells(block: int, rotate: bool, offset) -> np.ndarray:
    """Grid cubes of the loop of blocks (block³ cubes each), optionally rotated 90° about z."""
    loop = LOOP @ ROT_Z.T if rotate else LOOP
    loop = loop - loop.min(0)
    off = np.stack(np.meshgrid(*[np.arange(block)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return (loop[:, None, :] * block + off[None]).reshape(-1, 3) + np.asarray(offset)


def plot(spec: dict, out: Path) -> Path:
    """Fig. 11: λ_i against i for P1/P2 at both positions, and the relative differences."""
    series = {f"P{o}, position {p}": spec[o, p] for o in (1, 2) for p in (1, 2)}
    pairs = [(f"P{o}, position 1", f"P{o}, position 2") for o in (1, 2)]
    return spectrum_plot(series, out, pairs=pairs,
                         title="T³ minus an object at two isometric positions (trivial bundle)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=12, help="grid cells per axis (even)")
    ap.add_argument("--k", type=int, default=40, help="number of eigenvalues")
    ap.add_argument("--out", type=Path, default=Path("isometry_invariance.png"))
    args = ap.parse_args()
    block = max(1, args.n // 6)
    meshes = [torus3_minus_cells(args.n, object_cells(block, False, (2, 2, 3))),
              torus3_minus_cells(args.n, object_cells(block, True, (5, 4, 1)))]
    spec = {}
    for order in (1, 2):
        for pos, mesh in enumerate(meshes, 1):
            sp = compute_spectrum(mesh, order=order, k=args.k)
            spec[order, pos] = np.sort(sp.eigenvalues)
            print(f"P{order} position {pos}: {sp.dofs} DOFs, {sp.seconds:.2f} s")
    for order in (1, 2):
        d = spec[order, 2] - spec[order, 1]
        rel = np.abs(d[1:]) / spec[order, 1][1:]
        print(f"P{order}: max |Δλ| = {np.abs(d).max():.3e}, max |Δλ|/λ = {rel.max():.2e}, "
              f"mean |Δλ|/λ = {rel.mean():.2e}")
    plot(spec, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
