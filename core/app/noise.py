"""Noise and resolution, measured (paper Fig. 8 and the text after it; issue 11 item 5).

The zero surfaces are claimed to be robust homology generators: stable under noise on the
input surface and under changes of the discretization. For the solid torus (the preset
``solid-torus``: flip around the core) and the trefoil complement (``trefoil``: flip around the
meridian) the tube surface is perturbed (:func:`.presets.noisy_tube_surface`: every vertex moved
along its normal by U(−a, a)·r, a = the noise level, r the tube radius), meshed, solved, and the
zero surface compared with the clean one at the same level and with the clean one at the finest
level of the study by the symmetric Hausdorff distance

    d_H(S, T) = max(max_{p ∈ S} dist(p, T), max_{q ∈ T} dist(q, S)),

evaluated on dense point samples of both surfaces (:func:`surface_samples`: every triangle's
vertices, edge midpoints and 1-to-4 subdivision points) with ``scipy.spatial.cKDTree`` both ways,
and the mean distance (the average of the two one-sided means). Distances are reported in units
of the tube radius. The round solid torus is symmetric under rotations about its axis (z) and
its lowest twisted eigenvalue is double, so its meridian disk may sit at any angle: its
surfaces are compared after rotating each about z to put its centroid at angle 0
(:func:`align_about_z`; the rows say ``aligned``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..meshing.resolution import Resolution
from ..stages.surfaces.zeroset import TOPOLOGY_KEYS

#: the two inputs of the study: preset name and how its (noisy) domain is built
CASES = ("solid-torus", "trefoil")


def surface_samples(V: np.ndarray, F: np.ndarray, level: int = 2) -> np.ndarray:
    """Points on the triangles (V, F): the barycentric grid of ``level`` subdivisions per edge
    ((level+1)(level+2)/2 points per triangle; vertices and edge points repeat)."""
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    if len(F) == 0:
        return V
    i, j = np.meshgrid(np.arange(level + 1), np.arange(level + 1), indexing="ij")
    keep = i + j <= level
    b = np.stack([i[keep], j[keep], level - i[keep] - j[keep]], 1) / level  # (s, 3)
    return np.einsum("sk,tkd->tsd", b, V[F]).reshape(-1, 3)


def surface_distance(A: tuple[np.ndarray, np.ndarray], B: tuple[np.ndarray, np.ndarray],
                     level: int = 2) -> dict[str, float]:
    """Symmetric Hausdorff and mean distance between two triangle surfaces (module doc)."""
    from scipy.spatial import cKDTree

    pa, pb = surface_samples(*A, level=level), surface_samples(*B, level=level)
    if len(pa) == 0 or len(pb) == 0:
        return {"hausdorff": float("inf"), "mean_distance": float("inf")}
    dab = cKDTree(pb).query(pa)[0]
    dba = cKDTree(pa).query(pb)[0]
    return {"hausdorff": float(max(dab.max(), dba.max())),
            "mean_distance": float(0.5 * (dab.mean() + dba.mean()))}


def align_about_z(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, F) rotated about the z axis so that the centroid of its samples has angle 0."""
    c = surface_samples(V, F).mean(0)
    a = -np.arctan2(c[1], c[0])
    R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(V, float) @ R.T, F


def noisy_domain(case: str, noise: float, level: Resolution | str, seed: int = 1,
                 mesher: str = "gmsh") -> tuple[Any, list[str], float]:
    """The case's domain with its tube surface perturbed by ``noise`` (0: the clean polyhedral
    tube, meshed the same way): (domain, the flip of its class, tube radius)."""
    from ..meshing import domains as dm
    from .presets import load_preset, noisy_solid_tube, noisy_tube_surface, preset_curves

    preset = load_preset(case)
    d = preset.domain
    curves = preset_curves(d)
    r, seg = float(d["tube_radius"]), int(d.get("segments", 12))
    params = Resolution.parse(level)
    name = f"{case}-noise{noise:g}-seed{seed}"
    if d["type"] == "solid-tube":
        dom = noisy_solid_tube(curves, r, seg, noise, seed, resolution=params, name=name,
                               mesher=mesher)
        return dom, ["core-1"], r
    tube = noisy_tube_surface(curves, r, seg, noise, seed)
    from ..meshing.knots import meridians

    box = dm.container_box([tube], d.get("margin", 0.25))
    dom = dm.complement_in_box([tube], box=box, resolution=params, name=name, mesher=mesher,
                               loops=meridians(curves, r, box=box), component_names=["K"])
    return dom, ["K"], r


def noise_rows(cases: Sequence[str] = CASES, noises: Sequence[float] = (0.0, 0.1, 0.25),
               levels: Sequence[str] = ("coarse", "preview"), seed: int = 1,
               mesher: str = "gmsh", on_row: Callable[[dict], None] | None = None
               ) -> list[dict]:
    """One row per case × level × noise: tets, χ, boundary loops, orientable, area (welded), λ0 and
    the Hausdorff / mean distance (in tube radii) of the zero surface to the clean one at the
    same level (``d_clean``) and to the clean one at the finest level (``d_ref``)."""
    from .pipeline import Pipeline

    rows: list[dict] = []
    for case in cases:
        clean: dict[str, tuple] = {}
        for level in levels:
            for noise in sorted(set([0.0, *noises])):
                t0 = time.perf_counter()
                dom, flip, r = noisy_domain(case, noise, level, seed, mesher)
                res = Pipeline(dom).run(flip=flip, k=2)
                S = (np.asarray(res.surface.vertices), np.asarray(res.surface.triangles))
                if case == "solid-torus":
                    S = align_about_z(*S)
                if noise == 0.0:
                    clean[level] = S
                top = res.surface.topology()
                row = {"case": case, "level": level, "noise": float(noise), "seed": seed,
                       "aligned": case == "solid-torus", "mesher": mesher,
                       "tets": int(dom.mesh.n_tets),
                       **{k: top[k] for k in TOPOLOGY_KEYS},
                       "area": float(top["welded_area"]),
                       "lambda0": float(res.eigenvalues[0])}
                dc = surface_distance(S, clean[level])
                row.update(hausdorff_clean=dc["hausdorff"] / r, mean_clean=dc["mean_distance"] / r)
                row["seconds"] = round(time.perf_counter() - t0, 2)
                rows.append(row)
                row["_surface"] = S
        ref = clean[levels[-1]]
        for row in rows:
            if row["case"] == case:
                S = row.pop("_surface")
                dr = surface_distance(S, ref)
                row.update(hausdorff_ref=dr["hausdorff"] / r, mean_ref=dr["mean_distance"] / r)
                if on_row:
                    on_row(row)
    return rows
