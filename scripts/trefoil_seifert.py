"""Trefoil spanning surface, headless: a .blend and a Cycles CPU render.

Runs unchanged in the bpy module and in Blender:

    .venv/bin/python scripts/trefoil_seifert.py [--preset trefoil-elongated] [--resolution preview]
                                                [--out demo_out] [--samples 16] [--size 1280]
                                                [--flip A B | --holonomy 1,0] [--eigen 1]
                                                [--cut --phi 0.25] [--container auto]
    blender -b --python scripts/trefoil_seifert.py -- [same options]

It registers the add-on if it is not enabled, runs ``flatbundle.compute`` on the preset (mesh the
knot complement in a box, flip the sign around the knot, lowest eigenfunction, its zero surface),
and writes ``OUT/<preset>.blend`` and ``OUT/<preset>.png`` showing the knot tube, the wire box and
the two-sided surface. It prints the surface topology as one JSON line.

``--phase θ`` (turns) chooses the complex bundle with holonomy e^{2πiθ} around every meridian
instead (the panel's U(1) Phases): the output is the eigenfunction's nodal curves as tubes (or
the surface at θ = ½), written to ``OUT/<preset>_phase<θ>.png``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

import bpy

REPO = Path(__file__).resolve().parents[1]


def ensure_addon() -> bool:
    """Use the installed extension if enabled; else load this checkout as ``flatbundle`` and
    register it (then True: the caller unregisters it before exit, since the bpy 4.2 module
    crashes at exit freeing a panel that is still registered)."""
    if hasattr(bpy.types.Scene, "flatbundle"):
        return False
    if "flatbundle" not in sys.modules:
        try:
            import flatbundle  # noqa: F401  (dev environment: editable install)
        except ImportError:  # Blender without the extension: load the checkout, no sys.path edit
            spec = importlib.util.spec_from_file_location(
                "flatbundle", REPO / "__init__.py", submodule_search_locations=[str(REPO)])
            mod = importlib.util.module_from_spec(spec)
            sys.modules["flatbundle"] = mod
            spec.loader.exec_module(mod)
    sys.modules["flatbundle"].register()
    return True


def parse_args() -> argparse.Namespace:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    if bpy.app.binary_path and "--python" in sys.argv and "--" not in sys.argv:
        argv = []  # blender -b --python x.py: Blender's own arguments are not ours
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="trefoil-elongated",
                    help="preset name (default: trefoil-elongated, whose surface is the Seifert "
                         "surface; the round \"trefoil\" gives a non-orientable band)")
    ap.add_argument("--resolution", default="preview",
                    help="coarse | preview | default | fine (default: preview)")
    ap.add_argument("--out", default=str(REPO / "demo_out"), help="output folder")
    ap.add_argument("--samples", type=int, default=16, help="Cycles samples (default 16)")
    ap.add_argument("--size", type=int, default=1280,
                    help="image width in pixels; the height is 3/4 of it (default 1280)")
    ap.add_argument("--name", default=None,
                    help="output file stem (default: the preset, with the phase/eigen/cut)")
    ap.add_argument("--flip", nargs="*", default=None, metavar="LOOP",
                    help="the class: flip the sign around exactly these generators (by their "
                         "loop names, e.g. --flip A B; --flip alone is the trivial bundle)")
    ap.add_argument("--holonomy", default=None,
                    help="the class as 0/1 per generator, comma-separated (e.g. 1,0)")
    ap.add_argument("--cut", action="store_true",
                    help="also compute and show the harmonic cut of the class (green)")
    ap.add_argument("--phi", type=float, default=0.5,
                    help="level of the harmonic cut, mod 1 (default 0.5)")
    ap.add_argument("--cocycle", action="store_true",
                    help="also draw the dual one-form: the interior triangles on which the "
                         "class's Z2 cocycle is 1 (violet; paper Fig. 5, upper left)")
    ap.add_argument("--container", choices=("auto", "show", "hide"), default="auto",
                    help="the box or ball: auto shows a box as a thin light outline and leaves "
                         "a ball out (it would cover the scene)")
    ap.add_argument("--azimuth", type=float, default=300.0,
                    help="camera azimuth in degrees from -y (default 300)")
    ap.add_argument("--elevation", type=float, default=30.0,
                    help="camera elevation in degrees above the xy plane (default 30)")
    ap.add_argument("--phase", type=float, default=None,
                    help="U(1) phase in turns around every meridian: nodal curves of the "
                         "complex bundle (default: the real twisted bundle's surface)")
    ap.add_argument("--curve-radius", type=float, default=0.006,
                    help="nodal curve tube radius relative to the box diagonal")
    ap.add_argument("--eigen", type=int, default=None,
                    help="eigenfunction index (default: the preset's)")
    ap.add_argument("--crossings", choices=("resolve", "raw"), default="resolve",
                    help="near-crossings of the zero set decided one way (default) or the raw "
                         "zero set (the panel's Resolve Crossings)")
    ap.add_argument("--with-surface", action="store_true",
                    help="with --phase: also show the zero surface of the real bundle (phase "
                         "1/2) see-through, for comparison")
    ap.add_argument("--tube-alpha", type=float, default=None,
                    help="opacity of the knot tube in the render (default 0.45; 0.15 for a "
                         "solid's boundary, which surrounds the surface)")
    return ap.parse_args(argv)


def look_at(obj: bpy.types.Object, target) -> None:
    from mathutils import Vector

    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


def view_direction(azimuth: float, elevation: float):
    """Unit vector from the scene centre towards the camera (degrees; azimuth from -y)."""
    import numpy as np

    a, e = np.radians(azimuth), np.radians(elevation)
    return np.array([np.sin(a) * np.cos(e), -np.cos(a) * np.cos(e), np.sin(e)])


def fit_distance(points, center, direction, lens: float, sensor: float, aspect: float,
                 fill: float = 0.92) -> float:
    """Smallest camera distance along ``direction`` at which every point is in the frame
    (pinhole model: |x| <= fill * depth * sensor / (2 lens), |y| <= the same * aspect)."""
    import numpy as np

    d = direction / np.linalg.norm(direction)
    right = np.cross(d, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    q = np.asarray(points, float) - center
    kx = fill * sensor / (2 * lens)
    ky = kx * aspect
    along = q @ d
    return float(np.max(along + np.maximum(np.abs(q @ right) / kx, np.abs(q @ up) / ky)))


def material_colour(mat: bpy.types.Material, rgba, alpha: float = 1.0,
                    roughness: float | None = None) -> None:
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = rgba
        bsdf.inputs["Alpha"].default_value = alpha
        if roughness is not None:
            bsdf.inputs["Roughness"].default_value = roughness
    mat.diffuse_color = rgba


def stage_and_render(coll: bpy.types.Collection, out_png: Path, samples: int, width: int,
                     azimuth: float = 300.0, elevation: float = 30.0,
                     tube_alpha: float | None = None, extra: list | None = None,
                     solid: bool = False, outline: bool = False) -> None:
    """Camera framing the knot and its surface (the wire box may be cropped), from a side where
    the Seifert surface shows both of its sides (orange front, blue back); key, rim and under
    lights and a light-grey world; the tube is dark and semi-transparent so the surface is not
    hidden behind it (copies of the add-on's materials: the add-on's own stay as they are)."""
    import numpy as np

    scene = bpy.context.scene
    objs = {o.name.rsplit(" ", 1)[-1]: o for o in coll.objects}
    container = objs.get("box") or objs.get("ball")
    if container is not None:
        corners = np.array([v.co[:] for v in container.data.vertices])
    else:  # a solid (no container): frame everything the run added
        corners = np.vstack([np.array([v.co[:] for v in o.data.vertices])
                             for o in coll.objects if o.type == "MESH" and len(o.data.vertices)])
    center = 0.5 * (corners.min(0) + corners.max(0))
    diag = float(np.linalg.norm(corners.max(0) - corners.min(0)))
    aspect = 3 / 4
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens, cam_data.sensor_width, cam_data.sensor_fit = 50, 36.0, "HORIZONTAL"
    cam_data.clip_end = 20 * diag
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    d = view_direction(azimuth, elevation)
    # frame the knot and its surface (the box's far edges and corners may leave the frame)
    shown = [np.array([v.co[:] for v in o.data.vertices]) for k, o in objs.items()
             if o.type == "MESH" and (k in ("tube", ")") or "surface" in o.name
                                      or " cut " in o.name)]
    shown += [np.array([p.co[:3] for sp in o.data.splines for p in sp.points])
              for o in coll.objects if o.type == "CURVE" and len(o.data.splines)]
    shown += [np.array([v.co[:] for v in o.data.vertices]) for o in extra or []]
    pts = np.vstack(shown) if shown else corners
    center = 0.5 * (pts.min(0) + pts.max(0))  # the surface and tube in the middle of the frame
    dist = fit_distance(pts, center, d, cam_data.lens, 36.0, aspect, fill=0.75)
    cam.location = center + d * max(dist, fit_distance(corners, center, d, cam_data.lens,
                                                       36.0, aspect, fill=1.7))
    look_at(cam, center)
    scene.camera = cam
    for name, az, el, energy, angle in (("Key", azimuth - 40, elevation + 20, 3.5, 8.0),
                                        ("Rim", azimuth + 150, 15.0, 2.0, 15.0),
                                        ("Under", azimuth + 60, -60.0, 1.0, 30.0)):
        light_data = bpy.data.lights.new(name, "SUN")
        light_data.energy = energy
        light_data.angle = np.radians(angle)
        light = bpy.data.objects.new(name, light_data)
        scene.collection.objects.link(light)
        light.location = center + diag * view_direction(az, el)
        look_at(light, center)
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.color = (0.9, 0.9, 0.92)
    bg = world.node_tree.nodes.get("Background") if world.node_tree else None
    if bg is not None:
        bg.inputs["Color"].default_value = (0.92, 0.92, 0.94, 1.0)
        bg.inputs["Strength"].default_value = 0.8
    tube = objs.get("tube")
    if tube is not None and tube.active_material is not None:
        mat = tube.active_material.copy()  # the add-on's shared material stays as it is
        mat.name = "Demo Tube"
        if solid:  # a solid: a faint matte boundary, its sharp edges drawn dark
            material_colour(mat, (0.62, 0.72, 0.86, 1.0),
                            alpha=0.1 if tube_alpha is None else tube_alpha, roughness=1.0)
            if outline:  # a voxel solid: its corners and holes as dark edges
                feature_edges_object(tube, 0.0035 * diag)
        else:
            material_colour(mat, (0.08, 0.08, 0.09, 1.0),
                            alpha=0.45 if tube_alpha is None else tube_alpha, roughness=0.25)
        tube.data.materials[0] = mat
    for cut in (o for o in coll.objects if " cut " in o.name and o.active_material):
        mat = cut.active_material.copy()  # readable: a bluish green, nearly opaque
        mat.name = "Demo Cut"
        material_colour(mat, (0.0, 0.62, 0.36, 1.0), alpha=1.0, roughness=0.5)
        cut.data.materials[0] = mat
    if container is not None and container.active_material is not None:
        mat = container.active_material.copy()
        mat.name = "Demo Box"
        material_colour(mat, (0.55, 0.56, 0.6, 1.0))  # a thin, light outline
        container.data.materials[0] = mat
        for mod in container.modifiers:
            if mod.type == "WIREFRAME":
                mod.thickness = 0.003 * diag
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.max_bounces = 6
    scene.cycles.transparent_max_bounces = 8
    scene.cycles.use_denoising = bool(getattr(bpy.app.build_options, "openimagedenoise", False))
    scene.view_settings.view_transform = "Standard"
    scene.render.resolution_x = width
    scene.render.resolution_y = int(width * aspect)
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(out_png)
    bpy.ops.render.render(write_still=True)


def feature_edges_object(obj: bpy.types.Object, radius: float, angle_deg: float = 35.0
                         ) -> bpy.types.Object:
    """The sharp edges of a solid's boundary (dihedral angle above ``angle_deg``, and open
    edges) as thin dark triangular prisms, a new object in ``obj``'s collections: the outline
    that makes a voxel solid's corners and holes readable through its translucent boundary."""
    import numpy as np

    me = obj.data
    me.calc_loop_triangles()
    V = np.empty(3 * len(me.vertices))
    me.vertices.foreach_get("co", V)
    V = V.reshape(-1, 3) @ np.array(obj.matrix_world)[:3, :3].T + np.array(
        obj.matrix_world)[:3, 3]
    F = np.empty(3 * len(me.loop_triangles), dtype=np.int64)
    me.loop_triangles.foreach_get("vertices", F)
    F = F.reshape(-1, 3)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-300
    E = np.sort(np.stack([F, np.roll(F, -1, 1)], 2).reshape(-1, 2), 1)
    face = np.repeat(np.arange(len(F)), 3)
    uE, inv, cnt = np.unique(E, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    order = np.argsort(inv, kind="stable")
    first = np.searchsorted(inv[order], np.arange(len(uE)))
    f0 = face[order[first]]
    f1 = face[order[np.minimum(first + 1, len(order) - 1)]]
    cosang = np.einsum("ij,ij->i", n[f0], n[f1])
    sharp = (cnt != 2) | (cosang < np.cos(np.radians(angle_deg)))
    a, b = V[uE[sharp, 0]], V[uE[sharp, 1]]
    d = b - a
    d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-300
    helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(d, u)
    ang = 2 * np.pi * np.arange(3) / 3
    ring = radius * (np.cos(ang)[None, :, None] * u[:, None] + np.sin(ang)[None, :, None]
                     * w[:, None])  # (e,3,3)
    P = np.concatenate([a[:, None] + ring, b[:, None] + ring], 1).reshape(-1, 3)
    k = np.arange(3)
    quad = np.stack([k, (k + 1) % 3, 3 + (k + 1) % 3, 3 + k], 1)  # 3 side quads per prism
    faces = (quad[None] + 6 * np.arange(len(a))[:, None, None]).reshape(-1, 4)
    mesh = bpy.data.meshes.new(f"{obj.name} edges")
    mesh.from_pydata(P.tolist(), [], faces.tolist())
    out = bpy.data.objects.new(f"{obj.name} edges", mesh)
    mat = bpy.data.materials.new("Demo Solid Edges")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    material_colour(mat, (0.06, 0.08, 0.12, 1.0), roughness=0.6)
    mesh.materials.append(mat)
    for c in obj.users_collection:
        c.objects.link(out)
    return out


def reference_surface(s) -> bpy.types.Object:
    """Compute the phase-1/2 (real bundle) zero surface and keep a see-through copy of it in a
    collection of its own (the next compute replaces the add-on's output)."""
    for p in s.phases:
        p.value = 0.5
    bpy.ops.flatbundle.compute()
    src = next(c for c in bpy.data.collections if c.get("flatbundle_source") == s.preset)
    surf = next(o for o in src.objects if "surface" in o.name)
    ref = surf.copy()
    ref.data = surf.data.copy()
    ref.name = f"{s.preset} surface at phase 1/2 (reference)"
    mat = bpy.data.materials.new("Demo Reference Surface")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    material_colour(mat, (0.95, 0.55, 0.15, 1.0), alpha=0.35, roughness=0.5)
    ref.data.materials.clear()
    ref.data.materials.append(mat)
    coll = bpy.data.collections.new("Reference")
    bpy.context.scene.collection.children.link(coll)
    coll.objects.link(ref)
    return ref


def preset_domain(name: str) -> dict:
    """The preset's [domain] table ({} for an unknown preset: the add-on says why later)."""
    from flatbundle.core.app.presets import load_preset

    try:
        return dict(load_preset(name).raw.get("domain", {}))
    except Exception:
        return {}


def preset_has_ball(name: str) -> bool:
    return preset_domain(name).get("container") == "ball"


def loop_name(label: str) -> str:
    """'flip around A' -> 'A' (the panel's generator label -> the loop's name)."""
    return label.removeprefix("flip around ")


def choose_class(s, flip: list[str] | None, holonomy: str | None) -> None:
    """Set the analyzed generators' flips: by loop name, or 0/1 per generator."""
    labels = [loop_name(g.label) for g in s.generators]
    if holonomy is not None:
        bits = [int(b) for b in holonomy.split(",")]
        if len(bits) != len(labels):
            raise SystemExit(f"--holonomy needs {len(labels)} values (generators: {labels})")
    else:
        unknown = sorted(set(flip) - set(labels))
        if unknown:
            raise SystemExit(f"--flip: no generator {unknown}; the generators are {labels}")
        bits = [int(label in flip) for label in labels]
    for g, b in zip(s.generators, bits, strict=True):
        g.flip = bool(b)


def cocycle_object(preset: str, resolution: str, flips: list[str]) -> bpy.types.Object:
    """The interior triangles where the class's cocycle ω is −1 (phase ½), as a violet mesh
    object (the same cached mesh and Z2 basis as the add-on's compute)."""
    from flatbundle.core.app.cocycle import cocycle_surface
    from flatbundle.core.app.source_spec import open_source

    pipe = open_source(preset, resolution).pipeline()
    h = pipe.resolve(flip=flips) if flips else pipe.default_class
    coc = cocycle_surface(pipe.mesh, pipe.bundle(h).phase)
    me = bpy.data.meshes.new(f"{preset} cocycle")
    me.from_pydata(coc.vertices.tolist(), [], coc.triangles.tolist())
    obj = bpy.data.objects.new(f"{preset} cocycle ({len(coc.triangles)} triangles)", me)
    mat = bpy.data.materials.new("Demo Cocycle")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    material_colour(mat, (0.45, 0.2, 0.75, 1.0), alpha=0.6, roughness=0.6)
    me.materials.append(mat)
    coll = bpy.data.collections.new("Cocycle")
    bpy.context.scene.collection.children.link(coll)
    coll.objects.link(obj)
    return obj


def cut_report(coll) -> dict | None:
    cut = next((o for o in coll.objects if " cut " in o.name), None)
    return None if cut is None else {"object": cut.name, "triangles": len(cut.data.polygons)}


def main() -> int:
    args = parse_args()
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    registered = ensure_addon()
    try:
        report = compute_and_render(args, out)
    finally:
        if registered:
            sys.modules["flatbundle"].unregister()
    print(json.dumps(report))
    return 0


def compute_and_render(args: argparse.Namespace, out: Path) -> dict:
    """Compute the preset's surface, render it to OUT/PRESET.png and save OUT/PRESET.blend."""
    s = bpy.context.scene.flatbundle
    s.source, s.preset = "PRESET", args.preset
    s.use_preset_resolution, s.resolution = False, args.resolution
    s.show_tube = True
    s.show_box = args.container == "show" or (args.container == "auto"
                                              and not preset_has_ball(args.preset))
    s.show_cut, s.cut_phi = args.cut, args.phi % 1.0
    s.resolve_crossings = args.crossings == "resolve"
    t0 = time.perf_counter()
    stem = args.preset
    extra = []
    if args.eigen is not None:
        from flatbundle.core.app.query import settled_k

        # one eigenvalue past the one shown, to compare with (its multiplicity, its gap)
        s.k, s.eigen = settled_k(s.k, args.eigen, beyond=1), args.eigen
    if args.flip is not None or args.holonomy is not None:
        bpy.ops.flatbundle.analyze()
        choose_class(s, args.flip, args.holonomy)
        stem += "_" + ("-".join(loop_name(g.label) for g in s.generators if g.flip) or "trivial")
    if args.eigen is not None and args.phase is None:
        stem += f"_eigen{s.eigen}"
    if args.cut:
        stem += f"_cut{args.phi:g}"
    if args.phase is not None:
        if not s.analyzed:
            bpy.ops.flatbundle.analyze()
        s.use_phases, s.curve_radius = True, args.curve_radius
        stem = f"{stem}_phase{args.phase:g}" + (f"_eigen{s.eigen}" if s.eigen else "")
        if args.with_surface:
            extra.append(reference_surface(s))
        for p in s.phases:
            p.value = args.phase
    if args.cocycle:
        stem += "_cocycle"
    stem = args.name or stem
    bpy.ops.flatbundle.compute()
    if args.cocycle:
        extra.append(cocycle_object(args.preset, args.resolution,
                                    [loop_name(g.label) for g in s.generators if g.flip]))
    seconds = time.perf_counter() - t0
    coll = next(c for c in bpy.data.collections if c.get("flatbundle_source") == args.preset)
    t1 = time.perf_counter()
    stage_and_render(coll, out / f"{stem}.png", args.samples, args.size,
                     args.azimuth, args.elevation, args.tube_alpha, extra,
                     solid=preset_domain(args.preset).get("type", "").startswith("solid"),
                     outline=preset_domain(args.preset).get("type") == "solid-voxels")
    bpy.ops.wm.save_as_mainfile(filepath=str(out / f"{stem}.blend"))
    report = {"preset": args.preset, "resolution": args.resolution, "tets": s.mesh_tets,
              "eigenvalue": s.eigenvalues[s.eigen].value if len(s.eigenvalues) else math.nan,
              "euler_characteristic": s.euler_characteristic,
              "boundary_loops": s.boundary_loops, "orientable": s.orientable, "genus": s.genus,
              "class": [loop_name(g.label) for g in s.generators if g.flip], "section": s.section,
              "nodal_loops": s.nodal_loops, "nodal_arcs": s.nodal_arcs,
              "nodal_length": s.nodal_length, "status": s.status,
              "cut": cut_report(coll) if args.cut else None, "compute_seconds": round(seconds, 2),
              "render_seconds": round(time.perf_counter() - t1, 2),
              "blend": str(out / f"{stem}.blend"), "png": str(out / f"{stem}.png")}
    return report


if __name__ == "__main__":
    code = main()
    if not bpy.app.binary_path or "--python" not in sys.argv:
        sys.exit(code)
