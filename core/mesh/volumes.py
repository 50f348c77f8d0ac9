"""Tet volumes and edge lengths in passes over contiguous coordinate rows (used by
:meth:`.TetMesh.from_arrays`; :func:`signed_volumes` is the convention of :mod:`.tetmesh`)."""

from __future__ import annotations

import numpy as np


def edge_vectors(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x1-x0, x2-x0, x3-x0 of (m,4,3) corners, each as (3,m) contiguous coordinate rows."""
    d = corners[:, 1:, :] - corners[:, :1, :]
    return tuple(np.ascontiguousarray(d[:, k, :].T) for k in range(3))


def edge_rows(points: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`edge_vectors` of ``points[tets]`` without forming the (m,4,3) corners."""
    pt, tt = np.ascontiguousarray(points.T), np.ascontiguousarray(tets.T)
    x0 = pt[:, tt[0]]
    return tuple(pt[:, tt[k]] - x0 for k in range(1, 4))


def signed_volumes(corners: np.ndarray) -> np.ndarray:
    """Signed Euclidean volumes det[x1-x0, x2-x0, x3-x0]/6 of tets given as (m,4,3) corners:
    d1 · (d2 × d3) in passes over contiguous coordinate rows, summed as (x + z) + y (the order
    of the former ``einsum``: the same bits on numpy 1.24, 1.26 and 2.3)."""
    return volumes_from_edges(*edge_vectors(corners))


def volumes_from_edges(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    cx = b[1] * c[2] - b[2] * c[1]
    cy = b[2] * c[0] - b[0] * c[2]
    cz = b[0] * c[1] - b[1] * c[0]
    return ((a[0] * cx + a[2] * cz) + a[1] * cy) / 6.0


def longest_edges(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(m,) longest of the six edge lengths, from the three edge vectors at corner 0."""
    def sq(u):
        return u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    l2 = np.maximum(np.maximum(sq(a), sq(b)), sq(c))
    for u, v in ((b, a), (c, a), (c, b)):
        l2 = np.maximum(l2, sq(u - v))
    return np.sqrt(l2)


def exact_offset(points: np.ndarray) -> np.ndarray:
    """A translation that brings ``points`` near the origin and is exact in floating point:
    the bounding box's centre rounded to a multiple of a power of two at least the box's size,
    or zero when the box is not farther from the origin than its size. ``points - offset``
    and ``(points - offset) + offset`` then lose no bits, and geometry far from the origin
    (a model at 1e9) is computed where the coordinates keep their precision."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0 or not np.isfinite(P).all():
        return np.zeros(3)
    lo, hi = P.min(axis=0), P.max(axis=0)
    extent = float((hi - lo).max())
    centre = 0.5 * (lo + hi)
    if float(np.abs(centre).max()) <= max(extent, 1e-300):
        return np.zeros(3)
    step = 2.0 ** np.ceil(np.log2(max(extent, 1e-300)))
    return np.round(centre / step) * step
