"""Geometry of triangle surfaces (V (n,3), F (f,3)) shared by the stages, meshing and scripts.

For a triangle (a, b, c) the face vector is n_T = (b − a) × (c − a): normal to T by the
right-hand rule of its vertex order, of length 2|T|. The area-weighted vertex normal is
N_i = Σ_{T ∋ i} n_T (twice the area-weighted sum of unit face normals). A triangle is *flat*
(zero area) when |n_T| ≤ ``FLAT_AREA`` · s², s the largest side of the bounding box of V.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FLAT_AREA", "face_vectors", "flat_triangles", "vertex_normals"]

#: a triangle is flat when twice its area is at most this × (largest bounding-box side)²
FLAT_AREA = 1e-14


def face_vectors(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(f,3) face vectors n_T = (b − a) × (c − a): along the normal, of length 2|T|."""
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(n,3) area-weighted vertex normals N_i = Σ_{T ∋ i} n_T, not normalized (zero at vertices
    in no triangle). One unbuffered scatter-add over the 3f corners, corner 0 of every
    triangle first, then corners 1 and 2 (the summation order of the former per-corner loops,
    so the result is the same to the bit)."""
    F = np.asarray(F, dtype=np.int64)
    N = np.zeros((len(V), 3))
    np.add.at(N, F.T.ravel(), np.tile(face_vectors(V, F), (3, 1)))
    return N


def flat_triangles(V: np.ndarray, F: np.ndarray, area: float = FLAT_AREA) -> np.ndarray:
    """Indices of the flat (zero-area) triangles: |n_T| ≤ ``area`` · s² (module doc; a larger
    ``area`` finds nearly flat ones)."""
    area2 = np.linalg.norm(face_vectors(V, F), axis=1)
    scale = float(np.ptp(V, axis=0).max()) if len(V) else 1.0
    return np.flatnonzero(area2 <= area * (scale or 1.0) ** 2)
