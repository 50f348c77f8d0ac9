"""Tetrahedral meshes of 3-manifolds: validation, orientation and incidence (stage 0).

Conventions (written down once, used by every stage):

* A tet ``(v0, v1, v2, v3)`` is *positively oriented* when ``det[x1-x0, x2-x0, x3-x0] > 0`` in
  its corner coordinates. Inverted tets are reoriented by swapping local vertices 2 and 3.
* Local face ``i`` of a tet is the triangle opposite local vertex ``i`` (``LOCAL_FACES``);
  local edges are ``LOCAL_EDGES`` = (0,1), (0,2), (0,3), (1,2), (1,3), (2,3).
* Global triangles and edges are sorted vertex-id tuples, numbered in lexicographic order.
* The dual edge across an interior triangle is oriented from its lower tet index to its higher
  one: ``triangle_tets[t] = (lo, hi)``; boundary triangles have ``hi = -1``.

A closed manifold made by gluing (3-torus, platycosms, dodecahedral spaces) is the same object:
``tets`` hold *identified* vertex ids and ``corner_coords`` hold each tet's corners in the
fundamental domain's model coordinates (``points`` then only places a representative copy of each
vertex, for display). Vertex ids alone must form a simplicial complex (no two tets on the same
vertex set, no repeated vertex in a tet): refine the fundamental domain until they do.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..hugepages import before_large_arrays
from .errors import MeshError
from .errors import count_of as _count
from .errors import name_some as _name_some
from .errors import near as _near
from .errors import tet_defect as _tet_defect
from .local import FACE_EDGES, LOCAL_EDGES, LOCAL_FACES  # noqa: F401 (the conventions live here)
from .manifold import manifold_defects
from .metric import EUCLIDEAN, Metric
from .rows import (
    edge_slot_keys,
    group_keys,
    group_rows,
    sorted_columns,
    sorted_rows,
    triangle_slot_keys,
    unique_rows,
    unpack,
)
from .starlinks import VertexStars, edge_star_links, vertex_stars
from .volumes import edge_rows, edge_vectors, longest_edges, signed_volumes, volumes_from_edges

#: glued triangles are congruent when their edge lengths in the two tets agree to this
#: fraction of the longest (the presets' fundamental domains agree to round-off)
CONGRUENCE_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class TetMesh:
    """A validated, positively oriented tetrahedral mesh of a compact 3-manifold.

    Build it with :meth:`from_arrays` (which validates) or :func:`load_mesh`. Incidence arrays
    are computed on first use and cached.
    """

    points: np.ndarray  #: (n,3) float64 vertex positions (a representative copy when glued)
    tets: np.ndarray  #: (m,4) int64 vertex ids, positively oriented
    corner_coords: np.ndarray | None = None  #: (m,4,3) model coordinates per tet corner (glued)
    metric: Metric = field(default=EUCLIDEAN)  #: Riemannian metric in model coordinates
    name: str = ""
    #: passed every check of :meth:`from_arrays` including :meth:`check_manifold`
    validated: bool = field(default=False, repr=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        points: np.ndarray,
        tets: np.ndarray,
        corner_coords: np.ndarray | None = None,
        metric: Metric | None = None,
        name: str = "",
        check_manifold: bool = True,
    ) -> TetMesh:
        """Validate and orient a mesh given as arrays.

        Raises :class:`MeshError` for: bad shapes or indices, non-finite coordinates, tets with
        a repeated vertex, degenerate (zero-volume) tets, duplicate tets, triangles in more than
        two tets, and edges or vertices whose link is not a disk or a sphere. The message counts
        the offending simplices and says where the first is (model coordinates) and what to do;
        their numbers are in ``detail`` (the CLI's ``--verbose``). Unused vertices are dropped;
        inverted tets are reoriented.
        """
        before_large_arrays()
        points = np.asarray(points, dtype=np.float64)
        tets = np.asarray(tets)
        if points.ndim != 2 or points.shape[1] != 3:
            raise MeshError(f"points must have shape (n, 3), got {points.shape}")
        if tets.ndim != 2 or tets.shape[1] != 4:
            raise MeshError(f"tets must have shape (m, 4), got {tets.shape}; is this a tet mesh?")
        if tets.shape[0] == 0:
            raise MeshError("the mesh has no tetrahedra: mesh the volume (not only its surface)")
        if not np.issubdtype(tets.dtype, np.integer):
            raise MeshError("tets must be integer vertex indices")
        tets = tets.astype(np.int64)
        if tets.min() < 0 or tets.max() >= len(points):
            bad = np.flatnonzero((tets < 0).any(1) | (tets >= len(points)).any(1))
            rng = f"vertex numbers out of range (there are {len(points)} points, from 0)"
            raise _tet_defect(bad, None, (f"uses {rng}", f"use {rng}"),
                              "the file is damaged or counts its points from 1; export it "
                              "again")
        if corner_coords is not None:
            corner_coords = np.asarray(corner_coords, dtype=np.float64)
            if corner_coords.shape != (len(tets), 4, 3):
                raise MeshError(
                    f"corner_coords must have shape (m, 4, 3) = {(len(tets), 4, 3)}, "
                    f"got {corner_coords.shape}"
                )
        glued = corner_coords is not None
        if not (np.isfinite(corner_coords).all() if glued else
                np.isfinite(points).all() or np.isfinite(points[tets]).all()):
            raise MeshError("coordinates contain NaN or infinity")

        def corners(p0=points, t0=tets, c0=corner_coords) -> np.ndarray:
            return c0 if glued else p0[t0]  # the input corners, formed for a message only

        cols, perm = sorted_rows(tets)
        rep = np.flatnonzero((cols[1:] == cols[:-1]).any(0))
        if rep.size:
            raise _tet_defect(rep, corners(), ("repeats a vertex (it is flat)",
                                             "repeat a vertex (they are flat)"),
                              "remesh the domain; for a glued manifold refine the fundamental "
                              "domain so that vertex ids form a simplicial complex")
        d = edge_vectors(corner_coords) if glued else edge_rows(points, tets)
        vol = volumes_from_edges(*d)
        # flat relative to the tet's own size (its longest edge), whatever the mesh's extent
        tiny = np.abs(vol) <= 1e-12 * longest_edges(*d) ** 3
        if tiny.any():
            raise _tet_defect(np.flatnonzero(tiny), corners(),
                              ("has zero volume (degenerate)", "have zero volume (degenerate)"),
                              "remesh the domain or remove the flat cells")
        inv = vol < 0
        if inv.any():  # (the sorted ids stay; local vertices 2 and 3 trade places)
            perm = np.where(inv[:, None] & (perm >= 2), 5 - perm, perm)
            tets = tets.copy()
            tets[inv] = tets[inv][:, [0, 1, 3, 2]]
            if glued:
                corner_coords = corner_coords.copy()
                corner_coords[inv] = corner_coords[inv][:, [0, 1, 3, 2]]
        used = np.zeros(len(points), dtype=bool)
        used[tets.ravel()] = True
        if not used.all():
            remap = np.cumsum(used) - 1
            tets = remap[tets]
            cols = remap[cols]  # increasing: the order of each row stays
            points = points[used]
        mesh = cls(points=points, tets=tets, corner_coords=corner_coords,
                   metric=metric or EUCLIDEAN, name=name)
        # reorienting swaps two corners, which negates the determinant exactly: |vol| is
        # bit for bit euclidean_volumes of the oriented mesh (kept, not computed again)
        mesh.__dict__["euclidean_volumes"] = np.abs(vol)
        mesh.__dict__["_sorted_rows"] = (cols, perm)
        mesh._check_duplicates(corners)
        if glued:
            mesh._check_congruent()
        if check_manifold:
            mesh.check_manifold()
            object.__setattr__(mesh, "validated", True)  # frozen: set once, here only
        return mesh

    def glued_face_mismatch(self) -> tuple[np.ndarray, np.ndarray]:
        """(tets, mismatch): for every triangle shared by two tets, the first tet and the
        largest difference of the triangle's three edge lengths (geodesic, :meth:`.Metric.
        distance`) between the two tets' corner coordinates, relative to the longest of them;
        0 when the face pairing is an isometry there."""
        _, _, order, starts = self._triangles
        counts = np.diff(starts, append=order.size)
        s = np.stack([order[starts[counts == 2]], order[starts[counts == 2] + 1]])  # (2, k)
        t, i = s // 4, s % 4
        loc = LOCAL_FACES[i]  # (2, k, 3)
        ids = self.tets[t[..., None], loc]
        by_id = np.argsort(ids, axis=2)  # the same vertex in both tets, column by column
        xyz = self.corners[t[..., None], np.take_along_axis(loc, by_id, axis=2)]  # (2,k,3,3)
        a, b = xyz[:, :, [0, 0, 1]], xyz[:, :, [1, 2, 2]]
        lengths = self.metric.distance(a, b)  # (2, k, 3)
        scale = np.maximum(lengths.max(axis=(0, 2)), 1e-300)
        return t[0], np.abs(lengths[0] - lengths[1]).max(axis=1) / scale

    def _check_congruent(self) -> None:
        """The rule for a glued mesh: two tets that share a triangle give it congruent
        corner coordinates (the face pairing is an isometry), within ``CONGRUENCE_RTOL``
        (checked for the named metrics, whose geodesic distance is known)."""
        from .metric import METRIC_NAMES

        if self.metric.name not in METRIC_NAMES:
            return
        tets, mismatch = self.glued_face_mismatch()
        bad = np.flatnonzero(mismatch > CONGRUENCE_RTOL)
        if bad.size:
            worst = bad[np.argmax(mismatch[bad])]
            raise MeshError(
                f"{_count(bad.size, 'triangle', 'triangles')} of the glued mesh get "
                "corner coordinates that are not congruent in the two tets sharing it (edge "
                f"lengths differ by up to {mismatch[worst]:.3g} of the longest, above "
                f"{CONGRUENCE_RTOL:g}), e.g. near "
                f"{_near(self.corners[tets[worst]])}: the face pairing is not an isometry of "
                "the corner coordinates; fix them or the gluing",
                detail=_name_some(tets[bad], "tets"))

    def _check_duplicates(self, corners) -> None:
        """Raise if two tets have the same 4 vertices (``corners()``: where, for the message).
        Such tets share their 4 triangles: with no triangle in more than two tets, they are the
        pairs of tets across a triangle with the same opposite vertex (no sort of the rows)."""
        _, _, order, starts = self._triangles
        counts = np.diff(starts, append=order.size)
        if counts.max() > 2:  # a non-manifold triangle (reported later): compare rows
            _, inv_u = unique_rows(self._sorted_rows[0].T, self.n_vertices)
            n_same = np.bincount(inv_u)
            dup = np.flatnonzero(n_same[inv_u] > 1)
        else:
            s0 = order[starts[counts == 2]]
            s1 = order[starts[counts == 2] + 1]
            flat = self.tets.ravel()  # slot 4t + i is opposite local vertex i
            same = flat[s0] == flat[s1]
            dup = np.unique(np.concatenate([s0[same], s1[same]]) // 4)
        if dup.size:
            raise _tet_defect(dup, corners(), ("is a duplicate (another cell has the same 4 "
                              "vertices)", "are duplicates (other cells have the same 4 "
                              "vertices)"), "remove the copies or remesh the domain")

    # ------------------------------------------------------------------ geometry
    @property
    def n_vertices(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_tets(self) -> int:
        return int(self.tets.shape[0])

    @property
    def glued(self) -> bool:
        """True when geometry is given per tet corner (a manifold made by gluing)."""
        return self.corner_coords is not None

    @cached_property
    def corners(self) -> np.ndarray:
        """(m,4,3) model coordinates of each tet's corners."""
        return self.points[self.tets] if self.corner_coords is None else self.corner_coords

    @cached_property
    def euclidean_volumes(self) -> np.ndarray:
        """(m,) positive Euclidean volumes in model coordinates."""
        return signed_volumes(self.corners)

    # ------------------------------------------------------------------ incidence
    @cached_property
    def _triangles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(triangles, tet_triangles, order, starts): ``order`` lists the (tet, local face)
        slots ``4*t + i`` grouped by triangle, tets ascending (:func:`group_keys`)."""
        n = self.n_vertices
        if float(n) * len(self.edges) < 2.0**62:
            ukey, inv, order, starts = group_keys(
                triangle_slot_keys(*self._sorted_rows, n, self.tet_edges).ravel())
            tri = np.empty((len(ukey), 3), dtype=np.int64)
            tri[:, :2] = self.edges[ukey // n]
            tri[:, 2] = ukey % n
            return tri, inv.reshape(-1, 4), order, starts
        cols = sorted_columns([self.tets[:, LOCAL_FACES[:, j]] for j in range(3)])
        uniq, inv, order, starts = group_rows(cols, n)
        return uniq, inv.reshape(-1, 4), order, starts

    @cached_property
    def _sorted_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """:func:`.rows.sorted_rows` of ``tets``: (4,m) ids by sorted position, (m,4) perm."""
        return sorted_rows(self.tets)

    @property
    def triangles(self) -> np.ndarray:
        """(nt,3) sorted vertex ids of every triangle."""
        return self._triangles[0]

    @property
    def tet_triangles(self) -> np.ndarray:
        """(m,4) triangle id of local face i (opposite local vertex i)."""
        return self._triangles[1]

    @cached_property
    def triangle_tets(self) -> np.ndarray:
        """(nt,2) the tets on each triangle, (lower, higher); higher = -1 on the boundary."""
        nt = len(self.triangles)
        counts = np.diff(self._triangles[3], append=4 * self.n_tets)
        if counts.max() > 2:
            bad = np.flatnonzero(counts > 2)
            raise MeshError(
                f"the mesh is non-manifold at {_count(bad.size, 'triangle', 'triangles')}: "
                "each lies in more than two tetrahedra (e.g. near "
                f"{_near(self.points[self.triangles[bad[0]]])}); remesh the domain or separate "
                "the parts that meet there",
                detail=f"{_name_some(bad, 'triangles')} (e.g. vertices "
                       f"{self.triangles[bad[0]].tolist()})")
        order, start = self._triangles[2], self._triangles[3]  # == lexsort((owner, tt))
        own_s = order // 4
        out = np.full((nt, 2), -1, dtype=np.int64)
        out[:, 0] = own_s[start]
        two = counts == 2
        out[two, 1] = own_s[start[two] + 1]
        return out

    @cached_property
    def tet_face_local(self) -> np.ndarray:
        """(m,4) for local face i of tet t, the local face index of the same triangle in the
        neighbouring tet across it (-1 on the boundary)."""
        nb = self.tet_neighbors
        out = np.full((self.n_tets, 4), -1, dtype=np.int64)
        t, i = np.nonzero(nb >= 0)
        tri = self.tet_triangles[t, i]
        nbt = nb[t, i]
        match = self.tet_triangles[nbt] == tri[:, None]
        out[t, i] = np.argmax(match, axis=1)
        return out

    @cached_property
    def tet_neighbors(self) -> np.ndarray:
        """(m,4) the tet across local face i, or -1 on the boundary."""
        tt = self.triangle_tets[self.tet_triangles]  # (m,4,2)
        me = np.arange(self.n_tets)[:, None]
        return np.where(tt[:, :, 0] == me, tt[:, :, 1], tt[:, :, 0])

    @property
    def interior_triangles(self) -> np.ndarray:
        """(nt,) bool mask of triangles shared by two tets."""
        return self.triangle_tets[:, 1] >= 0

    @cached_property
    def _edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(edges, tet_edges, order, starts): ``order`` lists the slots ``6*t + j`` grouped by
        edge, tets ascending (the first of each group: the lowest node of the edge star)."""
        n = self.n_vertices
        ukey, inv, order, starts = group_keys(edge_slot_keys(*self._sorted_rows, n).ravel())
        return unpack(ukey, n, 2), inv.reshape(-1, 6), order, starts

    @property
    def edges(self) -> np.ndarray:
        """(ne,2) sorted vertex ids of every edge."""
        return self._edges[0]

    @property
    def edge_first_slots(self) -> np.ndarray:
        """(ne,) the lowest slot ``6*t + j`` holding each edge (the root of its star)."""
        _, _, order, starts = self._edges
        return order[starts]

    @property
    def tet_edges(self) -> np.ndarray:
        """(m,6) edge id of each local edge (LOCAL_EDGES order)."""
        return self._edges[1]

    @cached_property
    def triangle_edges(self) -> np.ndarray:
        """(nt,3) edge ids of triangle (a,b,c): edges (b,c), (a,c), (a,b) (opposite a, b, c)."""
        # from the lower tet of each triangle: its 3 local edges; edge ids are lexicographic,
        # so for a < b < c the ids of (a,b) < (a,c) < (b,c): descending order is the answer
        lo = self.triangle_tets[:, 0]
        i = np.argmax(self.tet_triangles[lo] == np.arange(len(lo))[:, None], axis=1)
        e = self.tet_edges[lo[:, None], FACE_EDGES[i]]
        return np.sort(e, axis=1)[:, ::-1].copy()

    @cached_property
    def boundary_triangles(self) -> np.ndarray:
        """(nb,) ids of boundary triangles."""
        return np.flatnonzero(self.triangle_tets[:, 1] < 0)

    @cached_property
    def boundary_faces(self) -> np.ndarray:
        """(nb,3) boundary triangles as vertex ids, oriented with outward normals."""
        t, i = np.nonzero(self.tet_neighbors < 0)
        f = self.tets[t][np.arange(len(t))[:, None], LOCAL_FACES[i]]
        # face opposite vertex i of a positive tet: (1,2,3) is outward iff i is odd
        flip = (i % 2) == 1
        f[flip] = f[flip][:, [0, 2, 1]]
        return f

    @cached_property
    def boundary_edge_mask(self) -> np.ndarray:
        """(ne,) True for edges of boundary triangles."""
        m = np.zeros(len(self.edges), dtype=bool)
        m[self.triangle_edges[self.boundary_triangles].ravel()] = True
        return m

    @cached_property
    def boundary_vertex_mask(self) -> np.ndarray:
        """(n,) True for vertices on the boundary."""
        m = np.zeros(self.n_vertices, dtype=bool)
        m[self.triangles[self.boundary_triangles].ravel()] = True
        return m

    @property
    def closed(self) -> bool:
        return self.boundary_triangles.size == 0

    @cached_property
    def boundary_component_labels(self) -> np.ndarray:
        """(nb,) component label of each boundary triangle (in boundary_triangles order)."""
        bt = self.boundary_triangles
        if bt.size == 0:
            return np.zeros(0, dtype=np.int64)
        be = self.triangle_edges[bt]  # (nb,3)
        rows = np.repeat(np.arange(bt.size), 3)
        g = coo_matrix((np.ones(rows.size), (rows, be.ravel())),
                       shape=(bt.size, len(self.edges))).tocsr()
        adj = g @ g.T
        _, lab = connected_components(adj, directed=False)
        return lab

    @property
    def n_boundary_components(self) -> int:
        lab = self.boundary_component_labels
        return int(lab.max() + 1) if lab.size else 0

    @cached_property
    def tet_component_labels(self) -> np.ndarray:
        """(m,) connected-component label of each tet (through shared triangles)."""
        tt = self.triangle_tets[self.interior_triangles]
        g = coo_matrix((np.ones(len(tt)), (tt[:, 0], tt[:, 1])),
                       shape=(self.n_tets, self.n_tets))
        _, lab = connected_components(g, directed=False)
        return lab

    @property
    def n_components(self) -> int:
        return int(self.tet_component_labels.max() + 1)

    # ------------------------------------------------------------------ validation
    def manifold_defects(self) -> tuple[np.ndarray, np.ndarray]:
        """Ids of the edges and vertices whose link is not a disk or a sphere.

        Edge star: the tets around an edge, linked through the triangles containing it, must be
        one cycle (interior edge) or one path ending on two boundary triangles.
        Vertex star: the tets around a vertex must be connected through triangles containing it,
        and the link's Euler characteristic V - E + T must be 2 (interior) or 1 (boundary).
        Only the vertex stars are traversed (:mod:`.manifold`: a good vertex has good edges).
        """
        return manifold_defects(self)

    def check_manifold(self) -> None:
        """Raise :class:`MeshError` unless every edge and vertex link is a disk or sphere
        (see :meth:`manifold_defects`)."""
        if self.validated:
            return
        bad, bad_v = self.manifold_defects()
        if bad.size:
            e = self.edges[bad[0]].tolist()
            raise MeshError(
                f"the mesh is non-manifold at {_count(bad.size, 'edge', 'edges')}: the "
                "tetrahedra around them do not form a single fan (e.g. near "
                f"{_near(self.points[e])}); repair the surface or remesh",
                detail=f"{_name_some(bad, 'edges')} (e.g. edge {e})")
        if bad_v.size:
            raise MeshError(
                f"the mesh is non-manifold at {_count(bad_v.size, 'vertex', 'vertices')}: "
                "the neighbourhood there is not a ball or half-ball (pinched, e.g. at "
                f"{_near(self.points[bad_v[0]])}); repair the surface or remesh",
                detail=_name_some(bad_v, "vertices"))

    def star_links(self, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Adjacency inside the stars of all vertices (``kind='vertex'``) or edges ('edge').

        Star nodes are (tet, local simplex) pairs numbered ``4*t + i`` (vertices) or ``6*t + j``
        (edges). Two nodes of the same simplex are linked when their tets share an interior
        triangle containing the simplex. Returns ``(a, b, tri)``: node in the lower tet, node in
        the higher tet, and the triangle id; the dual edge runs from ``a`` to ``b``
        (:mod:`.starlinks`).
        """
        if kind == "vertex":
            vs = self.vertex_stars
            return vs.a, vs.b, vs.tri
        if kind == "edge":
            return edge_star_links(self.tets, self.tet_edges, self._interior_slots)
        raise ValueError(f"kind must be 'vertex' or 'edge', not {kind!r}")

    @cached_property
    def vertex_stars(self) -> VertexStars:
        """The vertex-star links as lists and as a table (:class:`.starlinks.VertexStars`),
        kept: the manifold check, the bundle and cuts all use them."""
        _, inv, order, starts = self._triangles
        return vertex_stars(self.tets, (inv.ravel(), order, starts), self._sorted_rows)

    @cached_property
    def _interior_slots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, i, nb, tri) for each interior triangle: its lower tet, local face there, higher
        tet and id (for the edge star links)."""
        nbr = self.tet_neighbors
        t_all, i_all = np.nonzero(nbr > np.arange(self.n_tets)[:, None])
        return t_all, i_all, nbr[t_all, i_all], self.tet_triangles[t_all, i_all]

    # ------------------------------------------------------------------ reporting
    def summary(self) -> dict:
        """Counts for reports: tets, vertices, edges, triangles, boundary, components."""
        return {
            "tets": self.n_tets,
            "vertices": self.n_vertices,
            "edges": int(len(self.edges)),
            "triangles": int(len(self.triangles)),
            "boundary_triangles": int(self.boundary_triangles.size),
            "boundary_components": self.n_boundary_components,
            "closed": bool(self.closed),
            "components": self.n_components,
            "glued": self.glued,
            "metric": self.metric.name,
        }

