"""The dodecahedral spaces: opposite faces of a regular dodecahedron glued with a twist (§10.4).

The dodecahedron is cut into 60 cones (centre, face centre, edge), each subdivided edgewise m
times, and glued by :func:`dodecahedral_space`: a 1/10 turn gives the Poincaré homology sphere
(round S³/I*, gnomonic model), 3/10 the Seifert–Weber space (hyperbolic, Klein model), 5/10 a
flat cone-manifold homeomorphic to RP³. Also the inradius for a dihedral angle
(:func:`dodecahedron_inradius`), the model volume, and the Klein → Poincaré ball map for display.

Face pairings of the dodecahedral spaces: the face with outward unit normal ``-n`` (plane
``n·x = -d``) is mapped onto the face ``n·x = d`` by the translation along the axis n by twice the
inradius followed by the rotation by ``2πk/10`` about n. Restricted to the face plane, the
hyperbolic/spherical translation is ``x ↦ x + 2dn`` in the projective (Klein/gnomonic) model, so the
restriction is affine, as needed for P1/P2 continuity across the glued face.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..mesh.metric import EUCLIDEAN, hyperbolic_klein, spherical_gnomonic
from ..mesh.tetmesh import TetMesh
from .gluing import Pairing, glue
from .platycosms import grid_corners

__all__ = ["DODECAHEDRAL", "dodecahedral_space", "dodecahedron_inradius", "klein_to_poincare"]


PHI = (1.0 + np.sqrt(5.0)) / 2.0
DODECAHEDRAL = {"poincare-sphere": 1, "seifert-weber": 3, "rp3": 5}
#: H_1 of each space (rank, torsion), known independently of this code: the Poincaré homology
#: sphere has H_1 = 0, the Seifert–Weber space (Z5)³ (Weber–Seifert 1933), RP³ Z2
DODECAHEDRAL_H1 = {"poincare-sphere": (0, ()), "seifert-weber": (0, (5, 5, 5)),
                   "rp3": (0, (2,))}


def _dodecahedron() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit-inradius regular dodecahedron: vertices (20,3), face normals (12,3), and the 5
    vertex ids of each face in counter-clockwise order about its outward normal (12,5)."""
    v = [list(p) for p in itertools.product((-1, 1), repeat=3)]
    for a, b in itertools.product((-1, 1), repeat=2):
        v += [[0, a / PHI, b * PHI], [a / PHI, b * PHI, 0], [b * PHI, 0, a / PHI]]
    verts = np.array(v, dtype=np.float64)
    nr = []
    for a, b in itertools.product((-1, 1), repeat=2):
        nr += [[0, a * PHI, b], [b, 0, a * PHI], [a * PHI, b, 0]]
    normals = np.array(nr) / np.linalg.norm(nr[0])
    inr = (verts @ normals.T).max()
    verts = verts / inr
    faces = np.empty((12, 5), dtype=np.int64)
    for f, nrm in enumerate(normals):  # 12 faces: a loop over faces, not simplices
        ids = np.flatnonzero(np.abs(verts @ nrm - 1.0) < 1e-9)
        c = verts[ids].mean(0)
        e1 = verts[ids[0]] - c
        e2 = np.cross(nrm, e1)
        ang = np.arctan2((verts[ids] - c) @ e2, (verts[ids] - c) @ e1)
        faces[f] = ids[np.argsort(ang)]
    return verts, normals, faces


def _simplex_subdivision(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Edgewise (Freudenthal) subdivision of a tet into m³ tets: barycentric coordinates (p,4)
    of the lattice points and the (m³,4) sub-tets. Its restriction to every face is the
    uniform subdivision of the triangle, so neighbouring tets conform whatever their order."""
    corners, _ = grid_corners((m, m, m), "kuhn")
    inside = ((corners[..., 0] >= corners[..., 1]) & (corners[..., 1] >= corners[..., 2])).all(1)
    corners = corners[inside]
    pts, inv = np.unique(corners.reshape(-1, 3), axis=0, return_inverse=True)
    x1, x2, x3 = (pts / m).T
    bary = np.stack([1 - x1, x1 - x2, x2 - x3, x3], axis=1)
    return bary, inv.reshape(-1, 4)


def _dodecahedron_domain(m: int, inradius: float) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray, np.ndarray]:
    """The dodecahedron as 60 cones (centre, face centre, edge) subdivided edgewise m times:
    points (n,3), tets (60 m³, 4), face normals, and the inradius used."""
    verts, normals, faces = _dodecahedron()
    verts = verts * inradius
    fc = normals * inradius
    coarse = np.empty((60, 4, 3))
    nxt = np.roll(faces, -1, axis=1)
    coarse[:, 0] = 0.0
    coarse[:, 1] = np.repeat(fc, 5, axis=0)
    coarse[:, 2] = verts[faces.ravel()]
    coarse[:, 3] = verts[nxt.ravel()]
    bary, sub = _simplex_subdivision(m)
    pts = np.einsum("pk,ckd->cpd", bary, coarse).reshape(-1, 3)  # (60 p, 3)
    tets = (sub[None] + (np.arange(60) * len(bary))[:, None, None]).reshape(-1, 4)
    # merge coincident points of neighbouring cones
    tree = cKDTree(pts)
    pr = tree.query_pairs(1e-9 * inradius, output_type="ndarray")
    g = coo_matrix((np.ones(len(pr)), (pr[:, 0], pr[:, 1])), shape=(len(pts), len(pts)))
    ncls, lab = connected_components(g, directed=False)
    rep = np.full(ncls, -1, dtype=np.int64)
    rep[lab[::-1]] = np.arange(len(pts))[::-1]
    return pts[rep], lab[tets], normals, inradius


def _rotation(axis: np.ndarray, theta: float) -> np.ndarray:
    """Rotation by theta about the unit vector axis (right-hand rule)."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def dodecahedron_inradius(geometry: str, dihedral_deg: float | None = None) -> float:
    """Face distance d (projective-model coordinates, curvature ±1) of the regular dodecahedron
    with the given dihedral angle θ: with c = cos(π-θ) and n1·n2 = 1/√5 for adjacent faces,
    gnomonic: c = (1/√5 + d²)/(1 + d²); Klein: c = (1/√5 - d²)/(1 - d²)."""
    q = 1 / np.sqrt(5.0)
    if geometry == "spherical":
        c = -np.cos(np.radians(120.0 if dihedral_deg is None else dihedral_deg))
        return float(np.sqrt((c - q) / (1 - c)))
    if geometry == "hyperbolic":
        c = -np.cos(np.radians(72.0 if dihedral_deg is None else dihedral_deg))
        return float(np.sqrt((q - c) / (1 - c)))
    raise ValueError("geometry must be 'spherical' or 'hyperbolic'")


def dodecahedral_space(twist: int, m: int = 4, geometry: str | None = None,
                       radius: float = 1.0) -> TetMesh:
    """Opposite faces of a regular dodecahedron glued after a ``twist``/10 turn (1, 3 or 5).

    Geometry (default by twist): 1 → ``spherical`` (gnomonic model of the round S³ of the given
    radius, dihedral 120°: the Poincaré homology sphere), 3 → ``hyperbolic`` (Klein model,
    curvature -1/radius², dihedral 72°: the Seifert–Weber space), 5 → ``euclidean`` (unit
    inradius; a flat cone-manifold homeomorphic to RP³). ``m``: edgewise subdivision of the 60
    cones (centre, face centre, edge); 60·m³ tets.
    """
    if twist not in (1, 3, 5, 7, 9):
        raise ValueError("the twist must be an odd number of tenths of a turn (1, 3, 5)")
    if geometry is None:
        geometry = {1: "spherical", 9: "spherical", 3: "hyperbolic", 7: "hyperbolic"}.get(
            twist, "euclidean")
    if geometry == "spherical":
        d, metric = radius * dodecahedron_inradius("spherical"), spherical_gnomonic(radius)
    elif geometry == "hyperbolic":
        d, metric = radius * dodecahedron_inradius("hyperbolic"), hyperbolic_klein(radius)
    elif geometry == "euclidean":
        d, metric = 1.0, EUCLIDEAN
    else:
        raise ValueError("geometry must be 'spherical', 'hyperbolic' or 'euclidean'")
    pts, tets, normals, d = _dodecahedron_domain(m, d)
    theta = 2 * np.pi * twist / 10
    pairings = []
    for nrm in _half_of(normals):  # one pairing per pair of opposite faces
        R = _rotation(nrm, theta)
        pairings.append(Pairing(R, 2 * d * nrm, (-nrm, d)))
    name = {1: "poincare-sphere", 3: "seifert-weber", 5: "rp3"}.get(twist, f"dodecahedral-{twist}")
    return glue(pts, tets, pairings, metric=metric, name=name)


def _half_of(normals: np.ndarray) -> np.ndarray:
    """One normal of each antipodal pair (6 of 12)."""
    keep = []
    for i, nrm in enumerate(normals):
        if not any(np.allclose(nrm, -normals[j]) for j in keep):
            keep.append(i)
    return normals[keep]


def inradius_of(name: str) -> float:
    """Model-coordinate inradius of the dodecahedron of a dodecahedral space preset."""
    return {"poincare-sphere": dodecahedron_inradius("spherical"),
            "seifert-weber": dodecahedron_inradius("hyperbolic"), "rp3": 1.0}[name]


def dodecahedron_volume(d: float) -> float:
    """Euclidean volume of the regular dodecahedron of inradius d: (1/3) d × total face area."""
    verts, normals, faces = _dodecahedron()
    p = verts[faces] * d  # (12,5,3)
    c = p.mean(1, keepdims=True)
    area = 0.5 * np.linalg.norm(np.cross(p - c, np.roll(p, -1, 1) - c), axis=2).sum()
    return float(area * d / 3)


def klein_to_poincare(x: np.ndarray) -> np.ndarray:
    """Klein model → Poincaré ball model of hyperbolic space: x ↦ x / (1 + sqrt(1 - |x|²))."""
    x = np.asarray(x, dtype=np.float64)
    r2 = np.einsum("...i,...i->...", x, x)[..., None]
    return x / (1.0 + np.sqrt(1.0 - r2))
