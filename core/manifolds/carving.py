"""Objects carved out of a glued manifold: knot tubes in a dodecahedral space (paper Fig. 12).

:func:`carve` removes the tets whose centroid lies inside an object (e.g. the solid tube
N_r(K) of :func:`tube_inside`) and cleans the rest up to a manifold with boundary;
:func:`carved_dodecahedral` does it for a knot family placed in the fundamental dodecahedron and
records the H_1 its complement must have (H_1(base) ⊕ Z for an unknot; the pipeline checks it
when it computes the topology); :func:`meridian_in` finds a meridian of the carved tube that
fits in the mesh.
:func:`disc_cocycle` is the Z2 class dual to the flat disc spanning the voxel unknot of
``torus3-unknot`` (paper Fig. 10).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..mesh.locate import locate_points
from ..mesh.tetmesh import MeshError, TetMesh
from .dodecahedral import DODECAHEDRAL, DODECAHEDRAL_H1, dodecahedral_space, inradius_of

__all__ = ["carve", "carved_dodecahedral", "disc_cocycle", "meridian_in", "tube_inside"]


def tube_inside(curves: Sequence[np.ndarray], radius: float) -> Callable[[np.ndarray], np.ndarray]:
    """Indicator of the closed solid tube N_r(K) = {x : dist(x, K) < r} around closed polylines
    (model coordinates): ``inside(x (p,3)) -> (p,) bool``, by exact point–segment distances."""
    segs = [(np.asarray(c, float), np.roll(np.asarray(c, float), -1, axis=0)) for c in curves]
    a = np.concatenate([s[0] for s in segs])
    b = np.concatenate([s[1] for s in segs])

    def inside(x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, float))
        out = np.zeros(len(x), dtype=bool)
        d = b - a
        dd = np.einsum("sd,sd->s", d, d)
        for lo in range(0, len(x), 4096):  # chunks of points × all segments (vectorized)
            p = x[lo:lo + 4096, None, :] - a[None]
            t = np.clip(np.einsum("psd,sd->ps", p, d) / dd, 0.0, 1.0)
            dist2 = np.einsum("psd,psd->ps", p - t[..., None] * d, p - t[..., None] * d)
            out[lo:lo + 4096] = dist2.min(1) < radius * radius
        return out

    return inside


def _nonmanifold(mesh: TetMesh) -> tuple[np.ndarray, np.ndarray]:
    """Vertex ids of ``mesh`` (built unchecked) violating :meth:`TetMesh.check_manifold`:
    pinched vertices, and both ends of pinched edges (edge star not one fan)."""
    bad_e, bad_v = mesh.manifold_defects()
    return bad_v, np.unique(mesh.edges[bad_e].ravel())


def carve(mesh: TetMesh, inside: Callable[[np.ndarray], np.ndarray], name: str | None = None,
          max_iter: int = 30, info: dict | None = None) -> TetMesh:
    """``mesh`` minus the tets whose centroid (model coordinates, ``mesh.corners``) satisfies
    ``inside``, cleaned up to a manifold with boundary.

    Removing tets by centroid can pinch the rest (a vertex whose remaining star is two cones,
    an edge whose remaining star is two fans). Each round removes the whole star of every
    offending vertex (and of both ends of every offending edge), which grows the carved region
    by one layer there, until :meth:`TetMesh.check_manifold` passes; only the largest connected
    component of the rest is kept. Works on glued meshes (the gluing is untouched away from the
    object). ``info`` receives ``removed`` tets, cleanup ``rounds`` and ``grown`` tets."""
    remove = np.asarray(inside(mesh.corners.mean(1)), dtype=bool)
    first = int(remove.sum())
    if first == 0:
        raise MeshError("the carved object contains no tet centroid: refine the mesh")
    cc = mesh.corner_coords
    for rounds in range(max_iter):
        keep = np.flatnonzero(~remove)
        kept = mesh.tets[keep]
        used = np.unique(kept)
        sub = TetMesh.from_arrays(mesh.points, kept, corner_coords=None if cc is None else cc[keep],
                                  metric=mesh.metric, name=name or mesh.name + "-carved",
                                  check_manifold=False)
        if sub.n_components > 1:  # keep the largest piece
            lab = sub.tet_component_labels
            big = np.argmax(np.bincount(lab))
            remove[keep[lab != big]] = True
            continue
        bad_v, bad_e = _nonmanifold(sub)
        bad = np.union1d(used[bad_v], used[bad_e])
        if bad.size == 0:
            sub.check_manifold()
            if info is not None:
                info.update(removed=int(remove.sum()), rounds=rounds,
                            grown=int(remove.sum()) - first)
            return sub
        remove |= np.isin(mesh.tets, bad).any(axis=1)
    raise MeshError(f"carving did not give a manifold after {max_iter} cleanup rounds: "
                    "refine the mesh or thicken the object")


def _fit_curve(curve: str, radius: float) -> list[np.ndarray]:
    """A named curve family (knots.CURVES) centred at 0 and scaled to max |x| = ``radius``."""
    from ..meshing import knots as kn

    cs = kn.make_curves(curve)
    allp = np.concatenate(cs)
    c0 = allp.mean(0)
    s = radius / np.linalg.norm(allp - c0, axis=1).max()
    return [(c - c0) * s for c in cs]


def _circle(c: np.ndarray, u: np.ndarray, v: np.ndarray, rho: float, t: np.ndarray) -> np.ndarray:
    return c + rho * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)


def meridian_in(mesh: TetMesh, curve: np.ndarray, radius: float, n: int = 48) -> np.ndarray:
    """A circle around ``curve`` (at the sample where the curve is farthest from itself) in its
    normal plane, of the smallest radius ρ ∈ [1.2 r, 4 r] such that the annulus [0.95 ρ, ρ]
    (which holds the polygon's chords) lies in ``mesh`` (outside the carved tets), checked at
    16 n angles: a meridian of the carved tube. Raises MeshError if none fits."""
    from ..meshing import knots as kn

    T, N, B = kn.parallel_frames(curve)
    phi = 2 * np.pi * np.arange(n) / n
    dense = 2 * np.pi * np.arange(16 * n) / (16 * n)  # checked 16× denser than returned
    for i in (0, len(curve) // 4, len(curve) // 2):
        for rho in radius * np.linspace(1.2, 4.0, 15):
            ring = np.concatenate([_circle(curve[i], N[i], B[i], f * rho, dense)
                                   for f in (0.95, 1.0)])  # chords stay in this annulus
            if (locate_points(mesh, ring) >= 0).all():
                return _circle(curve[i], N[i], B[i], rho, phi)
    raise MeshError("no meridian of the carved tube fits in the mesh")


def carved_dodecahedral(base: str, m: int, curve: str = "unknot", radius: float = 0.5,
                        tube_radius: float = 0.2, info: dict | None = None,
                        method: str = "smooth") -> tuple[TetMesh, list[np.ndarray]]:
    """A dodecahedral space minus a solid tube N_r(K) placed in its fundamental dodecahedron
    (paper Fig. 12): ``curve`` (a knots.CURVES family, centred, max radius ``radius``) and
    ``tube_radius``, both in units of the dodecahedron's inradius (model coordinates). Returns
    the carved mesh and the curves. ``method``: ``smooth`` cuts the tets along the tube's
    surface (:func:`.levelset.carve_levelset`, conforming, vertices on the surface),
    ``staircase`` removes whole tets (:func:`carve`). For an unknot (which bounds a disc in the
    ball) H_1 = H_1(base) ⊕ Z: Seifert–Weber Z ⊕ (Z5)³, Poincaré sphere Z."""
    from .levelset import carve_levelset, tube_distance

    mesh = dodecahedral_space(DODECAHEDRAL[base], m)
    d = inradius_of(base)
    curves = _fit_curve(curve, radius * d)
    if method == "smooth":
        out = carve_levelset(mesh, tube_distance(curves, tube_radius * d),
                             name=f"{base}-{curve}", info=info)
    elif method == "staircase":
        out = carve(mesh, tube_inside(curves, tube_radius * d), name=f"{base}-{curve}",
                    info=info)
    else:
        raise ValueError(f"carving method {method!r}: use 'smooth' or 'staircase'")
    if curve == "unknot" and info is not None:  # the carved tube must be a solid torus
        rank, torsion = DODECAHEDRAL_H1[base]
        info["expected_h1"] = {
            "rank": rank + 1, "torsion": list(torsion),
            "why": f"the carved tube is too thin for subdivision m = {m}; use a finer "
                   f"resolution (m >= {4 if method == 'smooth' else 5})"}
    return out, curves


def disc_cocycle(mesh: TetMesh, z: float = 0.5, R: float = 0.25,
                 center: tuple[float, float] = (0.5, 0.5)) -> np.ndarray:
    """Z2 phase (nt,) in {0, 0.5}: 1/2 on the triangles of the flat disc {z, ρ < R} (a union of
    grid triangles when z is a grid plane), the cocycle dual to the disc spanning the unknot:
    holonomy -1 around the tube's meridian, +1 around the torus cycles."""
    tt = mesh.triangle_tets[:, 0]
    loc = np.argmax(mesh.tet_triangles[tt] == np.arange(len(tt))[:, None], axis=1)
    from ..mesh.tetmesh import LOCAL_FACES

    p = mesh.corners[tt[:, None], LOCAL_FACES[loc]]  # (nt,3,3) corners in the lower tet
    flat = np.all(np.abs(p[..., 2] - z) < 1e-9, axis=1)
    cen = p.mean(1)
    inside = np.hypot(cen[:, 0] - center[0], cen[:, 1] - center[1]) < R
    return np.where(flat & inside & mesh.interior_triangles, 0.5, 0.0)
