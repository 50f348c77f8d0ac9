"""The dual one-form of a class as a surface (paper Fig. 5, upper left): the interior triangles
on which the class's cochain ω is nonzero (phase ½ for a real class, ω = −1 there).

A Z2 cocycle is a set of triangles that every loop in the class's support crosses an odd number
of times: welded on the mesh's vertex ids it is a (possibly branched) surface dual to the class —
for an axis class of T³ a closed plane, for a knot's meridian class a surface spanning the knot
up to the cochain's gauge. Display coordinates are the triangle's corners in its lower tet
(model coordinates, so glued meshes show it inside the fundamental domain).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..mesh.tetmesh import LOCAL_FACES, TetMesh

__all__ = ["CocycleSurface", "cocycle_surface", "write_cocycle"]


@dataclass
class CocycleSurface:
    """The support of a cochain: display geometry and the triangles on mesh vertex ids."""

    vertices: np.ndarray  #: (k,3) display positions (model coordinates)
    triangles: np.ndarray  #: (f,3) display triangles
    support: np.ndarray  #: (f,) ids of the mesh triangles where the cochain is nonzero
    welded_triangles: np.ndarray  #: (f,3) the same triangles on mesh vertex ids
    _topology: dict | None = field(default=None, init=False, repr=False)

    def topology(self) -> dict[str, Any]:
        """χ, boundary loops, components and orientability of the welded support (the rules of
        :func:`..stages.surfaces.surftopo.surface_topology`), and the vertex and triangle counts of
        the display surface (the one written: a vertex per position on glued meshes)."""
        if self._topology is None:
            from ..stages.surfaces.zeroset import TOPOLOGY_KEYS, surface_topology

            top = surface_topology(self.welded_triangles)  # the empty support included
            self._topology = {"vertices": int(len(self.vertices)),
                              "triangles": int(len(self.triangles)),
                              **{k: top[k] for k in TOPOLOGY_KEYS}}
        return dict(self._topology)


def cocycle_surface(mesh: TetMesh, phase: np.ndarray, tol: float = 1e-9) -> CocycleSurface:
    """The interior triangles where the cochain ``phase`` (nt,) (turns, as in
    :class:`..stages.bundle.bundle.Bundle`) is nonzero mod 1."""
    phase = np.mod(np.asarray(phase, dtype=np.float64), 1.0)
    if phase.shape != (len(mesh.triangles),):
        raise ValueError(f"phase must have one value per triangle ({len(mesh.triangles)}), "
                         f"got {phase.shape}")
    on = mesh.interior_triangles & (np.minimum(phase, 1.0 - phase) > tol)
    support = np.flatnonzero(on)
    tt = mesh.triangle_tets[support, 0]
    loc = np.argmax(mesh.tet_triangles[tt] == support[:, None], axis=1)
    corners = mesh.corners[tt[:, None], LOCAL_FACES[loc]]  # (f,3,3) in the lower tet
    welded = mesh.tets[tt[:, None], LOCAL_FACES[loc]]
    c = corners.reshape(-1, 3)
    key = np.column_stack([welded.reshape(-1, 1), np.round(c, 9)])  # one copy per position
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return CocycleSurface(vertices=c[first], triangles=inv.reshape(-1, 3),
                          support=support, welded_triangles=welded)


def write_cocycle(path: str | Path, mesh: TetMesh, phase: np.ndarray) -> dict[str, Any]:
    """Write the cochain's support as .ply or .obj (atomically) and return its report: the
    file, the triangle count and the welded topology."""
    from ..mesh.surface_io import write_surface

    surf = cocycle_surface(mesh, phase)
    return {"file": str(write_surface(path, surf)), **surf.topology()}
