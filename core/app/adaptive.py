"""``--resolution adaptive``: refine the mesh where the zero surface is (issue 11).

A uniformly finer mesh is the expensive way to resolve a clasp. Here the domain is meshed at a
coarse level (``ADAPTIVE_START``), the class is solved and its zero surface Σ extracted; then the
domain is remeshed by gmsh with a background size field (:func:`.gmsh_bridge.mesh_region`)
given at the vertices of the current mesh by

    h(x) = min(h_cur(x), REFINE · h_cur(x) + GRADING · max(d(x) − h_cur(x), 0)),
    d = min(d_Σ, d_T),

where h_cur is the current mesh's local edge length (mean at the vertex), d_Σ the distance to
Σ (a KD-tree on its vertices and triangle centroids) and d_T the distance to the tubes (to the
core curves minus the tube radius): each round makes the mesh REFINE × finer in a band one
local edge length wide around Σ and the tubes (the tets Σ crosses), grading back to the
current mesh elsewhere (gmsh also keeps the sizes its boundary triangles imply). The class is
solved again. The loop stops when two successive rounds have the
same surface topology (χ, boundary loops, components, orientability) and areas within
``AREA_RTOL`` (relative), or after ``MAX_ROUNDS`` rounds.

Only generated knot / link complements (presets of type ``link-complement`` and curve files)
can be remeshed this way: their tubes and container are rebuilt by the mesher; a mesh file,
a surface file or a glued manifold gets a one-line error. The rounds (tets, sizes, χ, …) are
``Domain.info["adaptive"]`` = {"adaptive_rounds": [...], "adaptive_converged": bool, and
"adaptive_note" when the rounds did not settle}, keys of the JSON reports of ``surface`` and
``run``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..mesh.domain import Domain
from ..stages.zeroset import TOPOLOGY_KEYS
from .pipeline import Pipeline
from .sources import Source, UsageError

#: the first round's uniform level
ADAPTIVE_START = "coarse"
#: at most this many rounds (solves)
MAX_ROUNDS = 4
#: the near-surface size shrinks by this factor per round
REFINE = 0.5
#: growth of the size with the distance from the surface or the tubes (dh/dx)
GRADING = 0.5
#: two successive rounds agree when their areas differ by less than this (relative)
AREA_RTOL = 0.03
#: crossed tets where |∇f| is below this × its median are counted as near a saddle of f
CRITICAL_RATIO = 0.3
#: the surface invariants that must agree between two successive rounds


@dataclass(frozen=True)
class SolvedSource(Source):
    """A source whose pipeline has already solved the requested class (the last round)."""

    solved: Any = None

    def pipeline(self, **kw: Any) -> Pipeline:
        pipe = self.solved
        if kw.get("progress") is not None:
            pipe.progress = kw["progress"]
        if kw.get("cancel") is not None:
            pipe.cancel = kw["cancel"]
        return pipe


def size_field(mesh: Any, surface_points: np.ndarray, curves: list[np.ndarray],
               radius: float, refine: float = REFINE, grading: float = GRADING,
               h_cur: np.ndarray | None = None) -> np.ndarray:
    """h(x) = min(h_cur(x), refine · h_cur(x) + grading · max(d(x) − h_cur(x), 0)) with
    d = min(d_Σ, d_T), at the mesh's vertices (module doc): d_Σ by a KD-tree on
    ``surface_points``, d_T = distance to the core ``curves`` (densely resampled) minus
    ``radius``, clamped at 0. ``h_cur``: the mesh's :func:`local_size` when known."""
    from scipy.spatial import cKDTree

    from ..meshing.knots import curve_length, resample_closed

    P = np.asarray(mesh.points, float)
    h = local_size(mesh) if h_cur is None else h_cur
    d = np.full(len(P), np.inf)
    if len(surface_points):
        d = cKDTree(np.asarray(surface_points, float)).query(P)[0]
    if curves:
        step = 0.25 * float(h.min())
        dense = np.concatenate([resample_closed(c, max(16, int(np.ceil(curve_length(c) / step))))
                                for c in curves])
        d = np.minimum(d, np.maximum(cKDTree(dense).query(P)[0] - float(radius), 0.0))
    return np.minimum(h, refine * h + grading * np.maximum(d - h, 0.0))


def critical_points(mesh: Any, values: np.ndarray, psi: np.ndarray | None,
                    rho: float = CRITICAL_RATIO) -> np.ndarray:
    """Centroids of the tets the zero surface crosses where |∇f| (of the P1 interpolant of the
    vertex values ψ·f, in each tet's trivialization) is below ``rho`` × its median over the
    crossed tets: there two sheets of the surface nearly meet at a saddle of f (the nodal set
    of a class A+B is close to Σ_A ∪ Σ_B, whose crossing curves the discretization resolves
    either way), and the topology is decided by small values of f. Reported per round
    (``critical_tets``) as a diagnostic: refining there too (refine² · h_cur) was tried on the
    Borromean rings' class A+B and did not settle χ in 4 rounds (−6, −13, −9, −4 at 17k →
    306k tets), while it multiplied the tets."""
    T = np.asarray(mesh.tets, np.int64)
    f = np.real(np.asarray(values))[: mesh.n_vertices][T]
    if psi is not None:
        f = f * np.sign(np.real(np.asarray(psi))[:, :4])
    cut = (f.min(1) < 0) & (f.max(1) > 0)
    if not cut.any():
        return np.zeros((0, 3))
    X = mesh.points[T[cut]]
    g = np.linalg.solve(X[:, 1:] - X[:, :1], (f[cut, 1:] - f[cut, :1])[..., None])[..., 0]
    gn = np.linalg.norm(g, axis=1)
    low = gn < rho * np.median(gn)
    return X[low].mean(1)


def local_size(mesh: Any) -> np.ndarray:
    """Mean length of the edges at each vertex of a tet mesh."""
    E = np.asarray(mesh.edges, np.int64)
    ell = np.linalg.norm(mesh.points[E[:, 0]] - mesh.points[E[:, 1]], axis=1)
    n = mesh.n_vertices
    cnt = np.bincount(E.ravel(), minlength=n)
    return np.bincount(E.ravel(), weights=np.repeat(ell, 2), minlength=n) / np.maximum(cnt, 1)


def nearest_vertices(mesh: Any, samples: np.ndarray) -> np.ndarray:
    """The mesh vertex nearest to each of ``samples`` (a KD-tree on the mesh points)."""
    from scipy.spatial import cKDTree

    return cKDTree(mesh.points).query(samples)[1]


def surface_size(mesh: Any, samples: np.ndarray, sizes: np.ndarray | None = None,
                 nearest: np.ndarray | None = None) -> float:
    """The median of ``sizes`` (default :func:`local_size`) at the mesh vertices nearest to
    ``samples`` (the size on the zero surface); ``nearest``: those vertices when known
    (:func:`nearest_vertices`)."""
    idx = nearest_vertices(mesh, samples) if nearest is None else nearest
    return float(np.median((local_size(mesh) if sizes is None else sizes)[idx]))


def surface_samples(surface: Any) -> np.ndarray:
    """The zero surface's vertices and triangle centroids (the points d_Σ is measured to)."""
    V = np.asarray(surface.vertices, float)
    F = np.asarray(surface.triangles, np.int64)
    return np.concatenate([V, V[F].mean(axis=1)]) if len(F) else V


def _remesher(arg: str, mesher: str | None, tube_radius: float | None, domain: str | None,
              margin: float | None) -> tuple[Callable[[str, tuple | None], Source], Any]:
    """``mesh(level, size_field) -> Source`` for a knot / link complement, and its preset."""
    from ..mesh.surface_files import CURVE_SUFFIXES
    from .presets import build_preset_domain, list_presets, load_preset

    path = Path(arg)
    if path.suffix.lower() in CURVE_SUFFIXES and path.exists():
        from .sources import open_curves

        return (lambda level, sf: open_curves(path, level, domain or "box", margin, "gmsh",
                                              tube_radius, size_field=sf)), None
    if arg in [p.name for p in list_presets()]:
        preset = load_preset(arg)
        if preset.domain.get("type") == "link-complement":
            return (lambda level, sf: Source(build_preset_domain(
                preset, resolution=level, size_field=sf), preset)), preset
    raise UsageError(f"--resolution adaptive remeshes generated knot and link complements "
                     f"(link presets, curve files), not {arg!r}: use coarse, preview, default "
                     "or fine")


def _round_row(r: int, src: Source, surf: Any, spec: Any, eigen: int, h_near: float,
               h_far: float, seconds: float, n_crit: int) -> dict:
    top = surf.topology()
    mesh = src.domain.mesh
    return {"round": r, "tets": int(mesh.n_tets), "vertices": int(mesh.n_vertices),
            "h_near": float(h_near), "h_far": float(h_far), "critical_tets": int(n_crit),
            **{k: top[k] for k in TOPOLOGY_KEYS}, "area": float(top["area"]),
            "eigenvalue": float(spec.eigenvalues[eigen]), "seconds": round(seconds, 3)}


def stable(a: dict, b: dict, area_rtol: float = AREA_RTOL) -> bool:
    """Two rounds (or study rows) agree: same topology, areas within ``area_rtol``."""
    return (all(a[k] == b[k] for k in TOPOLOGY_KEYS)
            and abs(a["area"] - b["area"]) <= area_rtol * max(abs(b["area"]), 1e-300))


def adaptive_source(arg: str, holonomy: list[int] | None = None, flip: list[str] | None = None,
                    order: int | None = None, k: int | None = None, eigen: int | None = None,
                    solver: str = "auto", start: str = ADAPTIVE_START,
                    max_rounds: int = MAX_ROUNDS, area_rtol: float = AREA_RTOL,
                    mesher: str | None = None, tube_radius: float | None = None,
                    domain: str | None = None, margin: float | None = None,
                    progress: Any = None) -> SolvedSource:
    """Mesh, solve, remesh near the zero surface and the tubes, solve again… (module doc);
    returns the last round's source with its solved pipeline, the rounds in
    ``domain.info["adaptive"]`` (module doc)."""
    mesh_at, preset = _remesher(arg, mesher, tube_radius, domain, margin)
    order = int(order or (preset.order if preset else 1))
    eigen = int((preset.eigen_index if preset else 0) if eigen is None else eigen)
    k = max(int(k or (preset.k if preset else 10)), eigen + 1)
    rows: list[dict] = []
    field = None
    h_far = h_near = float("nan")
    converged = False
    for r in range(max(1, int(max_rounds))):
        t0 = time.perf_counter()
        if progress:
            progress(f"adaptive round {r + 1}", r / max_rounds)
        src = mesh_at(start, field)
        pipe = src.pipeline(solver=solver)
        h = pipe.resolve(holonomy, flip)
        spec = pipe.spectrum(h, order, k)
        surf = pipe.surface(h, order, k, eigen)
        samples = surface_samples(surf)
        d = src.domain
        h_cur = near = None  # this mesh's local size and the vertices nearest to Σ
        if r == 0:  # the uniform start: its nominal size and its size on the surface
            h_far = float(d.info.get("gmsh_size", np.nan))
            h_cur, near = local_size(d.mesh), nearest_vertices(d.mesh, samples)
            h_near = surface_size(d.mesh, samples, h_cur, near)
        crit = critical_points(pipe.mesh, spec.eigenvectors[:, eigen], pipe.bundle(h).psi(order))
        rows.append(_round_row(r + 1, src, surf, spec, eigen, h_near, h_far,
                               time.perf_counter() - t0, len(crit)))
        if r and stable(rows[-1], rows[-2], area_rtol):
            converged = True
            break
        if r + 1 == max_rounds:
            break
        sizes = size_field(d.mesh, samples, list(d.curves), float(d.tube_radius),
                           h_cur=h_cur)
        h_near = surface_size(d.mesh, samples, sizes, near)
        field = (d.mesh.points, d.mesh.tets, sizes)
    d = src.domain
    rep: dict[str, Any] = {"adaptive_rounds": rows, "adaptive_converged": converged}
    if not converged and len(rows) > 1:
        chis = ", ".join(str(q["euler_characteristic"]) for q in rows)
        rep["adaptive_note"] = (
            f"the zero surface did not settle in {len(rows)} rounds (χ {chis}): it is near a "
            "singular set (sheets that nearly cross, e.g. a class flipping several components, "
            "whose eigenfunction is close to the product of theirs), so its topology is "
            "decided by small values of f; read χ with care")
    info = {**d.info, "adaptive": rep}
    return SolvedSource(Domain(**{**d.__dict__, "info": info}), src.preset, solved=pipe)


def open_adaptive(args: Any, arg: str, holonomy: list[int] | None,
                  flip: list[str] | None) -> SolvedSource:
    """:func:`adaptive_source` for a CLI command's arguments (``holonomy``/``flip`` parsed)."""
    if getattr(args, "phases", None) is not None or getattr(args, "roots", None) is not None:
        raise UsageError("--resolution adaptive refines near the zero surface of a real class "
                         "(--flip / --holonomy), not of a --phases / --roots character")
    return adaptive_source(arg, holonomy, flip, getattr(args, "order", None),
                           getattr(args, "k", None), getattr(args, "eigen", None),
                           solver=getattr(args, "solver", "auto"), mesher=args.mesher,
                           tube_radius=args.tube_radius, domain=args.domain,
                           margin=args.margin)
