"""Sections of flat bundles at points, and the phase winding of a complex section along a loop.

Independent of the nodal-line extraction (:mod:`..surfaces.nodal`): a point is located in a tet, the
section is evaluated there in that tet's trivialization, ``u_τ(x) = Σ_n φ_n(λ) ψ_τn f^n`` (paper
§6–7), and two tets τ, τ' sharing a vertex σ compare values by parallel transport through the
star of σ: ``u_τ = (ψ_τσ / ψ_τ'σ) u_τ'`` (flat, and the star is a ball, so any shared vertex
gives the same factor).

The *winding with the connection* of f along a closed loop γ avoiding the zeros of f is
``W(γ) = (1/2π) Σ_k arg(u_{k+1} / T u_k)`` over dense samples, T the parallel transport from
sample k to k+1. Parallel transport once around γ multiplies by the holonomy
H(γ) = Π ψ(U_{i+1}, U_i) = exp(2πi hol(γ)) (paper §5), hol(γ) = Σ_j θ_j ⟨z_j, γ⟩ the real lift
of the character's phase; f itself comes back to its value, so e^{2πiW} H = 1:
W(γ) + hol(γ) = n(γ) ∈ Z. The integer n changes only where γ is moved across nodal curves: for a
loop bounding a disc D in M (hol = 0), W(∂D) is the signed number of nodal curves through D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...mesh.locate import locate_points
from ...mesh.tetmesh import TetMesh
from ..spectrum.elements import P2_QUADRATIC_FORMS
from ..spectrum.fem import tet_dofs

__all__ = ["Winding", "barycentric", "phase_winding", "section_values"]


def barycentric(mesh: TetMesh, tets: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,4) barycentric coordinates of points (N,3) in tets (N,) (model coordinates)."""
    c = mesh.corners[tets]
    J = np.swapaxes(c[:, 1:] - c[:, :1], -1, -2)
    lam = np.linalg.solve(J, (points - c[:, 0])[..., None])[..., 0]
    return np.concatenate([1 - lam.sum(-1, keepdims=True), lam], axis=-1)


def section_values(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None, order: int,
                   points: np.ndarray, tets: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(tets, u)``: the tet of each point (-1 outside M) and the section's value there in
    that tet's trivialization (NaN outside)."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    t = locate_points(mesh, pts) if tets is None else np.asarray(tets, dtype=np.int64)
    nodes, _ = tet_dofs(mesh, order)
    u = np.full(len(pts), np.nan, dtype=np.complex128)
    ok = t >= 0
    lam = barycentric(mesh, t[ok], pts[ok])
    if order == 1:
        phi = lam
    else:
        phi = np.einsum("nab,pa,pb->pn", P2_QUADRATIC_FORMS, lam, lam)
    loc = np.asarray(values)[nodes[t[ok]]].astype(np.complex128)
    if psi is not None:
        loc = loc * np.asarray(psi)[t[ok]]
    u[ok] = (phi * loc).sum(1)
    return t, u


def chart_factor(mesh: TetMesh, psi: np.ndarray | None, t_to: np.ndarray, t_from: np.ndarray
                 ) -> np.ndarray:
    """r with u_{t_to} = r · u_{t_from} (transport through a shared vertex's star); NaN where
    the tets share no vertex."""
    same = mesh.tets[t_to][:, :, None] == mesh.tets[t_from][:, None, :]  # (N,4,4)
    hit = same.any(axis=(1, 2))
    r = np.full(len(t_to), np.nan, dtype=np.complex128)
    if psi is None:
        r[hit] = 1.0
        return r
    flat = same.reshape(len(t_to), 16).argmax(1)
    i, j = flat // 4, flat % 4
    pv = np.asarray(psi)[:, :4]
    r[hit] = (pv[t_to, i] / pv[t_from, j])[hit]
    return r


@dataclass(frozen=True)
class Winding:
    """The phase winding of a section along a loop (turns), with what bounds its reliability."""

    turns: float  #: W(γ) = (1/2π) Σ arg(u_{k+1} / T u_k), T the parallel transport
    samples: int  #: points used after refinement
    max_step: float  #: largest |arg step| (radians); far below π for a trustworthy count
    min_modulus: float  #: smallest |f| met, relative to the largest on the loop


def phase_winding(mesh: TetMesh, values: np.ndarray, psi: np.ndarray | None, order: int,
                  polyline: np.ndarray, closed: bool = True, spacing: float | None = None,
                  max_step: float = 0.3) -> Winding:
    """Winding with the connection of the complex section ``values`` along a polyline (closed
    by a segment; ``closed=False``: its two ends are glued, as the axis loops of a torus).

    Samples at ``spacing`` (default 0.25 × the mean edge length) are refined by bisection until
    consecutive samples lie in tets sharing a vertex and their phases differ by less than
    ``max_step`` radians. Raises ValueError when the polyline leaves the mesh or meets a zero.
    """
    P = np.asarray(polyline, dtype=np.float64)
    if closed:
        P = np.vstack([P, P[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    L = float(arc[-1])
    if L <= 0:
        raise ValueError("polyline has zero length")
    h = spacing or 0.25 * float(np.mean(mesh.euclidean_volumes) * 6) ** (1 / 3)
    s = np.linspace(0.0, L, max(int(np.ceil(L / h)), 16) + 1)

    def at(sv: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(sv, arc, P[:, d]) for d in range(3)], axis=1)

    t, u = section_values(mesh, values, psi, order, at(s))
    for _ in range(40):
        if np.any(t < 0):
            raise ValueError(f"the polyline leaves the mesh near {at(s[t < 0][:1])[0].tolist()}")
        r = chart_factor(mesh, psi, t[:-1], t[1:])  # u_{k+1} seen in the chart of sample k
        step = np.angle(r * u[1:] * np.conj(u[:-1]))
        bad = ~np.isfinite(r) | (np.abs(step) > max_step) | ~np.isfinite(step)
        if not bad.any():
            break
        if np.min(np.diff(s)[bad]) < 1e-12 * L:
            raise ValueError("the polyline passes through a zero of the section")
        mid = 0.5 * (s[:-1] + s[1:])[bad]
        tm, um = section_values(mesh, values, psi, order, at(mid))
        s = np.concatenate([s, mid])
        o = np.argsort(s, kind="stable")
        s, t, u = s[o], np.concatenate([t, tm])[o], np.concatenate([u, um])[o]
    else:
        raise ValueError("the phase along the polyline did not resolve (a zero nearby?)")
    total = float(step.sum())
    if not closed:  # the ends are one point of M through the gluing: compare their charts
        r_end = chart_factor(mesh, psi, t[-1:], t[:1])[0]
        if not np.isfinite(r_end):
            raise ValueError("the ends of the polyline are not in neighbouring tets")
        total += float(np.angle(r_end * u[0] * np.conj(u[-1])))
    mod = np.abs(u)
    return Winding(turns=total / (2 * np.pi), samples=int(len(s)),
                   max_step=float(np.abs(step).max()),
                   min_modulus=float(mod.min() / max(mod.max(), 1e-300)))
