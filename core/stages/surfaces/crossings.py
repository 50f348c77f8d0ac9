"""Near-singular zero sets resolved one way along each near-crossing (stage 5, issue 11).

Where the zero set Σ = {f = 0} of a real section nearly meets itself, f ≈ a·x·y + r in
coordinates (x, y) normal to a curve γ: two sheets cross (the nodal set of a class A+B is
close to Σ_A ∪ Σ_B, ``study.product_correlation`` ≈ 0.999), or one sheet folds back onto
itself. Which quadrants join is decided by the sign of the small remainder r on γ, and every
change of that sign along γ adds a saddle to Σ (χ drops by one). Where r is below the
discretization error, its sign falls differently on every mesh, so the raw χ of such a class
wanders under refinement (the resolution study's rows "raw").

The resolution keeps the zero set of f everywhere but in the near-singular cells and decides
each near-crossing once:

1. near-singular cells: the crossed cells (P1 tets, P2 sub-tets; ``zeroset.crossed_cells``)
   where |∇f| of the linear interpolant of the local values ψ·f is below ``rho`` × its median
   over all crossed cells (a scale-free test: near γ, |∇f| ≈ |a|·dist(γ), so the region has the
   same size in model units on every mesh), and the crossed cells next to them; for a class
   near a product of the generators' eigenfunctions (:func:`product_fit`), also every cell
   of the tets around the factors' double curves Σ_i ∩ Σ_j, crossed or not, so that one
   double curve makes one region;
2. regions: the components of those cells' nodes joined by cell edges, each with a flat unit
   section σ of the bundle over it (±1 per node with σ_b = ψ_τa ψ_τb σ_a along every edge),
   found as components of the orientation double cover. A region over which the bundle has
   holonomy −1 has no such σ (every section vanishes on it): it is left as it is, and counted;
3. each region's nodes are shifted by s·σ·μ, so that in the region the zero set is the
   level set σ·f = −s·μ, a parallel surface, and outside it the zero set of f. s = ±1 and μ
   (over quantiles of |f| at the nodes on the other side, ``MU_QUANTILES``) are those that
   raise χ most, with the least such μ (χ is counted on the cells, :func:`zero_set_euler`:
   each saddle removed raises it by one); on a tie of the two sides the one whose surface is
   orientable, then the one of the smaller μ, then the side of the mass-weighted mean
   Σ m_v σ_v f_v (the mean of r along γ: a·x·y averages out over the quadrants). For a
   near-product the fitted product c·Π f_i replaces f at the region's nodes before the shift
   (:func:`product_section`), so the resolved sheets follow the generators' surfaces up to
   the neck. A region where neither side raises χ is left as it is: a low-gradient patch of
   a regular sheet is no near-crossing, and moving it could only add handles. A region of
   the gradient test must raise χ by ``MIN_GAIN`` = 2 at least: a single saddle near the
   zero level is the eigenfunction's own (the elongated trefoil's genus-1 Seifert surface,
   paper Fig. 4, is one saddle away from a band), while a near-crossing curve shows several;
   on a product's double curve one is enough.

The result is another section of the same bundle, so its zero set is a watertight surface
dual to the same class, equal to Σ outside the near-singular cells. The gradient is measured
in model coordinates (a Riemannian metric rescales the median too; the test is relative).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ...mesh.tetmesh import LOCAL_EDGES, TetMesh
from ..spectrum.elements import node_positions, p2_cells
from ..spectrum.fem import tet_dofs
from .curvature import taubin_smooth
from .zeroset import ZeroSurface, crossed_cells, real_psi, real_values, zero_surface

__all__ = ["PRODUCT_CORR", "RHO", "Resolution", "near_singular_tets", "product_fit",
           "product_section", "resolve_crossings", "resolve_section", "smooth_resolved",
           "zero_set_euler"]

#: near-singular cells: |∇f| below RHO × its median over the crossed cells. Chosen on the
#: resolution study: 0.3 makes every link class's χ the same from coarse to fine; 0.1 and 0.2
#: leave Whitehead B's fold partly raw (χ −3 … −1).
RHO = 0.3
#: a class flipping several generators is treated as near-product (its factors' double curves
#: seed the near-singular cells) when corr(f, Π f_i) is at least this (the link presets'
#: several-flip classes: 0.998-0.9999)
PRODUCT_CORR = 0.99
#: rings of crossed cells added around the near-singular ones (a region then holds the whole
#: neighbourhood of its near-crossing, not scattered cells each resolved on its own)
GROW = 1
#: the gradient test's regions are resolved when that removes at least this many saddles
MIN_GAIN = 2
#: the shifts tried per region and side: these quantiles of |f| at its nodes on the other side
MU_QUANTILES = (0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
#: the margin (× max|f|) by which the shifted nodes clear zero
MOVED = 1e-6
#: Taubin steps that smooth the display surface over the resolved regions
#: (:func:`smooth_resolved`), and the rings of tets around them that it takes in
SMOOTH_ITERATIONS = 20
SMOOTH_RINGS = 1


@dataclass(frozen=True)
class Resolution:
    """The resolved section and what was done to reach it."""

    values: np.ndarray  #: resolved global coefficients (a copy; f itself when nothing moved)
    cells: int  #: near-singular cells
    regions: int  #: their regions (components with a flat unit section)
    resolved: int  #: regions put on one side (that raised χ)
    kept: int  #: regions whose resolution would not have raised χ, left as they are
    frustrated: int  #: regions with holonomy −1, left as they are
    moved_nodes: int  #: nodes that changed side (a resolved region is shifted as a whole)
    #: the nodes of the resolved regions (global DOF ids; :func:`smooth_resolved`)
    region_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def report(self) -> dict:
        """JSON-ready counts (``crossings`` in the surface's JSON)."""
        return {"near_singular_cells": self.cells, "regions": self.regions,
                "regions_resolved": self.resolved, "regions_kept": self.kept,
                "regions_frustrated": self.frustrated,
                "moved_nodes": self.moved_nodes}


def product_fit(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None,
                factors: list[tuple[np.ndarray, np.ndarray | None]]) -> tuple[float, np.ndarray]:
    """How close f is to the product of the sections ``factors`` ((values, psi) of the
    generators' eigenfunctions; their product is a section of the same bundle, ψ_h = Π ψ_i):
    (|corr(f, Π f_i)|, volume-weighted over the tets' vertex values in each tet's
    trivialization; the tets where two or more factors change sign, (m,) bool: the cells
    around the double curves Σ_i ∩ Σ_j). P2 vectors are read at their vertex DOFs."""
    T = np.asarray(mesh.tets, np.int64)
    n = mesh.n_vertices

    def local(vec: np.ndarray, ps: np.ndarray | None) -> np.ndarray:
        v = np.real(np.asarray(vec))[:n][T]
        return v if ps is None else v * np.sign(np.real(np.asarray(ps))[:, :4])

    fl = [local(v, p) for v, p in factors]
    prod = np.prod(fl, axis=0)
    f = local(values, psi)
    w = np.asarray(mesh.euclidean_volumes)[:, None]
    den = np.sqrt((w * prod**2).sum() * (w * f**2).sum())
    corr = float(abs((w * prod * f).sum()) / den) if den > 0 else 0.0
    crossing = sum(((x > 0).any(1) & (x < 0).any(1)).astype(np.int8) for x in fl)
    return corr, np.asarray(crossing >= 2)


def product_section(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None,
                    factors: list[tuple[np.ndarray, np.ndarray | None]], order: int = 1
                    ) -> np.ndarray:
    """c·Π f_i as global coefficients in the gauge of ``psi`` (P1 or P2: every DOF), c the
    least-squares fit to f with lumped (volume/nodes) weights. In each tet the local values
    multiply, ψ_h Π_i ψ_i f_i, and ψ_h = Π ψ_i up to a gauge, which the scatter through any
    tet of a node undoes consistently (the same in every tet: the cocycle condition)."""
    nodes_all, ndof = tet_dofs(mesh, order)
    f = real_values(values, ndof, order)
    loc = np.ones(nodes_all.shape)
    for fv, fp in factors:
        fi = real_values(fv, ndof, order)[nodes_all]
        loc *= fi if fp is None else np.sign(np.real(np.asarray(fp))) * fi
    if psi is not None:
        loc *= np.sign(np.real(np.asarray(psi)))
    g = np.zeros(ndof)
    g[nodes_all] = loc
    w = np.bincount(nodes_all.ravel(), minlength=ndof,
                    weights=np.repeat(np.asarray(mesh.euclidean_volumes) / nodes_all.shape[1],
                                      nodes_all.shape[1]))
    den = float((w * g * g).sum())
    return g * (float((w * g * f).sum()) / den if den > 0 else 0.0)


def _low_gradient(nodes: np.ndarray, v: np.ndarray, X: np.ndarray, ndof: int, rho: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(K,) bool: the crossed cells (``nodes``, local values ``v``, corners ``X``) where |∇f|
    is below ``rho`` × its median over them, and the ``GROW`` rings of crossed cells around
    them; (K,) their volumes."""
    if not len(nodes):
        return np.zeros(0, bool), np.zeros(0)
    E = X[:, 1:] - X[:, :1]
    grad = np.linalg.solve(E, (v[:, 1:] - v[:, :1])[..., None])[..., 0]
    gn = np.linalg.norm(grad, axis=1)
    low = gn < rho * np.median(gn)
    for _ in range(GROW * bool(low.any())):  # and the crossed cells next to them
        mark = np.zeros(ndof, bool)
        mark[nodes[low]] = True
        low = mark[nodes].any(1)
    return low, np.abs(np.linalg.det(E)) / 6.0


def near_singular_tets(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None = None,
                       order: int = 1, rho: float = RHO) -> np.ndarray:
    """(m,) bool: the tets holding near-singular cells of the zero set of ``values`` (module
    doc, step 1): for a product, its factors' own near-crossings seed it."""
    nodes_all, ndof = tet_dofs(mesh, order)
    f = real_values(values, ndof, order)
    ps = real_psi(psi, mesh.n_tets, nodes_all.shape[1])
    nodes, v, _, X, parent = crossed_cells(mesh, nodes_all, f, ps, order)
    low, _ = _low_gradient(nodes, v, X, ndof, rho)
    out = np.zeros(mesh.n_tets, bool)
    out[parent[low]] = True
    return out


def _all_cells(mesh: TetMesh, nodes_all: np.ndarray, ps: np.ndarray | None, tets: np.ndarray,
               order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(nodes (K,4), ψ (K,4), volumes (K,)) of every cell of ``tets`` (P2: 8 sub-tets each)."""
    nodes = nodes_all[tets]
    sig = np.ones(nodes.shape) if ps is None else ps[tets]
    X = node_positions(mesh.corners[tets], order)
    if order == 2:
        X, nodes, sig, _ = p2_cells(X, nodes, sig)
    return nodes, sig, np.abs(np.linalg.det(X[:, 1:] - X[:, :1])) / 6.0


def resolve_crossings(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None = None,
                      order: int = 1, rho: float = RHO, seeds: np.ndarray | None = None,
                      model: np.ndarray | None = None) -> Resolution:
    """The section ``values`` (global coefficients, P1 or P2 as in ``zeroset.zero_surface``)
    with every near-crossing of its zero set decided one way (module doc, steps 1-3).
    ``seeds``: (m,) bool, for a product (:func:`product_fit`): the tets around its factors'
    double curves and their own near-crossings (:func:`near_singular_tets` of each factor);
    then all cells of these tets, crossed or not, are the near-singular cells, in place of
    the gradient test. The zero set of f leaves the double curves' tube where |r| is large,
    so its crossed cells alone would split one double curve into pieces, each decided on its
    own; and the gradient test would take in wide regions of a product (|∇f| = |f_B ∇f_A| on
    Σ_A is small all along Σ_B, and to second order around a triple point), from all of which
    the resolved surface would retreat. ``model``: global coefficients that replace f at a
    region's nodes before the shift (the fitted product c·Π f_i, :func:`product_section`:
    its zero set in the tube is the generators' surfaces themselves, so the resolved sheets
    follow them up to the neck instead of parting along the whole tube)."""
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, not {order}")
    if not rho > 0:
        raise ValueError(f"rho must be positive, not {rho}")
    nodes_all, ndof = tet_dofs(mesh, order)
    f = real_values(values, ndof, order)
    ps = real_psi(psi, mesh.n_tets, nodes_all.shape[1])
    f_sign = np.where(f == 0.0, np.finfo(np.float64).tiny, f)
    parts = []  # (cell nodes (K,4), their ψ (K,4), volumes (K,))
    if seeds is None:
        nodes, v, s, X, _ = crossed_cells(mesh, nodes_all, f, ps, order)
        low, vol = _low_gradient(nodes, v, X, ndof, rho)
        parts.append((nodes[low], np.sign(s[low] * f_sign[nodes[low]]), vol[low]))
    elif np.any(seeds):
        parts.append(_all_cells(mesh, nodes_all, ps, np.flatnonzero(seeds), order))
    parts = [p for p in parts if len(p[0])]
    if not parts:
        return Resolution(f, 0, 0, 0, 0, 0, 0)
    cells = np.concatenate([p[0] for p in parts])
    sig = np.concatenate([p[1] for p in parts])
    vol = np.concatenate([p[2] for p in parts])

    # flat unit sections: components of the double cover (node a+ = a, a- = a + ndof)
    a, b = cells[:, LOCAL_EDGES[:, 0]].ravel(), cells[:, LOCAL_EDGES[:, 1]].ravel()
    same = (sig[:, LOCAL_EDGES[:, 0]] * sig[:, LOCAL_EDGES[:, 1]]).ravel() > 0
    rows = np.concatenate([a, a + ndof])
    cols = np.concatenate([np.where(same, b, b + ndof), np.where(same, b + ndof, b)])
    graph = sp.coo_matrix((np.ones(len(rows), np.int8), (rows, cols)),
                          shape=(2 * ndof, 2 * ndof)).tocsr()
    _, lab = connected_components(graph, directed=False)
    tube = np.unique(cells)
    up, down = lab[tube], lab[tube + ndof]
    key = np.minimum(up, down)
    sigma = np.where(up == key, 1.0, -1.0)
    frustrated = up == down
    regions, inv = np.unique(key, return_inverse=True)
    mass = np.bincount(cells.ravel(), weights=np.repeat(vol / 4.0, 4), minlength=ndof)[tube]
    mean = np.bincount(inv, weights=mass * sigma * f[tube], minlength=len(regions))
    prefer = np.where(mean < 0, -1.0, 1.0)  # per region: the side of the mean
    current = np.sign(f_sign[tube])
    # each region takes the side that raises χ most (removes the most saddles); on a tie the
    # one that leaves the surface orientable, then the side of the mean. A region is changed
    # only when that raises χ: a low-gradient patch of a regular sheet is no near-crossing,
    # and moving its nodes could only add handles
    out, chi = f, _euler(mesh, nodes_all, f, ps, order)
    # a region of the gradient test must remove two saddles or more: a near-crossing curve
    # shows several along it (r changes sign again and again), while a single saddle near
    # the zero level is the eigenfunction's own and stays (the elongated trefoil's genus-1
    # Seifert surface, paper Fig. 4, is one saddle away from a band); a product's double
    # curve is known to be one, so there one saddle is enough
    min_gain = 1 if seeds is not None else MIN_GAIN
    magnitude = MOVED * float(np.abs(f).max())
    resolved = moved = 0
    done = []  # the nodes of the regions resolved
    for j in np.unique(inv[~frustrated]):  # a loop over the few regions
        here = inv == j
        mark = np.zeros(ndof, bool)
        mark[tube[here]] = True
        near = np.flatnonzero(mark[nodes_all].any(1))  # the tets a shift here can change
        base = _euler(mesh, nodes_all, out, ps, order, near)
        ref = out if model is None else model
        now = current if model is None else np.where(ref[tube] < 0, -1.0, 1.0)
        best = None
        for side in (prefer[j], -prefer[j]):
            sel = here & (now != side * sigma)
            if not sel.any():
                continue
            # the region's nodes shifted by s·σ·μ: there the zero set is the level set
            # σ·f = −s·μ, a parallel surface. χ changes only where a node changes side, so μ
            # runs over quantiles of the other side's |f| and the least μ of the highest χ is
            # kept: the saddles are passed, the surface moves no more than that needs (all
            # nodes on the side would push the surface out of the whole region)
            wrong = np.sort(-side * sigma[sel] * ref[tube[sel]])
            c, trial, n_moved, shift = chi, None, 0, 0.0
            for q in MU_QUANTILES:
                mu = float(wrong[min(int(q * len(wrong)), len(wrong) - 1)]) + magnitude
                t = out.copy()
                t[tube[here]] = ref[tube[here]] + side * sigma[here] * mu
                cq = chi + _euler(mesh, nodes_all, t, ps, order, near) - base
                if cq > c:
                    c, trial, n_moved, shift = cq, t, int((wrong < mu).sum()), mu
            if c < chi + min_gain:
                continue
            cand = [c, trial, n_moved, None, shift]
            if best is None or c > best[0]:
                best = cand
            elif c == best[0]:  # the same χ both ways: the orientable one, then the least μ
                if best[3] is None:
                    best[3] = _orientable(mesh, best[1], ps, order)
                cand[3] = _orientable(mesh, trial, ps, order)
                if (cand[3], -shift) > (best[3], -best[4]):
                    best = cand
        if best is None:
            continue
        chi, out = best[0], best[1]
        resolved, moved = resolved + 1, moved + best[2]
        done.append(tube[here])
    n_frustrated = int(np.unique(inv[frustrated]).size)
    kept = int(len(regions)) - n_frustrated - resolved
    return Resolution(out, int(len(cells)), int(len(regions)), resolved, kept, n_frustrated,
                      moved, np.concatenate(done) if done else np.zeros(0, np.int64))


def smooth_resolved(surf: ZeroSurface, region_nodes: np.ndarray,
                    iterations: int = SMOOTH_ITERATIONS) -> int:
    """Smooth the display surface of ``surf`` where its resolved regions are, in place; the
    number of vertices moved. In a near-singular region |∇f| is small, so the zero set's
    position there is the interpolation error's: the fold or neck a resolution leaves has a
    sawtooth rim one tet wide (the sheets' linear pieces in tets whose values barely clear
    zero). Taubin λ|μ steps (:func:`.curvature.taubin_smooth`) move the display vertices of the
    triangles cut from the tets around those nodes (and one ring more), a vertex only when all
    its triangles are there, so the rest of the surface and the region's rim stay exactly
    where they were (boundary vertices of the display surface never move: they stay on ∂M).
    Only positions change: the welded surface, its topology, ``welded_area`` and seam are those
    of the zero set; the reported ``area`` (:meth:`.zeroset.ZeroSurface.topology`) is the
    smoothed surface's, as it is written."""
    mesh = surf.mesh
    region_nodes = np.asarray(region_nodes, np.int64)
    if mesh is None or not region_nodes.size or not len(surf.triangles) or iterations <= 0:
        return 0
    nodes_all, ndof = tet_dofs(mesh, surf.order)
    mark = np.zeros(ndof, bool)
    mark[region_nodes] = True
    for _ in range(SMOOTH_RINGS):
        mark[nodes_all[mark[nodes_all].any(1)]] = True
    near = mark[nodes_all].any(1)
    idx = (np.arange(len(surf.triangles)) if surf.display_index is None
           else np.asarray(surf.display_index))
    inside = near[np.asarray(surf.triangle_tets)[idx]]
    F = np.asarray(surf.triangles, np.int64)
    nv = len(surf.vertices)
    outside = np.bincount(F[~inside].ravel(), minlength=nv) > 0
    used = np.bincount(F.ravel(), minlength=nv) > 0
    free = used & ~outside
    if not free.any():
        return 0
    V = taubin_smooth(surf.vertices, F, iterations, fixed=~free)
    moved = int((np.abs(V - surf.vertices).max(1) > 0).sum())
    surf.vertices = V
    return moved


def _orientable(mesh: TetMesh, values: np.ndarray, ps: np.ndarray | None, order: int) -> bool:
    return bool(zero_surface(mesh, values, ps, order).topology()["orientable"])


def resolve_section(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None, order: int,
                    factors: Callable[[], list[tuple[np.ndarray, np.ndarray | None]]]
                    | None = None) -> tuple[Resolution, dict]:
    """:func:`resolve_crossings` of the section, and the JSON report (``mode``, the counts,
    ``product_corr``). When the zero set has near-singular cells and ``factors`` is given (a
    call that returns the (values, ψ) of sections whose product is a section of the same
    bundle: the generators' eigenfunctions of a several-flip class; called only then), the
    product is fitted, and when corr ≥ :data:`PRODUCT_CORR` the resolution is redone seeded
    by the factors' double curves and their own near-singular tets, with the fitted product
    in place of f at the regions' nodes."""
    res = resolve_crossings(mesh, values, psi, order)
    corr = None
    if res.cells and factors is not None:
        parts = factors()
        corr, double = product_fit(mesh, values, psi, parts)
        if corr >= PRODUCT_CORR:
            seeds = double.copy()
            for fv, fp in parts:
                seeds |= near_singular_tets(mesh, fv, fp, order)
            res = resolve_crossings(mesh, values, psi, order, seeds=seeds,
                                    model=product_section(mesh, values, psi, parts, order))
    return res, {"mode": "resolve", **res.report(), "product_corr": corr}


def zero_set_euler(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None = None,
                   order: int = 1) -> int:
    """χ of the zero set of a real section, counted on the cells without building the
    surface: marching tetrahedra puts one vertex on each crossed cell edge, one segment on
    each crossed cell face and, in each crossed cell, a triangle or a quad split into two
    (F − E_inside = 1 either way), so χ = #edges − #faces + #cells crossed. ``values`` and
    ``psi`` as for ``zeroset.zero_surface``."""
    nodes_all, ndof = tet_dofs(mesh, order)
    return _euler(mesh, nodes_all, real_values(values, ndof, order),
                  real_psi(psi, mesh.n_tets, nodes_all.shape[1]), order)


def _euler(mesh: TetMesh, nodes_all: np.ndarray, f: np.ndarray, ps: np.ndarray | None,
           order: int, tets: np.ndarray | None = None) -> int:
    """χ counted on the crossed cells of ``tets`` (default all). Over the tets that hold
    every node where two sections differ, the difference of the two counts is the
    difference of the two χ (the other entities' crossings are the same)."""
    ndof = int(f.shape[0])
    nodes, _, s, _, _ = crossed_cells(mesh, nodes_all, f, ps, order, tets)
    if not len(nodes):
        return 0
    pos = s > 0
    a, b = LOCAL_EDGES[:, 0], LOCAL_EDGES[:, 1]
    x = pos[:, a] != pos[:, b]
    lo, hi = np.minimum(nodes[:, a], nodes[:, b]), np.maximum(nodes[:, a], nodes[:, b])
    edges = np.unique(lo[x] * np.int64(ndof) + hi[x]).size
    faces = np.sort(nodes[:, _FACES], axis=2)  # (K,4,3)
    fpos = pos[:, _FACES]
    fx = fpos.any(2) & ~fpos.all(2)
    crossed = np.unique(faces[fx], axis=0).shape[0]
    return int(edges - crossed + len(nodes))


#: the local faces of a tet, each opposite one vertex
_FACES = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
