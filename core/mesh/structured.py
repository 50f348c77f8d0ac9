"""Structured tet meshes: boxes and the flat 3-torus (periodic box), for tests and references.

Each grid cube is split into the 6 Freudenthal (Kuhn) tets along its main diagonal, one per
permutation π of the axes: 0 → e_π0 → e_π0 + e_π1 → (1,1,1). Neighbouring cubes then match
face to face, and the periodic version glues opposite faces of the box by translations.
"""

from __future__ import annotations

import itertools

import numpy as np

from .tetmesh import TetMesh

_PERMS = np.array(list(itertools.permutations(range(3))), dtype=np.int64)


def kuhn_offsets() -> np.ndarray:
    """(6,4,3) integer corner offsets of the 6 Kuhn tets of the unit cube."""
    out = np.zeros((6, 4, 3), dtype=np.int64)
    for k, p in enumerate(_PERMS):
        for step in range(3):
            out[k, step + 1] = out[k, step]
            out[k, step + 1, p[step]] += 1
    return out


def _grid(n: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Integer corner coordinates (m,4,3) of all Kuhn tets of an n0 x n1 x n2 grid."""
    cells = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    off = kuhn_offsets()
    corners = cells[:, None, None, :] + off[None]  # (cells,6,4,3)
    return corners.reshape(-1, 4, 3), cells


def box_mesh(n: int | tuple[int, int, int] = 8,
             size: float | tuple[float, float, float] = 1.0,
             origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> TetMesh:
    """The box [0,size] (per axis) with n cubes per axis, 6 tets each."""
    n3 = (n, n, n) if isinstance(n, int) else tuple(n)
    s3 = np.broadcast_to(np.asarray(size, dtype=np.float64), (3,))
    corners, _ = _grid(n3)
    dims = np.array(n3) + 1
    vid = (corners[..., 0] * dims[1] + corners[..., 1]) * dims[2] + corners[..., 2]
    grid = np.stack(np.meshgrid(*[np.arange(k) for k in dims], indexing="ij"), -1).reshape(-1, 3)
    points = grid * (s3 / np.array(n3)) + np.asarray(origin)
    return TetMesh.from_arrays(points, vid, name="box")


def torus3_mesh(n: int | tuple[int, int, int] = 6,
                size: float | tuple[float, float, float] = 1.0) -> TetMesh:
    """The flat 3-torus R³ / (size·Z³) as a glued mesh: opposite faces identified by
    translation. Needs n >= 3 per axis so that vertex ids form a simplicial complex."""
    n3 = (n, n, n) if isinstance(n, int) else tuple(n)
    if min(n3) < 3:
        raise ValueError("the periodic grid needs at least 3 cells per axis")
    s3 = np.broadcast_to(np.asarray(size, dtype=np.float64), (3,))
    corners, _ = _grid(n3)
    dims = np.array(n3)
    w = corners % dims
    vid = (w[..., 0] * dims[1] + w[..., 1]) * dims[2] + w[..., 2]
    h = s3 / dims
    grid = np.stack(np.meshgrid(*[np.arange(k) for k in dims], indexing="ij"), -1).reshape(-1, 3)
    return TetMesh.from_arrays(grid * h, vid, corner_coords=corners * h, name="torus3")


def carve_cells(mesh: TetMesh, n: int | tuple[int, int, int], remove: np.ndarray,
                size: float | tuple[float, float, float] = 1.0) -> TetMesh:
    """Remove the grid cubes ``remove`` ((k,3) integer cell indices) from a :func:`box_mesh`
    or :func:`torus3_mesh` made with the same ``n`` and ``size``; e.g. a ring of cubes gives a
    box minus a solid torus, with exact, deterministic geometry for tests."""
    n3 = np.array((n, n, n) if isinstance(n, int) else n)
    s3 = np.broadcast_to(np.asarray(size, dtype=np.float64), (3,))
    cell = np.floor(mesh.corners.mean(1) / (s3 / n3)).astype(np.int64)
    code = lambda c: (c[:, 0] * n3[1] + c[:, 1]) * n3[2] + c[:, 2]  # noqa: E731
    keep = ~np.isin(code(cell), code(np.asarray(remove, dtype=np.int64).reshape(-1, 3)))
    cc = None if mesh.corner_coords is None else mesh.corner_coords[keep]
    return TetMesh.from_arrays(mesh.points, mesh.tets[keep], corner_coords=cc,
                               metric=mesh.metric, name=mesh.name + "-carved")


def square_ring_cells(lo: int, hi: int, layer: int, axis: int = 2) -> np.ndarray:
    """Cells on the boundary of the square [lo, hi]² in grid layer ``layer`` normal to
    ``axis``: removed from a box they leave a box minus a (square) solid torus."""
    a, b = np.meshgrid(np.arange(lo, hi + 1), np.arange(lo, hi + 1), indexing="ij")
    on = (a == lo) | (a == hi) | (b == lo) | (b == hi)
    a, b = a[on], b[on]
    cols = [a, b]
    cols.insert(axis, np.full_like(a, layer))
    return np.stack(cols, 1)
