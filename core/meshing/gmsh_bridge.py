"""Bridge to gmsh (PyPI ``gmsh==4.15.2``) for generated, clean surfaces (issue 3 / issue 5).

fTetWild (:mod:`.tetwild`) accepts any triangle soup but is slow (it remeshes the surface inside
an envelope and optimizes an AMIPS energy). The surfaces this project *generates* — knot and
link tubes (:func:`.knots.tube_surface`), boxes and icosphere balls — are already watertight,
manifold and free of self-intersections, so a boundary-conforming Delaunay mesher can use them
as they are: :func:`mesh_region` hands them to gmsh as *discrete* surfaces (``addDiscreteEntity``
+ ``addNodes`` + ``addElementsByType``), builds one surface loop per closed shell (the outer one
first, then the holes) and a volume with holes, and tetrahedralizes it with HXT
(``Mesh.Algorithm3D = 10``) or Delaunay (1). The boundary triangulation is kept exactly (no
Steiner points on the surfaces in practice), so the meshed volume equals the polyhedral volume
``vol(outer) − Σ vol(hole)`` up to rounding, and the interior element size is ``size``
(``Mesh.MeshSizeMax``; sizes are also interpolated from the boundary edge lengths).

Discrete surfaces are not remeshed by gmsh: their triangles should already be about ``size``
(:func:`box_surface_grid` for a box, :func:`refine_surface` for a coarse surface — midpoint
subdivision, which keeps the polyhedral geometry and its volume exactly).

Determinism: with one thread (``General.NumThreads = 1``) and no user configuration files
(``readConfigFiles=False``) two runs give identical arrays (tested). Every call runs between
``gmsh.initialize`` and ``gmsh.finalize`` (try/finally), without the SIGINT handler
(``interruptible=False``, so it also works off the main thread, e.g. in a Blender job), with
terminal output off, and leaves no gmsh state behind.

:func:`periodic_cube_minus_torus` (issue 5) uses the OCC kernel: the box minus a solid torus,
with opposite box faces made periodic (``setPeriodic`` with translations), so the faces'
triangulations match and :func:`..manifolds.gluing.glue` identifies them exactly.
"""

from __future__ import annotations

import contextlib
import io
import time
import types
from collections.abc import Sequence

import numpy as np

from ..mesh.errors import MeshError
from ..mesh.volumes import exact_offset
from . import isolated

GMSH_VERSION = "4.15.2"
#: gmsh 3D algorithm ids
ALGORITHMS = {"delaunay": 1, "hxt": 10}

_MODULE: types.ModuleType | None = None
_REASON: str | None = None


class GmshUnavailable(MeshError):
    """gmsh (and its shared library libgmsh) cannot be loaded here."""


def wheel_library() -> str | None:
    """libgmsh where an installer that does not map a wheel's ``.data/data`` to the prefix
    leaves it: ``<site>/gmsh-<version>.data/data/lib/<libname>``. Blender's extension
    installer is one: it unpacks the wheel as it is into the extension's site-packages.
    None when gmsh is not installed there (pip puts the library in ``<prefix>/lib``, where
    gmsh.py looks by itself)."""
    import importlib.util
    from pathlib import Path

    try:
        spec = importlib.util.find_spec("gmsh")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin:
        return None
    names = ("libgmsh.so.*", "libgmsh.*.dylib", "gmsh-*.dll")
    hits = sorted(p for pat in names
                  for p in Path(spec.origin).parent.glob(f"gmsh-*.data/data/lib/{pat}"))
    return str(hits[-1]) if hits else None


@contextlib.contextmanager
def _find_library_gives(path: str | None):
    """While importing gmsh: ``ctypes.util.find_library`` (gmsh.py's fallback when libgmsh
    is not in its own search paths) answers ``path`` for gmsh; restored afterwards."""
    import ctypes.util

    original = ctypes.util.find_library
    if path is not None:
        ctypes.util.find_library = lambda name: path if "gmsh" in name else original(name)
    try:
        yield
    finally:
        ctypes.util.find_library = original


def load_gmsh() -> types.ModuleType:
    """Import the ``gmsh`` module lazily and check that libgmsh really loaded.

    gmsh.py locates ``libgmsh`` next to itself or in ``<prefix>/lib`` (where pip puts the
    wheel's ``.data/data/lib``), else asks ``ctypes.util.find_library``, which here answers
    the library left in ``.data/data/lib`` by Blender's installer (:func:`wheel_library`).
    When it is missing gmsh.py prints a warning and loads *nothing* (``CDLL(None)``), and a
    missing system library (libGLU, libX11, ...) raises ``OSError``. Both are reported as
    :class:`GmshUnavailable` with the reason.
    """
    global _MODULE, _REASON
    if _MODULE is not None:
        return _MODULE
    if _REASON is not None:
        raise GmshUnavailable(_REASON)
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), _find_library_gives(wheel_library()):
            import gmsh  # noqa: PLC0415  (lazy: optional, heavy shared library)
        if not hasattr(gmsh.lib, "gmshInitialize"):
            raise AttributeError("libgmsh was not found: " + out.getvalue().strip()[:300])
    except ImportError as exc:
        _REASON = (f"gmsh is not installed ({exc}); pip install gmsh=={GMSH_VERSION}, or mesh "
                   "with fTetWild (mesher='tetwild')")
    except OSError as exc:
        _REASON = (f"gmsh's shared library cannot be loaded ({exc}); on Linux it needs libGLU and "
                   "libX11 (e.g. apt install libglu1-mesa libxcursor1 libxft2 libxinerama1); or "
                   "mesh with fTetWild (mesher='tetwild')")
    except AttributeError as exc:
        _REASON = f"gmsh's shared library is missing ({exc}); mesh with fTetWild instead"
    if _REASON is not None:
        raise GmshUnavailable(_REASON)
    _MODULE = gmsh
    return gmsh


def gmsh_available() -> bool:
    """True when gmsh and libgmsh load on this machine (see :func:`gmsh_unavailable_reason`)."""
    try:
        load_gmsh()
    except GmshUnavailable:
        return False
    return True


def gmsh_unavailable_reason() -> str | None:
    """Why gmsh cannot be used here, or None when it can."""
    try:
        load_gmsh()
    except GmshUnavailable as exc:
        return str(exc)
    return None


@contextlib.contextmanager
def _session(threads: int = 1):
    """A clean gmsh session: initialize (no config files, no SIGINT handler), quiet,
    ``threads`` threads; always finalized."""
    gmsh = load_gmsh()
    if gmsh.isInitialized():
        raise MeshError("gmsh is already initialized by someone else in this process")
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.Verbosity", 1)
        gmsh.option.setNumber("General.NumThreads", int(threads))
        gmsh.option.setNumber("Mesh.MaxNumThreads3D", int(threads))
        gmsh.option.setNumber("Mesh.RandomSeed", 1)
        yield gmsh
    finally:
        gmsh.finalize()


def _set_mesh_options(gmsh, size: float, algorithm: str, optimize: str | None) -> None:
    if algorithm not in ALGORITHMS:
        raise MeshError(f"unknown gmsh algorithm {algorithm!r}; use one of {list(ALGORITHMS)}")
    gmsh.option.setNumber("Mesh.Algorithm3D", ALGORITHMS[algorithm])
    gmsh.option.setNumber("Mesh.MeshSizeMax", float(size))
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.Optimize", 1 if optimize in ("gmsh", "netgen") else 0)
    gmsh.option.setNumber("Mesh.OptimizeNetgen", 1 if optimize == "netgen" else 0)


def _volume_arrays(gmsh) -> tuple[np.ndarray, np.ndarray]:
    """All tets of the model with their nodes renumbered 0..n-1 (unused nodes dropped)."""
    tags, xyz, _ = gmsh.model.mesh.getNodes()
    _, etags = gmsh.model.mesh.getElementsByType(4)
    if len(etags) == 0:
        raise MeshError("gmsh returned no tetrahedra")
    tags = np.asarray(tags, dtype=np.int64)
    lut = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    lut[tags] = np.arange(len(tags))
    tets = lut[np.asarray(etags, dtype=np.int64).reshape(-1, 4)]
    used, inv = np.unique(tets, return_inverse=True)
    pts = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)[used]
    return pts, inv.reshape(-1, 4).astype(np.int64)


def mesh_region(outer: tuple[np.ndarray, np.ndarray],
                holes: Sequence[tuple[np.ndarray, np.ndarray]], size: float,
                algorithm: str = "hxt", optimize: str | None = "gmsh", threads: int = 1,
                stats: dict | None = None, background: tuple | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Tetrahedralize the region between a closed outer surface and closed inner surfaces.

    ``outer`` = (V, F) and each hole (V, F) are closed, manifold, disjoint triangle surfaces
    (any orientation; a hole may have several components, but each hole becomes one surface
    loop, so pass components separately when they are not nested). ``size``: target edge length
    inside (``Mesh.MeshSizeMax``); the surface triangles are kept as given. ``algorithm``:
    ``hxt`` or ``delaunay``; ``optimize``: None, ``gmsh`` (Mesh.Optimize) or ``netgen``
    (additionally Mesh.OptimizeNetgen). Returns ``(points (n,3), tets (m,4) int64)``; ``stats``
    receives ``seconds``. gmsh runs in a child process that is stopped after
    :func:`.isolated.time_limit` seconds (:class:`..mesh.errors.MesherTimeout`); the shells are
    meshed translated by :func:`..mesh.volumes.exact_offset` (exact; a model far from the
    origin keeps its precision). ``background`` = (points, tets, sizes): a size field given by its
    values at the nodes of a tet mesh covering the region (P1 interpolation), handed to gmsh
    as a background mesh (a list-data ``SS`` view and a ``PostView`` field); the size used is
    the smaller of it, ``size`` and the boundary's own edge lengths.
    """
    if algorithm not in ALGORITHMS:
        raise MeshError(f"unknown gmsh algorithm {algorithm!r}; use one of {list(ALGORITHMS)}")
    load_gmsh()  # GmshUnavailable here, with the reason
    shells = [(np.asarray(V, np.float64), np.asarray(F, np.int64)) for V, F in [outer, *holes]]
    shift = exact_offset(np.concatenate([V for V, _ in shells]))
    arrays = {f"V{k}": V - shift for k, (V, _) in enumerate(shells)}
    arrays.update({f"F{k}": F for k, (_, F) in enumerate(shells)})
    h = float(size)
    if background is not None:
        pts, tets, hs = background
        arrays.update(bg_points=np.asarray(pts, np.float64) - shift,
                      bg_tets=np.asarray(tets, np.int64), bg_sizes=np.asarray(hs, np.float64))
        h = min(h, float(np.median(hs)))
    vol = abs(_volume(*shells[0])) - sum(abs(_volume(*q)) for q in shells[1:])
    triangles = sum(len(F) for _, F in shells)
    limit = isolated.time_limit(triangles, isolated.expected_tets(vol, h))
    t0 = time.perf_counter()
    out = isolated.call("gmsh_bridge", "_mesh_region_arrays", arrays,
                        {"shells": len(shells), "size": float(size), "algorithm": algorithm,
                         "optimize": optimize, "threads": int(threads)}, limit,
                        f"gmsh ({algorithm}) on {triangles} boundary triangles")
    if stats is not None:
        stats["seconds"] = time.perf_counter() - t0
    return out["points"] + shift, out["tets"]


def _volume(V: np.ndarray, F: np.ndarray) -> float:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _mesh_region_arrays(shells: int, size: float, algorithm: str, optimize: str | None,
                        threads: int, **arrays: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`mesh_region`'s gmsh session, in the child process (:mod:`.isolated`)."""
    background = None
    if "bg_points" in arrays:
        background = (arrays["bg_points"], arrays["bg_tets"], arrays["bg_sizes"])
    with _session(threads) as gmsh:
        _set_mesh_options(gmsh, size, algorithm, optimize)
        gmsh.model.add("region")
        off = 1
        loops = []
        for k in range(1, shells + 1):
            V, F = arrays[f"V{k - 1}"], arrays[f"F{k - 1}"]
            gmsh.model.addDiscreteEntity(2, k)
            gmsh.model.mesh.addNodes(2, k, np.arange(off, off + len(V)), V.ravel())
            gmsh.model.mesh.addElementsByType(k, 2, [], (F + off).ravel())
            off += len(V)
            loops.append(gmsh.model.geo.addSurfaceLoop([k]))
        gmsh.model.geo.addVolume(loops)
        gmsh.model.geo.synchronize()
        if background is not None:
            _background_field(gmsh, *background)
        try:
            gmsh.model.mesh.generate(3)
        except Exception as exc:  # gmsh raises a bare Exception with its last error
            raise MeshError(f"gmsh ({algorithm}) failed to mesh the region: {exc}") from exc
        pts, tets = _volume_arrays(gmsh)
    return {"points": pts, "tets": tets}


def _background_field(gmsh, points: np.ndarray, tets: np.ndarray, sizes: np.ndarray) -> None:
    """Install a background size field: one ``SS`` (scalar tetrahedron) list-data view with the
    4 corners' coordinates and sizes of every tet (vectorized), as a ``PostView`` field."""
    P = np.asarray(points, np.float64)[np.asarray(tets, np.int64)]  # (m, 4, 3)
    h = np.asarray(sizes, np.float64)[np.asarray(tets, np.int64)]   # (m, 4)
    # gmsh list data per element: x1..x4, y1..y4, z1..z4, then the 4 values
    data = np.concatenate([P.transpose(0, 2, 1).reshape(len(P), 12), h], axis=1)
    view = gmsh.view.add("size")
    gmsh.view.addListData(view, "SS", len(P), data.ravel())
    field = gmsh.model.mesh.field.add("PostView")
    gmsh.model.mesh.field.setNumber(field, "ViewTag", view)
    gmsh.model.mesh.field.setAsBackgroundMesh(field)


# ---------------------------------------------------------------------- surfaces at a size
def box_surface_grid(lo: Sequence[float], hi: Sequence[float],
                     size: float) -> tuple[np.ndarray, np.ndarray]:
    """Boundary of the box [lo, hi], outward, each face a grid of about ``size`` squares split
    into 4 triangles at their centres (isosceles right triangles, no preferred diagonal)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    n = np.maximum(1, np.ceil((hi - lo) / size - 1e-9).astype(np.int64))
    Vs, Fs, off = [], [], 0
    for a in range(3):  # 6 faces: a loop over faces, not simplices
        b, c = (a + 1) % 3, (a + 2) % 3
        ub = np.linspace(lo[b], hi[b], n[b] + 1)
        uc = np.linspace(lo[c], hi[c], n[c] + 1)
        gb, gc = np.meshgrid(ub, uc, indexing="ij")
        cb, cc = np.meshgrid(0.5 * (ub[1:] + ub[:-1]), 0.5 * (uc[1:] + uc[:-1]), indexing="ij")
        nb1, nc1 = n[b] + 1, n[c] + 1
        idx = np.arange(nb1 * nc1).reshape(nb1, nc1)
        cen = nb1 * nc1 + np.arange(n[b] * n[c]).reshape(n[b], n[c])
        q = [idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]]  # counter-clockwise in b,c
        tri = np.concatenate([np.stack([q[i], q[(i + 1) % 4], cen], -1).reshape(-1, 3)
                              for i in range(4)])
        for side, val in ((1, hi[a]), (-1, lo[a])):
            P = np.zeros((nb1 * nc1 + n[b] * n[c], 3))
            P[:, a] = val
            P[:, b] = np.concatenate([gb.ravel(), cb.ravel()])
            P[:, c] = np.concatenate([gc.ravel(), cc.ravel()])
            Vs.append(P)
            Fs.append((tri if side == 1 else tri[:, [0, 2, 1]]) + off)
            off += len(P)
    V = np.concatenate(Vs)
    F = np.concatenate(Fs)
    key = np.round((V - lo) / np.maximum(hi - lo, 1e-300) * 2 * n.max() * 8).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return V[first], inv.ravel()[F]


def midpoint_subdivide(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One 1-to-4 midpoint subdivision of a triangle surface (orientation kept)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    ue, inv = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True)
    inv = inv.ravel().reshape(3, -1).T + len(V)
    V = np.vstack([V, 0.5 * (V[ue[:, 0]] + V[ue[:, 1]])])
    a, b, c = F.T
    ab, bc, ca = inv.T
    F = np.concatenate([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                        np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
    return V, F


def refine_surface(V: np.ndarray, F: np.ndarray, size: float,
                   factor: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """1-to-4 midpoint subdivision until the longest edge is at most ``factor`` × ``size``:
    the same polyhedral surface (same enclosed volume), finer triangles."""
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    while True:
        e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        if np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1).max() <= factor * size:
            return V, F
        V, F = midpoint_subdivide(V, F)


#: surface remeshing: largest patch gmsh parametrizes (``Mesh.ReparamMaxTriangles``) is
#: max(REPARAM_MIN_TRIANGLES, input triangles // REPARAM_PATCHES). gmsh's default (no cap)
#: makes ``classifySurfaces`` test whole surfaces for a harmonic map and bisect them one
#: METIS cut at a time; capped, a large surface is cut into that many pieces at once:
#: classification 2.9 s → 0.9 s on the 45k-triangle genus-4 model at default resolution, the
#: same volume (within 0.1 %) and a few more patches (34, not 23; benchmarks/bench_meshing.py
#: --surfaces 50k). The count bound keeps the patches large next to the new edge length
#: for much finer inputs (so patch boundaries do not crowd the remeshed surface).
REPARAM_MIN_TRIANGLES = 2000
REPARAM_PATCHES = 24


def remesh_surface(V: np.ndarray, F: np.ndarray, size: float,
                   feature_angle: float = 40.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface remeshed by gmsh at edge length about ``size`` (between ½ × and 1 ×):
    the discrete surface is split at creases sharper than ``feature_angle`` degrees and into
    parametrizable patches of at most ``REPARAM_MIN_TRIANGLES`` (or 1/``REPARAM_PATCHES`` of
    the input) triangles (``classifySurfaces``), each reparametrized (a harmonic map to a
    disk) and meshed anew (gmsh's default 2D algorithm). Returns the new (V, F), oriented
    like gmsh orients it (check it before use). Runs in a child process stopped after
    :func:`.isolated.time_limit` seconds for the input's triangles (``classifySurfaces`` never
    returns on some surfaces: :class:`..mesh.errors.MesherTimeout`)."""
    load_gmsh()
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    shift = exact_offset(V)
    out = isolated.call("gmsh_bridge", "_remesh_arrays", {"V": V - shift, "F": F},
                        {"size": float(size), "feature_angle": float(feature_angle)},
                        isolated.time_limit(len(F), base=isolated.REMESH_BASE_SECONDS),
                        f"gmsh's surface remeshing of {len(F)} triangles")
    return out["V"] + shift, out["F"]


def _remesh_arrays(V: np.ndarray, F: np.ndarray, size: float,
                   feature_angle: float) -> dict[str, np.ndarray]:
    """:func:`remesh_surface`'s gmsh session, in the child process (:mod:`.isolated`)."""
    with _session(1) as gmsh:
        gmsh.option.setNumber("Mesh.ReparamMaxTriangles",
                              max(REPARAM_MIN_TRIANGLES, len(F) // REPARAM_PATCHES))
        gmsh.model.add("remesh")
        gmsh.model.addDiscreteEntity(2, 1)
        gmsh.model.mesh.addNodes(2, 1, np.arange(1, len(V) + 1), V.ravel())
        gmsh.model.mesh.addElementsByType(1, 2, [], (F + 1).ravel())
        try:
            gmsh.model.mesh.classifySurfaces(np.radians(feature_angle), True, True, np.pi)
            gmsh.model.mesh.createGeometry()
            gmsh.option.setNumber("Mesh.MeshSizeMax", float(size))
            gmsh.option.setNumber("Mesh.MeshSizeMin", 0.5 * float(size))
            gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
            gmsh.model.mesh.generate(2)
        except Exception as exc:  # gmsh raises a bare Exception with its last error
            raise MeshError(f"gmsh could not remesh the surface: {exc}") from exc
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        tris = [gmsh.model.mesh.getElementsByType(2, e[1])[1]
                for e in gmsh.model.getEntities(2)]
    idx = np.zeros(int(tags.max()) + 1, np.int64)
    idx[tags.astype(np.int64)] = np.arange(len(tags))
    F2 = idx[np.concatenate(tris).astype(np.int64)].reshape(-1, 3)
    used = np.unique(F2)
    re = -np.ones(len(tags), np.int64)
    re[used] = np.arange(len(used))
    return {"V": xyz.reshape(-1, 3)[used], "F": re[F2]}


# ---------------------------------------------------------------------- periodic (issue 5)
def periodic_cube_minus_torus(size: float, major: float = 0.25, minor: float = 0.09,
                              center: Sequence[float] = (0.5, 0.5, 0.5), side: float = 1.0,
                              algorithm: str = "delaunay", optimize: str | None = "gmsh",
                              threads: int = 1, stats: dict | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
    """The cube [0, side]³ minus the solid round torus (core circle of radius ``major`` in the
    plane z = center_z, tube radius ``minor``), meshed by gmsh's OCC kernel with opposite faces
    periodic (``setPeriodic`` by translations), so the triangulations of paired faces coincide
    and :func:`..manifolds.gluing.glue` makes the flat 3-torus minus a smooth unknot tube.

    ``size``: target edge length (``Mesh.MeshSizeMax``; finer along the tube, 16 edges per
    circle from its curvature, ``Mesh.MeshSizeFromCurvature``). Returns
    ``(points, tets)``; ``stats`` receives ``seconds``.
    """
    c = np.asarray(center, float)
    if not (minor < major and (c - major - minor > 0).all() and (c + major + minor < side).all()
            and minor < c[2] < side - minor):
        raise MeshError("the torus must lie strictly inside the cube (and minor < major)")
    load_gmsh()
    if algorithm not in ALGORITHMS:
        raise MeshError(f"unknown gmsh algorithm {algorithm!r}; use one of {list(ALGORITHMS)}")
    vol = side**3 - 2 * np.pi**2 * major * minor**2
    t0 = time.perf_counter()
    out = isolated.call("gmsh_bridge", "_periodic_arrays", {},
                        {"size": float(size), "major": float(major), "minor": float(minor),
                         "center": c.tolist(), "side": float(side), "algorithm": algorithm,
                         "optimize": optimize, "threads": int(threads)},
                        isolated.time_limit(0, isolated.expected_tets(vol, size)),
                        "gmsh (periodic cube minus a torus)")
    if stats is not None:
        stats["seconds"] = time.perf_counter() - t0
    return out["points"], out["tets"]


def _periodic_arrays(size: float, major: float, minor: float, center: list, side: float,
                     algorithm: str, optimize: str | None,
                     threads: int) -> dict[str, np.ndarray]:
    """:func:`periodic_cube_minus_torus`'s gmsh session, in the child (:mod:`.isolated`)."""
    c = np.asarray(center, float)
    with _session(threads) as gmsh:
        _set_mesh_options(gmsh, size, algorithm, optimize)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 16)
        gmsh.model.add("torus3-minus-torus")
        occ = gmsh.model.occ
        box = occ.addBox(0, 0, 0, side, side, side)
        tor = occ.addTorus(float(c[0]), float(c[1]), float(c[2]), float(major), float(minor))
        occ.cut([(3, box)], [(3, tor)])
        occ.synchronize()
        eps = 1e-6 * side
        for ax in range(3):
            lo_box = [-eps] * 3 + [side + eps] * 3
            lo_box[ax + 3] = eps  # the face x_ax = 0
            lo_faces = gmsh.model.getEntitiesInBoundingBox(*lo_box, dim=2)
            if len(lo_faces) != 1:
                raise MeshError(f"expected one box face at x{ax} = 0, found {len(lo_faces)}")
            hi_box = [-eps] * 3 + [side + eps] * 3
            hi_box[ax] = side - eps
            hi_faces = gmsh.model.getEntitiesInBoundingBox(*hi_box, dim=2)
            T = np.eye(4)
            T[ax, 3] = side
            gmsh.model.mesh.setPeriodic(2, [hi_faces[0][1]], [lo_faces[0][1]], T.ravel())
        try:
            gmsh.model.mesh.generate(3)
        except Exception as exc:
            raise MeshError(f"gmsh failed to mesh the periodic cube: {exc}") from exc
        pts, tets = _volume_arrays(gmsh)
    return {"points": pts, "tets": tets}
