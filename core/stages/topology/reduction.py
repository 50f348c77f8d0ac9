"""Sparse integer reduction of the edge relations and the Smith normal form (stage 1).

The relation matrix of H_1 on the dual complex (one row per interior edge, one column per
non-tree triangle) is peeled (unit pivots removed) and contracted in sparse form, then the
small dense remainder is diagonalized over Z (Smith normal form): the diagonal gives the rank
and the torsion of H_1(M;Z), the column operations the cocycle bases.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

__all__ = ["TopologyError", "invariant_factors", "rref_gf2", "smith_normal_form", "solve_gf2"]


class TopologyError(RuntimeError):
    """An internal consistency check failed (a bug, or a mesh that is not a manifold)."""


def _ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Concatenation of arange(s, e) for all pairs (vectorized)."""
    lens = ends - starts
    total = int(lens.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(starts - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens)
    return offs + np.arange(total, dtype=np.int64)


def two_colour(n: int, a: np.ndarray, b: np.ndarray, flip: np.ndarray) -> np.ndarray:
    """Solve s(a) = (-1)^flip s(b) on a graph by the doubled-graph trick.

    Nodes (v, bit) -> 2v + bit; an edge joins (a, β) and (b, β ^ flip). Returns bits (n,) with
    bit(b) = bit(a) ^ flip for every edge, or raises if some component is inconsistent."""
    flip = flip.astype(np.int64)
    r = np.concatenate([2 * a, 2 * a + 1])
    c = np.concatenate([2 * b + flip, 2 * b + 1 - flip])
    g = coo_matrix((np.ones(r.size, dtype=np.int8), (r, c)), shape=(2 * n, 2 * n))
    _, lab = connected_components(g, directed=False)
    l0, l1 = lab[0::2], lab[1::2]
    if np.any(l0 == l1):
        raise TopologyError("inconsistent sign propagation (graph is not 2-colourable)")
    return (l0 > l1).astype(np.int64)


def canonical_matrix(rows, cols, vals, shape):
    a = coo_matrix((vals, (rows, cols)), shape=shape).tocsr()
    a.eliminate_zeros()
    r = np.repeat(np.arange(shape[0], dtype=np.int64), np.diff(a.indptr))
    return r, a.indices.astype(np.int64), a.data.astype(np.int64)


def peel(rows, cols, vals, n_rows, alive, peeled):
    """Repeatedly kill generators that are the single remaining entry (±1) of a relation.

    Incremental: per relation we keep the count, sum of column ids and sum of coefficients of
    its live entries; a relation with count 1 names its column by the sum."""
    n_gen = alive.size
    cnt = np.bincount(rows, minlength=n_rows).astype(np.int64)
    csum = np.rint(np.bincount(rows, weights=cols, minlength=n_rows)).astype(np.int64)
    vsum = np.rint(np.bincount(rows, weights=vals, minlength=n_rows)).astype(np.int64)
    order = np.argsort(cols, kind="stable")
    r_s, c_s, v_s = rows[order], cols[order], vals[order]
    colptr = np.searchsorted(c_s, np.arange(n_gen + 1))
    ready = np.flatnonzero((cnt == 1) & (np.abs(vsum) == 1))
    rounds = 0
    while ready.size:
        kill = np.unique(csum[ready])
        kill = kill[alive[kill]]
        if kill.size == 0:
            break
        rounds += 1
        alive[kill] = False
        peeled[kill] = True
        idx = _ranges(colptr[kill], colptr[kill + 1])
        er = r_s[idx]
        np.subtract.at(cnt, er, 1)
        np.subtract.at(csum, er, c_s[idx])
        np.subtract.at(vsum, er, v_s[idx])
        touched = np.unique(er)
        ready = touched[(cnt[touched] == 1) & (np.abs(vsum[touched]) == 1)]
    keep = alive[cols]
    return rows[keep], cols[keep], vals[keep], rounds


def contract_relations(rows, cols, vals, n_rows, alive, rep, sgn):
    """Identify generators along relations x_a = p·x_b (p = ±1) using a spanning forest of
    their graph; returns the substituted canonical matrix, or None if there is nothing to do."""
    n_gen = alive.size
    cnt = np.bincount(rows, minlength=n_rows)
    start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    two = np.flatnonzero(cnt == 2)
    i0 = start[two]
    i1 = i0 + 1
    ok = (np.abs(vals[i0]) == 1) & (np.abs(vals[i1]) == 1)
    if not ok.any():
        return None
    i0, i1 = i0[ok], i1[ok]
    p = -vals[i0] * vals[i1]  # v0 x_a + v1 x_b = 0  <=>  x_a = -v0 v1 x_b
    nodes, inv = np.unique(np.concatenate([cols[i0], cols[i1]]), return_inverse=True)
    k = nodes.size
    ia, ib = inv[: i0.size], inv[i0.size:]
    lo, hi = np.minimum(ia, ib), np.maximum(ia, ib)
    key = lo * k + hi
    ukey, first = np.unique(key, return_index=True)
    g = coo_matrix((np.ones(ukey.size), (lo[first], hi[first])), shape=(k, k)).tocsr()
    forest = minimum_spanning_tree(g).tocoo()
    fi, fj = forest.row.astype(np.int64), forest.col.astype(np.int64)
    fkey = np.minimum(fi, fj) * k + np.maximum(fi, fj)
    fp = p[first][np.searchsorted(ukey, fkey)]
    bits = two_colour(k, fi, fj, fp < 0)
    _, comp = connected_components(forest, directed=False)
    _, root_of_comp = np.unique(comp, return_index=True)  # lowest node index per component
    root = root_of_comp[comp]
    s = np.where(bits == bits[root], 1, -1)
    newrep = np.arange(n_gen, dtype=np.int64)
    news = np.ones(n_gen, dtype=np.int64)
    newrep[nodes] = nodes[root]
    news[nodes] = s
    sgn *= news[rep]
    rep[:] = newrep[rep]
    alive[nodes[root != np.arange(k)]] = False
    return canonical_matrix(rows, newrep[cols], vals * news[cols], (n_rows, n_gen))


# ---------------------------------------------------------------------- Smith normal form
def diagonalize(a: np.ndarray) -> tuple[list[int], np.ndarray]:
    """Exact integer diagonalization U·A·V = diag(d_0..d_{r-1}, 0, ..) (d_i ≠ 0, not yet a
    divisibility chain) by unimodular row and column operations; returns (d, V) with V an
    (n,n) object array of Python ints."""
    A = np.array(a, dtype=object).reshape(np.shape(a))
    m, n = A.shape
    V = np.identity(n, dtype=np.int64).astype(object)
    d: list[int] = []
    t = 0
    while t < min(m, n):
        sub = A[t:, t:]
        nz = np.argwhere(sub != 0)
        if nz.size == 0:
            break
        mags = np.array([abs(int(sub[i, j])) for i, j in nz])
        i, j = nz[int(np.argmin(mags))] + t
        A[[t, i]] = A[[i, t]]
        A[:, [t, j]] = A[:, [j, t]]
        V[:, [t, j]] = V[:, [j, t]]
        while True:
            piv = A[t, t]
            q = A[t + 1:, t] // piv
            A[t + 1:] -= np.outer(q, A[t])
            q = A[t, t + 1:] // piv
            A[:, t + 1:] -= np.outer(A[:, t], q)
            V[:, t + 1:] -= np.outer(V[:, t], q)
            col = np.flatnonzero(A[t + 1:, t] != 0)
            row = np.flatnonzero(A[t, t + 1:] != 0)
            if col.size == 0 and row.size == 0:
                break
            # a remainder smaller than the pivot: move it to the pivot position and repeat
            if col.size:
                i = t + 1 + col[int(np.argmin([abs(int(x)) for x in A[t + 1 + col, t]]))]
                A[[t, i]] = A[[i, t]]
            else:
                j = t + 1 + row[int(np.argmin([abs(int(x)) for x in A[t, t + 1 + row]]))]
                A[:, [t, j]] = A[:, [j, t]]
                V[:, [t, j]] = V[:, [j, t]]
        d.append(int(A[t, t]))
        t += 1
    return d, V


def invariant_factors(diagonal: list[int]) -> tuple[int, ...]:
    """Turn a diagonal of nonzero integers into the Smith chain d_1 | d_2 | ... (positive)."""
    from math import gcd

    d = sorted(abs(int(x)) for x in diagonal)
    for i in range(len(d)):
        for j in range(i + 1, len(d)):
            g = gcd(d[i], d[j])
            d[i], d[j] = g, d[i] * d[j] // g
    return tuple(sorted(d))


def smith_normal_form(a: np.ndarray) -> tuple[int, ...]:
    """Nonzero invariant factors d_1 | d_2 | ... of an integer matrix (exact)."""
    a = np.asarray(a)
    if a.size == 0:
        return ()
    return invariant_factors(diagonalize(a)[0])


def rref_gf2(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reduced row echelon form over Z2 of a (k,n) 0/1 matrix: ``(rows, pivot columns)``, the
    rank being the number of pivots (rows past it are zero). Gauss–Jordan on small dense
    matrices (one row per generator); each step XORs the pivot row into every other row."""
    a = (np.asarray(a) % 2).astype(np.uint8)
    k, n = a.shape
    piv = []
    r = 0
    for c in range(n):
        if r == k:
            break
        hit = np.flatnonzero(a[r:, c]) + r
        if hit.size == 0:
            continue
        a[[r, hit[0]]] = a[[hit[0], r]]
        others = np.flatnonzero(a[:, c])
        others = others[others != r]
        a[others] ^= a[r]
        piv.append(c)
        r += 1
    return a, np.array(piv, dtype=np.int64)


def solve_gf2(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """One solution x of a x = b over Z2 (a: (r, c)), or None when there is none: the
    :func:`rref_gf2` of [a | b] has no pivot in the last column; x is b's reduced column on
    the pivot columns, 0 elsewhere."""
    a = np.asarray(a, dtype=np.uint8) % 2
    c = a.shape[1]
    aug, piv = rref_gf2(np.concatenate([a, (np.asarray(b, np.uint8) % 2).reshape(-1, 1)], 1))
    if piv.size and piv[-1] == c:
        return None
    x = np.zeros(c, dtype=np.uint8)
    x[piv] = aug[: piv.size, -1]
    return x
