"""Naming real line bundles by loops: "flip around component A".

A real line bundle is a class c ∈ H^1(M;Z2) = Hom(H_1(M), Z2) (paper §8), determined by its
holonomy around loops that generate H_1. For a link complement the meridians of the
components generate H_1 = Z^n, so a class is named by the set of components it flips around.
Given the holonomy matrix H[i, j] = ⟨γ_i, loop_j⟩ of the cocycle basis around the named
loops, the class with holonomy t_j around loop j is Σ h_i γ_i with Hᵀ h = t over Z2.
"""

from __future__ import annotations

import numpy as np

from .mesh import TetMesh


class NamingError(ValueError):
    """The named loops do not determine the requested class."""


def loop_holonomies(mesh: TetMesh, cocycles: np.ndarray, loops: list[np.ndarray]
                    ) -> np.ndarray:
    """(g, L) uint8 Z2 holonomy of each cocycle around each closed polyline loop."""
    from .topology import holonomy_along_polyline

    g = np.atleast_2d(cocycles).shape[0]
    if g == 0 or not loops:
        return np.zeros((g, len(loops)), dtype=np.uint8)
    cols = [holonomy_along_polyline(mesh, cocycles, np.asarray(p)) for p in loops]
    return np.stack(cols, axis=1).astype(np.uint8)


def solve_gf2(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """One solution x of a x = b over Z2 (a: (r, c)), or None when there is none."""
    a = np.asarray(a, dtype=np.uint8) % 2
    b = np.asarray(b, dtype=np.uint8) % 2
    r, c = a.shape
    aug = np.concatenate([a, b.reshape(-1, 1)], axis=1)
    pivots = []
    row = 0
    for col in range(c):  # tiny dense system: one column per generator
        hit = np.flatnonzero(aug[row:, col]) + row
        if hit.size == 0:
            continue
        p = hit[0]
        aug[[row, p]] = aug[[p, row]]
        others = np.flatnonzero(aug[:, col])
        others = others[others != row]
        aug[others] ^= aug[row]
        pivots.append(col)
        row += 1
        if row == r:
            break
    if np.any(aug[row:, -1]):
        return None
    x = np.zeros(c, dtype=np.uint8)
    for i, col in enumerate(pivots):
        x[col] = aug[i, -1]
    return x


def holonomy_for_flips(H: np.ndarray, flips: list[int]) -> list[int]:
    """Coefficients h (one per Z2 generator) of the class whose holonomy is -1 exactly around
    the loops ``flips`` (indices into the columns of H) and +1 around the other loops."""
    g, L = H.shape
    target = np.zeros(L, dtype=np.uint8)
    for j in flips:
        if not 0 <= j < L:
            raise NamingError(f"loop index {j} out of range (0..{L - 1})")
        target[j] = 1
    h = solve_gf2(H.T, target)
    if h is None:
        raise NamingError(
            "no real line bundle has exactly these flips: the named loops are not independent "
            "in H_1 (choose another combination)"
        )
    return [int(x) for x in h]


def class_name(H: np.ndarray, holonomy: list[int], names: list[str]) -> str:
    """'flip around A, B' for the class Σ h_i γ_i, from its holonomy around named loops."""
    h = np.asarray(holonomy, dtype=np.int64)
    if not h.any():
        return "trivial"
    if H.shape[1] == 0:
        return "class " + "".join(str(int(x)) for x in h)
    t = (h @ H.astype(np.int64)) % 2
    flipped = [names[j] if j < len(names) else f"loop {j}" for j in np.flatnonzero(t)]
    return "flip around " + ", ".join(flipped) if flipped else "flip around no named loop"


def dual_basis(cocycles: np.ndarray, H: np.ndarray) -> np.ndarray | None:
    """Cocycles γ'_j = Σ_i x_ij γ_i (mod 2) with holonomy δ_jl around loop l, when the g loops
    determine H^1(M;Z2) (H square and invertible over Z2); otherwise None."""
    g = np.atleast_2d(cocycles).shape[0]
    if H.shape != (g, g):
        return None
    rows = []
    for j in range(g):
        target = np.zeros(g, dtype=np.uint8)
        target[j] = 1
        x = solve_gf2(H.T, target)
        if x is None:
            return None
        rows.append(x)
    X = np.array(rows, dtype=np.int64)  # (g, g): row j = coefficients of γ'_j
    if round(abs(np.linalg.det(X.astype(float)))) % 2 == 0:
        return None
    return ((X @ cocycles.astype(np.int64)) % 2).astype(np.uint8)
