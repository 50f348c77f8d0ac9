"""Naming real line bundles by loops: "flip around component A".

A real line bundle is a class c ∈ H^1(M;Z2) = Hom(H_1(M), Z2) (paper §8), determined by its
holonomy around loops that generate H_1. For a link complement the meridians of the
components generate H_1 = Z^n, so a class is named by the set of components it flips around.
Given the holonomy matrix H[i, j] = ⟨γ_i, loop_j⟩ of the cocycle basis around the named
loops, the class with holonomy t_j around loop j is Σ h_i γ_i with Hᵀ h = t over Z2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...mesh.tetmesh import TetMesh
from .reduction import solve_gf2


class NamingError(InputError):
    """The named loops do not determine the requested class (``field``: holonomy or flip)."""


def as_loop(loop) -> tuple[np.ndarray, bool]:
    """``(polyline (k,3), closed)`` of a named loop. A loop is a closed polyline (an array), or
    a pair ``(polyline, closed)``: ``closed=False`` for a polyline across a fundamental domain
    whose two ends are glued (an axis loop of the 3-torus), closed up through the gluing by
    :func:`.loops.holonomy_along_polyline`."""
    if isinstance(loop, tuple) and len(loop) == 2 and isinstance(loop[1], bool | np.bool_):
        return np.asarray(loop[0], dtype=np.float64), bool(loop[1])
    return np.asarray(loop, dtype=np.float64), True


def loop_holonomies(mesh: TetMesh, cocycles: np.ndarray, loops: list[np.ndarray]
                    ) -> np.ndarray:
    """(g, L) uint8 Z2 holonomy of each cocycle around each loop (closed polylines, or
    ``(polyline, closed)`` pairs, :func:`as_loop`)."""
    from .loops import holonomy_along_polyline

    g = np.atleast_2d(cocycles).shape[0]
    if g == 0 or not loops:
        return np.zeros((g, len(loops)), dtype=np.uint8)
    cols = [holonomy_along_polyline(mesh, cocycles, p, closed=c)
            for p, c in map(as_loop, loops)]
    return np.stack(cols, axis=1).astype(np.uint8)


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


def integer_loop_holonomies(mesh: TetMesh, cocycles: np.ndarray, loops: list[np.ndarray]
                            ) -> np.ndarray:
    """(r, L) int64 signed periods ⟨c_i, loop_j⟩ of integer cocycles around loops (closed
    polylines or ``(polyline, closed)`` pairs, :func:`as_loop`)."""
    from .loops import holonomy_along_polyline

    r = np.atleast_2d(cocycles).shape[0]
    if r == 0 or not loops:
        return np.zeros((r, len(loops)), dtype=np.int64)
    cols = [holonomy_along_polyline(mesh, cocycles, p, integer=True, closed=c)
            for p, c in map(as_loop, loops)]
    return np.stack(cols, axis=1).astype(np.int64)


def integer_inverse(a: np.ndarray) -> np.ndarray | None:
    """Exact inverse over Z of a small square integer matrix (Gauss-Jordan in rationals);
    None unless det = ±1 (unimodular)."""
    from fractions import Fraction

    a = np.asarray(a, dtype=np.int64)
    n = a.shape[0]
    if a.ndim != 2 or a.shape != (n, n):
        return None
    m = [[Fraction(int(x)) for x in row] + [Fraction(int(i == j)) for j in range(n)]
         for i, row in enumerate(a)]
    for col in range(n):  # tiny: one row per generator
        piv = next((r for r in range(col, n) if m[r][col] != 0), None)
        if piv is None:
            return None
        m[col], m[piv] = m[piv], m[col]
        p = m[col][col]
        m[col] = [x / p for x in m[col]]
        for r in range(n):
            if r != col and m[r][col] != 0:
                f = m[r][col]
                m[r] = [x - f * y for x, y in zip(m[r], m[col], strict=True)]
    inv = [row[n:] for row in m]
    if any(x.denominator != 1 for row in inv for x in row):
        return None
    return np.array([[int(x) for x in row] for row in inv], dtype=np.int64).reshape(n, n)


def integer_dual_basis(cocycles: np.ndarray, H: np.ndarray) -> np.ndarray | None:
    """Integer cocycles c'_j = Σ_i X_ji c_i with period ⟨c'_j, loop_l⟩ = δ_jl around the named
    loops, from the integer holonomy matrix H[i, l] = ⟨c_i, loop_l⟩ (X = H⁻¹ over Z). The
    integer analogue of :func:`dual_basis`: for meridians of a link complement H is unimodular
    (the meridians are a basis of H_1 = Zⁿ). None when H is not square or not invertible over Z.
    """
    c = np.atleast_2d(np.asarray(cocycles, dtype=np.int64))
    H = np.asarray(H, dtype=np.int64)
    if H.shape != (c.shape[0], c.shape[0]):
        return None
    X = integer_inverse(H)
    if X is None:
        return None
    return X @ c


# ---------------------------------------------------------------------- the class language
def loop_periods(mesh: TetMesh, cochains: np.ndarray, loops: list, integer: bool = False
                 ) -> np.ndarray:
    """(g, L) periods of cochains around loops of either kind: a dual loop of tet ids (an
    int array, the topology's own loops) or a polyline / ``(polyline, closed)`` pair."""
    from .loops import loop_holonomy

    g = np.atleast_2d(cochains).shape[0]
    if g == 0 or not loops:
        return np.zeros((g, len(loops)), dtype=np.int64 if integer else np.uint8)
    cols = []
    for lp in loops:
        if isinstance(lp, np.ndarray) and lp.ndim == 1 and np.issubdtype(lp.dtype, np.integer):
            cols.append(loop_holonomy(mesh, cochains, lp, integer=integer))
        elif integer:
            cols.append(integer_loop_holonomies(mesh, cochains, [lp])[:, 0])
        else:
            cols.append(loop_holonomies(mesh, cochains, [lp])[:, 0])
    return np.stack(cols, axis=1).astype(np.int64 if integer else np.uint8)


def describe_dual_loop(mesh: TetMesh, loop: np.ndarray) -> str:
    """Where a person finds a dual loop of tets: centroid and length of its polyline."""
    from .loops import loop_polyline

    p = loop_polyline(mesh, loop)
    length = float(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1).sum())
    c = ", ".join(f"{x:.3g}" for x in p.mean(0))
    return f"a loop of {len(loop)} tets through ({c}), length {length:.3g}"


@dataclass(frozen=True, eq=False)
class ClassBasis:
    """The one basis of H^1(M;Z2) that every command, Python and the panel speak in.

    A real line bundle is a class h = Σ h_i γ_i (h ∈ Z2^g, γ_i = ``cocycles[i]``, paper §8).
    Where the domain names loops (meridians of link components, axis loops of the 3-torus,
    cores of solid handles) and they determine H^1(M;Z2), γ_i is the class that flips around
    loop i only (the dual basis) and is named "flip around <loop name>". Without named loops the
    basis is the topology's own, dual to its own dual loops ("loop 1", ... with a description of
    where each runs). ``holonomy[i, j]`` is the Z2 holonomy of γ_i around loop j. Immutable.
    """

    cocycles: np.ndarray  #: (g, nt) uint8
    names: tuple[str, ...]  #: per generator: "flip around A"
    loop_names: tuple[str, ...]  #: per loop: "A", "x", "loop 1"
    loops: tuple  #: per loop: polyline, (polyline, closed) or dual loop of tet ids
    holonomy: np.ndarray  #: (g, L) uint8
    dual: bool  #: holonomy is the identity: generator i flips around loop i only
    loop_descriptions: tuple[str, ...] = ()  #: where each loop runs (own loops only)

    @property
    def n(self) -> int:
        return int(self.cocycles.shape[0])

    def vector(self, holonomy: list[int] | None = None, flip: list[str] | None = None
               ) -> tuple[int, ...]:
        """The class as a 0/1 vector from ``holonomy`` (one entry per generator) or ``flip``
        (loop names such as "A", or generator names such as "flip around A"); neither: the
        class that flips around every generator. Raises :class:`NamingError`."""
        if holonomy is not None and flip is not None:
            raise NamingError("choose the class either by $holonomy or by $flip, not both",
                              field="flip", value=list(flip))
        if flip is not None:
            return self._from_flips(flip)
        if holonomy is None:
            return (1,) * self.n
        h = [int(x) for x in holonomy]
        if len(h) != self.n:
            if self.n == 0:
                raise NamingError("this manifold has H^1(M;Z2) = 0: there is no nontrivial "
                                  "real line bundle (only the trivial one: give no class)",
                                  field="holonomy", value=h, limit=0)
            raise NamingError(f"the class needs {self.n} holonomy entries (one per generator: "
                              f"{', '.join(self.names)}), got {len(h)}",
                              field="holonomy", value=h, limit=self.n)
        if any(x not in (0, 1) for x in h):
            raise NamingError("holonomy entries must be 0 (no flip) or 1 (sign flip)",
                              field="holonomy", value=h, allowed=[0, 1])
        return tuple(h)

    def _from_flips(self, flip: list[str]) -> tuple[int, ...]:
        """h = Σ e_i over the generators named (non-dual basis) + the class flipping around
        exactly the loops named (over Z2); every name in ``flip`` counts."""
        if self.n == 0:
            raise NamingError("this manifold has H^1(M;Z2) = 0: there is nothing to flip",
                              field="flip", value=list(flip))
        loops, gens = [], []
        for raw in flip:
            word = str(raw).strip()
            key = word[len("flip around "):] if word.startswith("flip around ") else word
            if key in self.loop_names:
                loops.append(self.loop_names.index(key))
            elif word in self.names:  # a generator named by its loops
                (loops if self.dual else gens).append(self.names.index(word))
            else:
                known = ", ".join(self.loop_names) or "none"
                raise NamingError(f"unknown loop {word!r} in $flip; the loops are: {known}",
                                  field="flip", value=word, allowed=list(self.loop_names))
        h = np.zeros(self.n, dtype=np.uint8)
        h[sorted(set(gens))] = 1
        if loops or not gens:
            if self.holonomy.shape[1] == 0:
                raise NamingError("the named loops leave the mesh: choose the class by "
                                  "$holonomy", field="flip", value=list(flip))
            h ^= np.asarray(holonomy_for_flips(self.holonomy, sorted(set(loops))), np.uint8)
        return tuple(int(x) for x in h)

    def name_of(self, h: tuple[int, ...] | list[int]) -> str:
        """'flip around A, B' (or 'trivial') for the class h."""
        if not any(h):
            return "trivial"
        if self.holonomy.shape[1] == 0:
            return " + ".join(n for n, x in zip(self.names, h, strict=True) if x)
        return class_name(self.holonomy, list(h), list(self.loop_names))

    def summary(self) -> dict:
        """JSON-ready: generator names, loop names and (own loops) where they run."""
        out: dict = {"generators": list(self.names), "loops": list(self.loop_names),
                     "dual_to_loops": bool(self.dual)}
        if self.loop_descriptions:
            out["loop_descriptions"] = list(self.loop_descriptions)
        return out


def class_basis(mesh: TetMesh, topology, loops: list | None = None,
                loop_names: list[str] | None = None) -> ClassBasis:
    """The named basis of H^1(M;Z2) for a mesh whose domain names ``loops``.

    Dual to the named loops when their holonomy matrix is invertible over Z2; otherwise the
    topology's basis, each generator named by the named loops it flips around; without named
    loops (or when a named loop leaves the mesh) the topology's own dual loops name the basis.
    """
    z2 = np.atleast_2d(np.asarray(topology.z2_cocycles, dtype=np.uint8))
    g = int(topology.n_z2)
    loops = list(loops or [])
    loop_names = [str(x) for x in (loop_names or [])][: len(loops)]
    loop_names += [f"loop {j + 1}" for j in range(len(loop_names), len(loops))]
    if g == 0:
        return ClassBasis(np.zeros((0, z2.shape[-1]), np.uint8), (), tuple(loop_names),
                          tuple(loops), np.zeros((0, len(loops)), np.uint8), True)
    if loops:
        try:
            H = loop_holonomies(mesh, z2, loops)
        except ValueError:  # a named loop leaves the mesh (e.g. crosses a tight wall)
            H = None
        if H is not None:
            rebased = dual_basis(z2, H)
            if rebased is not None:
                return ClassBasis(rebased, tuple(f"flip around {n}" for n in loop_names),
                                  tuple(loop_names), tuple(loops), np.eye(g, dtype=np.uint8),
                                  True)
            names = tuple(class_name(H, list(r), loop_names) for r in np.eye(g, dtype=int))
            if len(set(names)) == g and "flip around no named loop" not in names:
                return ClassBasis(z2, names, tuple(loop_names), tuple(loops), H, False)
    own = [np.asarray(lp, dtype=np.int64) for lp in topology.z2_loops]
    own_names = tuple(f"loop {j + 1}" for j in range(g))
    return ClassBasis(z2, tuple(f"flip around {n}" for n in own_names), own_names, tuple(own),
                      np.asarray(topology.pairing, dtype=np.uint8), True,
                      tuple(describe_dual_loop(mesh, lp) for lp in own))
