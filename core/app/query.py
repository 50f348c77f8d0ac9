"""What one solve asks for: the class, the element order, k eigenpairs and the eigen index.

:class:`Query` is the one value every front end builds (the CLI from its flags, the job from
its spec, ``run`` and the adaptive strategy from a preset's defaults) and the Pipeline is
asked with; k is settled once here (:func:`settled_k`), nowhere else.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Any

__all__ = ["Query", "settled_k"]


def settled_k(k: int, eigen: int, beyond: int = 0, kmax: int | None = None) -> int:
    """The number of eigenpairs to solve for so that eigenfunction ``eigen`` (0-based) and the
    ``beyond`` eigenvalues after it are among them: max(k, eigen + 1 + beyond), the extra ones
    capped at ``kmax`` (the most the mesh gives). ``beyond=1`` is what counting the
    multiplicity of λ_eigen needs: the next eigenvalue, to compare with."""
    want = int(eigen) + 1 + int(beyond)
    if beyond and kmax is not None:
        want = max(int(eigen) + 1, min(want, int(kmax)))
    return max(int(k), want)


def _tuple(x: Any) -> tuple | None:
    return None if x is None else tuple(x)


@dataclass(frozen=True)
class Query:
    """One solve's question. ``holonomy`` (0/1 per generator) or ``flip`` (loop names) choose
    the class (neither: the source's own); ``order`` 1 or 2; ``k`` eigenpairs; ``eigen`` the
    eigenfunction whose zero set is wanted; ``crossings`` as :data:`.pipeline.CROSSINGS`.
    ``order``, ``k`` (None or 0) or ``eigen`` (None): the source's own (:meth:`settle`).
    Whenever ``k`` and ``eigen`` are both known, k ≥ eigen + 1 (:func:`settled_k`)."""

    holonomy: tuple[int, ...] | None = None
    flip: tuple[str, ...] | None = None
    order: int | None = None
    k: int | None = None
    eigen: int | None = None
    crossings: str = "resolve"

    def __post_init__(self) -> None:
        object.__setattr__(self, "holonomy", _tuple(self.holonomy))
        object.__setattr__(self, "flip", _tuple(self.flip))
        if self.k and self.eigen is not None:
            object.__setattr__(self, "k", settled_k(self.k, self.eigen))

    @classmethod
    def from_json(cls, spec: dict) -> Query:
        """The query of a job spec (:mod:`.job`): its ``holonomy``, ``order`` (default 1),
        ``k`` (10), ``eigen`` (0) and ``crossings`` ("resolve")."""
        return cls(holonomy=spec.get("holonomy"), order=int(spec.get("order", 1)),
                   k=int(spec.get("k", 10)), eigen=int(spec.get("eigen", 0)),
                   crossings=spec.get("crossings") or "resolve")

    def settle(self, preset: Any = None) -> Query:
        """This query with every number known: a missing (or zero) ``order`` and ``k`` and a
        missing ``eigen`` from the preset (``order``, ``k``, ``eigen_index``), else 1, 10, 0."""
        return replace(self, order=int(self.order or (preset.order if preset else 1)),
                       k=int(self.k or (preset.k if preset else 10)),
                       eigen=int((preset.eigen_index if preset else 0) if self.eigen is None
                                 else self.eigen))

    @property
    def holonomy_list(self) -> list[int] | None:
        return None if self.holonomy is None else list(self.holonomy)

    @property
    def flip_list(self) -> list[str] | None:
        return None if self.flip is None else list(self.flip)

    def key(self) -> str:
        """Text that is equal for equal queries (a part of a source's cache key)."""
        return json.dumps([self.holonomy, self.flip, self.order, self.k, self.eigen,
                           self.crossings])
