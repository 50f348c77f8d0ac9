"""The mesh error and the wording of its messages (used by :mod:`.tetmesh` and the meshers).

A :class:`MeshError` message is one sentence for the user: what is wrong, how many simplices,
where the first one is (model coordinates) and what to do. The simplex numbers go to
``detail``, which only the CLI's ``--verbose`` shows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import Phrased

__all__ = ["MeshError", "MesherTimeout", "count_of", "name_some", "near", "tet_defect"]


class MeshError(Phrased, ValueError):
    """The input is not a valid tetrahedral mesh of a 3-manifold (or a usable surface); the
    message says what is wrong and what to do, in the user's terms (a setting as ``$field``,
    :mod:`..errors`). ``detail`` holds what only a developer needs (triangle or vertex
    numbers): the CLI shows it with ``--verbose``."""

    def __init__(self, message: str = "", detail: str = "", **data: Any) -> None:
        super().__init__(message, **data)
        self.detail = detail


class MesherTimeout(MeshError):
    """An external mesher (gmsh, fTetWild) was stopped at its time limit (``seconds``); the
    callers try the next mesher instead of remeshing with other parameters."""

    def __init__(self, message: str = "", detail: str = "", seconds: float = 0.0) -> None:
        super().__init__(message, detail)
        self.seconds = seconds


def name_some(ids: np.ndarray, what: str, limit: int = 8) -> str:
    """``"tets 3, 5, 9 and 12 more"``: the numbers a developer needs (``MeshError.detail``)."""
    ids = np.asarray(ids).ravel()
    shown = ", ".join(str(int(i)) for i in ids[:limit])
    more = f" and {ids.size - limit} more" if ids.size > limit else ""
    return f"{what} {shown}{more}"


def near(xyz: np.ndarray) -> str:
    """Where a defect is, in the user's (model) coordinates: ``[x, y, z]`` to 4 decimals."""
    return str(np.round(np.asarray(xyz, dtype=np.float64).reshape(-1, 3).mean(0), 4).tolist())


def count_of(n: int, one: str, many: str) -> str:
    """``"1 edge"`` / ``"3 edges"``."""
    return f"{n} {one if n == 1 else many}"


def tet_defect(ids: np.ndarray, corners: np.ndarray | None, what: tuple[str, str],
                fix: str) -> MeshError:
    """One error for a set of bad tets: how many, what is wrong with them (``what``: the
    singular and plural predicate) and where the first one is, what to do; the tet numbers go
    to ``detail`` (the CLI's ``--verbose``), never into the message the add-on shows."""
    ids = np.asarray(ids).ravel()
    n = int(ids.size)
    where = f", e.g. near {near(corners[ids[0]])}" if corners is not None else ""
    return MeshError(f"{count_of(n, 'tetrahedron', 'tetrahedra')} {what[n != 1]}{where}: {fix}",
                     detail=name_some(ids, "tets"))
