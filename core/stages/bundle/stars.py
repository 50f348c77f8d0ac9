"""Spanning forests of the star-link graphs, built once per mesh and reused by every class.

A potential on the stars (paper §6: ψ(U_·, U_σ) solves p[b] - p[a] = w on the links of the
star of σ) is a sum of link values along tree paths. The tree and the order of those sums do not
depend on w, only on the mesh: :class:`StarForest` keeps them (the tree edge of every node with
its sign, and a compact pointer-jumping schedule), so a new bundle class costs a few gathers.

The arithmetic is the one of a fresh BFS forest + pointer jumping: the same steps are added in the
same order, so the potentials are bitwise those of the one-shot computation on the same forest.
The vertex stars of a mesh get their forest from the star table (``of_vertex_stars``: roots by
vertex, the one BFS of the table that the manifold check also uses, tree links read off it):
another spanning forest than the general one over the link list, so the same potentials up to
rounding (exactly the same for real bundles and integer cochains), with the same gauge.
"""

from __future__ import annotations

import weakref

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from ...mesh.starlinks import VertexStars
from ...mesh.tetmesh import LOCAL_EDGES, TetMesh


class StarForest:
    """BFS forest of a link graph on ``n_nodes`` nodes (links ``a[k] -> b[k]``), each connected
    component rooted at its lowest node."""

    def __init__(self, n_nodes: int, a: np.ndarray, b: np.ndarray) -> None:
        self.n_nodes = int(n_nodes)
        self.a = np.asarray(a, dtype=np.int64)
        self.b = np.asarray(b, dtype=np.int64)
        s = self.n_nodes
        g = coo_matrix((np.ones(self.a.size), (self.a, self.b)), shape=(s, s)).tocsr()
        _, lab = connected_components(g, directed=False)
        _, roots = np.unique(lab, return_index=True)  # lowest node of each component
        # a super-source linked to every root turns the forest search into one BFS
        rows = np.concatenate([self.a, np.full(roots.size, s)])
        cols = np.concatenate([self.b, roots])
        big = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(s + 1, s + 1)).tocsr()
        _, pred = breadth_first_order(big, s, directed=False, return_predecessors=True)
        pred = pred[:s].astype(np.int64)
        is_root = pred == s
        # the link of the tree edge pred -> node: forward (pred, node) or backward (node, pred)
        code = self.a * (s + 1) + self.b
        order = np.argsort(code)
        code_s = code[order]
        nodes = np.flatnonzero(~is_root)
        p_of = pred[nodes]
        fwd = p_of * (s + 1) + nodes
        i = np.searchsorted(code_s, fwd)
        hit = (i < code_s.size) & (code_s[np.minimum(i, code_s.size - 1)] == fwd)
        bwd = nodes[~hit] * (s + 1) + p_of[~hit]
        j = np.searchsorted(code_s, bwd)
        self._tree(pred, is_root, (nodes[hit], order[i[hit]]), (nodes[~hit], order[j]))

    @classmethod
    def of_vertex_stars(cls, vs: VertexStars) -> StarForest:
        """The forest of the vertex stars from their table (:class:`...mesh.starlinks.VertexStars`):
        each star rooted at its lowest node, the table's one BFS from a super-source
        (:attr:`~...mesh.starlinks.VertexStars.search`), each tree link read from the table (no
        search of the links). A star that is not connected (unchecked mesh) falls back to the
        general form."""
        n = vs.nbr.shape[0]
        pred = vs.search  # shared with the manifold check
        if (pred < 0).any():
            return cls(n, vs.a, vs.b)
        self = cls.__new__(cls)
        self.n_nodes, self.a, self.b = n, vs.a, vs.b
        is_root = pred == n
        nodes = np.flatnonzero(~is_root).astype(vs.nbr.dtype)
        p_of = pred[nodes]
        col = np.argmax(vs.nbr[nodes] == p_of[:, None], axis=1)
        k = vs.lid.ravel()[3 * nodes + col]
        hit = vs.b[k] == nodes  # the link runs pred -> node
        self._tree(pred, is_root, (nodes[hit], k[hit]), (nodes[~hit], k[~hit]))
        return self

    def _tree(self, pred: np.ndarray, is_root: np.ndarray, fwd: tuple, bwd: tuple) -> None:
        s = self.n_nodes
        self._fwd, self._bwd = fwd, bwd
        cotree = np.ones(self.a.size, dtype=bool)
        cotree[fwd[1]] = False
        cotree[bwd[1]] = False
        cotree = np.flatnonzero(cotree)  # the links off the tree: the only ones to check
        self._cotree = (cotree, self.a[cotree], self.b[cotree])
        # pointer jumping, kept compact: at each round only nodes whose ancestor is no root
        # change (acc[root] = 0 and x + 0.0 == x), so only they are stored
        idx_t = np.int32 if s < 2**31 - 1 else np.int64
        anc = np.where(is_root, np.arange(s, dtype=pred.dtype), pred)
        self._jumps: list[tuple[np.ndarray, np.ndarray]] = []
        while True:
            live = np.flatnonzero(~is_root[anc])
            if live.size == 0:
                break
            self._jumps.append((live.astype(idx_t), anc[live].astype(idx_t)))
            anc = anc[anc]

    def potential(self, w: np.ndarray, wrap: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Potential p with p[b] - p[a] = w on the links, 0 at each root; returns
        (p, residual per link). ``wrap``: p mod 1, residual mod 1 in [-½, ½) (turns);
        otherwise additive (exact in float64 for integer w)."""
        w = np.asarray(w, dtype=np.float64)
        acc = self._sums(w)
        if not wrap:
            return acc, acc[self.b] - acc[self.a] - w
        p = np.mod(acc, 1.0)
        res = np.mod(p[self.b] - p[self.a] - w + 0.5, 1.0) - 0.5
        return p, res

    def flat_potential(self, w: np.ndarray) -> tuple[np.ndarray, float]:
        """(p mod 1, the largest |residual| mod 1): :meth:`potential` with the residual taken
        on the links off the tree only (on a tree link it is 0 but for rounding)."""
        w = np.asarray(w, dtype=np.float64)
        p = np.mod(self._sums(w), 1.0)
        k, a, b = self._cotree
        res = np.mod(p[b] - p[a] - w[k] + 0.5, 1.0) - 0.5
        return p, float(np.abs(res).max(initial=0.0))

    def _sums(self, w: np.ndarray) -> np.ndarray:
        acc = np.zeros(self.n_nodes)
        acc[self._fwd[0]] = w[self._fwd[1]]
        acc[self._bwd[0]] = -w[self._bwd[1]]
        for live, anc in self._jumps:
            acc[live] += acc[anc]  # the right side is gathered first: one simultaneous round
        return acc


class MeshStars:
    """The vertex-star forest of a mesh and the map from edge-star nodes to vertex-star nodes.

    Node ``6*t + j`` of the star of edge e = (v, v') (v < v') sits in tet t; its vertex-star node
    is ``4*t + i`` with i the local index of v in t. An edge-star potential is the vertex-star
    potential of v restricted to the star of e, minus its value at the lowest node of the star of
    e (the gauge): both solve the same equations on the (connected) star of e.
    """

    def __init__(self, mesh: TetMesh) -> None:
        m = mesh.n_tets
        vs = mesh.vertex_stars
        self.tri = vs.tri
        self.forest = StarForest.of_vertex_stars(vs)
        e0, e1 = LOCAL_EDGES[:, 0], LOCAL_EDGES[:, 1]
        loc = np.where(mesh.tets[:, e0] < mesh.tets[:, e1], e0, e1)  # the lower vertex
        self.edge_vnode = (4 * np.arange(m, dtype=vs.nbr.dtype)[:, None] + loc).ravel()
        self.edge_ref = self.edge_vnode[mesh.edge_first_slots][mesh.tet_edges.ravel()]


_CACHE: weakref.WeakKeyDictionary[TetMesh, MeshStars] = weakref.WeakKeyDictionary()


def mesh_stars(mesh: TetMesh) -> MeshStars:
    """The :class:`MeshStars` of ``mesh``, built on first use and kept while the mesh lives."""
    st = _CACHE.get(mesh)
    if st is None:
        st = _CACHE[mesh] = MeshStars(mesh)
    return st
