"""A zero surface in the Seifert–Weber space, drawn in the Poincaré ball model (paper Fig. 12).

The Seifert–Weber space has H^1(M; Z2) = 0 (H_1 = (Z5)³): only the trivial real line bundle.
The script takes the first non-constant eigenfunction of its Laplacian (P1 or P2), extracts the
zero surface in the fundamental dodecahedron (Klein model), maps it to the Poincaré ball with
x ↦ x / (1 + sqrt(1 - |x|²)), and writes it as OBJ (ball coordinates) and as a PNG rendered by a
small numpy point-splatting rasterizer (z-buffer, Lambert shading; dodecahedron edges, now
circular arcs, in black; the ideal sphere's outline in grey).

Run: ``OMP_NUM_THREADS=1 .venv/bin/python scripts/seifert_weber_view.py [--m 4] [--order 1]
[--eigen 1] [--out sw]`` → ``sw.obj``, ``sw.png``. ``--carved --m 8``: paper Fig. 12 proper, the
spanning surface of the unknotted solid torus carved out of the space (grey; cut along its
smooth surface by :func:`flatbundle.core.manifolds.levelset.carve_levelset`), whose complement
has H_1 = Z ⊕ (Z5)³ and one nontrivial real line bundle. Shading: interpolated vertex normals.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from flatbundle.core.app.plots import write_png
from flatbundle.core.manifolds.catalog import glued_manifold
from flatbundle.core.manifolds.dodecahedral import (
    _dodecahedron,
    dodecahedron_inradius,
    klein_to_poincare,
)
from flatbundle.core.mesh.trisurf import vertex_normals
from flatbundle.core.stages.spectrum.spectrum import compute_spectrum
from flatbundle.core.stages.surfaces.zeroset import zero_surface


def view_rotation() -> np.ndarray:
    a, b = np.radians(25.0), np.radians(-35.0)
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    return rx @ ry


def _splat(V: np.ndarray, F: np.ndarray, rgb, R: np.ndarray, size: int
           ) -> tuple[np.ndarray, np.ndarray]:
    """Sample points (closer than a pixel) and smooth-shaded colours of the triangles: the
    area-weighted vertex normals interpolated at each sample (Phong normals), two-sided
    Lambert light plus a soft highlight."""
    Vr = V @ R.T
    tri = Vr[F]  # (f,3,3)
    vn = vertex_normals(Vr, F)  # area-weighted
    vn /= np.linalg.norm(vn, axis=1, keepdims=True) + 1e-300
    light = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    edge_px = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max() * 0.48 * size
    k = int(min(60, np.ceil(1.5 * edge_px) + 1))  # samples closer than a pixel
    a, b = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = a + b <= k
    w = np.stack([a[keep], b[keep]], 1) / k
    bary = np.column_stack([1 - w.sum(1), w])  # (s,3)
    pts = np.einsum("sk,fkd->fsd", bary, tri).reshape(-1, 3)
    nrm = np.einsum("sk,fkd->fsd", bary, vn[F]).reshape(-1, 3)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True) + 1e-300
    lam = np.abs(nrm @ light)  # two-sided
    half = (light + np.array([0.0, 0.0, 1.0])) / np.linalg.norm(light + [0.0, 0.0, 1.0])
    spec = np.abs(nrm @ half) ** 40
    shade = np.clip(0.22 + 0.7 * lam, 0, 1)[:, None] * np.asarray(rgb, float)
    return pts, np.clip(shade + 90 * spec[:, None], 0, 255)


def render(V: np.ndarray, F: np.ndarray, arcs: np.ndarray, size: int = 700,
           extra: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Splat samples of the triangles (red), of ``extra`` (grey: the carved object) and the
    arcs into a z-buffered RGB image."""
    R = view_rotation()
    pts, col = _splat(V, F, (220, 40, 40), R, size)
    if extra is not None:
        p2, c2 = _splat(*extra, (175, 175, 175), R, size)
        pts, col = np.vstack([pts, p2]), np.vstack([col, c2])
    arc = arcs @ R.T
    pts = np.vstack([pts, arc])
    col = np.vstack([col, np.zeros((len(arc), 3))])
    depth = pts[:, 2].copy()
    depth[-len(arc):] += 0.02  # edges drawn slightly in front
    img = np.full((size, size, 3), 255, np.uint8)
    u = ((pts[:, 0] * 0.48 + 0.5) * size).astype(int)
    v = ((0.5 - pts[:, 1] * 0.48) * size).astype(int)
    ok = (u >= 0) & (u < size) & (v >= 0) & (v < size)
    order = np.argsort(depth[ok])  # far first, near last: the last write wins
    img[v[ok][order], u[ok][order]] = col[ok][order].astype(np.uint8)
    t = np.linspace(0, 2 * np.pi, 4000)
    cu = ((0.48 * np.cos(t) + 0.5) * size).astype(int)
    cv = ((0.5 - 0.48 * np.sin(t)) * size).astype(int)
    img[np.clip(cv, 0, size - 1), np.clip(cu, 0, size - 1)] = 150
    return img


def dodecahedron_arcs() -> np.ndarray:
    """Points on the dodecahedron's 30 edges, Klein straight segments mapped to the ball."""
    verts, _, faces = _dodecahedron()
    verts = verts * dodecahedron_inradius("hyperbolic")
    e = np.stack([faces, np.roll(faces, -1, 1)], -1).reshape(-1, 2)
    e = np.unique(np.sort(e, 1), axis=0)
    t = np.linspace(0, 1, 400)[None, :, None]
    seg = verts[e[:, 0]][:, None] + t * (verts[e[:, 1]] - verts[e[:, 0]])[:, None]
    return klein_to_poincare(seg.reshape(-1, 3))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--m", type=int, default=None,
                    help="edgewise subdivision of the 60 cones (default 4; 6 with --carved)")
    ap.add_argument("--order", type=int, default=1, choices=(1, 2))
    ap.add_argument("--eigen", type=int, default=1, help="eigenfunction index (0 is constant)")
    ap.add_argument("--out", type=Path, default=Path("seifert_weber"))
    ap.add_argument("--carved", action="store_true",
                    help="Fig. 12: the preset seifert-weber-unknot (an unknotted solid torus "
                         "carved out; --m is then its cone subdivision) and the spanning surface "
                         "of its one nontrivial bundle (flip around K; --eigen defaults to 0)")
    args = ap.parse_args()
    if args.m is None:
        args.m = 6 if args.carved else 4
    extra = None
    if args.carved:
        from flatbundle.core.app.pipeline import Pipeline
        from flatbundle.core.manifolds.catalog import glued_domain

        dom = glued_domain("seifert-weber-unknot", args.m)
        res = Pipeline(dom).run(flip=["K"], order=args.order, k=2, eigen=0)
        print("eigenvalues (flip around K):", np.round(res.eigenvalues, 4))
        zs = res.surface
        extra = (klein_to_poincare(dom.surfaces[0][0]), dom.surfaces[0][1])
    else:
        mesh = glued_manifold("seifert-weber", args.m)
        sp = compute_spectrum(mesh, order=args.order, k=args.eigen + 4)
        print("eigenvalues:", np.round(sp.eigenvalues, 4))
        zs = zero_surface(mesh, sp.eigenvectors[:, args.eigen], None, order=args.order)
    topo = zs.topology()
    print({k: topo[k] for k in ("euler_characteristic", "components", "boundary_loops",
                                "orientable", "area")})
    V = klein_to_poincare(zs.vertices)
    F = zs.triangles
    obj = args.out.with_suffix(".obj")
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in V]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    obj.write_text("\n".join(lines) + "\n")
    png = args.out.with_suffix(".png")
    write_png(png, render(V, F, dodecahedron_arcs(), extra=extra))
    print(f"wrote {obj} and {png}")


if __name__ == "__main__":
    main()
