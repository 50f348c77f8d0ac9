"""Closed triangle surfaces going into the meshers (stage 0 input): simple shapes and checks.

Builders for the boxes, icospheres and voxel unions that bound solids and containers
(:func:`box_surface`, :func:`sphere_surface`, :func:`voxel_surface`, all outward oriented), and
the checks every input surface passes before meshing: closed, manifold, consistently oriented,
non-degenerate (:func:`check_closed_surface`), free of self-intersections
(:func:`check_self_intersection`, Möller–Trumbore on k-d tree candidate pairs) and enclosing a
non-zero volume; :func:`surface_components` counts the expected boundary components.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..mesh.errors import count_of, name_some
from ..mesh.tetmesh import MeshError
from ..mesh.trisurf import flat_triangles
from . import knots as kn


# ---------------------------------------------------------------------- simple surfaces
def box_surface(lo: Sequence[float], hi: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The 12-triangle boundary of the box [lo, hi], outward oriented."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
    V = lo + c * (hi - lo)
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    if kn.enclosed_volume(V, F) < 0:
        F = F[:, [0, 2, 1]]
    return V, F


def sphere_surface(center: Sequence[float], radius: float,
                   subdivisions: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Icosphere (20·4^s triangles) of the given radius, outward oriented."""
    g = (1 + 5**0.5) / 2
    V = np.array([[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g],
                  [0, -1, -g], [0, 1, -g], [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]],
                 dtype=float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    from .gmsh_bridge import midpoint_subdivide  # pure numpy; gmsh itself loads lazily

    for _ in range(subdivisions):
        V, F = midpoint_subdivide(V, F)
    V = V / np.linalg.norm(V, axis=1, keepdims=True) * radius + np.asarray(center, float)
    if kn.enclosed_volume(V, F) < 0:
        F = F[:, [0, 2, 1]]
    return V, F


def voxel_surface(occupied: np.ndarray, size: float = 1.0,
                  origin: Sequence[float] = (0, 0, 0)) -> tuple[np.ndarray, np.ndarray]:
    """Outward boundary surface of a union of grid cubes (``occupied`` (nx,ny,nz) bool, cubes
    of edge ``size``). Watertight; manifold as long as no two cubes touch only along an edge
    or a corner."""
    occ = np.pad(np.asarray(occupied, bool), 1)
    shape = np.array(occ.shape) + 1
    quads = []
    # unit cube corner offsets of the face normal to axis a at the +side
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        diff = occ[tuple(slice(1, None) if k == a else slice(None) for k in range(3))].astype(
            np.int8) - occ[tuple(slice(None, -1) if k == a else slice(None)
                                 for k in range(3))].astype(np.int8)
        for sign in (-1, 1):  # -1: occupied below (normal +a); +1: occupied above (normal -a)
            idx = np.argwhere(diff == sign)
            if idx.size == 0:
                continue
            base = idx.copy()
            base[:, a] += 1
            eb, ec = np.eye(3, dtype=np.int64)[b], np.eye(3, dtype=np.int64)[c]
            q = np.stack([base, base + eb, base + eb + ec, base + ec], 1)  # normal +a
            if sign == 1:
                q = q[:, ::-1]
            quads.append(q)
    Q = np.concatenate(quads)  # (k,4,3) lattice points
    key = (Q[..., 0] * shape[1] + Q[..., 1]) * shape[2] + Q[..., 2]
    uk, inv = np.unique(key.ravel(), return_inverse=True)
    inv = inv.reshape(-1, 4)
    P = np.stack([uk // (shape[1] * shape[2]), (uk // shape[2]) % shape[1], uk % shape[2]], 1)
    V = (P - 1) * size + np.asarray(origin, float)
    F = np.concatenate([inv[:, [0, 1, 2]], inv[:, [0, 2, 3]]])
    if kn.enclosed_volume(V, F) < 0:
        F = F[:, [0, 2, 1]]
    return V, F


# ---------------------------------------------------------------------- surface checks
def _edges_of(F: np.ndarray) -> np.ndarray:
    return np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])


def surface_components(F: np.ndarray, n_vertices: int) -> tuple[int, np.ndarray]:
    """Connected components of a triangle surface (through shared vertices): count, labels
    per face."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = _edges_of(F)
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    n, lab = connected_components(g, directed=False)
    used = np.unique(F)
    relabel = -np.ones(n, dtype=np.int64)
    u = np.unique(lab[used])
    relabel[u] = np.arange(len(u))
    return len(u), relabel[lab[F[:, 0]]]


def _edge_defect(what: str, state: str, keys: np.ndarray, how: str, V: np.ndarray, n: int,
                 fix: str) -> MeshError:
    """One error for a set of bad edges (keys a·n + b): how many, where the first one is (in
    the user's coordinates), what to do; the edge itself goes to ``detail`` (``--verbose``)."""
    a, b = int(keys[0] // n), int(keys[0] % n)
    return MeshError(f"{what} is {state}: {len(keys)} edges {how} (e.g. near "
                     f"{np.round(V[a], 4).tolist()}); {fix}", detail=f"edge {[a, b]}")


def check_surface_arrays(V: np.ndarray, F: np.ndarray, what: str = "surface"
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(V, F) as arrays after the checks any computation on them needs first: shapes V (n,3)
    and F (k,3) with k >= 4, indices in range, every coordinate finite (a NaN or inf would
    reach numpy as a warning before any message). Raises :class:`MeshError`."""
    V = np.asarray(V, float)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) < 4:
        raise MeshError(f"{what}: need V (n,3) and at least 4 triangles F (k,3), got "
                        f"{V.shape}, {F.shape}")
    if F.min() < 0 or F.max() >= len(V):
        raise MeshError(f"{what}: triangle vertex index out of range")
    bad = np.flatnonzero(~np.isfinite(V).all(axis=1))
    if len(bad):
        raise MeshError(f"{what}: {count_of(len(bad), 'vertex has', 'vertices have')} a "
                        f"coordinate that is not a finite number (the first: "
                        f"{V[bad[0]].tolist()})", detail=name_some(bad, "vertices"))
    return V, F


def check_closed_surface(V: np.ndarray, F: np.ndarray, what: str = "surface") -> None:
    """Raise :class:`MeshError` unless (V, F) is a closed, consistently oriented, manifold
    triangle surface with finite coordinates and non-degenerate triangles."""
    V, F = check_surface_arrays(V, F, what)
    bad = flat_triangles(V, F)
    if len(bad):
        raise MeshError(f"{what} has {len(bad)} faces of zero area (e.g. near "
                        f"{np.round(V[F[bad[0], 0]], 4).tolist()}); merge or delete them",
                        detail=f"triangle {int(bad[0])}")
    e = _edges_of(F).astype(np.int64)
    n = len(V)
    key_dir = e[:, 0] * n + e[:, 1]
    key = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
    uk, cnt = np.unique(key, return_counts=True)
    if (cnt == 1).any():
        k = uk[cnt == 1]
        raise _edge_defect(what, "open", k, "lie on only one face", V, n,
                           "close the holes (make it watertight)")
    if (cnt > 2).any():
        k = uk[cnt > 2]
        raise _edge_defect(what, "non-manifold", k, "lie on more than two faces", V, n,
                           "separate the parts that touch there")
    ud, cd = np.unique(key_dir, return_counts=True)
    if (cd > 1).any():
        k = ud[cd > 1]
        raise _edge_defect(what, "not consistently oriented", k,
                           "are used twice in the same direction", V, n,
                           "make the normals consistent (recalculate them outside)")


def check_self_intersection(V: np.ndarray, F: np.ndarray, what: str = "surface",
                            plural: bool = False) -> None:
    """Raise :class:`MeshError` if two triangles without a common vertex intersect (``what``
    names the surface, or with ``plural`` the surfaces).

    Candidate pairs come from a k-d tree on triangle centroids (within the sum of circumradii);
    each edge of one triangle is tested against the other triangle (Möller–Trumbore)."""
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    C = V[F].mean(axis=1)
    rad = np.linalg.norm(V[F] - C[:, None, :], axis=2).max(axis=1)
    pairs = cKDTree(C).query_pairs(2 * rad.max(), output_type="ndarray")
    if len(pairs) == 0:
        return
    i, j = pairs[:, 0], pairs[:, 1]
    near = np.linalg.norm(C[i] - C[j], axis=1) <= rad[i] + rad[j]
    i, j = i[near], j[near]
    share = (F[i][:, :, None] == F[j][:, None, :]).any(axis=(1, 2))
    i, j = i[~share], j[~share]
    if len(i) == 0:
        return
    hit = np.zeros(len(i), dtype=bool)
    for a, b in ((i, j), (j, i)):
        for k in range(3):
            p, q = V[F[a, k]], V[F[a, (k + 1) % 3]]
            hit |= _segment_hits_triangle(p, q, V[F[b, 0]], V[F[b, 1]], V[F[b, 2]])
    if hit.any():
        k = int(np.flatnonzero(hit)[0])
        verb = "intersect each other or themselves" if plural else "intersects itself"
        raise MeshError(f"{what} {verb} near {np.round(C[i[k]], 4).tolist()} "
                        f"({int(hit.sum())} pairs of faces cross); separate or repair the "
                        "crossing parts",
                        detail=f"triangles {int(i[k])} and {int(j[k])}")


def _segment_hits_triangle(p, q, a, b, c, eps: float = 1e-12) -> np.ndarray:
    d = q - p
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > eps * (np.linalg.norm(d, axis=1) * np.linalg.norm(e1, axis=1)
                              * np.linalg.norm(e2, axis=1) + 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p - a
    u = inv * np.einsum("ij,ij->i", s, h)
    qv = np.cross(s, e1)
    v = inv * np.einsum("ij,ij->i", d, qv)
    t = inv * np.einsum("ij,ij->i", e2, qv)
    tol = 1e-9
    return ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol) & (t >= tol) & (t <= 1 - tol)


def check_input_surface(V, F, what: str) -> float:
    check_closed_surface(V, F, what)
    vol = kn.enclosed_volume(np.asarray(V, float), np.asarray(F))
    scale = float(np.ptp(np.asarray(V, float), axis=0).max())
    if abs(vol) <= 1e-9 * scale**3:
        raise MeshError(f"{what} encloses zero volume (flat or folded onto itself)")
    return vol
