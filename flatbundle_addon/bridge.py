"""Scene <-> numpy: evaluated mesh triangles in world space out, mesh data blocks in.

All transfers use ``foreach_get`` / ``foreach_set`` on flat numpy arrays (DESIGN §3: 1M triangles
in about 2 s, where ``from_pydata`` takes 7 s).
"""

from __future__ import annotations

import bpy
import numpy as np


class SourceError(ValueError):
    """The chosen source cannot be used; the message is one sentence for the user."""


def object_triangles(obj: bpy.types.Object, depsgraph) -> tuple[np.ndarray, np.ndarray]:
    """World-space vertices (n,3) float64 and triangles (f,3) int64 of the evaluated mesh."""
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        me.calc_loop_triangles()
        n = len(me.vertices)
        co = np.empty(n * 3, dtype=np.float32)
        me.vertices.foreach_get("co", co)
        tri = np.empty(len(me.loop_triangles) * 3, dtype=np.int32)
        me.loop_triangles.foreach_get("vertices", tri)
    finally:
        ev.to_mesh_clear()
    mw = np.array(obj.matrix_world, dtype=np.float64)
    v = co.reshape(-1, 3).astype(np.float64) @ mw[:3, :3].T + mw[:3, 3]
    return v, tri.reshape(-1, 3).astype(np.int64)


def closed_surface_problem(v: np.ndarray, f: np.ndarray) -> str | None:
    """None if (V, F) is a closed 2-manifold triangle mesh by edge counts, else a sentence.

    Input validation only (the core re-validates): every edge must lie on exactly two triangles.
    """
    if len(f) == 0:
        return "it has no faces"
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e[:, 0] * (len(v) + 1) + e[:, 1], return_counts=True)
    if np.any(counts > 2):
        return f"it is not manifold ({int(np.sum(counts > 2))} edges on more than two faces)"
    if np.any(counts == 1):
        return f"it is open ({int(np.sum(counts == 1))} boundary edges)"
    return None


def source_surface(context, obj) -> tuple[np.ndarray, np.ndarray]:
    """The active object's closed surface, or :class:`SourceError` saying what is wrong."""
    if obj is None:
        raise SourceError("Select a mesh object first (there is no active object).")
    if obj.type != "MESH":
        raise SourceError(f"The active object {obj.name!r} is a {obj.type.lower()}, not a mesh.")
    v, f = object_triangles(obj, context.evaluated_depsgraph_get())
    problem = closed_surface_problem(v, f)
    if problem:
        raise SourceError(f"The mesh {obj.name!r} must be a closed surface, but {problem}.")
    return v, f


def mesh_from_arrays(name: str, vertices: np.ndarray, triangles: np.ndarray,
                     smooth: bool = True) -> bpy.types.Mesh:
    """A new mesh data block from (n,3) vertices and (f,3) triangles via ``foreach_set``."""
    v = np.ascontiguousarray(vertices, dtype=np.float32).reshape(-1, 3)
    f = np.ascontiguousarray(triangles, dtype=np.int32).reshape(-1, 3)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(v))
    me.vertices.foreach_set("co", v.ravel())
    me.loops.add(f.size)
    me.loops.foreach_set("vertex_index", f.ravel())
    me.polygons.add(len(f))
    me.polygons.foreach_set("loop_start", np.arange(0, f.size, 3, dtype=np.int32))
    me.polygons.foreach_set("use_smooth", np.full(len(f), smooth, dtype=bool))
    me.update(calc_edges=True)
    me.validate(clean_customdata=False)
    return me


def mesh_arrays(me: bpy.types.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n,3) and loop triangles (f,3) of a mesh data block (local coordinates)."""
    me.calc_loop_triangles()
    co = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    tri = np.empty(len(me.loop_triangles) * 3, dtype=np.int32)
    me.loop_triangles.foreach_get("vertices", tri)
    return co.reshape(-1, 3).astype(np.float64), tri.reshape(-1, 3).astype(np.int64)


def box_corners(lo_hi: np.ndarray) -> np.ndarray:
    """The 8 corners of an axis-aligned box given as [[lo], [hi]] (bit i of index -> axis i)."""
    lo, hi = np.asarray(lo_hi, dtype=np.float64)
    idx = np.arange(8)
    bits = np.stack([(idx >> 0) & 1, (idx >> 1) & 1, (idx >> 2) & 1], axis=1).astype(bool)
    return np.where(bits, hi, lo)
