"""Repairs of a user's surface that leave it the same point set: flat triangles flipped away.

Blender's text objects (and other outline fills) leave *flat* triangles: three vertices on
one line, the middle one c on the segment ab (a glyph outline with collinear points). Such a
triangle has zero area, and a constrained Delaunay mesher cannot keep it. Flipping its longest
edge ab with the neighbour (b, a, d) across it replaces the two triangles (a, b, c), (b, a, d)
by (a, d, c), (d, b, c): the same union (c lies on ab), the same boundary cycle a→d→b→c, so
the surface, its orientation and its enclosed volume are unchanged and the zero-area triangle
is gone.
"""

from __future__ import annotations

import numpy as np

from ..mesh.trisurf import FLAT_AREA, flat_triangles


def flip_flat_triangles(V: np.ndarray, F: np.ndarray, rounds: int = 4,
                        area: float = FLAT_AREA) -> tuple[np.ndarray, int]:
    """(F with flat triangles flipped away, number of flips). Each round flips, at once, every
    flat triangle whose longest edge has one neighbour that is not flat and not claimed by
    another flip, unless the new edge cd exists already; what is left stays (the surface
    checks then name it). ``F`` must be a closed, consistently oriented surface for a flip
    to apply; anything else is left alone. ``area``: the flatness bound of
    :func:`..mesh.trisurf.flat_triangles` (larger: nearly flat triangles too, which moves the
    surface by about their height)."""
    V = np.asarray(V, np.float64)
    F = np.array(F, dtype=np.int64)
    n, total = len(V), 0
    for _ in range(rounds):  # a few rounds of vectorized flips, not a loop over triangles
        bad = flat_triangles(V, F, area)  # by default the zero-area test of the checks
        if len(bad) == 0:
            break
        P = V[F[bad]]
        k = np.argmax(np.linalg.norm(P[:, [1, 2, 0]] - P, axis=2), axis=1)  # edge k: k -> k+1
        rows = np.arange(len(bad))
        a, b, c = (F[bad][rows, (k + s) % 3] for s in range(3))
        # the neighbour across (a, b) holds the directed edge (b, a)
        u, w = F.ravel(), F[:, [1, 2, 0]].ravel()
        keys = u * n + w
        order = np.argsort(keys)
        pos = np.searchsorted(keys, b * n + a, sorter=order)
        pos = np.minimum(pos, len(keys) - 1)
        hit = keys[order[pos]] == b * n + a
        g = order[pos] // 3
        d = F.ravel()[(order[pos] // 3) * 3 + (order[pos] % 3 + 2) % 3]
        edges = np.unique(np.minimum(u, w) * n + np.maximum(u, w))
        cd = np.minimum(c, d) * n + np.maximum(c, d)
        new_edge = ~np.isin(cd, edges)
        ok = hit & new_edge & ~np.isin(g, bad) & (c != d)
        used, counts = np.unique(np.concatenate([bad[ok], g[ok]]), return_counts=True)
        once = np.isin(bad, used[counts == 1]) & np.isin(g, used[counts == 1])
        ok &= once
        if not ok.any():
            break
        F[bad[ok]] = np.stack([a[ok], d[ok], c[ok]], axis=1)
        F[g[ok]] = np.stack([d[ok], b[ok], c[ok]], axis=1)
        total += int(ok.sum())
    return F, total
