"""The tetrahedral mesh of a 3-manifold and its files (stage 0; see tetmesh.py for conventions).

The package face: :class:`TetMesh` (validated, oriented, with cached incidence), :class:`MeshError`,
the local numbering tables and :func:`load_mesh` / :func:`save_mesh`. Submodules: ``tetmesh``,
``files``, ``quality`` (mesh_quality), ``domain`` (the Domain record), ``locate`` (point
location), ``metric`` (Riemannian metrics in model coordinates), ``structured`` (grid meshes),
``surface_io``, ``trisurf`` (triangle-surface normals and flat triangles). Nothing here
imports from outside this package.
"""

from .files import load_mesh, save_mesh
from .tetmesh import FACE_EDGES, LOCAL_EDGES, LOCAL_FACES, MeshError, TetMesh

__all__ = ["FACE_EDGES", "LOCAL_EDGES", "LOCAL_FACES", "MeshError", "TetMesh", "load_mesh",
           "save_mesh"]
