"""Output objects: one collection per source with the zero surface (or, for a complex bundle,
the nodal curves as a curve object with a bevel: tubes), optionally the harmonic cut of the same
class, the tube and the container (wire box or wire sphere).

The zero surface gets a two-sided material (Geometry "Backfacing" -> Mix Shader, front and back
colours differ), so a non-orientable surface visibly shows its single side.
"""

from __future__ import annotations

import uuid

import bpy
import numpy as np

from .bridge import box_corners, mesh_from_arrays

SOURCE_KEY = "flatbundle_source"
#: the id of the run that made an object (on the object, its mesh and the collection)
RUN_KEY = "flatbundle_run"
#: the collection's list of the objects its last run made (ID pointers)
MADE_LIST = "flatbundle_objects"
FRONT = (0.85, 0.35, 0.10, 1.0)
BACK = (0.10, 0.35, 0.85, 1.0)
CUT = (0.15, 0.70, 0.30, 1.0)
NODAL = (0.80, 0.10, 0.45, 1.0)
COCYCLE = (0.45, 0.20, 0.75, 1.0)  # violet: the dual one-form, apart from surface and cut


def _use_nodes(mat: bpy.types.Material) -> None:
    """Node-based material (always so from Blender 5.0, where ``use_nodes`` is deprecated)."""
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True


def _reused(name: str, marker: str) -> bpy.types.Material | None:
    """The add-on's own material ``name`` (tagged ``marker``) if it exists already."""
    mat = bpy.data.materials.get(name)
    return mat if mat is not None and mat.get(marker) else None


def _new_material(name: str, marker: str) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    mat[marker] = True
    _use_nodes(mat)
    return mat


def two_sided_material(name: str = "FlatBundle Two-Sided") -> bpy.types.Material:
    """A material whose front (orange) and back (blue) faces differ: Backfacing -> Mix Shader."""
    mat = _reused(name, "flatbundle_two_sided")
    if mat is not None:
        return mat
    mat = _new_material(name, "flatbundle_two_sided")
    mat.use_backface_culling = False
    mat.diffuse_color = FRONT
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    mix = nt.nodes.new("ShaderNodeMixShader")
    geo = nt.nodes.new("ShaderNodeNewGeometry")
    front = nt.nodes.new("ShaderNodeBsdfPrincipled")
    back = nt.nodes.new("ShaderNodeBsdfPrincipled")
    front.name, back.name = "Front", "Back"
    front.label, back.label = "Front", "Back"
    front.inputs["Base Color"].default_value = FRONT
    back.inputs["Base Color"].default_value = BACK
    for bsdf in (front, back):
        bsdf.inputs["Roughness"].default_value = 0.45
    out.location, mix.location, geo.location = (400, 0), (200, 0), (0, 250)
    front.location, back.location = (-100, 0), (-100, -400)
    nt.links.new(geo.outputs["Backfacing"], mix.inputs["Fac"])
    nt.links.new(front.outputs["BSDF"], mix.inputs[1])
    nt.links.new(back.outputs["BSDF"], mix.inputs[2])
    nt.links.new(mix.outputs["Shader"], out.inputs["Surface"])
    return mat


def cut_material(name: str = "FlatBundle Cut") -> bpy.types.Material:
    """A semi-transparent green material for the harmonic cut (compared with the zero
    surface: it must not hide it). Alpha-blended in EEVEE, a glass-like mix in Cycles."""
    mat = _reused(name, "flatbundle_cut")
    if mat is not None:
        return mat
    mat = _new_material(name, "flatbundle_cut")
    mat.diffuse_color = (*CUT[:3], 0.45)
    if hasattr(mat, "surface_render_method"):  # EEVEE Next (4.2+)
        mat.surface_render_method = "BLENDED"
    elif hasattr(mat, "blend_method"):
        mat.blend_method = "BLEND"
    mat.use_backface_culling = False
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = CUT
        bsdf.inputs["Roughness"].default_value = 0.4
        bsdf.inputs["Alpha"].default_value = 0.45
    return mat


def plain_material(name: str, marker: str, color: tuple) -> bpy.types.Material:
    """The add-on's own plain material ``name`` (tagged ``marker``; a user's material of the
    same name is left alone and a new one is made beside it)."""
    mat = _reused(name, marker)
    if mat is not None:
        return mat
    mat = _new_material(name, marker)
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = color
        bsdf.inputs["Roughness"].default_value = 0.3
    mat.diffuse_color = color
    return mat


def nodal_material(name: str = "FlatBundle Nodal") -> bpy.types.Material:
    """A plain magenta material for nodal curves."""
    return plain_material(name, "flatbundle_nodal", NODAL)


def curve_object(name: str, arrays: dict[str, np.ndarray], radius: float,
                 coll: bpy.types.Collection) -> bpy.types.Object | None:
    """The nodal curves (arrays ``curve_vertices``, ``curve_indices``, ``curve_offsets``,
    ``curve_closed``) as one poly-spline curve object with a round bevel of ``radius``."""
    V = np.asarray(arrays["curve_vertices"], dtype=np.float64).reshape(-1, 3)
    idx = np.asarray(arrays["curve_indices"], dtype=np.int64)
    off = np.asarray(arrays["curve_offsets"], dtype=np.int64)
    closed = np.asarray(arrays["curve_closed"], dtype=bool)
    if len(off) < 2:
        return None
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions = "3D"
    cu.bevel_depth = float(radius)
    cu.bevel_resolution = 3
    cu.use_fill_caps = True
    for a, b, cyclic in zip(off[:-1], off[1:], closed, strict=True):  # one spline per curve
        pts = V[idx[a:b]]
        if len(pts) < 2:
            continue
        sp = cu.splines.new("POLY")
        sp.points.add(len(pts) - 1)
        sp.points.foreach_set("co", np.hstack([pts, np.ones((len(pts), 1))]).ravel())
        sp.use_cyclic_u = bool(cyclic)
    cu.materials.append(nodal_material())
    obj = bpy.data.objects.new(name, cu)
    coll.objects.link(obj)
    return obj


def tube_material(name: str = "FlatBundle Tube") -> bpy.types.Material:
    """A plain grey material for knot tubes and obstacles."""
    return plain_material(name, "flatbundle_tube", (0.6, 0.6, 0.62, 1.0))


def wire_material(name: str = "FlatBundle Container") -> bpy.types.Material:
    """A dark material for the container's wireframe (box or ball)."""
    return plain_material(name, "flatbundle_container", (0.15, 0.15, 0.17, 1.0))


def find_output(source: str) -> bpy.types.Collection | None:
    """The output collection of a source (tagged with its name), if any."""
    for coll in bpy.data.collections:
        if coll.get(SOURCE_KEY) == source:
            return coll
    return None


def made_objects(coll: bpy.types.Collection) -> list[bpy.types.Object]:
    """The objects the add-on's last run made in ``coll`` and that are still in it: listed in
    the collection (``MADE_LIST``, pointers, so a user's duplicate is not listed) and marked
    with that run's id (``RUN_KEY``)."""
    run = coll.get(RUN_KEY)
    listed = coll.get(MADE_LIST) or []
    inside = set(coll.objects)
    return [obj for obj in listed
            if obj is not None and obj in inside and run is not None and obj.get(RUN_KEY) == run]


def _delete(objects: list) -> None:
    """Delete objects the add-on made, with their mesh or curve data when it carries the
    add-on's run mark and nothing else uses it."""
    for obj in objects:
        data = obj.data
        bpy.data.objects.remove(obj, do_unlink=True)
        if isinstance(data, bpy.types.Mesh) and data.users == 0 and data.get(RUN_KEY):
            bpy.data.meshes.remove(data)
        elif isinstance(data, bpy.types.Curve) and data.users == 0 and data.get(RUN_KEY):
            bpy.data.curves.remove(data)


def remove_output(source: str, keep: tuple = ()) -> bpy.types.Collection | None:
    """Delete the objects (and their unused mesh data) a previous run made for ``source``;
    nothing else: objects the user put into the collection, child collections and the objects
    in ``keep`` (the source) stay. Returns the collection if anything of the user's is left
    in it (it is reused), else removes it and returns None."""
    coll = find_output(source)
    if coll is None:
        return None
    _delete([obj for obj in made_objects(coll) if obj not in keep])
    if len(coll.objects) or len(coll.children):
        return coll
    bpy.data.collections.remove(coll)
    return None


def class_label(generators: list[str], holonomy: list[int] | None) -> str:
    """Short name of the bundle class: 'flip A,B' when the generators are named by loops
    ("flip around A"), else 'flip 1,2' by generator number, or 'trivial'."""
    if not generators:
        return "trivial"
    hol = [1] * len(generators) if holonomy is None else list(holonomy)
    prefix = "flip around "
    named = all(g.startswith(prefix) and "," not in g for g in generators)
    flipped = [g[len(prefix):] if named else str(i + 1)
               for i, (g, h) in enumerate(zip(generators, hol, strict=False)) if h]
    return "trivial" if not flipped else "flip " + ",".join(flipped)


def build_output(scene: bpy.types.Scene, source: str, summary: dict,
                 arrays: dict[str, np.ndarray], holonomy: list[int] | None,
                 show_tube: bool = True, show_box: bool = True,
                 keep: tuple = (), curve_radius: float = 0.004
                 ) -> dict[str, bpy.types.Object]:
    """Replace ``source``'s previous output (only what the add-on made, never ``keep``) by
    this run's objects, in the source's collection; return them by role. ``curve_radius``:
    the nodal curves' bevel, relative to the domain's bounding box diagonal."""
    coll = remove_output(source, keep)
    if coll is None:
        coll = bpy.data.collections.new(f"FlatBundle {source}")
        coll[SOURCE_KEY] = source
    if coll not in scene.collection.children_recursive:  # new, or unlinked by the user
        scene.collection.children.link(coll)
    run = uuid.uuid4().hex
    made: dict[str, bpy.types.Object] = {}
    label = class_label(summary.get("generators", []), holonomy)
    phases = (summary.get("character") or {}).get("phases")
    if phases is not None:
        label = "phase " + ",".join(f"{x:.3g}" for x in phases)

    def add(key: str, name: str, material, topology: dict | None = None) -> None:
        me = mesh_from_arrays(name, arrays[f"{key}_vertices"], arrays[f"{key}_triangles"],
                              sharp_edges=arrays.get(f"{key}_seam"))
        me.materials.append(material)
        obj = bpy.data.objects.new(name, me)
        if topology is not None:
            obj["flatbundle_topology"] = str(topology)
        coll.objects.link(obj)
        made[key] = obj

    try:
        if "surface_vertices" in arrays and len(arrays["surface_triangles"]):
            add("surface", f"{source} surface ({label})", two_sided_material(),
                summary.get("surface", {}))
        if "curve_vertices" in arrays and len(arrays["curve_vertices"]):
            obj = curve_object(f"{source} nodal curves ({label})", arrays,
                               curve_radius * _diagonal(arrays), coll)
            if obj is not None:
                obj["flatbundle_nodal"] = str(summary.get("nodal", {}))
                made["curves"] = obj
        if show_tube and "tube_vertices" in arrays:
            add("tube", f"{source} tube", tube_material())
        if "cut_vertices" in arrays and len(arrays["cut_triangles"]):
            add("cut", f"{source} cut ({label})", cut_material(), summary.get("cut", {}))
        if "cocycle_vertices" in arrays and len(arrays["cocycle_triangles"]):
            add("cocycle", f"{source} cocycle ({label})",
                plain_material("FlatBundle Cocycle", "flatbundle_cocycle", COCYCLE),
                summary.get("cocycle", {}))
        if show_box and "ball" in arrays:
            made["ball"] = wire_sphere(f"{source} ball", arrays["ball"], coll)
        elif show_box and "box" in arrays:
            made["box"] = wire_box(f"{source} box", arrays["box"], coll)
    except BaseException:  # a failed build leaves none of its objects behind
        for obj in made.values():
            obj[RUN_KEY] = obj.data[RUN_KEY] = run
        _delete(list(made.values()))
        remove_output(source, keep)  # and the collection, if this run made it
        raise
    for obj in made.values():
        obj[RUN_KEY] = run
        obj.data[RUN_KEY] = run
    coll[RUN_KEY] = run
    coll[MADE_LIST] = list(made.values())
    return made


def _diagonal(arrays: dict[str, np.ndarray]) -> float:
    """Bounding box diagonal of the domain (its box, ball or the curves themselves)."""
    if "box" in arrays:
        lo, hi = np.asarray(arrays["box"], dtype=np.float64)
        return float(np.linalg.norm(hi - lo))
    if "ball" in arrays:
        return 2.0 * float(np.asarray(arrays["ball"])[3]) * np.sqrt(3.0)
    V = np.asarray(arrays["curve_vertices"], dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(V.max(0) - V.min(0))) or 1.0


def sphere_quads(segments: int = 24, rings: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Unit UV sphere: (2 + segments (rings - 1), 3) vertices (poles first) and faces as
    (f, 4) quads (triangles at the poles repeat their last vertex; see :func:`wire_sphere`)."""
    theta = np.pi * np.arange(1, rings) / rings  # polar angle of the inner rings
    phi = 2 * np.pi * np.arange(segments) / segments
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring = np.stack([st * np.cos(phi), st * np.sin(phi),
                     np.broadcast_to(ct, (rings - 1, segments))], axis=-1).reshape(-1, 3)
    verts = np.vstack([[0, 0, 1], [0, 0, -1], ring])
    j = np.arange(segments)
    jn = (j + 1) % segments
    r = np.arange(rings - 2)[:, None]
    a = 2 + r * segments + j
    b = 2 + r * segments + jn
    quads = np.stack([a, a + segments, b + segments, b], axis=-1).reshape(-1, 4)
    last = 2 + (rings - 2) * segments
    top = np.stack([np.zeros(segments, int), 2 + j, 2 + jn], axis=1)
    bottom = np.stack([np.ones(segments, int), last + jn, last + j], axis=1)
    return verts, (quads, np.vstack([top, bottom]))


def wire_sphere(name: str, center_radius: np.ndarray, coll: bpy.types.Collection
                ) -> bpy.types.Object:
    """The container ball (center, radius) as a renderable lat-long wireframe."""
    c = np.asarray(center_radius, dtype=np.float64)
    verts, (quads, tris) = sphere_quads()
    v = (c[:3] + c[3] * verts).astype(np.float32)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(v))
    me.vertices.foreach_set("co", v.ravel())
    loops = np.concatenate([quads.ravel(), tris.ravel()]).astype(np.int32)
    sizes = np.concatenate([np.full(len(quads), 4), np.full(len(tris), 3)]).astype(np.int32)
    me.loops.add(len(loops))
    me.loops.foreach_set("vertex_index", loops)
    me.polygons.add(len(sizes))
    me.polygons.foreach_set("loop_start", (np.cumsum(sizes) - sizes).astype(np.int32))
    me.update(calc_edges=True)
    me.validate(clean_customdata=False)
    me.materials.append(wire_material())
    obj = bpy.data.objects.new(name, me)
    mod = obj.modifiers.new("Wire", "WIREFRAME")
    mod.thickness = 0.004 * 2 * float(c[3])
    mod.use_even_offset = True
    coll.objects.link(obj)
    return obj


BOX_QUADS = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3],
                      [0, 4, 6, 2], [1, 3, 7, 5]], dtype=np.int32)


def wire_box(name: str, lo_hi: np.ndarray, coll: bpy.types.Collection) -> bpy.types.Object:
    """The box as thin beams (a quad cube with a Wireframe modifier), so it also renders."""
    corners = box_corners(lo_hi)
    me = bpy.data.meshes.new(name)
    me.vertices.add(8)
    me.vertices.foreach_set("co", corners.astype(np.float32).ravel())
    me.loops.add(24)
    me.loops.foreach_set("vertex_index", BOX_QUADS.ravel())
    me.polygons.add(6)
    me.polygons.foreach_set("loop_start", np.arange(0, 24, 4, dtype=np.int32))
    me.update(calc_edges=True)
    me.materials.append(wire_material())
    obj = bpy.data.objects.new(name, me)
    mod = obj.modifiers.new("Wire", "WIREFRAME")
    mod.thickness = 0.004 * float(np.linalg.norm(corners[7] - corners[0]))
    mod.use_even_offset = True
    coll.objects.link(obj)
    return obj
