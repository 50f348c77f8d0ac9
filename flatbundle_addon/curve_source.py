"""A curve object as a knot or link: its evaluated splines as closed polylines in world space.

Each cyclic spline (Bezier, NURBS or poly) is one component K_i of the link; the domain is the
complement of the tubes N_r(K_i) in a box or a ball (core: :func:`..core.meshing.domains.
link_complement`, with its clearance check). The tube radius r is the curve's bevel depth
(scaled by the object's world scale) when it has one, else a fraction of the curve's bounding
box diagonal (the panel's Tube Radius). Points come from Blender's own evaluation of the curve
(its ``resolution_u`` samples per span) on a temporary unbevelled copy, so the user's data is
never changed.
"""

from __future__ import annotations

import os

import bpy
import numpy as np

from .spec import SourceError


def curve_problem(obj: bpy.types.Object, domain: str) -> str | None:
    """Why this curve object cannot bound a spanning surface (cheap: for poll and the panel),
    or None: no splines, an open spline, too few points, or the Solid domain."""
    splines = obj.data.splines
    if len(splines) == 0:
        return (f"The curve {obj.name!r} has no splines: draw a closed curve (a knot) in it "
                "first")
    for k, sp in enumerate(splines):
        n = len(sp.bezier_points) if sp.type == "BEZIER" else len(sp.points)
        need = 2 if sp.type == "BEZIER" else 3
        if n < need:
            return (f"Spline {k + 1} of the curve {obj.name!r} has {n} point(s): a closed "
                    f"{sp.type.lower()} spline needs at least {need}")
        if not sp.use_cyclic_u:
            return (f"Spline {k + 1} of the curve {obj.name!r} is open, and an open curve "
                    "cannot bound a surface: close the spline (Alt+C in Edit Mode)")
    if domain == "SOLID":
        return (f"A curve ({obj.name!r}) is a knot: choose Complement in Box or Ball as the "
                "domain")
    return None


def bevel_radius(obj: bpy.types.Object) -> float | None:
    """The tube radius a round bevel gives in world space: the bevel depth times the object's
    world scale |det M|^(1/3) (M the 3×3 part of ``matrix_world``), or None when the curve has
    no round bevel (then the panel's Tube Radius applies). The panel shows this radius and the
    run uses it."""
    if not (obj.data.bevel_depth > 0 and obj.data.bevel_mode == "ROUND"):
        return None
    mw = np.array(obj.matrix_world, dtype=np.float64)
    return float(obj.data.bevel_depth) * abs(float(np.linalg.det(mw[:3, :3]))) ** (1 / 3)


def _evaluated_points(obj: bpy.types.Object) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n,3) in object space and edges (m,2) of the curve's evaluated polylines:
    a temporary copy of the curve data without bevel, extrusion or fill is evaluated by the
    depsgraph and converted to a mesh of loose edges, then removed again. In Edit Mode the
    edited splines are written to the curve first (those are what :func:`curve_problem` saw)."""
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    data = obj.data.copy()
    tmp = None
    try:
        data.bevel_depth, data.extrude, data.offset = 0.0, 0.0, 0.0
        data.bevel_object = data.taper_object = None
        if data.dimensions == "2D":
            data.fill_mode = "NONE"
        tmp = bpy.data.objects.new(f"{obj.name} (flatbundle sampling)", data)
        bpy.context.scene.collection.objects.link(tmp)
        ev = tmp.evaluated_get(bpy.context.evaluated_depsgraph_get())
        me = ev.to_mesh()
        try:
            co = np.empty(len(me.vertices) * 3, dtype=np.float64)
            me.vertices.foreach_get("co", co)
            e = np.empty(len(me.edges) * 2, dtype=np.int64)
            me.edges.foreach_get("vertices", e)
        finally:
            ev.to_mesh_clear()
    finally:
        if tmp is not None:
            bpy.data.objects.remove(tmp)
        bpy.data.curves.remove(data)
    return co.reshape(-1, 3), e.reshape(-1, 2)


def split_cycles(co: np.ndarray, edges: np.ndarray) -> list[np.ndarray]:
    """The closed polylines of a mesh of loose edges in which each cycle's vertices are
    consecutive (Blender's curve-to-mesh order: edges (i, i+1) and one closing edge
    (last, first) per spline). Raises :class:`SourceError` for any other edge pattern."""
    a, b = np.sort(edges, axis=1).T
    step = b == a + 1
    first, last = a[~step], b[~step]  # closing edges (first, last) of each cycle
    order = np.argsort(first)
    first, last = first[order], last[order]
    ok = (len(first) > 0 and first[0] == 0 and last[-1] == len(co) - 1
          and np.array_equal(first[1:], last[:-1] + 1)
          and len(edges) == len(co) and np.all(last - first >= 2))
    if not ok:
        raise SourceError("The curve's evaluated points do not form closed loops; convert it "
                          "to a mesh of closed edge loops or simplify it.")
    return [co[f:l + 1] for f, l in zip(first, last, strict=True)]


def source_curves(obj: bpy.types.Object, domain: str, tube_fraction: float
                  ) -> tuple[list[np.ndarray], float, list[str]]:
    """(world-space closed polylines, tube radius, component names) of a curve object, or
    :class:`SourceError` saying what is wrong. The components are named after the object
    (``Trefoil``; ``Link.1``, ``Link.2``, … for several splines): their meridians are the
    domain's loops."""
    problem = curve_problem(obj, domain)
    if problem:
        raise SourceError(problem + ".")
    co, edges = _evaluated_points(obj)
    mw = np.array(obj.matrix_world, dtype=np.float64)
    curves = [c @ mw[:3, :3].T + mw[:3, 3] for c in split_cycles(co, edges)]
    radius = bevel_radius(obj)
    if radius is None:
        radius = tube_fraction * float(np.linalg.norm(np.ptp(np.concatenate(curves), axis=0)))
    names = [obj.name] if len(curves) == 1 else [f"{obj.name}.{k + 1}"
                                                 for k in range(len(curves))]
    return curves, radius, names


def curves_spec(obj: bpy.types.Object, domain: str, tube_fraction: float, workdir: str) -> dict:
    """The job spec's source for a curve object (core: app.source_spec.SourceSpec.from_json, kind
    ``curves``): its polylines written to ``workdir/curves.npz`` (all points in order and the
    count per component), the tube radius and the component names."""
    curves, radius, names = source_curves(obj, domain, tube_fraction)
    path = os.path.join(workdir, "curves.npz")
    np.savez(path, points=np.concatenate(curves),
             counts=np.array([len(c) for c in curves], dtype=np.int64))
    return {"kind": "curves", "path": path, "name": obj.name, "tube_radius": radius,
            "names": names}
