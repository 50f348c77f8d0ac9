"""The mesh resolution as a value: parsed once where the user's input comes in, read by the meshers.

A :class:`Resolution` is one of

* a named level (``LEVELS``: coarse, preview, default, fine) — fTetWild's parameters
  ``RESOLUTIONS[level]``, gmsh's edge length from them, a glued manifold's own table;
* custom mesher sizes (a dict of ``MESH_KEYS``, the add-on's "Custom") — fTetWild/gmsh only;
* a number — a glued manifold's cells per axis or cone subdivision m (an int), or the gmsh edge
  length of ``torus3-unknot-smooth`` (a float); glued manifolds only;
* unset (``None``) — the source's own level (a preset's ``[mesh] resolution``), else ``default``.

:meth:`Resolution.parse` is the one parser (a :class:`ResolutionError` naming the field, the value
and what is allowed on anything else); what each mesher needs is a method: :meth:`tetwild_params`,
:meth:`gmsh_size`, :attr:`glued`. Refinement strategies (adaptive meshing) are no resolution:
they live in the application layer and mesh at a Resolution round after round.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..mesh.errors import MeshError

__all__ = ["GMSH_SIZE_RATIO", "LEVELS", "MESH_KEYS", "RESOLUTIONS", "Resolution",
           "ResolutionError", "UNSET"]

#: named mesh resolutions: fTetWild parameters (chosen by benchmarks/bench_meshing.py)
RESOLUTIONS: dict[str, dict] = {
    # measured on the trefoil complement (benchmarks/bench_meshing.py, 2 threads, shared box):
    # 2 optimization passes leave slivers (min dihedral 0.1°), 5 passes at stop energy 20 give
    # min dihedral ~17° at fac 0.05 (23k tets, 11 s); optimize=False leaves flat tets.
    "coarse": {"edge_length_fac": 0.08, "optimize": True, "num_opt_iter": 3},
    "preview": {"edge_length_fac": 0.05, "optimize": True, "num_opt_iter": 5,
                "stop_energy": 20.0},
    "default": {"edge_length_fac": 0.035, "optimize": True, "num_opt_iter": 20,
                "stop_energy": 10.0},
    "fine": {"edge_length_fac": 0.025, "optimize": True, "num_opt_iter": 20,
             "stop_energy": 10.0},
}
#: the level names, coarsest first
LEVELS: tuple[str, ...] = tuple(RESOLUTIONS)
#: the mesher parameters a custom resolution may set (fTetWild's; gmsh reads the edge length)
MESH_KEYS = ("edge_length_fac", "edge_length_abs", "optimize", "stop_energy", "num_opt_iter",
             "epsilon", "simplify", "coarsen")
#: parameters a caller may add per call without changing the mesh (not part of a cache key)
CALL_KEYS = ("num_threads",)
#: gmsh target edge length = GMSH_SIZE_RATIO × edge_length_fac × bounding-box diagonal (or ×
#: edge_length_abs): chosen so tet counts are comparable to fTetWild's at each level
#: (benchmarks/bench_meshing.py --compare)
GMSH_SIZE_RATIO = 1.0
#: what :meth:`Resolution.parse` accepts, in words (the ``allowed`` of its errors)
ALLOWED = (*LEVELS, "a positive number (a glued manifold's cells or subdivision)",
           f"an object of mesher sizes ({', '.join(MESH_KEYS)})", "null")


class ResolutionError(MeshError):
    """A resolution that is not one (or does not apply to the domain): ``field`` (``resolution``
    or ``resolution.KEY``), the ``value`` given, and what is ``allowed`` there."""

    def __init__(self, message: str, field: str = "resolution", value: Any = None,
                 allowed: tuple = ALLOWED) -> None:
        super().__init__(message)
        self.field, self.value, self.allowed = field, value, tuple(allowed)


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _count(value: Any) -> int | float:
    """A positive glued count from a number or its text (``"6"`` → 6, ``"0.05"`` → 0.05)."""
    x = value
    if isinstance(value, str):
        try:
            x = float(value)
        except ValueError:
            x = None
        else:
            x = int(x) if x.is_integer() and "." not in value and "e" not in value.lower() else x
    if not (_number(x) and x > 0):
        raise ResolutionError(f"unknown resolution {value!r}: use one of {', '.join(LEVELS)}, "
                              "a positive number (glued manifolds) or mesher sizes",
                              value=value)
    return x


def _sizes(value: Mapping) -> tuple[tuple[str, Any], ...]:
    """The custom sizes, checked: known keys (``MESH_KEYS``, ``CALL_KEYS``), numbers or flags."""
    for key, v in value.items():
        if key not in MESH_KEYS and key not in CALL_KEYS:
            raise ResolutionError(f"unknown meshing parameter {key!r} in the resolution; known: "
                                  f"{', '.join(MESH_KEYS)}", field=f"resolution.{key}",
                                  value=v, allowed=MESH_KEYS)
        if not (_number(v) or isinstance(v, bool)):
            raise ResolutionError(f"the resolution's {key!r} must be a finite number, not {v!r}",
                                  field=f"resolution.{key}", value=v,
                                  allowed=("a finite number",))
    return tuple(value.items())


@dataclass(frozen=True)
class Resolution:
    """How finely to mesh (module doc): ``level`` (a name of ``LEVELS`` or None), ``sizes``
    (custom mesher parameters over the level's, or alone when ``level`` is None; None: not
    custom), ``count`` (a glued manifold's explicit cells / subdivision / edge length)."""

    level: str | None = None
    sizes: tuple[tuple[str, Any], ...] | None = None
    count: int | float | None = None

    @classmethod
    def parse(cls, value: Any) -> Resolution:
        """The one parser: a Resolution (as is), None (unset), a level name, a positive number
        or its text (glued count), a dict of mesher sizes; :class:`ResolutionError` otherwise."""
        if isinstance(value, Resolution):
            return value
        if value is None:
            return cls()
        if isinstance(value, str) and value in RESOLUTIONS:
            return cls(level=value)
        if isinstance(value, Mapping):
            return cls(sizes=_sizes(value))
        if isinstance(value, str | int | float) and not isinstance(value, bool):
            return cls(count=_count(value))
        raise ResolutionError(f"a resolution is a level name, a positive number or mesher "
                              f"sizes, not {type(value).__name__} {value!r}", value=value)

    @classmethod
    def custom_edge(cls, edge_length_fac: float, base: str = "preview") -> Resolution:
        """A custom relative edge length over the ``base`` level's mesh optimization (the
        add-on's "Custom": without the optimization fTetWild leaves flat tets, and the edge
        length barely changes the mesh)."""
        return cls(level=base, sizes=(("edge_length_fac", float(edge_length_fac)),))

    @property
    def given(self) -> bool:
        """Whether anything was asked (an unset resolution takes the source's own level)."""
        return self != Resolution()

    @property
    def custom(self) -> bool:
        """Custom mesher sizes with no level under them (the add-on's "Custom")."""
        return self.sizes is not None and self.level is None

    def wire(self) -> Any:
        """The value as the user spelled it (what :meth:`parse` takes back): a level name, a
        number, a dict of sizes or None."""
        if self.count is not None:
            return self.count
        if self.sizes is None:
            return self.level
        return dict(self.sizes) if self.level is None else {**RESOLUTIONS[self.level],
                                                            **dict(self.sizes)}

    def over(self, level: str) -> Resolution:
        """This resolution, or the source's own ``level`` where none was given."""
        return self if self.given else Resolution(level=level)

    def scaled(self, factor: float) -> Resolution:
        """The same with fTetWild's relative edge length ``edge_length_fac`` × ``factor`` (a
        preset's ``[mesh] scale``); the level stays (a glued manifold reads it)."""
        fac = self.tetwild_params()["edge_length_fac"] * factor
        return replace(self, sizes=(*(self.sizes or ()), ("edge_length_fac", fac)))

    def _meshed(self, what: str) -> None:
        if self.count is not None:
            raise ResolutionError(f"the resolution {self.count!r} (a glued manifold's cells or "
                                  f"subdivision) does not apply to {what}: give a level name "
                                  f"({', '.join(LEVELS)}) or mesher sizes", value=self.count,
                                  allowed=ALLOWED[:-3] + ALLOWED[-2:])

    def tetwild_params(self, **overrides: Any) -> dict:
        """fTetWild's parameters: the level's (``RESOLUTIONS``, ``default`` when unset), then the
        custom sizes, then the non-None ``overrides`` (``CALL_KEYS`` or ``MESH_KEYS``)."""
        self._meshed("a domain meshed from its surfaces")
        base = {} if self.custom else RESOLUTIONS[self.level or "default"]
        p = {**base, **dict(self.sizes or ())}
        p.update({k: v for k, v in overrides.items() if v is not None})
        bad = sorted(set(p) - set(MESH_KEYS) - set(CALL_KEYS))
        if bad:
            raise ResolutionError(f"unknown meshing parameters {bad}; known: {list(MESH_KEYS)}",
                                  field=f"resolution.{bad[0]}", value=p[bad[0]],
                                  allowed=MESH_KEYS)
        return p

    def gmsh_size(self, points: np.ndarray) -> float:
        """gmsh's target edge length: ``GMSH_SIZE_RATIO`` × ``edge_length_abs``, or ×
        ``edge_length_fac`` × the bounding-box diagonal of ``points``."""
        return gmsh_size(self.tetwild_params(), points)

    @property
    def glued(self) -> int | float | str | None:
        """What a glued manifold's catalog takes: the explicit count, else the level name (None:
        its own default). Custom mesher sizes are refused: they do not apply to a glued grid."""
        if self.sizes is not None:
            raise ResolutionError("custom mesher sizes do not apply to a glued manifold (its "
                                  "mesh is a grid or a subdivision): give a level name "
                                  f"({', '.join(LEVELS)}) or a count", value=self.wire(),
                                  allowed=(*LEVELS, "a positive number"))
        return self.count if self.count is not None else self.level


#: the unset resolution (the source's own level, else ``default``): the meshers' default
UNSET = Resolution()


def gmsh_size(params: Mapping, points: np.ndarray) -> float:
    """gmsh target edge length for fTetWild-style ``params``: ``GMSH_SIZE_RATIO`` ×
    ``edge_length_abs``, or × ``edge_length_fac`` × the bounding-box diagonal of ``points``."""
    if params.get("edge_length_abs"):
        return GMSH_SIZE_RATIO * float(params["edge_length_abs"])
    diag = float(np.linalg.norm(np.ptp(np.asarray(points, float), axis=0)))
    return GMSH_SIZE_RATIO * float(params.get("edge_length_fac", 0.05)) * diag
