"""Knots and links: closed space curves, watertight tubes around them, and meridian loops.

A *link* is a list of closed polylines (components), each an (n,3) array whose last point is
joined to the first (never repeated). Curves are resampled uniformly by arc length.

* :func:`tube_surface` is the boundary of the tubular neighbourhood ``N_r(K)``: rings of
  ``segments`` points in the normal plane, framed by parallel transport (rotation-minimizing,
  double reflection of Wang et al. 2008) with the closing holonomy angle spread evenly over the
  arc length, so a closed tube has no twist seam. Triangles are outward oriented (positive
  enclosed volume). Its enclosed volume is ``π r² L · sin(2π/m) m/(2π)`` up to O(h²) (Pappus).
* :func:`check_tube_clearance` enforces that ``N_r(K)`` is embedded: points whose arc-length
  separation along one component exceeds ``π r`` (or on different components) are more than
  ``2 r`` apart, and the discrete curvature stays below ``1/r``.
* :func:`meridians` returns one small circle around each component; it links that component
  once and the others not at all, so it names the class "flip around component i" of
  ``H_1(S³ \\ K) = Z^n`` (paper §10.1).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..mesh.tetmesh import MeshError
from ..mesh.volumes import exact_offset
from .curves import (  # noqa: F401  (re-exported: presets name families through knots)
    CURVES,
    Curve,
    curve_length,
    make_curves,
    resample_closed,
)


# ---------------------------------------------------------------------- resampling
def as_curves(curves: np.ndarray | Sequence[np.ndarray], n: int | None = None) -> list[Curve]:
    """Normalize a user polyline or list of polylines to closed curves, resampled by arc length
    (to ``n`` points each, or keeping the count) ."""
    if isinstance(curves, np.ndarray) and curves.ndim == 2:
        curves = [curves]
    out = []
    for c in curves:
        c = np.asarray(c, dtype=np.float64)
        out.append(resample_closed(c, n or (len(c) - int(np.allclose(c[0], c[-1])))))
    return out


# ---------------------------------------------------------------------- frames and tubes
def _tangents(c: Curve) -> np.ndarray:
    t = np.roll(c, -1, axis=0) - np.roll(c, 1, axis=0)
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def parallel_frames(c: Curve) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotation-minimizing frames (T, N, B) along a closed curve, closed up without a seam.

    Double-reflection transport (Wang et al. 2008) along the polyline; the holonomy angle θ
    between the transported and the initial normal is removed by rotating the frame at arc
    length s by −θ s/L. (A loop over curve points: transport is sequential; n is small.)
    """
    n = len(c)
    T = _tangents(c)
    a = np.array([1.0, 0.0, 0.0]) if abs(T[0, 0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    N = np.empty_like(c)
    N[0] = a - T[0] * (a @ T[0])
    N[0] /= np.linalg.norm(N[0])
    x = np.vstack([c, c[:1]])
    Tx = np.vstack([T, T[:1]])
    r = N[0]
    for i in range(n):
        v1 = x[i + 1] - x[i]
        c1 = v1 @ v1
        rL = r - (2 / c1) * (v1 @ r) * v1
        tL = Tx[i] - (2 / c1) * (v1 @ Tx[i]) * v1
        v2 = Tx[i + 1] - tL
        c2 = v2 @ v2
        r = rL - (2 / c2) * (v2 @ rL) * v2 if c2 > 1e-30 else rL
        r = r - Tx[i + 1] * (r @ Tx[i + 1])
        r /= np.linalg.norm(r)
        if i + 1 < n:
            N[i + 1] = r
    B0 = np.cross(T[0], N[0])
    theta = np.arctan2(r @ B0, r @ N[0])  # transported normal after one loop vs N[0]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    ang = -theta * s / curve_length(c)
    B = np.cross(T, N)
    Nc = np.cos(ang)[:, None] * N + np.sin(ang)[:, None] * B
    Bc = np.cross(T, Nc)
    return T, Nc, Bc


def tube_surface(curves: Curve | Sequence[Curve], radius: float,
                 segments: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Watertight, outward-oriented triangle surface (V, F) of the tubes of the given radius
    around each closed curve (one torus per component, concatenated)."""
    if isinstance(curves, np.ndarray) and curves.ndim == 2:
        curves = [curves]
    if radius <= 0:
        raise MeshError(f"tube radius must be positive, got {radius}")
    if segments < 3:
        raise MeshError(f"a tube needs at least 3 segments around, got {segments}")
    Vs, Fs, off = [], [], 0
    phi = 2 * np.pi * np.arange(segments) / segments
    for c in curves:
        _, N, B = parallel_frames(c)
        n = len(c)
        ring = (np.cos(phi)[None, :, None] * N[:, None, :]
                + np.sin(phi)[None, :, None] * B[:, None, :])
        V = (c[:, None, :] + radius * ring).reshape(-1, 3)
        i = np.arange(n)[:, None]
        j = np.arange(segments)[None, :]
        a = i * segments + j
        b = ((i + 1) % n) * segments + j
        a1 = i * segments + (j + 1) % segments
        b1 = ((i + 1) % n) * segments + (j + 1) % segments
        # (T, N, B) right-handed: the quad (a, a1, b1, b) has normal along +ring = outward
        F = np.concatenate([np.stack([a, a1, b1], -1).reshape(-1, 3),
                            np.stack([a, b1, b], -1).reshape(-1, 3)])
        if enclosed_volume(V, F) < 0:
            F = F[:, [0, 2, 1]]
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
    return np.concatenate(Vs), np.concatenate(Fs).astype(np.int64)


def enclosed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Signed enclosed volume Σ det[a, b, c]/6 of a closed triangle surface (> 0 if outward),
    computed about a point near the surface (:func:`..mesh.volumes.exact_offset`): far from
    the origin the determinants would cancel to noise."""
    V = np.asarray(V, dtype=np.float64)
    V = V - exact_offset(V)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def tube_volume_exact(curves: Sequence[Curve], radius: float, segments: int) -> float:
    """Pappus: enclosed volume of the polygonal tube ≈ (m/2) sin(2π/m) r² · L."""
    L = sum(curve_length(c) for c in curves)
    return 0.5 * segments * np.sin(2 * np.pi / segments) * radius**2 * L


# ---------------------------------------------------------------------- embeddedness
def curve_clearance(curves: Sequence[Curve], radius: float) -> tuple[float, tuple | None]:
    """Smallest distance between non-adjacent parts of the curves (and where).

    "Non-adjacent": on different components, or on one component with arc-length separation
    above π·radius. Returns ``(d, (comp_i, idx_i, comp_j, idx_j))`` for the closest such pair
    within distance 2·radius, or ``(inf, None)`` when there is none.
    """
    pts = np.concatenate(curves)
    comp = np.concatenate([np.full(len(c), k) for k, c in enumerate(curves)])
    idx = np.concatenate([np.arange(len(c)) for c in curves])
    ds = np.concatenate([np.linalg.norm(np.roll(c, -1, 0) - c, axis=1) for c in curves])
    s = np.concatenate([np.concatenate([[0.0], np.cumsum(np.linalg.norm(
        np.diff(c, axis=0), axis=1))]) for c in curves])
    L = np.array([curve_length(c) for c in curves])
    h = float(ds.max())
    pairs = cKDTree(pts).query_pairs(2 * radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.inf, None
    i, j = pairs[:, 0], pairs[:, 1]
    same = comp[i] == comp[j]
    sep = np.abs(s[i] - s[j])
    sep = np.minimum(sep, L[comp[i]] - sep)
    bad = ~same | (sep > np.pi * radius + h)
    if not bad.any():
        return np.inf, None
    i, j = i[bad], j[bad]
    d = np.linalg.norm(pts[i] - pts[j], axis=1)
    k = int(np.argmin(d))
    return float(d[k]), (int(comp[i[k]]), int(idx[i[k]]), int(comp[j[k]]), int(idx[j[k]]))


def check_tube_clearance(curves: Sequence[Curve], radius: float,
                         names: Sequence[str] | None = None) -> None:
    """Raise :class:`MeshError` naming the spot when the tube of this radius self-intersects:
    two non-adjacent curve points closer than 2·radius, or curvature above 1/radius."""
    names = list(names) if names else [f"component {k}" for k in range(len(curves))]
    for k, c in enumerate(curves):
        e = np.roll(c, -1, 0) - c
        t = e / np.linalg.norm(e, axis=1, keepdims=True)
        turn = np.arccos(np.clip(np.einsum("ij,ij->i", t, np.roll(t, 1, 0)), -1, 1))
        seg = 0.5 * (np.linalg.norm(e, axis=1) + np.roll(np.linalg.norm(e, axis=1), 1))
        kappa = turn / seg
        if kappa.max() * radius >= 1.0:
            i = int(np.argmax(kappa))
            raise MeshError(
                f"tube radius {radius:g} is too large for {names[k]}: its curvature radius is "
                f"{1 / kappa[i]:.4g} at point {i} ({np.round(c[i], 4).tolist()}); the tube would "
                "fold over itself. Use a smaller radius.")
    d, where = curve_clearance(curves, radius)
    if where is not None:
        ci, ii, cj, jj = where
        p, q = curves[ci][ii], curves[cj][jj]
        spot = (f"{names[ci]} point {ii} {np.round(p, 4).tolist()} and "
                f"{names[cj]} point {jj} {np.round(q, 4).tolist()}")
        raise MeshError(
            f"tube radius {radius:g} is too large: the tubes would intersect near {spot}, which "
            f"are only {d:.4g} apart (need > 2 × radius = {2 * radius:g}); use radius "
            f"< {d / 2:.4g}")


def max_tube_radius(curves: Sequence[Curve]) -> float:
    """Largest radius (to 1%) that passes :func:`check_tube_clearance`, by bisection."""
    lo, hi = 0.0, 0.5 * max(np.ptp(np.concatenate(curves), axis=0))
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        try:
            check_tube_clearance(curves, mid)
            lo = mid
        except MeshError:
            hi = mid
        if hi - lo < 0.01 * hi:
            break
    return lo


# ---------------------------------------------------------------------- meridians
def _segment_distance(x: np.ndarray, curves: Sequence[Curve]) -> np.ndarray:
    """Distance from each point x (k,3) to the union of the closed polylines (all segments)."""
    P = np.concatenate(curves)
    Q = np.concatenate([np.roll(c, -1, axis=0) for c in curves])
    d = Q - P
    w = x[:, None, :] - P[None, :, :]
    s = np.clip(np.einsum("kij,ij->ki", w, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return np.linalg.norm(w - s[..., None] * d[None], axis=2).min(axis=1)


def _container_room(c: np.ndarray, N: np.ndarray, B: np.ndarray,
                    box: tuple[np.ndarray, np.ndarray] | None,
                    ball: tuple[np.ndarray, float] | None) -> np.ndarray:
    """Largest ρ for which the circle c + ρ(cos φ N + sin φ B) stays in the container.

    Box [lo, hi]: along axis k the circle reaches c_k ± ρ·sqrt(N_k² + B_k²). Ball (center m,
    radius R): max_φ |c − m + ρ v(φ)|² = |c−m|² + 2ρ a + ρ² with a = |((c−m)·N, (c−m)·B)|, so
    ρ = −a + sqrt(a² + R² − |c−m|²)."""
    room = np.full(len(c), np.inf)
    if box is not None:
        lo, hi = np.asarray(box[0], float), np.asarray(box[1], float)
        e = np.sqrt(N**2 + B**2)
        with np.errstate(divide="ignore"):
            r = np.where(e > 1e-12, np.minimum(hi - c, c - lo) / np.maximum(e, 1e-300), np.inf)
        room = np.minimum(room, r.min(axis=1))
    if ball is not None:
        m, R = np.asarray(ball[0], float), float(ball[1])
        x = c - m
        a = np.hypot(np.einsum("ij,ij->i", x, N), np.einsum("ij,ij->i", x, B))
        disc = a**2 + R**2 - np.einsum("ij,ij->i", x, x)
        room = np.minimum(room, np.where(disc > 0, -a + np.sqrt(np.maximum(disc, 0)), -np.inf))
    return room


def meridians(curves: Sequence[Curve], radius: float, n: int = 32,
              box: tuple[np.ndarray, np.ndarray] | None = None,
              ball: tuple[np.ndarray, float] | None = None) -> list[np.ndarray]:
    """One small circle around each component, in the normal plane at a point c_i, linking that
    component once and the others not at all, inside the container and outside every tube.

    With D_i the distance from c_i to the non-adjacent parts of the link and W_i the room to
    the container wall (:func:`_container_room`; ``box`` = (lo, hi), ``ball`` = (center,
    radius) — for a polyhedral ball pass its inradius), the circle of radius ρ has a gap ρ − r
    to its own tube and at least U_i − ρ, U_i = min(D_i − r, W_i), to everything else; ρ =
    (r + U_i)/2 equalizes them (capped at 1.6 r), at the point maximizing that gap. Each circle
    is checked against the exact polyline distance and the container; :class:`MeshError` if no
    point has room."""
    pts = np.concatenate(curves)
    comp = np.concatenate([np.full(len(c), k) for k, c in enumerate(curves)])
    offs = np.concatenate([[0], np.cumsum([len(x) for x in curves])])
    tree = cKDTree(pts)
    out = []
    phi = 2 * np.pi * np.arange(n) / n
    ring = np.stack([np.cos(phi), np.sin(phi)], 1)
    for k, c in enumerate(curves):
        T, N, B = parallel_frames(c)
        L = curve_length(c)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
        dd, ii = tree.query(c, k=min(len(pts), 64))
        own = comp[ii] == k
        jj = np.clip(np.where(own, ii - offs[k], 0), 0, len(c) - 1)
        sep = np.abs(s[:, None] - s[jj])
        sep = np.minimum(sep, L - sep)
        sep_ok = ~own | (sep > np.pi * radius + 2 * L / len(c))
        D = np.where(sep_ok, dd, np.inf).min(axis=1)
        D = np.where(np.isfinite(D), D, dd[:, -1])  # lower bound when all 64 are adjacent
        U = np.minimum(D - radius, _container_room(c, N, B, box, ball))
        gap = np.minimum(0.5 * (U - radius), 0.6 * radius)
        best = None
        for i in np.argsort(-gap)[:8]:  # a few candidates, best first
            if gap[i] <= 0.02 * radius:
                break
            rho = radius + gap[i]
            m = c[i] + rho * (ring[:, :1] * N[i] + ring[:, 1:] * B[i])
            inside = True
            if box is not None:
                inside = bool((m > np.asarray(box[0])).all() and (m < np.asarray(box[1])).all())
            if ball is not None:
                inside &= bool(np.linalg.norm(m - np.asarray(ball[0]), axis=1).max()
                               < float(ball[1]))
            if inside and _segment_distance(m, curves).min() > radius + 0.5 * gap[i]:
                best = m
                break
        if best is None:
            raise MeshError(
                f"no room for a meridian around component {k}: the tube (radius {radius:g}) "
                "nearly touches the container or another tube everywhere; enlarge the margin "
                "or use a thinner tube")
        out.append(best)
    return out
