"""Results into the scene: the panel's result properties and, for Compute, the output
collection (:func:`.output.build_output`); after a failure, no stale result stays."""

from __future__ import annotations

import bpy
import numpy as np

from .output import build_output
from .texts import analysis_status, compute_status, mesher_text


def apply_result(context, name: str, spec: dict, summary: dict,
                 arrays: dict[str, np.ndarray]) -> str:
    """Store the results in the panel settings (and, for compute, build the output)."""
    settings = context.scene.flatbundle
    topo = summary.get("topology") or {}
    h1 = topo.get("h1", {})
    names = summary.get("generators", [])
    keep = {g.label: g.flip for g in settings.generators} if (
        settings.analyzed and settings.analyzed_source == name) else {}
    # the class the core used (compute) or proposes (analyze: the preset's [bundle] flip)
    initial = [bool(h) for h in summary.get("holonomy") or []]
    if len(initial) != len(names):
        initial = [True] * len(names)
    settings.analyzed = True
    settings.analyzed_source = name
    settings.h1_rank = int(h1.get("rank", 0))
    settings.h1_torsion.clear()
    for t in h1.get("torsion", []):
        settings.h1_torsion.add().value = int(t)
    settings.mesh_tets = int(summary.get("mesh", {}).get("tets", 0))
    settings.mesher = mesher_text(summary.get("mesh", {}))
    if spec.get("phases") is None:  # a character's compute leaves the sign flips alone
        settings.generators.clear()
        for label, flip in zip(names, initial, strict=True):
            g = settings.generators.add()
            g.label = label
            g.flip = keep.get(label, flip) if spec["action"] == "analyze" else flip
    loops = summary.get("phase_generators") or []
    if [p.label for p in settings.phases] != loops:
        old = {p.label: p.value for p in settings.phases}
        settings.phases.clear()
        for label in loops:
            p = settings.phases.add()
            p.label = label
            p.value = old.get(label, 0.5)
    if spec["action"] == "analyze":
        settings.computed = False
        msg = analysis_status(settings.h1_rank, torsion_of(settings), len(names))
        settings.status = msg
        return msg
    surf = summary.get("surface") or {}
    settings.computed = True
    settings.eigenvalues.clear()
    for lam in summary.get("eigenvalues", []):
        settings.eigenvalues.add().value = lam
    settings.eigen_near = int(summary.get("eigenvalue_near", -1))
    settings.eigen_gap = float(summary.get("eigenvalue_gap") or 0.0)
    settings.section = summary.get("section", "real")
    nodal = summary.get("nodal") or {}
    settings.nodal_loops = int(nodal.get("nodal_loops", 0))
    settings.nodal_arcs = int(nodal.get("nodal_arcs", 0))
    settings.nodal_length = float(nodal.get("nodal_length", 0.0))
    settings.euler_characteristic = int(surf.get("euler_characteristic", 0))
    settings.boundary_loops = int(surf.get("boundary_loops", 0))
    settings.components = int(surf.get("components", 0))
    settings.orientable = bool(surf.get("orientable", False))
    settings.genus = int(surf.get("genus", surf.get("crosscaps", 0)) or 0)
    src_obj = bpy.data.objects.get(name) if spec["source"]["kind"] in (
        "surface", "curves") else None
    made = build_output(context.scene, name, summary, arrays, summary.get("holonomy"),
                        show_tube=settings.show_tube, show_box=settings.show_box,
                        curve_radius=settings.curve_radius,
                        keep=() if src_obj is None else (src_obj,))
    msg = compute_status(summary, made)
    settings.status = msg
    return msg


def torsion_of(settings) -> list[int]:
    """The torsion orders of H_1 stored by the last Analyze (invariant factors, in order)."""
    return [int(t.value) for t in settings.h1_torsion]


def clear_results(settings, action: str) -> None:
    """After a failed run the panel shows no stale result: the last Compute's eigenvalues and
    surface always go, the last analysis too when Analyze failed."""
    settings.computed = False
    settings.eigenvalues.clear()
    settings.eigen_near = -1
    if action == "analyze":
        settings.analyzed = False
        settings.generators.clear()
