"""Reports: the JSON keys of the CLI contract (DESIGN §6), one JSON converter, atomic writes.

Keys are added, never renamed or dropped. Every file the application writes goes through
:func:`..atomic.atomic_path` (a temporary file in the same folder, then one rename), so a killed run
never leaves a truncated file behind.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..atomic import atomic_path
from ..mesh.tetmesh import TetMesh

if TYPE_CHECKING:
    from ..stages.spectrum.spectrum import Spectrum
    from ..stages.topology.homology import Topology
    from ..stages.topology.naming import ClassBasis

__all__ = ["atomic_path", "dumps", "jsonable", "spectrum_report", "surface_report",
           "topology_summary"]


def jsonable(x: Any) -> Any:
    """Plain JSON types from numpy scalars and arrays inside dicts, lists and tuples; NaN and
    infinities become None (JSON has no such numbers)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating | float):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


def dumps(data: Any, indent: int | None = None) -> str:
    """Strict JSON text of ``data`` (after :func:`jsonable`)."""
    return json.dumps(jsonable(data), indent=indent, allow_nan=False)


def topology_summary(mesh: TetMesh, topo: Topology, basis: ClassBasis | None = None) -> dict:
    """The ``flatbundle info --json`` contract keys; with a basis also ``generators`` (names)
    and ``loops`` (the loop names classes are measured on)."""
    from ..stages.spectrum.fem import volume

    out = {
        "tets": mesh.n_tets,
        "vertices": mesh.n_vertices,
        "boundary_components": mesh.n_boundary_components,
        "closed": bool(mesh.closed),
        "orientable": bool(topo.orientable),
        "betti": [int(x) for x in topo.betti],
        "h1": {"rank": int(topo.h1_rank), "torsion": [int(t) for t in topo.h1_torsion]},
        "z2_generators": int(topo.n_z2),
        "real_line_bundles": 2 ** int(topo.n_z2),
        "components": mesh.n_components,
        "torsion_orders": [int(d) for d in getattr(topo, "torsion_orders", ())],
        "metric": mesh.metric.name,
        "volume": float(volume(mesh)),
    }
    if basis is not None:
        out.update(basis.summary())
    return out


def surface_report(surf: Any) -> dict:
    """The surface keys of every report (``surface --json``, ``run``'s report.json, the job's
    ``"surface"`` and ``"cut"``): the surface's topology (``surf.topology()``: χ, boundary
    loops, components, orientability, areas, …) then its curvature
    (:func:`..stages.surfaces.curvature.surface_curvature`)."""
    from ..stages.surfaces.curvature import surface_curvature

    return {**surf.topology(), **surface_curvature(surf)}


#: eigenvalues closer than this (relative) are "nearly equal": the discretization may mix or
#: swap their eigenfunctions, so where the zero surface lands is arbitrary between them
NEAR_DEGENERATE = 1e-2


def _rel_gap(a: float, b: float) -> float:
    return abs(b - a) / max(abs(a), abs(b), 1e-300)


def spectrum_report(spec: Spectrum, eigen: int | None = None) -> dict:
    """Eigenvalue keys of ``spectrum``/``run``/``surface``: with ``eigen`` also its value,
    ``eigenvalue_gap`` (relative gap to the next one) and, when a neighbour is nearly equal
    (:data:`NEAR_DEGENERATE`), ``eigenvalue_near`` (its index) and ``eigenvalue_note``."""
    vals = [float(v) for v in spec.eigenvalues]
    out: dict = {"order": int(spec.order), "dofs": int(spec.dofs), "eigenvalues": vals,
                 "solver": getattr(spec, "solver", "")}
    if eigen is not None and 0 <= eigen < len(vals):
        out["eigen"] = int(eigen)
        out["eigenvalue"] = vals[eigen]
        if eigen + 1 < len(vals):
            out["eigenvalue_gap"] = (vals[eigen + 1] - vals[eigen]) / max(abs(vals[eigen + 1]),
                                                                           1e-300)
        near = [j for j in (eigen + 1, eigen - 1) if 0 <= j < len(vals)
                and _rel_gap(vals[eigen], vals[j]) < NEAR_DEGENERATE]
        if near:
            j = near[0]
            out["eigenvalue_near"] = j
            out["eigenvalue_note"] = (
                f"eigenvalues {min(eigen, j)} and {max(eigen, j)} are nearly equal "
                f"({vals[min(eigen, j)]:.6g} and {vals[max(eigen, j)]:.6g}), so where the zero "
                f"surface lands is arbitrary between their eigenfunctions: compare with "
                f"eigenfunction {j}")
    return out


def emit(data: dict, as_json: bool) -> None:
    """Print a command's result: one JSON object, or one ``key: value`` line per key."""
    if as_json:
        print(dumps(data))
        return
    for key, val in jsonable(data).items():
        if isinstance(val, float):
            val = f"{val:.6g}"
        elif isinstance(val, list) and val and isinstance(val[0], float):
            val = ", ".join(f"{v:.6g}" for v in val)
        elif isinstance(val, list) and val and isinstance(val[0], str):
            val = "; ".join(val)
        print(f"{key:>22}: {val}")
