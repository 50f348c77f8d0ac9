"""The orientation seam of non-orientable zero surfaces: one shortest arc dual to w1."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from flatbundle.core.stages.surfaces.seam import orient_with_seam
from flatbundle.core.stages.surfaces.surftopo import _edge_pairs, _half_edges, surface_topology


def _mismatch_edges(F):
    """Half-edge pairs of interior edges traversed the same way by both triangles."""
    start, _, eid, cnt = _half_edges(F)
    h1, h2 = _edge_pairs(eid, cnt)
    return h1[start[h1] == start[h2]]


def shortest_essential_arc(F, P):
    """Independent reference for a band with one crosscap and one boundary circle: in the
    orientation double cover (an annulus) the boundary lifts to two circles, and an arc is dual
    to w1 iff its lift joins the two. Returns the Dijkstra distance between them."""
    f = len(F)
    start, end, eid, cnt = _half_edges(F)
    h1, h2 = _edge_pairs(eid, cnt)
    same = start[h1] == start[h2]
    # corner nodes (sheet s, half-edge h) = vertex start[h] of triangle h//3 on sheet s
    # glue corners across interior edges: the corner at vertex a of (t1, s) with the corner at
    # a of (t2, s') (s' = s if the edge is traversed both ways, flipped otherwise)
    nxt = 3 * (h1 // 3) + (h1 % 3 + 1) % 3
    nxt2 = 3 * (h2 // 3) + (h2 % 3 + 1) % 3
    a_at_2 = np.where(same, h2, nxt2)  # corner of t2 at start[h1]
    b_at_2 = np.where(same, nxt2, h2)  # corner of t2 at end[h1]
    rows, cols = [], []
    for s in (0, 1):
        s2 = np.where(same, 1 - s, s)
        rows += [s * 3 * f + h1, s * 3 * f + nxt]
        cols += [s2 * 3 * f + a_at_2, s2 * 3 * f + b_at_2]
    r, c = np.concatenate(rows), np.concatenate(cols)
    _, cv = connected_components(coo_matrix((np.ones(r.size), (r, c)), shape=(6 * f, 6 * f)),
                                 directed=False)
    # cover edges: each half-edge on each sheet, between its two corner vertices
    h = np.arange(3 * f)
    hn = 3 * (h // 3) + (h % 3 + 1) % 3
    u = np.concatenate([cv[h], cv[3 * f + h]])
    v = np.concatenate([cv[hn], cv[3 * f + hn]])
    length = np.tile(np.linalg.norm(P.reshape(-1, 3)[hn] - P.reshape(-1, 3)[h], axis=1), 2)
    n = int(cv.max()) + 1
    # each cover edge comes once per triangle on it: keep one copy (a csr sums duplicates)
    _, one = np.unique(np.minimum(u, v) * n + np.maximum(u, v), return_index=True)
    G = coo_matrix((length[one] + 1e-300, (u[one], v[one])), shape=(n, n)).tocsr()
    bh = np.flatnonzero(cnt[eid] == 1)
    bu = np.concatenate([cv[bh], cv[3 * f + bh]])
    bv = np.concatenate([cv[3 * (bh // 3) + (bh % 3 + 1) % 3],
                         cv[3 * f + 3 * (bh // 3) + (bh % 3 + 1) % 3]])
    nb, blab = connected_components(coo_matrix((np.ones(bu.size), (bu, bv)), shape=(n, n)),
                                    directed=False)
    circles = np.unique(blab[bu])
    assert circles.size == 2  # the boundary circle lifts to two
    bw = np.concatenate([bu, bv])  # (at a seam end both boundary edges may end at a vertex)
    A = np.unique(bw[blab[bw] == circles[0]])
    B = np.unique(bw[blab[bw] == circles[1]])
    d = dijkstra(G, directed=False, indices=A, min_only=True)
    return float(d[B].min())


@pytest.fixture(scope="module")
def band():
    """The non-orientable band spanning the trefoil (fixture mesh, flip around the knot)."""
    from pathlib import Path

    from flatbundle.core.app.pipeline import Pipeline
    from flatbundle.core.mesh.files import load_mesh

    mesh = load_mesh(Path(__file__).parent / "fixtures" / "trefoil.npz")
    pipe = Pipeline(mesh)
    return pipe.surface(pipe.default_class, 1, 2, 0)


def test_trefoil_band_seam_is_one_shortest_arc(band):
    top = band.topology()
    assert not top["orientable"] and top["crosscaps"] == 1 and top["boundary_loops"] == 1
    F = band.welded_triangles
    # every orientation mismatch lies on the seam, and the seam edges are all mismatched
    mm = _mismatch_edges(F)
    start, end = F.ravel(), F[:, [1, 2, 0]].ravel()
    got = {tuple(sorted(e)) for e in zip(start[mm], end[mm], strict=True)}
    assert got == {tuple(sorted(e)) for e in band.seam_edges.tolist()}
    assert top["seam_edges"] == len(got) > 0
    # one arc from boundary to boundary: a path whose two ends are on ∂S
    deg = np.bincount(band.seam_edges.ravel())
    ends = np.flatnonzero(deg == 1)
    assert ends.size == 2 and set(np.unique(deg[deg > 0]).tolist()) <= {1, 2}
    _, _, eid, cnt = _half_edges(F)
    bverts = np.unique(np.concatenate([F.ravel()[cnt[eid] == 1],
                                       F[:, [1, 2, 0]].ravel()[cnt[eid] == 1]]))
    assert np.isin(ends, bverts).all()
    # no longer than 1.5 × the shortest essential arc (independent: via the double cover)
    ref = shortest_essential_arc(F, _welded_positions(band))
    print(f"seam {top['seam_length']:.4f} ({top['seam_edges']} edges), shortest arc {ref:.4f}")
    assert top["seam_length"] <= 1.5 * ref + 1e-12


def _welded_positions(surf) -> np.ndarray:
    """(f,3,3) corner positions of the welded triangles (from the crossing keys and values)."""
    f, psi = surf.section
    m = surf.mesh
    from flatbundle.core.stages.spectrum.elements import node_positions
    from flatbundle.core.stages.spectrum.fem import tet_dofs

    nodes, _ = tet_dofs(m, surf.order)
    X = node_positions(m.corners, surf.order)
    t = surf.triangle_tets
    W = surf.welded_triangles
    out = np.zeros(W.shape + (3,))
    for k in range(3):  # three corners, vectorized over triangles
        lo, hi = surf.welded_keys[W[:, k], 0], surf.welded_keys[W[:, k], 1]
        il = np.argmax(nodes[t] == lo[:, None], axis=1)
        ih = np.argmax(nodes[t] == hi[:, None], axis=1)
        vl, vh = f[lo] * psi[t, il], f[hi] * psi[t, ih]
        s = vl / (vl - vh)
        out[:, k] = X[t, il] + s[:, None] * (X[t, ih] - X[t, il])
    return out


def test_mismatched_edges_of_the_band_display_are_its_seam(band):
    """The display triangles are oriented coherently except across the seam: the edges two of
    them traverse the same way (what the add-on marks sharp) are seam edges, and there are
    some (a band with a crosscap has no coherent orientation)."""
    from flatbundle.core.stages.surfaces.surftopo import mismatched_edges

    F = np.asarray(band.triangles)
    got = mismatched_edges(F)
    he = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    u, c = np.unique(he, axis=0, return_counts=True)  # independent: repeated half-edges
    assert len(got) > 0 and {tuple(e) for e in got.tolist()} == {
        tuple(sorted(e)) for e in u[c == 2].tolist()}
    assert mismatched_edges(np.zeros((0, 3), np.int64)).shape == (0, 2)


def test_orientable_surfaces_have_no_seam():
    # a closed octahedron, one face reversed: coherently reoriented, no seam
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5],
                  [0, 3, 5]])
    F[3] = F[3, ::-1]
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    flip, seam, shortest = orient_with_seam(F, V[F])
    assert seam.size == 0 and shortest
    G = np.where(flip[:, None], F[:, ::-1], F)
    assert _mismatch_edges(G).size == 0


def test_moebius_strip_seam_is_its_width():
    """A Möbius strip of width w and length 2π: the seam is one straight arc across it."""
    n, w = 40, 0.3
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = []
    for s in (-w / 2, 0.0, w / 2):
        V.append(np.stack([(1 + s * np.cos(u / 2)) * np.cos(u), (1 + s * np.cos(u / 2))
                           * np.sin(u), s * np.sin(u / 2)], 1))
    V = np.concatenate(V)  # row r (0..2), column i: index r*n + i
    tris = []
    for r in (0, 1):
        for i in range(n):
            j = (i + 1) % n
            a, b = r * n + i, r * n + j
            c, d = (r + 1) * n + i, (r + 1) * n + j
            if j == 0:  # the twist: row r at u = 2π is row 2 - r at u = 0
                b, d = (2 - r) * n, (1 - r) * n
            tris += [[a, b, d], [a, d, c]]
    F = np.array(tris)
    top = surface_topology(F)
    assert not top["orientable"] and top["boundary_loops"] == 1
    flip, seam, shortest = orient_with_seam(F, V[F])
    assert shortest
    G = np.where(flip[:, None], F[:, ::-1], F)
    length = np.linalg.norm(V[G.ravel()[seam]] - V[G[:, [1, 2, 0]].ravel()[seam]], axis=1)
    assert len(seam) == 2 and length.sum() == pytest.approx(w, rel=0.02)


def test_the_seam_and_the_topology_share_one_half_edge_structure(band, monkeypatch):
    """zero_surface builds the welded triangles' half-edges once: the seam uses them and
    topology() reuses them (of the triangles before the orientation flips, which change no
    number), and what it reports equals the topology recomputed from the oriented triangles."""
    from flatbundle.core.stages.surfaces import surftopo
    from flatbundle.core.stages.surfaces.zeroset import zero_surface

    calls = []
    real = surftopo._half_edges
    z = zero_surface(band.mesh, *band.section, order=band.order)
    monkeypatch.setattr(surftopo, "_half_edges", lambda F: calls.append(len(F)) or real(F))
    top = z.topology()
    assert calls == []  # the seam's structure, kept on the surface
    assert not top["orientable"] and top["seam_edges"] > 0
    fresh = surface_topology(z.welded_triangles)  # builds its own
    welded = {"vertices": "welded_vertices", "triangles": "welded_triangles"}
    assert {k: top[welded.get(k, k)] for k in fresh} == fresh
    assert calls == [len(z.welded_triangles)]
    assert top == {k: v for k, v in band.topology().items() if k != "crossings"}
