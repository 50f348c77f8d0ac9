"""Named knot and link families as closed space curves (the presets' `curve = ...`).

Each family returns a list of closed polylines (n,3), uniformly resampled by arc length, with
the last point joined to the first. Knot types are checked in tests/knot_invariants.py
(Alexander polynomials, linking numbers of diagrams).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..mesh.polylines import arc_length, at_arc_length
from ..mesh.tetmesh import MeshError

Curve = np.ndarray  #: (n,3) closed polyline, last point joined to the first


def resample_closed(points: np.ndarray, n: int) -> np.ndarray:
    """Resample a closed polyline at ``n`` points equally spaced in arc length."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3:
        raise MeshError(f"a closed curve needs at least 3 points of shape (n,3), got {p.shape}")
    if np.allclose(p[0], p[-1]):
        p = p[:-1]
    q, s = arc_length(p)
    if (np.diff(s) <= 0).any():
        q, s = arc_length(p[np.flatnonzero(np.diff(s) > 0)])
    L = s[-1]
    if L <= 0:
        raise MeshError("the curve has zero length")
    return at_arc_length(q, s, np.arange(n) * (L / n))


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


def knot_5_2_lissajous(n: int = 400) -> list[Curve]:
    """Three-twist knot 5_2 as the Lissajous knot (3, 2, 7) with phases (0.7, 0.2, 0),
    scaled by 2: (2 cos(3t + 0.7), 2 cos(2t + 0.2), 2 cos 7t). Long (length 66) for its
    largest tube radius 0.12: meshing it is slow; :func:`knot_5_2` is compact."""
    return [_sample(lambda t: 2.0 * np.stack([np.cos(3 * t + 0.7), np.cos(2 * t + 0.2),
                                              np.cos(7 * t)], 1), n)]


def closed_braid(word: Sequence[int], strands: int, R: float = 2.0, spacing: float = 0.7,
                 height: float = 0.4, per_crossing: int = 32) -> list[Curve]:
    """Closure of a braid in a solid torus around the z-axis: generator ±i (1-based) crosses
    the strands at radial positions i-1 and i (for +i the one moving outwards passes over).
    Positions sit ``spacing`` apart around radius R; crossings bump by ±``height`` in z.
    Returns one closed curve per cycle of the braid's permutation."""
    steps = len(word)
    pos = np.arange(strands)  # strand id at each position
    segs = {j: [] for j in range(strands)}  # per strand: sampled (theta, rho, z) pieces
    s = np.linspace(0.0, 1.0, per_crossing, endpoint=False)
    ease = 0.5 - 0.5 * np.cos(np.pi * s)
    for k, g in enumerate(word):  # a handful of crossings: not a loop over simplices
        i = abs(int(g))
        if not 1 <= i < strands:
            raise ValueError(f"braid generator {g} needs 1 <= |g| < {strands}")
        theta = 2 * np.pi * (k + s) / steps
        new = pos.copy()
        new[i - 1], new[i] = pos[i], pos[i - 1]
        for p in range(strands):
            rho = np.full_like(s, float(p))
            z = np.zeros_like(s)
            if p in (i - 1, i):
                q = i if p == i - 1 else i - 1
                rho = p + (q - p) * ease
                over = (q > p) == (g > 0)
                z = (1.0 if over else -1.0) * height * np.sin(np.pi * s) ** 2
            segs[pos[p]].append((p, np.stack([theta, rho, z], 1)))
        pos = new
    # strand j ends the word at position where(pos == j); the closure continues from there
    start_of = {j: segs[j][0][0] for j in range(strands)}
    end_pos = {int(pos[p]): p for p in range(strands)}  # strand -> final position
    by_start = {start_of[j]: j for j in range(strands)}
    curves, seen = [], set()
    for j0 in range(strands):
        if j0 in seen:
            continue
        pieces, j = [], j0
        while j not in seen:
            seen.add(j)
            pieces += [p for _, p in segs[j]]
            j = by_start[end_pos[j]]
        tr = np.concatenate(pieces)
        r = R + (tr[:, 1] - (strands - 1) / 2) * spacing
        pts = np.stack([r * np.cos(tr[:, 0]), r * np.sin(tr[:, 0]), tr[:, 2]], 1)
        curves.append(resample_closed(pts, max(64, 8 * per_crossing * len(pieces) // 8)))
    return curves


def knot_5_2(n: int = 384) -> list[Curve]:
    """Three-twist knot 5_2 as the closed 3-braid σ1³ σ2 σ1⁻¹ σ2 (KnotInfo's braid word):
    compact (length ≈ 40 around radius 2), verified by its Alexander polynomial 2 − 3t + 2t²."""
    (c,) = closed_braid([1, 1, 1, 2, -1, 2], 3, R=2.0, spacing=0.7, height=0.4)
    return [resample_closed(c, n)]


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
    "knot-5-2-lissajous": knot_5_2_lissajous,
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


