"""Flat closed 3-manifolds glued from a box (paper §10.4): the 3-torus and its quotients.

:func:`platycosm` glues a box of grid cubes (Kuhn, 6 tets per cube, or the fully symmetric
``cube24`` pattern) by the face pairings of the 3-torus, the half-turn and quarter-turn spaces
(dicosm, tetracosm) and the Hantzsche–Wendt space (didicosm), Euclidean metric. The 3-torus
complements of the unknot tube stand in for the knot tube of paper Fig. 10 (right): a voxel tube
of grid cubes (:func:`torus3_unknot`, exact gluing) and the smooth round tube meshed by gmsh with
periodic faces (:func:`torus3_unknot_smooth`); :func:`unroll_periodic` repeats a surface drawn
in the fundamental box in the neighbouring cells, for display.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from ..mesh.metric import EUCLIDEAN
from ..mesh.structured import kuhn_offsets
from ..mesh.tetmesh import TetMesh
from .gluing import Pairing, glue

__all__ = ["PLATYCOSMS", "platycosm", "torus3_minus_cells", "torus3_unknot", "torus3_unknot_smooth",
           "unknot_cells", "unroll_periodic"]


# ---------------------------------------------------------------------- grids
def _cube24_offsets() -> np.ndarray:
    """(24,4,3) corners of the 24 tets of the cube [0,2]³ coned from its centre (1,1,1) over
    its 6 faces, each split into 4 triangles from the face centre. Invariant under all 48
    symmetries of the cube, so any grid symmetry preserves it."""
    out = []
    cyc = np.array([[0, 0], [2, 0], [2, 2], [0, 2]])
    for ax in range(3):
        u, v = [a for a in range(3) if a != ax]
        for s in (0, 2):
            fc = np.array([1, 1, 1])
            fc[ax] = s
            for q in range(4):
                a = np.zeros(3, dtype=np.int64)
                b = np.zeros(3, dtype=np.int64)
                a[ax] = b[ax] = s
                a[[u, v]] = cyc[q]
                b[[u, v]] = cyc[(q + 1) % 4]
                out.append([a, b, fc, [1, 1, 1]])
    return np.array(out, dtype=np.int64)


def grid_corners(n3: tuple[int, int, int], pattern: str) -> tuple[np.ndarray, int]:
    """Integer corners (m,4,3) of the tets of an n0×n1×n2 grid, and the integer cell size."""
    cells = np.stack(np.meshgrid(*[np.arange(k) for k in n3], indexing="ij"), -1).reshape(-1, 3)
    if pattern == "kuhn":
        off, s = kuhn_offsets(), 1
    elif pattern == "cube24":
        off, s = _cube24_offsets(), 2
    else:
        raise ValueError(f"pattern must be 'kuhn' or 'cube24', not {pattern!r}")
    return (s * cells[:, None, None, :] + off[None]).reshape(-1, 4, 3), s


def _affine(A, b) -> Pairing:
    return Pairing(np.asarray(A, dtype=np.float64), np.asarray(b, dtype=np.float64))


# ---------------------------------------------------------------------- platycosms
PLATYCOSMS = ("torus3", "halfturn", "quarterturn", "hantzsche-wendt")


def platycosm(kind: str, n: int | tuple[int, int, int] = 4,
              size: float | tuple[float, float, float] = 1.0,
              pattern: str | None = None) -> TetMesh:
    """A flat closed 3-manifold glued from a box with ``n`` cells per axis (Euclidean metric).

    ``kind``: ``torus3`` (box [0,size]), ``halfturn`` / ``quarterturn`` (box centred on the
    z-axis, bottom glued to top by a screw motion; quarterturn needs a square cross-section),
    ``hantzsche-wendt`` (box [0,a]×[0,b]×[0,c], lattice a×b×4c, the z-faces glued to themselves by
    glide reflections; n even in x and y). ``pattern``: ``kuhn`` (6 tets per cube; the default
    where the pairings preserve it: torus3, halfturn) or ``cube24`` (24 tets per cube, invariant
    under every grid symmetry; default for quarterturn and hantzsche-wendt).
    """
    if kind not in PLATYCOSMS:
        raise ValueError(f"unknown platycosm {kind!r}; choose from {', '.join(PLATYCOSMS)}")
    n3 = (n, n, n) if isinstance(n, int | np.integer) else tuple(int(k) for k in n)
    L = np.broadcast_to(np.asarray(size, dtype=np.float64), (3,)).copy()
    if pattern is None:
        pattern = "kuhn" if kind in ("torus3", "halfturn") else "cube24"
    if kind == "quarterturn" and (n3[0] != n3[1] or L[0] != L[1]):
        raise ValueError("the quarter-turn space needs a square cross-section in x, y")
    if kind == "hantzsche-wendt" and (n3[0] % 2 or n3[1] % 2):
        raise ValueError("the Hantzsche-Wendt gluing needs an even number of cells in x and y")
    corners, s = grid_corners(n3, pattern)
    N = np.array(n3) * s  # box [0,N] in integer units
    h = L / N
    origin = np.zeros(3) if kind in ("torus3", "hantzsche-wendt") else np.array(
        [-L[0] / 2, -L[1] / 2, 0.0])
    # pairings in integer grid units: x_int ↦ A x_int + b
    eye = np.eye(3)
    tx, ty, tz = (_affine(eye, N[i] * eye[i]) for i in range(3))
    pairs = [tx, ty]
    if kind == "torus3":
        pairs.append(tz)
    elif kind == "halfturn":
        pairs.append(_affine(np.diag([-1, -1, 1]), [N[0], N[1], N[2]]))
    elif kind == "quarterturn":
        pairs.append(_affine([[0, -1, 0], [1, 0, 0], [0, 0, 1]], [N[1], 0, N[2]]))
    else:  # Hantzsche-Wendt: α on the bottom face, β on the top face, with x/y translates
        alpha = _affine(np.diag([1, -1, -1]), [N[0] / 2, N[1] / 2, 0])
        beta = _affine(np.diag([-1, 1, -1]), [0, N[1] / 2, 2 * N[2]])
        for g in (alpha, beta):
            for i, j in itertools.product((-1, 0, 1), repeat=2):
                pairs.append(_affine(g.A, g.b + i * N[0] * eye[0] + j * N[1] * eye[1]))
    # the same maps in model coordinates y = origin + h x
    model = [Pairing(np.diag(h) @ g.A @ np.diag(1 / h),
                     origin + h * g.b - np.diag(h) @ g.A @ np.diag(1 / h) @ origin) for g in pairs]
    pts_int, inv = np.unique(corners.reshape(-1, 3), axis=0, return_inverse=True)
    points = origin + pts_int * h
    tets = inv.reshape(-1, 4)
    return glue(points, tets, model, metric=EUCLIDEAN, name=kind)


# ---------------------------------------------------------------------- 3-torus complements
def torus3_minus_cells(n: int, cells: np.ndarray, size: float = 1.0) -> TetMesh:
    """The flat 3-torus R³/(size·Z³) on the periodic n³ Kuhn grid with the grid cubes ``cells``
    ((k,3) integer indices, taken mod n) removed: a complement whose gluing stays exact.
    Raises :class:`MeshError` if the removed set pinches the complement (cubes meeting only
    along an edge or at a vertex with both other cubes kept)."""
    from ..mesh.structured import carve_cells

    c = np.asarray(cells, dtype=np.int64).reshape(-1, 3) % n
    return carve_cells(platycosm("torus3", n, size), n, c, size)


def unknot_cells(n: int, R: float = 0.25, r: float = 0.09,
                 center: tuple[float, float, float] = (0.5, 0.5, 0.5)) -> np.ndarray:
    """Grid cubes (of the unit box, n per axis) whose centres lie within r of the circle of
    radius R about ``center`` in the plane z = center_z: a voxel solid torus."""
    c = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (c + 0.5) / n - np.asarray(center)
    rho = np.hypot(x[:, 0], x[:, 1])
    return c[(rho - R) ** 2 + x[:, 2] ** 2 < r * r]


def torus3_unknot(n: int = 16, R: float = 0.25, r: float = 0.09) -> TetMesh:
    """The unit 3-torus minus a voxel tube around an unknot (circle of radius R in the plane
    z = 1/2, tube radius r, staircase surface made of grid faces). Stands in for the smooth knot
    tube of paper Fig. 10 (right) with an exact gluing; H_1 = Z⁴ (the torus and the meridian)."""
    if r * n < 0.75:
        raise ValueError(f"the tube radius {r} is under one cell at n = {n}: raise the resolution")
    m = torus3_minus_cells(n, unknot_cells(n, R, r))
    return TetMesh.from_arrays(m.points, m.tets, corner_coords=m.corner_coords, metric=m.metric,
                               name="torus3-unknot")


def torus3_unknot_smooth(size: float = 0.06, R: float = 0.25, r: float = 0.09) -> TetMesh:
    """The unit 3-torus minus the smooth solid torus (core circle of radius R about
    (1/2, 1/2, 1/2) in the plane z = 1/2, tube radius r), meshed by gmsh with periodic opposite
    faces (:func:`..meshing.gmsh_bridge.periodic_cube_minus_torus`, target edge ``size``) and
    glued by the translations e_x, e_y, e_z. H_1 = Z⁴; volume 1 − 2π²Rr² up to the surface
    chord error."""
    from ..meshing.gmsh_bridge import periodic_cube_minus_torus

    pts, tets = periodic_cube_minus_torus(size, R, r)
    eye = np.eye(3)
    pairs = [Pairing(eye, eye[i], (eye[i], 0.0)) for i in range(3)]
    return glue(pts, tets, pairs, metric=EUCLIDEAN, name="torus3-unknot-smooth",
                keep_boundary=True)


def unroll_periodic(vertices: np.ndarray, triangles: np.ndarray,
                    box: tuple[np.ndarray, np.ndarray] | np.ndarray, copies: int = 1,
                    axes: Sequence[int] = (0, 1, 2)) -> tuple[np.ndarray, np.ndarray]:
    """A surface drawn in the fundamental box of a 3-torus, repeated in the neighbouring cells:
    translates by ``k·L_a`` (L = hi - lo, k ∈ [-copies, copies]) along each axis in ``axes``
    (all three: the 3×3×3 block for copies = 1). Pieces that the gluing joins meet up across
    the cell walls. Returns (V', F') with the central copy first."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(triangles, dtype=np.int64)
    lo, hi = (np.asarray(b, dtype=np.float64) for b in box)
    L = hi - lo
    rng = [range(-copies, copies + 1) if a in axes else range(1) for a in range(3)]
    shifts = np.array(sorted(itertools.product(*rng), key=lambda k: np.abs(k).sum()), float)
    Vs = (V[None] + (shifts * L)[:, None, :]).reshape(-1, 3)
    Fs = (F[None] + (np.arange(len(shifts)) * len(V))[:, None, None]).reshape(-1, 3)
    return Vs, Fs
