"""The local numbering of a tet (the conventions of :mod:`.tetmesh`, in one place).

Local face i is the triangle opposite local vertex i; local edges are (0,1), (0,2), (0,3),
(1,2), (1,3), (2,3).
"""

from __future__ import annotations

import numpy as np

LOCAL_FACES = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]], dtype=np.int64)
LOCAL_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]], dtype=np.int64)
#: local edges contained in local face i (indices into LOCAL_EDGES)
FACE_EDGES = np.array([[3, 4, 5], [1, 2, 5], [0, 2, 4], [0, 1, 3]], dtype=np.int64)
#: EDGE_OF[i, j]: the index in LOCAL_EDGES of the edge {i, j}
EDGE_OF = np.array([[-1, 0, 1, 2], [0, -1, 3, 4], [1, 3, -1, 5], [2, 4, 5, -1]], dtype=np.int64)
#: FACE_OF[i, l]: the place of face i among the three faces at local vertex l (i ≠ l, in
#: increasing i): i - (i > l)
FACE_OF = np.array([[-1, 0, 0, 0], [0, -1, 1, 1], [1, 1, -1, 2], [2, 2, 2, -1]], dtype=np.int64)
