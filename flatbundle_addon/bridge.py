"""Scene <-> numpy: evaluated mesh triangles in world space out, mesh data blocks in.

All transfers use ``foreach_get`` / ``foreach_set`` on flat numpy arrays (DESIGN §3: 1M triangles
in about 2 s, where ``from_pydata`` takes 7 s).
"""

from __future__ import annotations

import bpy
import numpy as np

from .spec import SourceError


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


def polygon_edges(me: bpy.types.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Vertex coordinates (n,3) and every polygon side as a vertex pair (l,2) of a mesh data
    block, read with ``foreach_get`` only (nothing is written: safe in ``poll``/``draw``)."""
    co = np.empty(len(me.vertices) * 3, dtype=np.float64)
    me.vertices.foreach_get("co", co)
    lv = np.empty(len(me.loops), dtype=np.int64)
    me.loops.foreach_get("vertex_index", lv)
    start = np.empty(len(me.polygons), dtype=np.int64)
    total = np.empty(len(me.polygons), dtype=np.int64)
    me.polygons.foreach_get("loop_start", start)
    me.polygons.foreach_get("loop_total", total)
    nxt = np.arange(1, len(lv) + 1)
    last = start + total - 1
    nxt[last[total > 0]] = start[total > 0]
    return co.reshape(-1, 3), np.stack([lv, lv[nxt]], axis=1) if len(lv) else np.zeros((0, 2),
                                                                                     np.int64)


def _edge_use(sides: np.ndarray, n: int) -> np.ndarray:
    """How many polygon sides use each distinct edge."""
    e = np.sort(sides, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    _, counts = np.unique(e[:, 0] * (n + 1) + e[:, 1], return_counts=True)
    return counts


def surface_problem(name: str, co: np.ndarray, sides: np.ndarray) -> str | None:
    """None if the polygon sides (l,2) close up into a 2-manifold (every edge on exactly two
    faces), else one sentence naming the object: open or non-manifold edges, and whether
    duplicate vertices along seams are the cause (Merge by Distance fixes that)."""
    if len(sides) == 0:
        return f"The mesh {name!r} has no faces: the domain needs a closed surface"
    use = _edge_use(sides, len(co))
    if np.any(use > 2):
        return (f"The mesh {name!r} is not manifold ({int(np.sum(use > 2))} edges on more "
                "than two faces): the domain needs a closed surface")
    if not np.any(use == 1):
        return None
    n_open = int(np.sum(use == 1))
    diag = float(np.linalg.norm(np.ptp(co, axis=0))) or 1.0
    _, merged = np.unique(np.round(co / (1e-6 * diag)), axis=0, return_inverse=True)
    use2 = _edge_use(merged.ravel()[sides], len(co))
    if not np.any(use2 == 1) and not np.any(use2 > 2):
        return (f"The mesh {name!r} is open along seams with duplicate vertices ({n_open} "
                "edges): Merge by Distance (Mesh > Clean Up) closes it")
    return (f"The mesh {name!r} is open ({n_open} boundary edges): the domain needs a "
            "closed surface (fill the holes)")


def open_mesh_key(obj: bpy.types.Object) -> tuple:
    """What :func:`open_mesh_problem` of a mesh object depends on (for a cache): the object's
    and mesh's names and the mesh's element counts."""
    me = obj.data
    return (obj.name, me.name, len(me.vertices), len(me.edges), len(me.loops),
            len(me.polygons))


def open_mesh_problem(obj: bpy.types.Object) -> str | None:
    """:func:`surface_problem` of a mesh object's own polygons (for the buttons' hints — the
    run checks the evaluated triangles; :meth:`.session.Session.open_problem` keeps it)."""
    co, sides = polygon_edges(obj.data)
    return surface_problem(obj.name, co, sides)


def source_surface(context, obj) -> tuple[np.ndarray, np.ndarray]:
    """The active object's closed surface, or :class:`SourceError` saying what is wrong."""
    if obj is None:
        raise SourceError("Select a mesh object first (there is no active object).")
    if obj.type != "MESH":
        raise SourceError(f"The active object {obj.name!r} is a {obj.type.lower()}, not a mesh.")
    v, f = object_triangles(obj, context.evaluated_depsgraph_get())
    problem = surface_problem(obj.name, v, np.concatenate([f[:, [0, 1]], f[:, [1, 2]],
                                                           f[:, [2, 0]]]))
    if problem:
        raise SourceError(problem + ".")
    return v, f


def mesh_from_arrays(name: str, vertices: np.ndarray, triangles: np.ndarray,
                     smooth: bool = True, sharp_edges: np.ndarray | None = None
                     ) -> bpy.types.Mesh:
    """A new mesh data block from (n,3) vertices and (f,3) triangles via ``foreach_set``.
    ``sharp_edges`` (k,2) vertex pairs get the ``sharp_edge`` attribute (Blender 4.1+: smooth
    shading splits the normals there): a non-orientable zero surface's seam, where averaging
    the two opposite normals would shade it black."""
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
    if sharp_edges is not None and len(sharp_edges):
        _mark_sharp(me, np.sort(np.asarray(sharp_edges, dtype=np.int64).reshape(-1, 2), axis=1))
    return me


def _mark_sharp(me: bpy.types.Mesh, pairs: np.ndarray) -> None:
    """Set the boolean edge attribute ``sharp_edge`` on the edges of ``me`` with these sorted
    vertex pairs."""
    ev = np.empty(len(me.edges) * 2, dtype=np.int32)
    me.edges.foreach_get("vertices", ev)
    ev = np.sort(ev.reshape(-1, 2).astype(np.int64), axis=1)
    n = int(max(ev.max(), pairs.max())) + 1
    sharp = np.isin(ev[:, 0] * n + ev[:, 1], pairs[:, 0] * n + pairs[:, 1])
    attr = me.attributes.get("sharp_edge") or me.attributes.new("sharp_edge", "BOOLEAN", "EDGE")
    attr.data.foreach_set("value", sharp)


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
