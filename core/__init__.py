"""flatbundle.core: the bpy-free library (numpy, scipy; pytetwild for meshing).

Stages (paper §9): mesh → topology → bundle → spectrum → zero surface. See DESIGN.md §2.
Importing it turns off numpy's huge-page advice where the kernel would compact memory at every
fault of a fresh large array (:mod:`.hugepages`; same numbers, fewer stalls).
"""

from .hugepages import avoid_compaction_stalls
from .mesh import MeshError, TetMesh, load_mesh, save_mesh
from .mesh.metric import EUCLIDEAN, Metric

avoid_compaction_stalls()

__all__ = ["EUCLIDEAN", "MeshError", "Metric", "TetMesh", "load_mesh", "save_mesh"]
