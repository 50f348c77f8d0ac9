"""The containers of a complement: the box or the (icosphere) ball around the surfaces, with
the check that they really contain them."""

from __future__ import annotations

import numpy as np

from ..mesh.tetmesh import MeshError
from ..mesh.trisurf import face_vectors
from .surfaces import sphere_surface

#: the largest margin of a container (a fraction of the surfaces' size on every side): the
#: container's side is then 201 × theirs. fTetWild's envelope (1e-3 of the container's
#: diagonal) is then a third of the surfaces' size, and gmsh loses a unit sphere in a box of
#: margin 1e5 (it meshes the box alone: one boundary component, not two); up to 1e4 it holds.
MAX_MARGIN = 100.0


def check_margin(margin: float) -> float:
    """``margin`` as a float when it is finite and in (0, ``MAX_MARGIN``]; else a
    :class:`MeshError` with the value and the limit (a huge margin is not a resolution
    problem: the surfaces become a speck the mesher cannot follow)."""
    m = float(margin)
    if not 0 < m < float("inf"):
        raise MeshError(f"the margin must be a finite positive number, got {margin}")
    if m > MAX_MARGIN:
        raise MeshError(f"the margin {m:g} is too large (at most {MAX_MARGIN:g} times the size "
                        "of what the container holds): that would be a speck in it that no "
                        "mesher follows; use a smaller margin")
    return m


def _bounds(surfaces) -> tuple[np.ndarray, np.ndarray]:
    P = np.concatenate([np.asarray(V, float) for V, _ in surfaces])
    return P.min(0), P.max(0)


def container_box(surfaces, margin: float = 0.25, margin_abs: float | None = None,
                  box=None) -> tuple[np.ndarray, np.ndarray]:
    """The box (lo, hi): given, or the surfaces' bounding box grown by ``margin_abs`` or by
    ``margin`` × its largest side on every side; checked to contain the surfaces."""
    lo, hi = _bounds(surfaces)
    if box is None:
        m = margin_abs if margin_abs is not None else check_margin(margin) * float(
            (hi - lo).max())
        if not 0 < m < float("inf"):
            raise MeshError(f"box margin must be a finite positive number, got {m}")
        return lo - m, hi + m
    blo, bhi = np.asarray(box[0], float), np.asarray(box[1], float)
    gap = min((lo - blo).min(), (bhi - hi).min())
    if gap <= 0:
        raise MeshError(f"the surface reaches outside its box {blo.tolist()}–{bhi.tolist()} "
                        f"(surface bounds {lo.tolist()}–{hi.tolist()}); enlarge the box")
    return blo, bhi


#: icosphere levels of the ball container (20·4^s triangles). fTetWild preserves every facet
#: within its envelope, so a finer ball costs a lot: Hopf link preset, preview, 2 threads:
#: s = 2 (320 triangles) 9.7 s / 11.6k tets, s = 3 (1280) 21.3 s / 11.9k tets.
BALL_SUBDIVISIONS = 2


def icosphere_inradius(radius: float, subdivisions: int) -> float:
    """Distance from the center to the nearest facet plane of :func:`sphere_surface`."""
    V, F = sphere_surface([0.0, 0.0, 0.0], radius, subdivisions)
    n = face_vectors(V, F)
    return float(np.abs(np.einsum("ij,ij->i", n / np.linalg.norm(n, axis=1, keepdims=True),
                                  V[F[:, 0]])).min())


def container_ball(surfaces, radius: float | None = None, center=None, margin: float = 0.25,
                   subdivisions: int = BALL_SUBDIVISIONS) -> tuple[np.ndarray, float]:
    """The ball (center, radius): given, or centered on the surfaces' bounding box with radius
    (1 + margin) × the farthest vertex; checked to contain the surfaces inside the polyhedral
    (icosphere) ball."""
    lo, hi = _bounds(surfaces)
    c = 0.5 * (lo + hi) if center is None else np.asarray(center, float)
    P = np.concatenate([np.asarray(V, float) for V, _ in surfaces])
    far = float(np.linalg.norm(P - c, axis=1).max())
    if radius is None:
        radius = (1 + check_margin(margin)) * far
    if far >= icosphere_inradius(radius, subdivisions):
        raise MeshError(f"the surface reaches outside its ball (radius {radius:g}, farthest "
                        f"surface point {far:g} from the center); enlarge the ball")
    return c, float(radius)
