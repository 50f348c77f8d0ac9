"""Sliver triangles merged without changing the topology."""

from __future__ import annotations

import numpy as np

from flatbundle.core.stages.surfaces.slivers import merge_slivers
from flatbundle.core.stages.surfaces.zeroset import surface_topology


def _grid(n: int = 6):
    x, y = np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0), indexing="ij")
    V = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    F = np.concatenate([np.stack([a, a + n + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + 1], 1)])
    return V, F


def test_near_corner_split_is_merged_back():
    V, F = _grid()
    t = 10
    a, b, c = F[t]
    p = V[a] + 1e-4 * (V[b] + V[c] - 2 * V[a])  # a new vertex very near corner a
    V2 = np.vstack([V, p])
    q = len(V)
    F2 = np.vstack([np.delete(F, t, 0), [[a, b, q], [b, c, q], [c, a, q]]])
    W, G, kept = merge_slivers(V2, F2)
    area = 0.5 * np.linalg.norm(np.cross(W[G[:, 1]] - W[G[:, 0]], W[G[:, 2]] - W[G[:, 0]]),
                                axis=1)
    assert len(G) == len(F) and len(W) == len(V) and area.min() > 0.1
    assert np.allclose(area.sum(), 36.0)  # same flat square, no hole
    top0, top1 = surface_topology(F2), surface_topology(G)
    for k in ("euler_characteristic", "boundary_loops", "components", "orientable"):
        assert top0[k] == top1[k]
    assert len(kept) == len(G)


def test_refused_when_the_topology_would_change():
    V, F = _grid()
    tiny = np.array([[20.0, 0, 0], [20.0 + 1e-3, 0, 0], [20.0, 1e-3, 0]])  # its own component
    V2 = np.vstack([V, tiny])
    F2 = np.vstack([F, len(V) + np.array([[0, 1, 2]])])
    W, G, kept = merge_slivers(V2, F2)
    assert G is F2 or np.array_equal(G, F2)
    assert len(kept) == len(F2)


def test_clean_surface_untouched():
    V, F = _grid()
    W, G, kept = merge_slivers(V, F)
    assert np.array_equal(G, F) and np.array_equal(W, V)


def _on_square_boundary(W: np.ndarray, n: int = 6) -> np.ndarray:
    return (np.isin(W[:, 0], (0.0, n)) | np.isin(W[:, 1], (0.0, n))) & (W[:, 2] == 0.0)


def test_boundary_vertex_stays_on_the_boundary():
    """A sliver between a boundary vertex and an interior one of lower index: the class is
    placed at the boundary vertex (it used to go to the lowest index, off the boundary)."""
    from flatbundle.core.stages.surfaces.surftopo import topology_and_boundary

    V, F = _grid()
    t = 1  # triangle (0, 7, 8): vertex 0 is the corner (0, 0), 1 .. 6 lie on x = 0
    a, b, c = F[t]
    p = V[a] + 1e-4 * (V[b] + V[c] - 2 * V[a])  # interior, very near the boundary vertex a
    V2 = np.vstack([p, V])  # p gets index 0, below a's
    F2 = np.vstack([np.delete(F, t, 0) + 1, [[a + 1, b + 1, 0], [b + 1, c + 1, 0],
                                             [c + 1, a + 1, 0]]])
    W, G, _ = merge_slivers(V2, F2)
    assert len(G) == len(F)  # merged
    bv = np.unique(topology_and_boundary(G)[1])
    assert _on_square_boundary(W[bv]).all()


def test_two_boundary_vertices_across_the_surface_are_not_merged():
    """A needle whose shortest edge joins two boundary vertices sharing no boundary edge (across
    a strip one cell wide: merging would pinch it) is left alone, and the other slivers are
    still merged (the pinch used to refuse the whole merge)."""
    x = np.arange(7.0)
    V = np.r_[np.c_[x, np.zeros(7), np.zeros(7)], np.c_[x, np.ones(7), np.zeros(7)]]
    i = np.arange(6)
    F = np.concatenate([np.stack([i, i + 1, i + 8], 1), np.stack([i, i + 8, i + 7], 1)])
    V[10] = [3.0 + 1e-5, 1e-4, 0.0]  # (3, 1) moved onto (3, 0): needles (2, 3, 10), (3, 11, 10)
    a, b, c = F[5]  # (5, 6, 13): split near its corner 5, a sliver merged back
    p = V[a] + 1e-4 * (V[b] + V[c] - 2 * V[a])
    V2 = np.vstack([V, p])
    q = len(V)
    F2 = np.vstack([np.delete(F, 5, 0), [[a, b, q], [b, c, q], [c, a, q]]])
    W, G, kept = merge_slivers(V2, F2)
    assert len(W) == len(V) and len(G) == len(F)  # p merged, the needle kept
    assert np.array_equal(W, V)
