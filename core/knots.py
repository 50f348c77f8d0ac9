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

from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from .mesh import MeshError

Curve = np.ndarray  #: (n,3) closed polyline, last point joined to the first


# ---------------------------------------------------------------------- resampling
def resample_closed(points: np.ndarray, n: int) -> np.ndarray:
    """Resample a closed polyline at ``n`` points equally spaced in arc length."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
        raise MeshError(f"a closed curve needs at least 3 points of shape (n,3), got {p.shape}")
    if np.allclose(p[0], p[-1]):
        p = p[:-1]
    q = np.vstack([p, p[:1]])
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    if (seg <= 0).any():
        keep = np.flatnonzero(seg > 0)
        p = p[keep]
        q = np.vstack([p, p[:1]])
        seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    L = s[-1]
    if L <= 0:
        raise MeshError("the curve has zero length")
    t = np.arange(n) * (L / n)
    return np.stack([np.interp(t, s, q[:, k]) for k in range(3)], axis=1)


def curve_length(c: Curve) -> float:
    """Length of the closed polyline."""
    return float(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1).sum())


def _sample(f: Callable[[np.ndarray], np.ndarray], n: int, dense: int = 4096) -> Curve:
    t = np.linspace(0.0, 2 * np.pi, dense, endpoint=False)
    return resample_closed(f(t), n)


# ---------------------------------------------------------------------- curves
def unknot(radius: float = 1.0, n: int = 128) -> list[Curve]:
    """A round circle of the given radius in the xy-plane."""
    return [_sample(lambda t: np.stack([radius * np.cos(t), radius * np.sin(t),
                                        0 * t], 1), n)]


def torus_link(p: int, q: int, R: float = 2.0, r: float = 1.0, n: int = 256) -> list[Curve]:
    """Torus knot / link T(p,q) on the torus of radii (R, r): p turns around the z-axis and q
    around the core circle; gcd(p,q) = d components, each T(p/d, q/d)."""
    if p < 1 or q < 1:
        raise MeshError("torus knot needs p, q >= 1")
    d = int(np.gcd(p, q))
    a, b = p // d, q // d
    out = []
    for k in range(d):
        ph = 2 * np.pi * k / p  # evenly spaced parallel copies: tube angle + 2πk/(a d)

        def f(t: np.ndarray, ph: float = ph) -> np.ndarray:
            rho = R + r * np.cos(b * t + ph)
            return np.stack([rho * np.cos(a * t), rho * np.sin(a * t),
                             r * np.sin(b * t + ph)], 1)

        out.append(_sample(f, n))
    return out


def torus_knot(p: int, q: int, R: float = 2.0, r: float = 1.0, n: int = 256) -> list[Curve]:
    """Torus knot T(p,q) (p, q coprime); see :func:`torus_link`."""
    if np.gcd(p, q) != 1:
        raise MeshError(f"T({p},{q}) is a link (gcd {np.gcd(p, q)}); use torus_link")
    return torus_link(p, q, R, r, n)


def trefoil(elongation: float = 1.0, n: int = 256) -> list[Curve]:
    """Trefoil (sin t + 2 sin 2t, cos t − 2 cos 2t, −e sin 3t); ``elongation`` e > 1 stretches
    it vertically (paper Fig. 4, bottom left vs right)."""
    return [_sample(lambda t: np.stack([np.sin(t) + 2 * np.sin(2 * t),
                                        np.cos(t) - 2 * np.cos(2 * t),
                                        -elongation * np.sin(3 * t)], 1), n)]


def figure_eight(n: int = 256) -> list[Curve]:
    """Figure-eight knot 4_1: ((2 + cos 2t) cos 3t, (2 + cos 2t) sin 3t, sin 4t)."""
    return [_sample(lambda t: np.stack([(2 + np.cos(2 * t)) * np.cos(3 * t),
                                        (2 + np.cos(2 * t)) * np.sin(3 * t),
                                        np.sin(4 * t)], 1), n)]


def cinquefoil(n: int = 320) -> list[Curve]:
    """Cinquefoil 5_1 = T(2,5)."""
    return torus_link(2, 5, R=2.0, r=1.0, n=n)


def knot_5_2(n: int = 400) -> list[Curve]:
    """Three-twist knot 5_2 as the Lissajous knot (3, 2, 7) with phases (0.7, 0.2, 0),
    scaled by 2: (2 cos(3t + 0.7), 2 cos(2t + 0.2), 2 cos 7t)."""
    return [_sample(lambda t: 2.0 * np.stack([np.cos(3 * t + 0.7), np.cos(2 * t + 0.2),
                                              np.cos(7 * t)], 1), n)]


def hopf_link(n: int = 128) -> list[Curve]:
    """Hopf link: unit circles in the xy-plane at 0 and in the xz-plane at (1,0,0); the
    distance between them is 1 everywhere."""
    a = _sample(lambda t: np.stack([np.cos(t), np.sin(t), 0 * t], 1), n)
    b = _sample(lambda t: np.stack([1 + np.cos(t), 0 * t, np.sin(t)], 1), n)
    return [a, b]


def borromean_rings(n: int = 192) -> list[Curve]:
    """Borromean rings: ellipses with semi-axes (2, 1) in three orthogonal planes."""
    return [
        _sample(lambda t: np.stack([2 * np.cos(t), np.sin(t), 0 * t], 1), n),
        _sample(lambda t: np.stack([0 * t, 2 * np.cos(t), np.sin(t)], 1), n),
        _sample(lambda t: np.stack([np.sin(t), 0 * t, 2 * np.cos(t)], 1), n),
    ]


def torus_link_2_4(n: int = 256) -> list[Curve]:
    """Torus link T(2,4): two components, linking number 2."""
    return torus_link(2, 4, R=2.0, r=1.0, n=n)


def whitehead_link(n: int = 400) -> list[Curve]:
    """Whitehead link: component A is a circle of radius 1.3 in the xz-plane around (2,0,0);
    component B is the Whitehead double pattern in a thin solid torus around the circle of
    radius 2 in the xy-plane: a long loop whose two lanes run around the torus (winding 0,
    linking number 0 with A) and hook into each other in a clasp at azimuth π."""
    a = _sample(lambda t: np.stack([2 + 1.3 * np.cos(t), 0 * t, 1.3 * np.sin(t)], 1), n // 3)
    h, s = 0.6, 0.6  # clasp half-overlap (radians of azimuth), lane offset

    def f(t: np.ndarray) -> np.ndarray:
        # t in [0, 2π): first lane forward (u: 0 -> 1), second lane backward (u: 1 -> 0),
        # azimuth phi(u) from π + h (hook A tip) around to 3π - h + 2h = 3π + h (hook B tip).
        t = np.mod(t, 2 * np.pi)
        fwd = t < np.pi
        u = np.where(fwd, t / np.pi, 2 - t / np.pi)  # 0 at hook A tip, 1 at hook B tip
        side = np.where(fwd, 1.0, -1.0)
        # hook tips are half circles: the lane offset shrinks to 0 at the tips
        tip = 0.08
        wa = np.clip(u / tip, 0, 1)
        wb = np.clip((1 - u) / tip, 0, 1)
        w = np.sqrt(1 - (1 - wa) ** 2) * np.sqrt(1 - (1 - wb) ** 2)
        phi = (np.pi - h) + u * (2 * np.pi + 2 * h)
        # lanes vertical near hook A (u small), horizontal near hook B, turning in between
        ang = (np.pi / 2) * np.clip((u - 0.25) / 0.5, 0, 1)
        du = side * s * w * np.sin(ang)  # radial offset
        dv = side * s * w * np.cos(ang)  # vertical offset
        rho = 2.0 + du
        return np.stack([rho * np.cos(phi), rho * np.sin(phi), dv], 1)

    return [a, _sample(f, n)]


#: named curve families: name -> function(**params) -> list of components
CURVES: dict[str, Callable[..., list[Curve]]] = {
    "unknot": unknot,
    "trefoil": trefoil,
    "figure-eight": figure_eight,
    "cinquefoil": cinquefoil,
    "knot-5-2": knot_5_2,
    "torus-knot": torus_knot,
    "torus-link": torus_link,
    "hopf-link": hopf_link,
    "whitehead-link": whitehead_link,
    "borromean-rings": borromean_rings,
    "torus-link-2-4": torus_link_2_4,
}


def make_curves(name: str, **params) -> list[Curve]:
    """Curves of a named family (``CURVES``) with its parameters."""
    if name not in CURVES:
        raise MeshError(f"unknown curve {name!r}; known: {', '.join(sorted(CURVES))}")
    try:
        return CURVES[name](**params)
    except TypeError as exc:
        raise MeshError(f"bad parameters for curve {name!r}: {exc}") from exc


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
    """Signed enclosed volume Σ det[a, b, c]/6 of a closed triangle surface (> 0 if outward)."""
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
def meridians(curves: Sequence[Curve], radius: float, n: int = 32) -> list[np.ndarray]:
    """One small circle around each component (in its normal plane, at the point farthest from
    the other parts of the link), of radius between the tube radius and the clearance, so it
    lies in the complement of the tubes and links only its own component, once."""
    pts = np.concatenate(curves)
    comp = np.concatenate([np.full(len(c), k) for k, c in enumerate(curves)])
    s_all = [np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
             for c in curves]
    out = []
    phi = 2 * np.pi * np.arange(n) / n
    for k, c in enumerate(curves):
        T, N, B = parallel_frames(c)
        L = curve_length(c)
        # distance from each point of c to points that are not adjacent to it
        tree = cKDTree(pts)
        dd, ii = tree.query(c, k=min(len(pts), 64))
        s = s_all[k]
        sep_ok = np.ones_like(dd, dtype=bool)
        own = comp[ii] == k
        off = np.concatenate([[0], np.cumsum([len(x) for x in curves])])[k]
        jj = np.where(own, ii - off, 0)
        sep = np.abs(s[:, None] - s[np.clip(jj, 0, len(c) - 1)])
        sep = np.minimum(sep, L - sep)
        sep_ok = ~own | (sep > np.pi * radius + 2 * L / len(c))
        D = np.where(sep_ok, dd, np.inf).min(axis=1)
        D = np.where(np.isfinite(D), D, dd[:, -1])
        i = int(np.argmax(D))
        rho = min(0.5 * D[i], 1.6 * radius) if D[i] > 2 * radius else 1.25 * radius
        out.append(c[i] + rho * (np.cos(phi)[:, None] * N[i] + np.sin(phi)[:, None] * B[i]))
    return out


def linking_number(a: Curve, b: Curve) -> float:
    """Gauss linking integral of two closed polylines (midpoint rule on segment pairs)."""
    da = np.roll(a, -1, 0) - a
    db = np.roll(b, -1, 0) - b
    ma = a + 0.5 * da
    mb = b + 0.5 * db
    r = ma[:, None, :] - mb[None, :, :]
    num = np.einsum("ijk,ijk->ij", np.cross(da[:, None, :], db[None, :, :]), r)
    return float((num / np.linalg.norm(r, axis=2) ** 3).sum() / (4 * np.pi))
