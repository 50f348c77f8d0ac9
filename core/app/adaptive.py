"""``--resolution adaptive``: refine the mesh where the zero surface is (issue 11).

A uniformly finer mesh is the expensive way to resolve a clasp. Here the domain is meshed at a
coarse level (``ADAPTIVE_START``), the class is solved and its zero surface Σ extracted; then the
domain is remeshed by gmsh with a background size field (:func:`..meshing.gmsh_bridge.mesh_region`)
given at the vertices of the current mesh by

    h(x) = min(h_cur(x), REFINE · h_cur(x) + GRADING · max(d(x) − h_cur(x), 0)),
    d = min(d_Σ, d_T),

where h_cur is the current mesh's local edge length (mean at the vertex), d_Σ the distance to
Σ (a KD-tree on its vertices and triangle centroids) and d_T the distance to the tubes (to the
core curves minus the tube radius; a surface file has no tubes: d = d_Σ): each round makes the
mesh REFINE × finer in a band one local edge length wide around Σ and the tubes (the tets Σ
crosses), grading back to the current mesh elsewhere (gmsh also keeps the sizes its boundary
triangles imply). The class is solved again. The loop stops when two successive rounds have
the same surface topology (χ, boundary loops, components, orientability) and areas (the zero
set's, ``welded_area``) within ``AREA_RTOL`` (relative), or after ``MAX_ROUNDS`` rounds.

What can be remeshed: generated knot / link complements (presets of type ``link-complement``
and curve files), whose tubes (rebuilt with as many points per ring as the field's finest size
asks) and container are rebuilt by gmsh, and surface files (``.obj .stl .ply .off``: the solid
a clean surface bounds, or its complement in a box or a ball), by gmsh's fast path only (no
fTetWild fallback; ``--mesher tetwild`` is an error). A surface file is checked and, when much
finer than the start level, remeshed once (first round, :func:`..meshing.user_surfaces
.maybe_remesh`); every later round meshes that same surface, subdivided at the start level as
in the first round, so the rounds differ only by the size field — near ∂M the mesh cannot be
finer than those boundary triangles. Its classes are named by the topology's own loops of one
mesh, which are not the next mesh's: later rounds name them by the first round's loops (as
polylines through tet and face barycentres), so ``--flip "loop 2"`` is one class in every
round. A size-field mesh is cached under a key that holds the field (never the uniform
level's). A mesh file or a glued manifold gets a one-line error. The rounds (tets; sizes: h_far the
start level's, h_near the one asked for on Σ, h_sigma the one met, :func:`sigma_size`; χ, …)
are ``Domain.info["adaptive"]`` = {"adaptive_rounds": [...], "adaptive_converged": bool, and
"adaptive_note" when the rounds did not settle}, keys of the JSON reports of ``surface`` and
``run``.

Adaptive refinement is a strategy, not a resolution: it meshes a source round after round from a
base :class:`Resolution` (``ADAPTIVE_START``), chosen at the edge (:class:`.meshplan.MeshPlan`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..mesh.domain import Domain
from ..mesh.tetmesh import MeshError
from ..meshing.resolution import Resolution
from ..stages.surfaces.zeroset import TOPOLOGY_KEYS
from .meshplan import ADAPTIVE_START
from .pipeline import Pipeline, check_crossings
from .query import Query
from .sources import Source, UsageError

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
        if kw.get("crossings") is not None:
            pipe.crossings = check_crossings(kw["crossings"])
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
              margin: float | None, surface: tuple | None = None
              ) -> tuple[Callable[[Resolution, tuple | None], Source], Any]:
    """``mesh(resolution, size_field) -> Source`` for a knot / link complement, a surface file or
    the ``surface`` (V, F) named ``arg``, and the preset (or None)."""
    from ..mesh.surface_files import CURVE_SUFFIXES, SURFACE_SUFFIXES, read_surface_file
    from .presets import build_preset_domain, list_presets, load_preset

    path = Path(arg)
    if mesher == "tetwild":
        raise UsageError("--resolution adaptive remeshes with gmsh's background size field: "
                         "use --mesher gmsh or auto, not tetwild")
    if surface is not None:
        return _surface_remesher(*surface, arg, domain or "solid", margin), None
    if path.suffix.lower() in SURFACE_SUFFIXES:
        if not path.exists():
            raise MeshError(f"surface file not found: {arg}")
        if tube_radius is not None:
            raise UsageError(f"--tube-radius applies to curve files ({', '.join(CURVE_SUFFIXES)}"
                             f"), not to {arg!r}")
        return _surface_remesher(*read_surface_file(path), path.stem, domain or "solid",
                                 margin), None
    if path.suffix.lower() in CURVE_SUFFIXES and path.exists():
        from .sources import open_curves

        return (lambda level, sf: open_curves(path, level, domain or "box", margin, "gmsh",
                                              tube_radius, size_field=sf)), None
    if arg in [p.name for p in list_presets()]:
        if domain is not None or margin is not None:
            raise UsageError("--domain and --margin apply to surface and curve files, not to "
                             f"the preset {arg!r}")
        preset = load_preset(arg)
        if preset.domain.get("type") == "link-complement":
            return (lambda level, sf: Source(build_preset_domain(
                preset, resolution=level, size_field=sf), preset)), preset
    other = ("use coarse, preview, default or fine" if not path.suffix
             else "a mesh file is meshed already: give no --resolution")
    raise UsageError(f"--resolution adaptive remeshes link presets, curve files "
                     f"({' '.join(CURVE_SUFFIXES)}) and surface files "
                     f"({' '.join(SURFACE_SUFFIXES)}), not {arg!r}: {other}")


#: the first round's notes on the input surface, copied into the later rounds' info
SURFACE_NOTES = ("flat_triangles_flipped", "remesh_reason", "surface_remeshed",
                 "remesh_skipped", "input_triangles", "remeshed_triangles")


def _surface_remesher(V: np.ndarray, F: np.ndarray, name: str, which: str,
                      margin: float | None) -> Callable[[Resolution, tuple | None], Source]:
    """``mesh(resolution, size_field)`` for a surface (V, F) (the solid it bounds or its complement
    in a box or a ball), by gmsh only (no fTetWild fallback: a failure is the user's error).
    The first call checks the surface and remeshes it when it is much finer than the level
    (:func:`..meshing.user_surfaces.maybe_remesh`); every later call meshes that same surface
    (``domain.surfaces[0]``), so that the rounds differ only by the size field."""
    from ..meshing import DOMAINS
    from ..meshing.user_surfaces import surface_domain

    if which not in DOMAINS:
        raise UsageError(f"unknown --domain {which!r}: choose one of {', '.join(DOMAINS)}")
    kw = dict(name=name, margin=0.25 if margin is None else margin, mesher="gmsh")
    first: dict = {}

    def mesh(level: Resolution, sf: tuple | None) -> Source:
        if not first:
            d = _gmsh_only(lambda: surface_domain(V, F, which, resolution=level,
                                                  size_field=sf, **kw))
            first.update(surface=d.surfaces[0], remeshed=bool(d.info.get("surface_remeshed")),
                         notes={k: d.info[k] for k in SURFACE_NOTES if k in d.info})
            return Source(d)
        d = _gmsh_only(lambda: surface_domain(*first["surface"], which, resolution=level,
                                              size_field=sf, remesh=False,
                                              remeshed=first["remeshed"], **kw))
        d.info.update(first["notes"])
        return Source(d)

    return mesh


def _gmsh_only(make: Callable[[], Domain]) -> Domain:
    """``make()``, with a gmsh failure's message (one line) saying why fTetWild did not take
    over (an adaptive round meshes with gmsh only); other errors (the surface's checks) as
    they are."""
    try:
        return make()
    except MeshError as exc:
        line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if "gmsh" not in line.lower():
            raise
        raise MeshError(f"{line} (--resolution adaptive meshes with gmsh only; a uniform "
                        "--resolution falls back to fTetWild)",
                        detail=getattr(exc, "detail", "")) from exc


def _named_loops(src: Source, pipe: Pipeline) -> tuple[list[np.ndarray], list[str]]:
    """The first round's loops as polylines and their names, for a domain that names none (a
    surface file): the topology's own dual loops of one mesh are not those of the next, so
    the later rounds name their classes by these (:func:`..stages.topology.loops.loop_polyline`,
    through tet and face barycentres: inside the domain, which every round meshes alike)."""
    from ..stages.topology.loops import loop_polyline

    if src.domain.loops or not pipe.basis.n:
        return [], []
    basis = pipe.basis
    return ([loop_polyline(pipe.mesh, lp) for lp in basis.loops], list(basis.loop_names))


def sigma_size(surf: Any, top: dict | None = None) -> float:
    """√(area / triangles) of the zero surface Σ: its triangles are cut from the tets Σ
    crosses, so this is the mesh size on Σ as meshed (``h_near`` is the size asked for)."""
    top = surf.topology() if top is None else top
    n = len(surf.triangles)
    return float(np.sqrt(top["welded_area"] / n)) if n else float("nan")


def _round_row(r: int, src: Source, surf: Any, spec: Any, eigen: int, h_near: float,
               h_far: float, seconds: float, n_crit: int) -> dict:
    top = surf.topology()
    mesh = src.domain.mesh
    return {"round": r, "tets": int(mesh.n_tets), "vertices": int(mesh.n_vertices),
            "h_near": float(h_near), "h_far": float(h_far), "h_sigma": sigma_size(surf, top),
            "critical_tets": int(n_crit),
            **{k: top[k] for k in TOPOLOGY_KEYS}, "area": float(top["welded_area"]),
            "eigenvalue": float(spec.eigenvalues[eigen]), "seconds": round(seconds, 3)}


def stable(a: dict, b: dict, area_rtol: float = AREA_RTOL) -> bool:
    """Two rounds (or study rows) agree: same topology, areas within ``area_rtol``."""
    return (all(a[k] == b[k] for k in TOPOLOGY_KEYS)
            and abs(a["area"] - b["area"]) <= area_rtol * max(abs(b["area"]), 1e-300))


def adaptive_source(arg: str, holonomy: list[int] | None = None, flip: list[str] | None = None,
                    order: int | None = None, k: int | None = None, eigen: int | None = None,
                    solver: str = "auto", start: Resolution = ADAPTIVE_START,
                    max_rounds: int = MAX_ROUNDS, area_rtol: float = AREA_RTOL,
                    mesher: str | None = None, tube_radius: float | None = None,
                    domain: str | None = None, margin: float | None = None,
                    progress: Any = None, crossings: str = "resolve",
                    surface: tuple[np.ndarray, np.ndarray] | None = None) -> SolvedSource:
    """Mesh, solve, remesh near the zero surface and the tubes, solve again… (module doc);
    returns the last round's source with its solved pipeline, the rounds in
    ``domain.info["adaptive"]`` (module doc). ``crossings``: the zero surfaces that are
    compared and refined towards (``Pipeline.crossings``). ``surface``: (V, F) of a surface
    named ``arg`` (the Blender job's mesh object) instead of a file or a preset."""
    mesh_at, preset = _remesher(arg, mesher, tube_radius, domain, margin, surface)
    q = Query(order=order, k=k, eigen=eigen).settle(preset)
    order, k, eigen = q.order, q.k, q.eigen
    rows: list[dict] = []
    field = None
    h_far = h_near = float("nan")
    converged = False
    loops: list[np.ndarray] = []
    names: list[str] = []
    for r in range(max(1, int(max_rounds))):
        t0 = time.perf_counter()
        if progress:
            progress(f"adaptive round {r + 1}", r / max_rounds)
        src = mesh_at(start, field)
        if loops:  # name the classes as in the first round (a surface file's own loops)
            src = Source(Domain(**{**src.domain.__dict__, "loops": loops,
                                   "component_names": names}), src.preset)
        pipe = src.pipeline(solver=solver, crossings=crossings)
        if r == 0:
            loops, names = _named_loops(src, pipe)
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
        sizes = size_field(d.mesh, samples, list(d.curves or []),
                           float(d.tube_radius or 0.0), h_cur=h_cur)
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
            "decided by small values of f; read χ with care"
            + ("; --crossings resolve decides the near-crossings one way" if crossings == "raw"
               else ""))
    info = {**d.info, "adaptive": rep}
    return SolvedSource(Domain(**{**d.__dict__, "info": info}), src.preset, solved=pipe)

