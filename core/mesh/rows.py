"""Sorting and grouping integer rows (the incidence of a tet mesh: triangles, edges, their
tets) with one stable sort each: rows packed into one int64 key when ``n**width < 2**62``, else
ranked column by column (meshes beyond ~2M vertices)."""

from __future__ import annotations

import numpy as np

from .local import EDGE_OF, LOCAL_EDGES, LOCAL_FACES


def group_keys(key: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(key, return_inverse=True)`` of an int64 array, with the stable sort order and
    the start of each group in it: ``(ukey, inv, order, starts)``, ``key[order[starts]] ==
    ukey``; equal keys keep their input order (one sort, no second pass). When the keys leave
    room for the positions (``key.max() * 2**bits(len) < 2**63``), the sort is a plain value
    sort of ``key << bits | position`` (ties broken by position: stable), else a stable argsort.
    """
    key = np.asarray(key, dtype=np.int64)
    shift = max(int(len(key) - 1).bit_length(), 1)
    top = int(key.max(initial=0))
    if key.size and key.min() >= 0 and top < 2 ** (62 - shift):
        packed = np.sort((key << shift) | np.arange(len(key), dtype=np.int64))
        order = packed & ((1 << shift) - 1)
        s = packed >> shift
    else:
        order = np.argsort(key, kind="stable")
        s = key[order]
    new = np.ones(len(s), dtype=bool)
    np.not_equal(s[1:], s[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    inv = np.empty(len(s), dtype=np.int64)
    inv[order] = np.cumsum(new, dtype=np.int32 if len(s) < 2**31 else np.int64) - 1
    return s[starts], inv, order, starts


def _pack(a: np.ndarray, n: int) -> np.ndarray:
    key = a[:, 0].astype(np.int64)
    for j in range(1, a.shape[1]):
        key = key * n + a[:, j]
    return key


def unpack(ukey: np.ndarray, n: int, w: int) -> np.ndarray:
    uniq = np.empty((len(ukey), w), dtype=np.int64)
    for j in range(w - 1, -1, -1):
        uniq[:, j] = ukey % n
        ukey = ukey // n
    return uniq


def unique_rows(a: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unique rows (lexicographic) of an int array with entries in [0, n), and the inverse map.

    Rows are packed into one int64 key when n**width fits, so the sort is one-dimensional;
    otherwise the rows without their last column are made unique first and their rank
    is packed with the last column (the same lexicographic order)."""
    w = a.shape[1]
    if float(n) ** w < 2.0**62:
        ukey, inv, _, _ = group_keys(_pack(a, n))
        return unpack(ukey, n, w), inv
    head, hinv = unique_rows(a[:, :-1], n)
    if float(len(head)) * n < 2.0**62:
        ukey, inv, _, _ = group_keys(hinv * n + a[:, -1])
        return np.column_stack([head[ukey // n], ukey % n]), inv
    uniq, inv = np.unique(a, axis=0, return_inverse=True)  # pragma: no cover (> 2**31 rows)
    return uniq, inv.ravel()


def group_rows(cols: list[np.ndarray], n: int, limit: float = 2.0**62):
    """:func:`group_keys` of the rows given as columns (entries in [0, n)): ``(unique rows,
    inv, order, starts)``; packed into one key when ``n**width < limit``, else ranked by
    :func:`unique_rows` first (the same rows and order)."""
    w = len(cols)
    if float(n) ** w < limit:
        key = cols[0].ravel().astype(np.int64)
        for c in cols[1:]:
            key = key * n + c.ravel()
        ukey, inv, order, starts = group_keys(key)
        return unpack(ukey, n, w), inv, order, starts
    uniq, inv = unique_rows(np.stack([c.ravel() for c in cols], axis=1), n)
    _, inv, order, starts = group_keys(inv)
    return uniq, inv, order, starts


def sorted_columns(cols: list[np.ndarray]) -> list[np.ndarray]:
    """Elementwise sort of 2 or 3 equal-shape int arrays (a sorting network: far faster than
    ``np.sort`` along a short last axis)."""
    if len(cols) == 2:
        a, b = cols
        return [np.minimum(a, b), np.maximum(a, b)]
    a, b, c = cols
    lo1, hi1 = np.minimum(a, b), np.maximum(a, b)
    t = np.maximum(lo1, c)
    return [np.minimum(lo1, c), np.minimum(t, hi1), np.maximum(t, hi1)]


_FACES = tuple(map(tuple, LOCAL_FACES.tolist()))  # face r: all but position r
_PAIRS = tuple(map(tuple, LOCAL_EDGES.tolist()))


def sorted_rows(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cols, perm): ``perm[t]`` (int8) the local vertices of tet t by increasing vertex id
    and ``cols`` (4, m) those ids, one contiguous row per sorted position (for distinct ids
    the argsort of each row, by a sorting network over the columns)."""
    c = [np.ascontiguousarray(tets[:, k]) for k in range(4)]
    p = [np.full(len(tets), k, dtype=np.int8) for k in range(4)]
    for x, y in ((0, 1), (2, 3), (0, 2), (1, 3), (1, 2)):  # a sorting network of 4
        swap = c[x] > c[y]
        c[x], c[y] = np.where(swap, c[y], c[x]), np.where(swap, c[x], c[y])
        p[x], p[y] = np.where(swap, p[y], p[x]), np.where(swap, p[x], p[y])
    return np.stack(c), np.stack(p, axis=1)


def _scatter(keys: list[np.ndarray], local: list[np.ndarray], width: int) -> np.ndarray:
    """(m, width) array whose entry (t, local[k][t]) is keys[k][t]."""
    m = keys[0].size
    out = np.empty(m * width, dtype=np.int64)
    base = width * np.arange(m, dtype=np.int64)
    for k, loc in zip(keys, local, strict=True):
        out[base + loc] = k
    return out.reshape(m, width)


def triangle_slot_keys(cols: np.ndarray, perm: np.ndarray, n: int,
                       tet_edges: np.ndarray) -> np.ndarray:
    """(m,4) key ``e*n + c`` of local face i (opposite local vertex i) of every tet, with e the
    id of its edge (a, b) and a < b < c: edge ids are lexicographic, so the keys order the
    triangles as (a, b, c) do, and they stay small enough to sort with their positions
    (:func:`group_keys`). From :func:`sorted_rows`: the face dropping sorted position r is
    opposite local vertex perm[t, r]."""
    flat = tet_edges.ravel()
    base = 6 * np.arange(len(perm), dtype=np.int64)
    keys = [flat[base + EDGE_OF[perm[:, x], perm[:, y]]] * n + cols[z] for x, y, z in _FACES]
    return _scatter(keys, [perm[:, r] for r in range(4)], 4)


def edge_slot_keys(cols: np.ndarray, perm: np.ndarray, n: int) -> np.ndarray:
    """(m,6) packed key lo*n + hi of local edge j (LOCAL_EDGES) of every tet."""
    keys = [cols[p] * n + cols[q] for p, q in _PAIRS]
    return _scatter(keys, [EDGE_OF[perm[:, p], perm[:, q]] for p, q in _PAIRS], 6)
