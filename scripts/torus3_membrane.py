"""The flat membrane of an unknot tube in the 3-torus, unrolled over neighbouring cells (Fig. 10).

Runs the preset ``torus3-unknot-smooth`` (or ``torus3-unknot``) with the class flipping around
the knot K only, takes the zero surface of the ground state in the fundamental cube, and repeats
it (and the tube) in the neighbouring cells of R³ (:func:`platycosms.unroll_periodic`; by default
the 3×3 block along x and y, ``--axes xyz`` for the 3×3×3 block). Prints the surface topology,
its flatness (max |z - 1/2| over its vertices, in units of the mean mesh edge) and its mean
curvature (:func:`surface_curvature`: the cotan estimate and the one from the eigenfunction);
writes ``OUT.obj`` (membranes as group ``membrane``, tubes as ``tube``, cell edges as ``l`` lines)
and ``OUT.png`` (numpy point-splatting rasterizer: z-buffer, Lambert shading; membranes red,
tubes grey, smooth-shaded; the fundamental cube's edges black).

Run: ``OMP_NUM_THREADS=1 .venv/bin/python scripts/torus3_membrane.py [--preset
torus3-unknot-smooth] [--resolution coarse] [--flip K] [--axes xy] [--out torus3_membrane]``
(~5 s). ``--flip x`` gives the plane x = const instead, unrolled into parallel planes.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from flatbundle.core.app.pipeline import Pipeline
from flatbundle.core.app.plots import write_png
from flatbundle.core.app.presets import build_preset_domain, load_preset
from flatbundle.core.manifolds.platycosms import unroll_periodic
from flatbundle.core.mesh.trisurf import vertex_normals
from flatbundle.core.meshing.resolution import Resolution
from flatbundle.core.stages.surfaces.curvature import surface_curvature
from flatbundle.core.stages.surfaces.zeroset import TOPOLOGY_KEYS


def cube_edges(lo: np.ndarray, hi: np.ndarray, n: int = 300) -> np.ndarray:
    """Points along the 12 edges of the box [lo, hi]."""
    c = np.array(list(itertools.product((0, 1), repeat=3)), float)
    e = [(i, j) for i in range(8) for j in range(i + 1, 8) if np.abs(c[i] - c[j]).sum() == 1]
    t = np.linspace(0, 1, n)[:, None]
    P = lo + c * (hi - lo)
    return np.concatenate([P[i] + t * (P[j] - P[i]) for i, j in e])


def view_rotation(elev: float = 28.0, azim: float = -35.0) -> np.ndarray:
    a, b = np.radians(elev), np.radians(azim)
    rz = np.array([[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    # look along -y after the azimuth, with z up: screen (x, z), depth y
    return np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]) @ rx @ rz


def render(parts: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]], lines: np.ndarray,
           size: int = 800, elev: float = 28.0, azim: float = -35.0) -> np.ndarray:
    """Splat samples of the triangles of each (V, F, rgb) part and the line points into a
    z-buffered image (larger depth = nearer the viewer; the last write wins), seen from the
    elevation and azimuth (degrees) of :func:`view_rotation`."""
    R = view_rotation(elev, azim)
    light = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    pts_all, col_all = [], []
    allv = np.concatenate([V for V, _, _ in parts] + [lines]) @ R.T
    lo, hi = allv.min(0), allv.max(0)
    scale = 0.92 / max(hi[0] - lo[0], hi[1] - lo[1])
    mid = 0.5 * (lo + hi)
    for V, F, rgb in parts:
        Vr = V @ R.T
        tri = Vr[F]
        vn = vertex_normals(Vr, F)  # area-weighted
        edge_px = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max() * scale * size
        k = int(min(40, np.ceil(1.5 * edge_px) + 1))
        a, b = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = a + b <= k
        w = np.stack([a[keep], b[keep]], 1) / k
        bary = np.column_stack([1 - w.sum(1), w])
        pts_all.append(np.einsum("sk,fkd->fsd", bary, tri).reshape(-1, 3))
        nrm = np.einsum("sk,fkd->fsd", bary, vn[F]).reshape(-1, 3)  # smooth (Phong) normals
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-300
        col_all.append((0.3 + 0.7 * np.abs(nrm @ light))[:, None] * np.array(rgb))
    ln = lines @ R.T
    ln[:, 2] += 1e-3
    pts_all.append(ln)
    col_all.append(np.zeros((len(ln), 3)))
    pts = np.concatenate(pts_all)
    col = np.concatenate(col_all)
    img = np.full((size, size, 3), 255, np.uint8)
    u = (((pts[:, 0] - mid[0]) * scale + 0.5) * size).astype(int)
    v = ((0.5 - (pts[:, 1] - mid[1]) * scale) * size).astype(int)
    ok = (u >= 0) & (u < size) & (v >= 0) & (v < size)
    order = np.argsort(pts[ok, 2])  # far first
    img[v[ok][order], u[ok][order]] = col[ok][order].astype(np.uint8)
    return img


def write_obj(path: Path, membrane: tuple[np.ndarray, np.ndarray],
              tube: tuple[np.ndarray, np.ndarray] | None, box: tuple[np.ndarray, np.ndarray]
              ) -> None:
    out, off = [], 1
    groups = [("membrane", membrane)] + ([("tube", tube)] if tube is not None else [])
    for name, (V, F) in groups:
        out.append(f"g {name}")
        out += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in V]
        out += [f"f {a + off} {b + off} {c + off}" for a, b, c in F]
        off += len(V)
    c = np.array(list(itertools.product((0, 1), repeat=3)), float)
    P = box[0] + c * (box[1] - box[0])
    out.append("g cell")
    out += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in P]
    out += [f"l {i + off} {j + off}" for i in range(8) for j in range(i + 1, 8)
            if np.abs(c[i] - c[j]).sum() == 1]
    path.write_text("\n".join(out) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="torus3-unknot-smooth",
                    choices=("torus3-unknot-smooth", "torus3-unknot"))
    ap.add_argument("--resolution", default="coarse")
    ap.add_argument("--order", type=int, default=1, choices=(1, 2))
    ap.add_argument("--flip", default=None,
                    help="comma-separated loops with holonomy -1 (x, y, z, K; default: the "
                         "preset's, K)")
    ap.add_argument("--axes", default="xy", help="axes to unroll along (subset of xyz)")
    ap.add_argument("--copies", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("torus3_membrane"))
    args = ap.parse_args()
    preset = load_preset(args.preset)
    domain = build_preset_domain(preset, resolution=Resolution.parse(args.resolution))
    pipe = Pipeline(domain)
    names = args.flip.split(",") if args.flip else list(preset.flip)
    res = pipe.run(flip=names, order=args.order, k=2, eigen=0)
    surf = res.surface
    topo = surf.topology()
    V, F = np.asarray(surf.vertices), np.asarray(surf.triangles)
    h_mesh = float(np.mean(np.linalg.norm(
        np.diff(domain.mesh.corners[:, [0, 1, 2, 3, 0]], axis=1), axis=2)))
    dev = float(np.abs(V[:, 2] - 0.5).max())
    curv = surface_curvature(surf)
    print(f"{args.preset} ({args.resolution}): {domain.mesh.n_tets} tets, flip around "
          f"{', '.join(names)} (h = {list(res.holonomy)}), "
          f"eigenvalue {res.eigenvalues[0]:.5f}")
    print({k: topo[k] for k in (*TOPOLOGY_KEYS, "area")})
    print(f"flatness: max |z - 1/2| = {dev:.2e} = {dev / h_mesh:.3f} mean edges; "
          f"mean curvature {curv}")
    axes = [("xyz".index(a)) for a in args.axes]
    box = domain.box
    Vu, Fu = unroll_periodic(V, F, box, copies=args.copies, axes=axes)
    tube = None
    if domain.surfaces:
        tube = unroll_periodic(*domain.surfaces[0], box, copies=args.copies, axes=axes)
    obj = args.out.with_suffix(".obj")
    write_obj(obj, (Vu, Fu), tube, box)
    parts = [(Vu, Fu, (220, 40, 40))] + ([(*tube, (170, 170, 170))] if tube else [])
    png = args.out.with_suffix(".png")
    write_png(png, render(parts, cube_edges(*box)))
    print(f"wrote {obj} and {png} ({len(Fu)} membrane triangles in "
          f"{len(Fu) // max(len(F), 1)} cells)")


if __name__ == "__main__":
    main()
