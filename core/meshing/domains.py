"""Domains (stage 0): solids, complements in a box or a ball, knot and link complements.

Meshers (``mesher=``): ``gmsh`` (:mod:`.gmsh_bridge`, a boundary-conforming Delaunay mesher) for
the *generated* clean surfaces — knot / link tubes in a box or a ball and solid tubes, the
default there when gmsh loads (``auto``) — and fTetWild (``tetwild``) for arbitrary user surfaces
(the default of :func:`solid_domain`, :func:`complement_in_box`, :func:`complement_in_ball`), and
as the fallback where gmsh is missing (e.g. inside Blender). gmsh keeps the given triangles, so
the box is triangulated at the target size (:func:`.gmsh_bridge.box_surface_grid`), the ball and
user surfaces are midpoint-subdivided (same polyhedron, same volume), and tubes are rebuilt with
rings about ``GMSH_RING_RATIO`` × their circumferential spacing apart and, when thin next to the
level's edge length h, fewer points per ring (:func:`tube_segments`: ring edge ≥
``TUBE_EDGE_RATIO`` × h), one rule for presets, curve files and Blender curves.

fTetWild meshes one triangle surface. fTetWild keeps
the tets whose winding number w.r.t. the input exceeds 1/2, so the complement of closed
surfaces ``S_i`` inside a container ``C`` (box or ball) is meshed from ``C`` (outward) together
with every ``S_i`` reversed (inward): inside ``S_i`` the winding number is 1 − 1 = 0.

The result is validated (:func:`validate_domain_mesh`): a connected 3-manifold with boundary
(``TetMesh.from_arrays``), the expected number of boundary components (container + one per
obstacle component, or the solid's surface components), and the volume within 1 % of
``vol(C) − Σ vol(S_i)`` (or ``vol(S)`` for a solid), using the input surfaces' enclosed volumes.

Meshes are cached by a SHA-256 of the input surface, the mesher and the meshing parameters in
``$FLATBUNDLE_CACHE`` (default ``~/.cache/flatbundle``) / ``meshes`` (:mod:`.cache`). The input
surfaces are built and checked in :mod:`.surfaces`; the result is a :class:`..mesh.domain.Domain`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from functools import partial

import numpy as np

from ..mesh.domain import Domain
from ..mesh.errors import MesherTimeout
from ..mesh.tetmesh import MeshError, TetMesh
from ..progress import warn
from . import knots as kn
from .cache import cache_dir, cached_mesh, mesh_cache_key, replace_failed_entry
from .containers import BALL_SUBDIVISIONS, container_ball, container_box, icosphere_inradius
from .isolated import ENV_LIMIT
from .resolution import (  # noqa: F401  (RESOLUTIONS, gmsh_size: the add-on and benchmarks)
    CALL_KEYS,
    MESH_KEYS,
    RESOLUTIONS,
    UNSET,
    Resolution,
    gmsh_size,
)
from .surfaces import (
    box_surface,
    check_input_surface,
    check_self_intersection,
    sphere_surface,
    surface_components,
)

#: the keyword arguments of the meshing functions that go to the mesher's parameters
PARAM_KEYS = MESH_KEYS + CALL_KEYS

MESHERS = ("auto", "gmsh", "tetwild")
#: gmsh tubes: ring spacing along the curve = this × the circumferential edge 2πr/segments
GMSH_RING_RATIO = 1.5
#: gmsh tubes: the ring edge 2πr/m is kept at least this × the level's edge length h (fewer
#: points per ring for a tube thin next to h, :func:`tube_segments`), so the resolution knob
#: sets the tets along a tube as in the interior: a level means the same for a thin tube (a
#: curve object's bevel) as for a preset's. 0.25 leaves the trefoil family's 12 segments at
#: preview and finer; a 0.2-radius Blender trefoil at preview gets 6 (27k tets, not 77k).
TUBE_EDGE_RATIO = 0.25
#: ... but never fewer than this many points per ring (a hexagonal cross-section)
TUBE_MIN_SEGMENTS = 6
#: gmsh 3D algorithm and optimizer (HXT aborts the process on some trefoil inputs: not used)
GMSH_OPTIONS = {"algorithm": "delaunay", "optimize": "netgen"}
#: gmsh options for a user's clean surface (solid, or obstacle in a box or a ball): gmsh's own
#: optimizer without Netgen's, 4 × faster on the 8k-triangle genus-4 model at preview (Netgen's
#: pass took 5 of 6.6 s) with min dihedral 11.9° and radius ratio ≥ 0.30, still well above
#: fTetWild's 5.1° / 0.03 there (benchmarks/bench_meshing.py --surfaces)
USER_GMSH_OPTIONS = {"algorithm": "delaunay", "optimize": "gmsh"}


def user_gmsh_options(optimize: str | None = None) -> dict:
    """``USER_GMSH_OPTIONS``, with the optimizer ``optimize`` (``gmsh`` or ``netgen``) if
    given (the sliver gate of :mod:`.user_surfaces` asks for Netgen's)."""
    return USER_GMSH_OPTIONS if optimize is None else {**USER_GMSH_OPTIONS, "optimize": optimize}

# ---------------------------------------------------------------------- meshers and the cache
def _tetrahedralize_cached(V, F, params: dict, use_cache: bool, info: dict, validate):
    from .tetwild import tetrahedralize_surface

    key = mesh_cache_key(V, F, params)
    path = cache_dir() / "meshes" / f"{key}.npz"
    info["cache_file"] = str(path)
    kw = {k: v for k, v in params.items() if k in PARAM_KEYS}
    return cached_mesh(path, use_cache, info, "tetwild_seconds",
                        lambda st: tetrahedralize_surface(V, F, stats=st, **kw), validate)


def resolve_mesher(mesher: str | None, generated: bool) -> str:
    """``auto`` (or None): gmsh for generated surfaces when it loads, else fTetWild."""
    mesher = mesher or "auto"
    if mesher not in MESHERS:
        raise MeshError(f"unknown mesher {mesher!r}; use one of {', '.join(MESHERS)}")
    if mesher == "auto":
        from .gmsh_bridge import gmsh_available

        return "gmsh" if generated and gmsh_available() else "tetwild"
    if mesher == "gmsh":
        from .gmsh_bridge import load_gmsh

        load_gmsh()  # raises GmshUnavailable with the reason
    return mesher


def _gmsh_cached(outer, holes, size: float, params: dict, use_cache: bool, info: dict,
                 validate, options: dict = GMSH_OPTIONS, background: tuple | None = None):
    from .gmsh_bridge import GMSH_VERSION, mesh_region

    opts = {**options, "size": round(float(size), 12), "mesher": "gmsh",
            "gmsh": GMSH_VERSION}
    if background is not None:  # a size field (points, tets, sizes): part of the cache key
        pts, tets, h = (np.asarray(a) for a in background)
        opts["background"] = mesh_cache_key(np.column_stack([pts, h]), tets, {})
    V = np.concatenate([np.asarray(a, float) for a, _ in [outer, *holes]])
    F = np.concatenate([np.asarray(b, np.int64) for _, b in [outer, *holes]])
    sizes = np.array([len(a) for a, _ in [outer, *holes]], dtype=np.float64)
    key = mesh_cache_key(np.concatenate([V, sizes[:, None].repeat(3, 1)]), F, opts)
    path = cache_dir() / "meshes" / f"{key}.npz"
    info.update(cache_file=str(path), mesher="gmsh", gmsh_size=float(size), **{
        f"gmsh_{k}": v for k, v in options.items()})
    return cached_mesh(path, use_cache, info, "mesher_seconds", lambda st: mesh_region(
        outer, holes, size, algorithm=options["algorithm"],
        optimize=options["optimize"], threads=1, stats=st, background=background), validate)


def _finish_gmsh(make_shells, n_boundary, expected_volume, params, use_cache, name,
                 options: dict = GMSH_OPTIONS, background=None):
    """Mesh with gmsh (``options``: algorithm and optimizer): ``make_shells(size) -> (outer,
    holes, expected or None)``; remeshed up to ``MESH_RETRIES`` times with 0.8 × the size
    when validation fails. ``background``: a size field for the interior
    (:func:`.gmsh_bridge.mesh_region`)."""
    info: dict = {}
    t0 = time.perf_counter()
    outer, holes, exp = make_shells(None)
    size = gmsh_size(params, np.concatenate([outer[0], *[h[0] for h in holes]]))

    def once(size: float):
        outer, holes, exp = make_shells(size)
        expected = expected_volume if exp is None else exp
        validate = partial(validate_domain_mesh, n_boundary=n_boundary,
                           expected_volume=expected, name=name)
        return _gmsh_cached(outer, holes, size, params, use_cache, info, validate, options,
                            background), expected

    mesh, expected = _with_retries(once, size, lambda s: 0.8 * s, "smaller gmsh sizes", info)
    replace_failed_entry(mesh.points, mesh.tets, info, use_cache)
    info["total_seconds"] = time.perf_counter() - t0
    return mesh, info, expected


def _with_retries(once, state, smaller, what: str, info: dict):
    """``once(state)`` (mesh + validate), retried up to ``MESH_RETRIES`` times with
    ``smaller(state)`` when validation raises :class:`MeshError`; the reasons go into
    ``info["retries"]``. A mesher stopped at its time limit (:class:`MesherTimeout`) is not
    retried (finer would take longer): the caller tries the next mesher."""
    first = None
    for attempt in range(MESH_RETRIES + 1):
        try:
            result = once(state)
        except MesherTimeout:
            raise
        except MeshError as exc:
            if attempt == MESH_RETRIES:
                raise MeshError(f"{exc} (after {attempt} remeshing attempts with {what})",
                                detail=getattr(exc, "detail", "")) from exc
            first = first or info.get("cache_file")
            state = smaller(state)
            info.setdefault("retries", []).append(str(exc).split(":")[0])
        else:
            if first and first != info.get("cache_file"):
                info["replaces"] = first  # the request's entry held a mesh that failed
            return result
    raise AssertionError("unreachable")  # pragma: no cover


def tube_segments(radius: float, segments: int, size: float | None) -> int:
    """Points per ring of a gmsh tube at target edge length ``size``: ``segments`` (the
    preset's or the caller's), fewer when that would make the ring edge 2πr/m shorter than
    ``TUBE_EDGE_RATIO`` × ``size``, but not fewer than ``TUBE_MIN_SEGMENTS``:
    m = clamp(⌊2πr / (TUBE_EDGE_RATIO·size)⌋, TUBE_MIN_SEGMENTS, segments)."""
    if size is None:
        return int(segments)
    fit = int(np.floor(2 * np.pi * radius / (TUBE_EDGE_RATIO * size)))
    return int(min(segments, max(TUBE_MIN_SEGMENTS, fit)))


def gmsh_tube(curve: np.ndarray, radius: float, segments: int, size: float | None,
              finest: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """A tube for gmsh: m = :func:`tube_segments` points per ring (for ``size``, or the
    ``finest`` size of an adaptive size field when smaller), the curve resampled with rings
    ``GMSH_RING_RATIO`` × 2πr/m apart (but not farther than ``size``)."""
    if size is None:
        return kn.tube_surface(curve, radius, segments)
    m = tube_segments(radius, segments, min(size, finest))
    edge = 2 * np.pi * radius / m
    ring = min(GMSH_RING_RATIO * edge, max(size, edge))
    n = max(3 * m // 2, int(np.ceil(kn.curve_length(curve) / ring)))
    return kn.tube_surface(kn.resample_closed(curve, n), radius, m)


# ---------------------------------------------------------------------- validation
def validate_domain_mesh(points: np.ndarray, tets: np.ndarray, n_boundary: int,
                         expected_volume: float, rtol: float = 0.01,
                         name: str = "", trusted: bool = False) -> TetMesh:
    """Build the :class:`TetMesh` and check: a connected 3-manifold, ``n_boundary`` boundary
    components, and volume within ``rtol`` of ``expected_volume``. ``trusted``: the arrays are
    those of a mesh that passed :meth:`TetMesh.from_arrays` (a cache entry whose checksum
    matches), so only the domain's checks run."""
    if trusted:
        mesh = TetMesh(points=points, tets=tets, name=name, validated=True)
    else:
        mesh = TetMesh.from_arrays(points, tets, name=name)
    if mesh.n_components != 1:
        raise MeshError(f"the meshed domain has {mesh.n_components} connected pieces, expected "
                        "one: an obstacle may cut the container, or the mesh is too coarse")
    if mesh.n_boundary_components != n_boundary:
        raise MeshError(f"the meshed domain has {mesh.n_boundary_components} boundary "
                        f"components, expected {n_boundary}: the mesh is too coarse for the "
                        "thinnest gap or tube (use a finer resolution)")
    vol = float(mesh.euclidean_volumes.sum())
    err = abs(vol - expected_volume) / abs(expected_volume)
    if err > rtol:
        raise MeshError(f"meshed volume {vol:.6g} differs from the expected {expected_volume:.6g} "
                        f"by {100 * err:.2f} % (> {100 * rtol:g} %): the mesh does not follow the "
                        "input surface; use a finer resolution")
    return mesh


# ---------------------------------------------------------------------- domains
#: fTetWild may pinch a gap thinner than its edge length (two boundary sheets sharing an edge
#: or a vertex, or a tube merged with the wall): such a result is remeshed this many times, each
#: time with edges 0.8 x shorter, before the error reaches the user.
MESH_RETRIES = 2


def _finish(V, F, n_boundary, expected_volume, params, use_cache, name):
    info: dict = {}
    t0 = time.perf_counter()
    def once(params: dict) -> TetMesh:
        validate = partial(validate_domain_mesh, n_boundary=n_boundary,
                           expected_volume=expected_volume, name=name)
        return _tetrahedralize_cached(V, F, params, use_cache, info, validate)

    def shorter(params: dict) -> dict:
        params = dict(params)
        for key in ("edge_length_fac", "edge_length_abs"):
            if params.get(key):
                params[key] = 0.8 * params[key]
        if not params.get("edge_length_fac") and not params.get("edge_length_abs"):
            params["edge_length_fac"] = 0.8 * 0.05
        return params

    mesh = _with_retries(once, dict(params), shorter, "shorter edges", info)
    replace_failed_entry(mesh.points, mesh.tets, info, use_cache)
    info["total_seconds"] = time.perf_counter() - t0
    return mesh, info


def solid_domain(V: np.ndarray, F: np.ndarray, resolution: Resolution = UNSET,
                 use_cache: bool = True, name: str = "solid",
                 loops: Sequence[np.ndarray] = (), component_names: Sequence[str] = (),
                 mesher: str | None = "tetwild", gmsh_optimize: str | None = None,
                 size_field: tuple | None = None, **overrides) -> Domain:
    """The solid bounded by a closed, outward oriented surface (V, F); ``mesher`` ``tetwild``
    (default: any user surface), ``gmsh`` (a clean, connected surface) or ``auto``;
    ``gmsh_optimize`` replaces gmsh's optimizer of ``USER_GMSH_OPTIONS`` (``netgen``);
    ``size_field``: gmsh's background size field (as for :func:`_complement`)."""
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    what = f"the surface of {name!r}"
    vol = check_input_surface(V, F, what)
    if vol < 0:
        F = F[:, [0, 2, 1]]
        vol = -vol
    check_self_intersection(V, F, what)
    nb, _ = surface_components(F, len(V))
    params = resolution.tetwild_params(**overrides)
    mesher = resolve_mesher(mesher, generated=False)
    if mesher == "gmsh":
        if nb != 1:
            raise MeshError(f"gmsh meshes a solid bounded by one connected surface, not {nb}; "
                            "use mesher='tetwild'")
        from .gmsh_bridge import refine_surface

        mesh, info, vol = _finish_gmsh(
            lambda h: ((V, F) if h is None else refine_surface(V, F, h), [], None), nb, vol,
            params, use_cache, name, user_gmsh_options(gmsh_optimize), size_field)
    elif size_field is not None:
        raise MeshError("a size field needs the gmsh mesher (mesher='gmsh')")
    else:
        mesh, info = _finish(V, F, nb, vol, params, use_cache, name)
        info["mesher"] = "tetwild"
    return Domain(mesh=mesh, kind="solid", surfaces=[(V, F)], loops=list(loops),
                  component_names=list(component_names), expected_volume=vol,
                  params=params, info=info)


def _obstacles(surfaces, name: str) -> tuple[np.ndarray, np.ndarray, float, int]:
    """The obstacle surfaces checked (closed, oriented outward, not crossing) and joined.
    Messages name them by the domain's ``name``: "the surface of 'Torus'", or "surface 2 of
    'Torus'" when there are several."""
    Vs, Fs, off, vol, nb = [], [], 0, 0.0, 0
    many = len(surfaces) > 1
    for k, (V, F) in enumerate(surfaces):
        V = np.asarray(V, float)
        F = np.asarray(F, np.int64)
        v = check_input_surface(V, F, f"surface {k + 1} of {name!r}" if many
                                 else f"the surface of {name!r}")
        if v < 0:
            F = F[:, [0, 2, 1]]
        vol += abs(v)
        nb += surface_components(F, len(V))[0]
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
    V, F = np.concatenate(Vs), np.concatenate(Fs)
    check_self_intersection(V, F, f"the surfaces of {name!r}" if many
                            else f"the surface of {name!r}", plural=many)
    return V, F, vol, nb


def _complement(outer, surfaces, kind, resolution, use_cache, name, overrides, mesher="tetwild",
                holes_at=None, size_field=None, gmsh_optimize=None, **extra):
    """``outer`` (V, F); with gmsh, ``holes_at(size)`` (if given) rebuilds the obstacle
    surfaces for a target size (generated tubes), else they are midpoint-refined;
    ``size_field`` (points, tets, sizes): gmsh's background size field (adaptive meshing);
    ``gmsh_optimize``: gmsh's optimizer for a user's surfaces (:func:`user_gmsh_options`)."""
    Vi, Fi, vol_in, nb_in = _obstacles(surfaces, name)
    Vo, Fo = outer
    expected = kn.enclosed_volume(Vo, Fo) - vol_in
    params = resolution.tetwild_params(**overrides)
    auto = (mesher or "auto") == "auto"
    mesher = resolve_mesher(mesher, generated=holes_at is not None)
    timed_out = None
    if mesher == "gmsh":
        try:
            return _complement_gmsh(outer, surfaces, kind, Vi, Fi, nb_in, expected, params,
                                    use_cache, name, holes_at, size_field, gmsh_optimize,
                                    extra)
        except MesherTimeout as exc:
            if not auto or size_field is not None:
                raise
            timed_out = next_mesher(exc, "fTetWild")
    if size_field is not None:
        raise MeshError("a size field needs the gmsh mesher (mesher='gmsh')")
    V = np.concatenate([Vo, Vi])
    F = np.concatenate([Fo, Fi[:, [0, 2, 1]] + len(Vo)])  # inner shells reversed
    try:
        mesh, info = _finish(V, F, 1 + nb_in, expected, params, use_cache, name)
    except MesherTimeout as exc:
        if not auto:  # the caller chose fTetWild (after its own gmsh try, maybe): its call
            raise
        raise gave_up(exc, timed_out) from exc
    info["mesher"] = "tetwild"
    if timed_out:
        info["mesher_reason"] = timed_out
    return Domain(mesh=mesh, kind=kind, surfaces=[(np.asarray(a, float), np.asarray(b))
                                                  for a, b in surfaces],
                  expected_volume=expected, params=params, info=info, **extra)


def gave_up(exc: MesherTimeout, before: str | None = None) -> MeshError:
    """The error when the last mesher was stopped too (``before``: why the earlier one was
    left): what timed out, and what to try."""
    what = f"{before.rsplit(';', 1)[0]}; then {exc}" if before else str(exc)
    return MeshError(f"{what}: try a coarser resolution or a simpler surface (fewer "
                     f"triangles), or allow more time (${ENV_LIMIT} seconds)")


def next_mesher(exc: MesherTimeout, fallback: str) -> str:
    """The reason (and one warning line) for trying ``fallback`` after ``exc``."""
    reason = f"{exc}; {fallback} fallback"
    warn(reason)
    return reason


def _complement_gmsh(outer, surfaces, kind, Vi, Fi, nb_in, expected, params, use_cache, name,
                     holes_at, size_field, gmsh_optimize, extra) -> Domain:
    """:func:`_complement` with gmsh."""
    Vo, Fo = outer
    from .gmsh_bridge import box_surface_grid, refine_surface

    box = extra.get("box")

    def shells(h):
        if h is None:
            return outer, [(Vi, Fi)], None
        out = box_surface_grid(*box, h) if box is not None else refine_surface(Vo, Fo, h)
        if holes_at is not None:
            holes = holes_at(h)
        else:  # one surface loop per connected component
            _, lab = surface_components(Fi, len(Vi))
            holes = [refine_surface(Vi, Fi[lab == k], h) for k in range(nb_in)]
        exp = kn.enclosed_volume(*out) - sum(abs(kn.enclosed_volume(*q)) for q in holes)
        return out, holes, exp

    mesh, info, expected = _finish_gmsh(shells, 1 + nb_in, expected, params, use_cache,
                                        name, GMSH_OPTIONS if holes_at is not None
                                        else user_gmsh_options(gmsh_optimize), size_field)
    return Domain(mesh=mesh, kind=kind, surfaces=[(np.asarray(a, float), np.asarray(b))
                                                  for a, b in surfaces],
                  expected_volume=expected, params=params, info=info, **extra)


def complement_in_box(surfaces: Sequence[tuple[np.ndarray, np.ndarray]],
                      margin: float = 0.25, margin_abs: float | None = None,
                      box: tuple[Sequence[float], Sequence[float]] | None = None,
                      resolution: Resolution = UNSET, use_cache: bool = True,
                      name: str = "complement", **kw) -> Domain:
    """Complement of closed surfaces in a box: the given ``box`` = (lo, hi), or the surfaces'
    bounding box grown by ``margin_abs`` or by ``margin`` × its largest side on every side.
    ``mesher``: ``tetwild`` (default), ``gmsh`` or ``auto`` (keyword)."""
    blo, bhi = container_box(surfaces, margin, margin_abs, box)
    kw.setdefault("mesher", "tetwild")
    overrides = {k: kw.pop(k) for k in list(kw) if k in PARAM_KEYS}
    return _complement(box_surface(blo, bhi), surfaces, "box-complement", resolution,
                       use_cache, name, overrides, box=(blo, bhi), **kw)


def complement_in_ball(surfaces: Sequence[tuple[np.ndarray, np.ndarray]],
                       radius: float | None = None, center: Sequence[float] | None = None,
                       margin: float = 0.25, subdivisions: int = BALL_SUBDIVISIONS,
                       resolution: Resolution = UNSET, use_cache: bool = True,
                       name: str = "complement", **kw) -> Domain:
    """Complement of closed surfaces in a ball (an icosphere, ``BALL_SUBDIVISIONS`` levels by
    default): given ``radius``/``center``, or centered on the surfaces' bounding box with radius
    (1 + margin) × the farthest vertex. ``mesher``: ``tetwild`` (default), ``gmsh``, ``auto``."""
    c, radius = container_ball(surfaces, radius, center, margin, subdivisions)
    kw.setdefault("mesher", "tetwild")
    overrides = {k: kw.pop(k) for k in list(kw) if k in PARAM_KEYS}
    return _complement(sphere_surface(c, radius, subdivisions), surfaces, "ball-complement",
                       resolution, use_cache, name, overrides, ball=(c, float(radius)), **kw)


def link_complement(curves: Sequence[np.ndarray], radius: float, segments: int = 12,
                    container: str = "box", names: Sequence[str] | None = None,
                    resolution: Resolution = UNSET, use_cache: bool = True,
                    name: str = "link", mesher: str | None = "auto", **kw) -> Domain:
    """Complement of the tubes of the given radius around a knot or link, in a box or a ball
    (``container``); ``kw`` go to :func:`complement_in_box` / :func:`complement_in_ball`.
    The domain's loops are the meridians of the components. ``mesher``: ``auto`` (gmsh when
    it loads, else fTetWild), ``gmsh`` or ``tetwild``."""
    curves = kn.as_curves(curves)
    names = list(names) if names else (["K"] if len(curves) == 1 else
                                       [chr(ord("A") + k) for k in range(len(curves))])
    if len(names) != len(curves):
        raise MeshError(f"{len(names)} names for {len(curves)} components")
    kn.check_tube_clearance(curves, radius, names)
    tubes = [kn.tube_surface(c, radius, segments) for c in curves]
    sf = kw.get("size_field")  # adaptive: points per ring for the field's finest size
    fine = np.inf if sf is None else float(np.min(sf[2]))
    extra = dict(curves=curves, tube_radius=float(radius), component_names=names,
                 mesher=mesher,
                 holes_at=lambda h: [gmsh_tube(c, radius, segments, h, fine) for c in curves])
    mesh_kw = {k: kw.pop(k) for k in list(kw) if k in PARAM_KEYS}
    if container == "box":
        box = container_box(tubes, kw.pop("margin", 0.25), kw.pop("margin_abs", None),
                            kw.pop("box", None))
        loops = kn.meridians(curves, radius, box=box)
        return complement_in_box(tubes, box=box, resolution=resolution, use_cache=use_cache,
                                 name=name, loops=loops, **extra, **mesh_kw, **kw)
    if container == "ball":
        sub = kw.pop("subdivisions", BALL_SUBDIVISIONS)
        c, R = container_ball(tubes, kw.pop("radius", None), kw.pop("center", None),
                              kw.pop("margin", 0.25), sub)
        loops = kn.meridians(curves, radius, ball=(c, icosphere_inradius(R, sub)))
        return complement_in_ball(tubes, radius=R, center=c, subdivisions=sub,
                                  resolution=resolution, use_cache=use_cache, name=name,
                                  loops=loops, **extra, **mesh_kw, **kw)
    raise MeshError(f"container must be 'box' or 'ball', not {container!r}")


def solid_tube(curves: Sequence[np.ndarray], radius: float, segments: int = 12,
               resolution: Resolution = UNSET, use_cache: bool = True,
               name: str = "solid-tube", mesher: str | None = "auto",
               **overrides) -> Domain:
    """The solid tube N_r(K) itself (a solid torus for a knot); its loops are the core
    curves (generators of H_1 = Z^n). ``mesher``: ``auto`` (gmsh for a knot when it loads),
    ``gmsh`` or ``tetwild``."""
    curves = kn.as_curves(curves)
    kn.check_tube_clearance(curves, radius)
    V, F = kn.tube_surface(curves, radius, segments)
    names = [f"core-{k + 1}" for k in range(len(curves))]
    timed_out = None
    if len(curves) == 1 and resolve_mesher(mesher, generated=True) == "gmsh":
        vol = kn.enclosed_volume(V, F)
        check_self_intersection(V, F, f"the tube of {name!r}")
        params = resolution.tetwild_params(**overrides)
        try:
            mesh, info, vol = _finish_gmsh(
                lambda h: (gmsh_tube(curves[0], radius, segments, h), [],
                           None if h is None else
                           kn.enclosed_volume(*gmsh_tube(curves[0], radius, segments, h))),
                1, vol, params, use_cache, name)
        except MesherTimeout as exc:
            if mesher not in (None, "auto"):
                raise
            timed_out = next_mesher(exc, "fTetWild")
        else:
            return Domain(mesh=mesh, kind="solid", surfaces=[(V, F)], loops=list(curves),
                          component_names=names, expected_volume=vol, params=params,
                          info=info, curves=curves, tube_radius=float(radius))
    try:
        d = solid_domain(V, F, resolution=resolution, use_cache=use_cache, name=name,
                         loops=list(curves), component_names=names,
                         mesher="tetwild" if mesher in (None, "auto") else mesher, **overrides)
    except MesherTimeout as exc:
        raise gave_up(exc, timed_out) from exc
    if timed_out:
        d.info["mesher_reason"] = timed_out
    return Domain(**{**d.__dict__, "curves": curves, "tube_radius": float(radius)})
