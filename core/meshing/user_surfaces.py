"""A user's surface (a file, a Blender mesh) to a domain: the fast path and its fallback.

The surface is checked first — closed, manifold, consistently oriented, non-degenerate, not
self-intersecting (:mod:`.surfaces`) — and a failed check is the user's error (one line, exit 2
in the CLI). A surface that passes is *clean*, and ``mesher="auto"`` meshes it with gmsh, a
boundary-conforming (constrained) Delaunay mesher that keeps the input triangles (refined by
midpoint subdivision when they are coarser than the resolution's edge length). When gmsh is not
installed, or cannot mesh the surface (it fails, or the result does not validate), fTetWild
meshes it instead. A gmsh mesh with slivers (min dihedral below ``SLIVER_DEGREES``, the low
end of fTetWild's) is made again with Netgen's optimizer, and if that still has them, auto
mode falls back to fTetWild (:func:`sliver_gate`). ``domain.info["mesher"]`` says which mesher
ran and ``info["mesher_reason"]`` why.

Why gmsh and not TetGen (DESIGN §4 measurements): both are constrained-Delaunay meshers of
similar speed on clean scans (gmsh 2.3 s / 5.9 s, TetGen 0.9 s / 5.2 s, fTetWild 18 s / 62 s),
gmsh is already a dependency (the knot tubes) under GPL-2.0-or-later, which combines with
flatbundle's GPL-3.0-or-later, while the PyPI ``tetgen`` is AGPL-3.0, whose network clause the
Blender extension platform and downstream users would inherit.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from ..mesh.domain import Domain
from ..mesh.errors import MesherTimeout, count_of
from ..mesh.tetmesh import MeshError
from ..progress import warn
from . import DOMAINS
from . import domains as dm
from .containers import check_margin
from .repair import flip_flat_triangles
from .resolution import UNSET, Resolution
from .surfaces import (
    check_input_surface,
    check_self_intersection,
    check_surface_arrays,
    surface_components,
)

#: a clean surface whose median edge is shorter than this × the resolution's edge length h is
#: remeshed by gmsh first (:func:`.gmsh_bridge.remesh_surface`), so that the resolution knob
#: means the same for a 1k- and a 100k-triangle model; coarser surfaces are subdivided. gmsh's
#: remeshing at h itself leaves a median edge of about 0.38 h (on the genus-4 model), so below
#: 0.35 h remeshing makes the surface coarser: the 8k-triangle genus-4 model (0.27 h) at preview
#: becomes 4.5k triangles and 9k tets, as many as fTetWild's, not 28k (λ0 within 0.3 % of
#: fTetWild's; benchmarks/bench_meshing.py --surfaces 8k).
REMESH_BELOW = 0.35
#: the remeshed surface must enclose the input's volume within this fraction: at edge h the
#: chords of curved parts cut off volume (2.0 % on the genus-4 model at preview, whose handles'
#: tube radius is 0.9 h; 1.1 % at default)
REMESH_VOLUME_RTOL = 0.03
#: ... or when more than this fraction of its triangles have an angle below SKINNY_DEGREES:
#: a constrained Delaunay mesher keeps them, and slivers grow from them (a Blender text
#: object's cap fill: 38 % of its triangles; min dihedral 0.01° unremeshed, 1.9° remeshed)
SKINNY_FRACTION = 0.01
SKINNY_DEGREES = 5.0
#: the sliver gate: a gmsh mesh whose smallest dihedral angle is below this (degrees) is made
#: again with Netgen's optimizer, and when that is still below it fTetWild meshes the surface
#: (auto mode). fTetWild gives 3–7° on the issue-10 models; gmsh's own optimizer leaves
#: 0.14° on the Blender text at preview (Netgen: 3.8°, 1.2 s more) and 2.4° on the
#: 45k-triangle genus-4 model at default (Netgen: 17.5°), 11.9° on the 8k one (no retry).
#: A surface remeshed first (:func:`maybe_remesh`) goes to Netgen's optimizer at once: gmsh's
#: patch corners leave short edges (down to 0.07 h), and gmsh's own optimizer left slivers
#: (0.1–1.4°) on every remeshed input measured (the text, the 8k model at preview, the 45k at
#: default), so its first mesh was thrown away each time (8k at preview: 0.27 s + 0.68 s).
SLIVER_DEGREES = 3.0
#: nearly flat triangles (twice the area ≤ this × the bounding box's side², see
#: :func:`..mesh.trisurf.flat_triangles`) are flipped away in the copy gmsh remeshes: the seam
#: of a Blender Boolean union of two tori has 290 of them (areas down to 7e-11), on which
#: gmsh's reparametrization in ``classifySurfaces`` never returned; flipped, the surface
#: remeshes in 0.5 s. Only the remeshing's input changes (its result is checked as before).
REMESH_NEAR_FLAT = 1e-8


def skinny_fraction(V: np.ndarray, F: np.ndarray) -> float:
    """Fraction of the triangles whose smallest angle is below ``SKINNY_DEGREES``."""
    P = V[F]
    u = P[:, [1, 2, 0]] - P
    w = P[:, [2, 0, 1]] - P
    cos = np.einsum("ijk,ijk->ij", u, w) / np.maximum(
        np.linalg.norm(u, axis=2) * np.linalg.norm(w, axis=2), 1e-300)
    return float(np.mean(np.degrees(np.arccos(np.clip(cos, -1, 1))).min(axis=1)
                         < SKINNY_DEGREES))


def maybe_remesh(V: np.ndarray, F: np.ndarray, resolution: Resolution, name: str,
                 info: dict) -> tuple[np.ndarray, np.ndarray]:
    """(V, F) remeshed at the resolution's gmsh edge length when it is much finer or has
    skinny triangles; the input unchanged when not, or when the remeshed surface fails a
    check (``info`` says which, and why it was remeshed)."""
    from .gmsh_bridge import remesh_surface
    from .knots import enclosed_volume

    size = resolution.gmsh_size(V)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    median = float(np.median(np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)))
    skinny = skinny_fraction(V, F)
    if median < REMESH_BELOW * size:
        why = "finer than the resolution"
    elif skinny > SKINNY_FRACTION:
        why = f"skinny triangles ({100 * skinny:.0f} % with an angle below {SKINNY_DEGREES:g}°)"
    else:
        return V, F
    info["remesh_reason"] = why
    Fr, near_flat = flip_flat_triangles(V, F, rounds=10, area=REMESH_NEAR_FLAT)
    if near_flat:
        info["near_flat_flipped"] = near_flat
    try:
        V2, F2 = remesh_surface(V, Fr, size)
        F2, _ = check_user_surface(V2, F2, name)
        v0, v2 = abs(enclosed_volume(V, F)), abs(enclosed_volume(V2, F2))
        if abs(v2 - v0) > REMESH_VOLUME_RTOL * v0:
            raise MeshError(f"the remeshed surface encloses {v2:.4g}, not {v0:.4g}")
        if surface_components(F2, len(V2))[0] != surface_components(F, len(V))[0]:
            raise MeshError("the remeshed surface has another number of components")
    except MeshError as exc:
        info["surface_remeshed"] = False
        info["remesh_skipped"] = str(exc).splitlines()[0][:160]
        if isinstance(exc, MesherTimeout):
            info["remesh_timed_out"] = True
            warn(f"{exc}; the surface is meshed as it is")
        return V, F
    info.update(surface_remeshed=True, input_triangles=int(len(F)),
                remeshed_triangles=int(len(F2)))
    return V2, F2


def check_user_surface(V: np.ndarray, F: np.ndarray, name: str) -> tuple[np.ndarray, int]:
    """Run every input check on (V, F); return the faces oriented outward and the number of
    connected components. Raises :class:`MeshError` (one line) on the first failure."""
    what = f"the surface of {name!r}"
    vol = check_input_surface(V, F, what)
    if vol < 0:
        F = F[:, [0, 2, 1]]
    check_self_intersection(V, F, what)
    return F, surface_components(F, len(V))[0]


def winding_number(V: np.ndarray, F: np.ndarray, p: np.ndarray) -> float:
    """Winding number of the closed surface (V, F) around the point ``p`` (solid angles,
    Van Oosterom–Strackee)."""
    a, b, c = (V[F[:, k]] - p for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
           + np.einsum("ij,ij->i", c, a) * lb)
    return float(2 * np.arctan2(num, den).sum() / (4 * np.pi))


def check_solid_connected(V: np.ndarray, F: np.ndarray, name: str) -> None:
    """A solid bounded by several surfaces is connected only when they nest (a shell): raise
    :class:`MeshError` when some component is neither inside another nor around one."""
    n, lab = surface_components(F, len(V))
    if n == 1:
        return
    inside = np.zeros((n, n), dtype=bool)  # inside[i, j]: component i lies inside j
    for i in range(n):
        p = V[F[lab == i][0, 0]]
        for j in range(n):
            if i != j:
                inside[i, j] = abs(winding_number(V, F[lab == j], p)) > 0.5
    lonely = ~(inside.any(axis=1) | inside.any(axis=0))
    if lonely.any():
        raise MeshError(f"the surface of {name!r} has {n} separate pieces that do not nest, so "
                        "the solid they bound is not connected; use $domain box or ball "
                        "for their complement, or mesh each piece on its own",
                        field="domain", value="solid", allowed=["box", "ball"])
    check_shell_orientation(V, F, lab, inside.sum(axis=1), name)


def check_shell_orientation(V: np.ndarray, F: np.ndarray, lab: np.ndarray,
                            depth: np.ndarray, name: str) -> None:
    """The rule for a solid bounded by nested shells: a shell inside an even number of others
    faces outward (encloses a positive volume), one inside an odd number (a cavity's wall)
    faces inward, into the cavity. :class:`MeshError` naming the first shell that does not."""
    from .knots import enclosed_volume

    for i in np.argsort(depth, kind="stable"):
        vol = enclosed_volume(V, F[lab == i])
        if (vol > 0) != (depth[i] % 2 == 0):
            where = np.round(V[F[lab == i][0, 0]], 4).tolist()
            faces = "outward" if vol > 0 else "inward"
            raise MeshError(
                f"the surface of {name!r}: the shell through {where}, inside "
                f"{count_of(int(depth[i]), 'other shell', 'other shells')}, faces {faces}; a "
                "solid with a cavity needs the cavity's wall facing into the cavity (the "
                "opposite way to the shell around it): flip that shell's normals")


def _fast_path_reason(which: str, n_components: int, mesher: str) -> tuple[str, str]:
    """(mesher to try first, the reason) for a clean surface."""
    if mesher == "tetwild":
        return "tetwild", "requested (mesher tetwild)"
    from .gmsh_bridge import gmsh_unavailable_reason

    why = gmsh_unavailable_reason()
    if why is not None:
        if mesher == "gmsh":
            raise MeshError(f"gmsh is not available: {why}")
        return "tetwild", f"gmsh unavailable ({why})"
    if which == "solid" and n_components != 1:
        if mesher == "gmsh":
            raise MeshError(f"gmsh meshes a solid bounded by one connected surface, not "
                            f"{n_components}; use $mesher tetwild or auto",
                            field="mesher", value="gmsh", allowed=["tetwild", "auto"])
        return "tetwild", (f"clean surface, but the solid has {n_components} components "
                           "(the gmsh fast path takes one)")
    return "gmsh", "clean surface: closed, oriented, not self-intersecting"


class Slivers(MeshError):
    """The gmsh mesh fails the sliver gate (``SLIVER_DEGREES``), even with Netgen's optimizer."""


def _min_dihedral(d: Domain) -> float:
    from ..mesh.quality import mesh_quality

    return mesh_quality(d.mesh)["min_dihedral_deg"]


def sliver_gate(d: Domain, with_netgen, mesher: str) -> tuple[Domain, str | None]:
    """(the domain to keep, a note for the reason or None): ``d`` when its min dihedral angle
    is at least ``SLIVER_DEGREES``, else ``with_netgen()`` (the same gmsh mesh with Netgen's
    optimizer) when that passes. When neither passes, raise :class:`Slivers` in auto mode (the
    caller falls back to fTetWild); with ``mesher="gmsh"`` keep the better of the two.
    ``with_netgen=None``: ``d`` was made with Netgen's optimizer already (no second try)."""
    q = _min_dihedral(d)
    d.info["gmsh_min_dihedral_deg"] = q
    if q >= SLIVER_DEGREES:
        return d, None
    if with_netgen is None:
        if mesher == "auto":
            raise Slivers(f"gmsh mesh has slivers (min dihedral {q:.2f}°, below "
                          f"{SLIVER_DEGREES:g}° with Netgen's optimizer)")
        return d, None
    d2 = with_netgen()
    q2 = d2.info["gmsh_min_dihedral_deg"] = _min_dihedral(d2)
    d2.info["sliver_retry"] = (f"min dihedral {q:.2f}° with gmsh's optimizer, {q2:.2f}° with "
                               "Netgen's")
    if q2 >= SLIVER_DEGREES:
        return d2, f"Netgen-optimized (gmsh's own optimizer left a {q:.2f}° sliver)"
    if mesher == "auto":
        raise Slivers(f"gmsh mesh has slivers (min dihedral {min(q, q2):.2f}°, below "
                      f"{SLIVER_DEGREES:g}° even with Netgen's optimizer)")
    return (d2, "Netgen-optimized") if q2 > q else (d, None)


def _build(V, F, which, mesher, name, resolution, margin, use_cache, extra):
    kw = dict(resolution=resolution, use_cache=use_cache, name=name, mesher=mesher, **extra)
    if which == "solid":
        return dm.solid_domain(V, F, **kw)
    if which == "box":
        return dm.complement_in_box([(V, F)], margin=margin, **kw)
    return dm.complement_in_ball([(V, F)], margin=margin, **kw)


def _fallback(V, F, which, name, resolution, margin, use_cache, extra,
              before: str | None) -> Domain:
    """The domain meshed by fTetWild after gmsh (``before``: why gmsh was left, if it was
    stopped); fTetWild stopped too: one :class:`MeshError` naming both and what to try."""
    try:
        return _build(V, F, which, "tetwild", name, resolution, margin, use_cache, extra)
    except MesherTimeout as exc:
        raise dm.gave_up(exc, before) from exc


def surface_domain(V: np.ndarray, F: np.ndarray, which: str = "solid", *,
                   resolution: Resolution = UNSET, margin: float = 0.25,
                   mesher: str | None = "auto", name: str = "surface", use_cache: bool = True,
                   loops: Sequence[np.ndarray] = (), component_names: Sequence[str] = (),
                   remesh: bool = True, remeshed: bool = False,
                   size_field: tuple | None = None) -> Domain:
    """The solid bounded by (V, F) (``which="solid"``) or its complement in a box or a ball
    (grown by ``margin`` × the largest side / the farthest vertex). ``mesher``: ``auto`` (gmsh
    for a clean surface, fTetWild when gmsh is missing or fails), ``gmsh`` or ``tetwild``;
    with gmsh, a surface much finer than the resolution is remeshed first (``remesh``,
    :func:`maybe_remesh`); ``remeshed``: (V, F) is such a remeshed surface already (an
    earlier call's ``domain.surfaces[0]``), meshed as one. Flat (zero-area) triangles are
    flipped away first (:func:`.repair.flip_flat_triangles`: the same surface;
    ``info["flat_triangles_flipped"]``). ``size_field`` (points, tets, sizes): gmsh's
    background size field (:mod:`..app.adaptive`): gmsh only, no fTetWild fallback."""
    if which not in DOMAINS:
        raise MeshError(f"unknown domain {which!r}: choose one of {', '.join(DOMAINS)}")
    mesher = mesher or "auto"
    if mesher not in dm.MESHERS:
        raise MeshError(f"unknown mesher {mesher!r}; use one of {', '.join(dm.MESHERS)}")
    if size_field is not None:
        if mesher == "tetwild":
            raise MeshError("a size field needs the gmsh mesher, not fTetWild")
        mesher = "gmsh"
    margin = check_margin(margin)
    V, F = check_surface_arrays(V, F, f"the surface of {name!r}")
    V, F = V.astype(np.float64), F.astype(np.int64)
    t0 = time.perf_counter()
    F, flipped = flip_flat_triangles(V, F)
    F, ncomp = check_user_surface(V, F, name)
    if which == "solid":
        check_solid_connected(V, F, name)
    first, reason = _fast_path_reason(which, ncomp, mesher)
    extra = {"loops": list(loops), "component_names": list(component_names)} \
        if which == "solid" else {}
    if size_field is not None:
        extra["size_field"] = size_field
    notes: dict = {"flat_triangles_flipped": flipped} if flipped else {}
    try:
        Vm, Fm = (maybe_remesh(V, F, resolution, name, notes) if first == "gmsh"
                  and remesh else (V, F))
        netgen = {**extra, "gmsh_optimize": "netgen"}
        # only maybe_remesh (gmsh) sets it
        remeshed = remeshed or notes.get("surface_remeshed", False)
        d = _build(Vm, Fm, which, first, name, resolution, margin, use_cache,
                   netgen if remeshed else extra)
        if first == "gmsh":
            d, note = sliver_gate(d, None if remeshed else lambda: _build(
                Vm, Fm, which, first, name, resolution, margin, use_cache, netgen), mesher)
            note = note or ("remeshed surface, Netgen-optimized" if remeshed else None)
            reason = f"{reason}; {note}" if note else reason
    except Slivers as exc:
        reason = f"{exc}: fTetWild"
        d = _fallback(V, F, which, name, resolution, margin, use_cache, extra, None)
    except MesherTimeout as exc:
        if first != "gmsh" or mesher == "gmsh":
            raise dm.gave_up(exc) from exc
        reason = dm.next_mesher(exc, "fTetWild")
        d = _fallback(V, F, which, name, resolution, margin, use_cache, extra, reason)
    except MeshError as exc:
        if first != "gmsh" or mesher == "gmsh":
            raise
        reason = f"gmsh failed ({str(exc).splitlines()[0][:160]}); fTetWild fallback"
        d = _fallback(V, F, which, name, resolution, margin, use_cache, extra, None)
    if notes.get("remesh_timed_out"):
        reason = f"{reason} (surface not remeshed: {notes['remesh_skipped']})"
    d.info.update(notes)
    d.info["mesher"] = d.info.get("mesher", first)
    d.info["mesher_reason"] = reason
    d.info["mesh_seconds"] = time.perf_counter() - t0
    return d
