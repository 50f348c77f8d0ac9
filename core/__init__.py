"""flatbundle.core: the bpy-free library (numpy, scipy; pytetwild for meshing).

Stages (paper §9): mesh → topology → bundle → spectrum → zero surface. See DESIGN.md §2.
Importing it changes nothing in the process: numpy's huge-page advice is turned off (where the
kernel would compact memory at every fault of a fresh large array) only at the first large
arrays (:func:`.hugepages.before_large_arrays`; same numbers, fewer stalls).
"""

from .errors import InputError
from .mesh import MeshError, TetMesh, load_mesh, save_mesh
from .mesh.metric import EUCLIDEAN, Metric

__all__ = ["EUCLIDEAN", "InputError", "MeshError", "Metric", "TetMesh", "load_mesh",
           "save_mesh"]
