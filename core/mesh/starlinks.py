"""Adjacency inside the stars of vertices and edges (used by :meth:`.TetMesh.star_links`).

Star nodes are (tet, local simplex) pairs numbered ``4*t + i`` (vertices) or ``6*t + j``
(edges). Two nodes of the same simplex are linked when their tets share an interior triangle
containing the simplex; the link runs from the node in the lower tet (``a``) to the node in the
higher one (``b``), across triangle ``tri``. Links are listed by (lower tet, its local face),
then by the local vertices (edges) of that face in increasing local index.

The vertex stars also get a table (:class:`VertexStars`): node ``4*t + l`` has one slot per
face of t at l (the faces i ≠ l, in increasing i), holding the node across that face (itself on
the boundary) and the link's index — a graph in CSR form with three entries per row, found from
the sorted rows of the tets (:func:`.rows.sorted_rows`) without matching vertex ids, and
searched once (:attr:`VertexStars.search`) for the manifold check and the bundle's forest.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

from .local import FACE_EDGES, FACE_OF, LOCAL_FACES

_COL_LOWER = np.take_along_axis(FACE_OF, LOCAL_FACES, 1)  # FACE_OF[i, LOCAL_FACES[i]]


@dataclass(frozen=True, eq=False)
class VertexStars:
    """The links of all vertex stars, as lists and as a table of three slots per node."""

    a: np.ndarray  #: (k,) node in the lower tet (int32 below 2**31 slots, as every array here)
    b: np.ndarray  #: (k,) node in the higher tet
    tri: np.ndarray  #: (k,) triangle crossed
    nbr: np.ndarray  #: (4m,3) node across each face at the node's vertex (itself: boundary)
    lid: np.ndarray  #: (4m,3) index of that link in a/b/tri, -1 on the boundary
    vertex: np.ndarray  #: (4m,) the vertex of each node (``tets.ravel()``)

    def graph(self, extra: np.ndarray | None = None) -> csr_matrix:
        """The symmetric link graph (self loops on the boundary) in CSR form; ``extra``: one
        more node, linked to the nodes ``extra`` (a super-source)."""
        n = self.nbr.shape[0]
        ind, ptr = self.nbr.ravel(), np.arange(0, 3 * n + 1, 3, dtype=self.nbr.dtype)
        if extra is not None:
            ind = np.concatenate([ind, extra.astype(ind.dtype)])
            ptr = np.append(ptr, ind.size).astype(ind.dtype)
            n += 1
        ones = np.broadcast_to(np.float64(1.0), (ind.size,))  # weights unused: no array
        return csr_matrix((ones, ind, ptr), shape=(n, n))

    @cached_property
    def search(self) -> np.ndarray:
        """(4m,) BFS predecessor of every node (``4m`` at a root, negative when unreached): one
        breadth-first search of the CSR table from a super-source linked to the lowest node of
        every vertex star. Links stay inside a star, so a star is connected iff all its nodes
        are reached: the manifold check and the bundle's forest share this one traversal."""
        n = self.nbr.shape[0]
        first = np.full(int(self.vertex.max(initial=-1)) + 1, n, dtype=self.nbr.dtype)
        np.minimum.at(first, self.vertex, np.arange(n, dtype=self.nbr.dtype))
        _, pred = breadth_first_order(self.graph(extra=first[first < n]), n, directed=True,
                                      return_predecessors=True)
        return pred[:n].astype(self.nbr.dtype)

    def disconnected(self) -> np.ndarray:
        """(nv,) True at the vertices whose star is not connected (some node unreached)."""
        bad = np.zeros(int(self.vertex.max(initial=-1)) + 1, dtype=bool)
        bad[self.vertex[self.search < 0]] = True
        return bad


def vertex_stars(tets: np.ndarray, tri_groups: tuple, sorted_rows: tuple) -> VertexStars:
    """:class:`VertexStars` from the tets, the triangle grouping ``(inv, order, starts)`` of
    :attr:`.TetMesh._triangles` (slots ``4*t + i`` by triangle, lower tet first) and the sorted
    rows ``(cols, perm)``. A face vertex of sorted rank q within face i of t (ranks of the
    tet's 4 ids, skipping the rank of local i) has the same rank within the face across."""
    m = tets.shape[0]
    n = 4 * m
    idx = np.int32 if 3 * n < 2**31 - 1 else np.int64  # node and link numbers
    inv, order, starts = tri_groups
    two = starts[np.diff(starts, append=n) == 2]
    lower = np.zeros(n, dtype=bool)
    lower[order[two]] = True
    partner = np.empty(n, dtype=idx)
    partner[order[two]] = order[two + 1]
    slots = np.flatnonzero(lower).astype(idx)  # (lower tet, local face) ascending
    ps = partner[slots]
    t, i, nb, j = slots >> 2, slots & 3, ps >> 2, ps & 3
    perm = sorted_rows[1].astype(np.int8).ravel()
    rank = np.zeros((m, 4), dtype=np.int8)  # rank of each local vertex's id within its tet
    for x in range(4):
        for y in range(4):
            if x != y:
                rank[:, x] += tets[:, y] < tets[:, x]
    rank = rank.ravel()
    lv = LOCAL_FACES.astype(idx)[i]  # (k,3)
    q = rank[4 * t[:, None] + lv]
    q -= q > rank[slots][:, None]  # rank within the face
    q += q >= rank[ps][:, None]  # rank within the tet across
    pos = perm[4 * nb[:, None] + q]
    a = 4 * t[:, None] + lv
    b = 4 * nb[:, None] + pos
    nbr = np.empty(3 * n, dtype=idx)
    lid = np.empty(3 * n, dtype=idx)
    lower[order[two + 1]] = True  # now: every slot of an interior triangle
    free = np.flatnonzero(~lower).astype(idx)  # boundary faces: self loops, no link
    node = 4 * (free >> 2)[:, None] + LOCAL_FACES.astype(idx)[free & 3]
    at = 3 * node + _COL_LOWER.astype(idx)[free & 3]
    nbr[at] = node
    lid[at] = -1
    link = np.arange(a.size, dtype=idx).reshape(a.shape)
    for other, at in ((b, 3 * a + _COL_LOWER.astype(idx)[i]),
                      (a, 3 * b + FACE_OF.astype(idx).ravel()[4 * j[:, None] + pos])):
        nbr[at] = other
        lid[at] = link
    return VertexStars(a=a.ravel(), b=b.ravel(), tri=np.repeat(inv[slots].astype(idx), 3),
                       nbr=nbr.reshape(n, 3), lid=lid.reshape(n, 3), vertex=tets.ravel())


def edge_star_links(tets: np.ndarray, tet_edges: np.ndarray, interior_slots: tuple
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, tri) of the edge stars; ``interior_slots`` = (t, i, nb, tri) for each interior
    triangle (lower tet, its local face, higher tet, triangle id)."""
    t_all, i_all, nb, tri = interior_slots
    le = FACE_EDGES[i_all]  # (k,3) local edges of face i in t
    eid = tet_edges[t_all[:, None], le]
    pos_nb = np.argmax(tet_edges[nb][:, None, :] == eid[:, :, None], axis=2)
    a = (6 * t_all[:, None] + le).ravel()
    b = (6 * nb[:, None] + pos_nb).ravel()
    return a, b, np.repeat(tri, 3)
