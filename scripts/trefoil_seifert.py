"""Trefoil spanning surface, headless: a .blend and a Cycles CPU render.

Runs unchanged in the bpy module and in Blender:

    .venv/bin/python scripts/trefoil_seifert.py [--preset trefoil-elongated] [--resolution preview]
                                                [--out demo_out] [--samples 16] [--size 480]
    blender -b --python scripts/trefoil_seifert.py -- [same options]

It registers the add-on if it is not enabled, runs ``flatbundle.compute`` on the preset (mesh the
knot complement in a box, flip the sign around the knot, lowest eigenfunction, its zero surface),
and writes ``OUT/<preset>.blend`` and ``OUT/<preset>.png`` showing the knot tube, the wire box and
the two-sided surface. It prints the surface topology as one JSON line.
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


def ensure_addon() -> None:
    """Use the installed extension if enabled; else load this checkout as ``flatbundle``."""
    if hasattr(bpy.types.Scene, "flatbundle"):
        return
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
    ap.add_argument("--size", type=int, default=480, help="image width in pixels (default 480)")
    return ap.parse_args(argv)


def look_at(obj: bpy.types.Object, target) -> None:
    from mathutils import Vector

    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


def stage_and_render(box, out_png: Path, samples: int, width: int) -> None:
    """Camera and lights framing the box; a small Cycles CPU render."""
    import numpy as np

    scene = bpy.context.scene
    lo, hi = (np.asarray(b, float) for b in box)
    center, diag = 0.5 * (lo + hi), float(np.linalg.norm(hi - lo))
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 40
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = center + diag * np.array([0.55, -0.95, 0.6])
    look_at(cam, center)
    scene.camera = cam
    for name, off, energy in (("Key", (1.0, -0.6, 1.2), 4.0), ("Fill", (-1.0, -0.4, 0.3), 1.5)):
        light_data = bpy.data.lights.new(name, "SUN")
        light_data.energy = energy
        light = bpy.data.objects.new(name, light_data)
        scene.collection.objects.link(light)
        light.location = center + diag * np.asarray(off)
        look_at(light, center)
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.color = (0.8, 0.8, 0.82)
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.render.resolution_x = width
    scene.render.resolution_y = int(width * 3 / 4)
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(out_png)
    bpy.ops.render.render(write_still=True)


def main() -> int:
    args = parse_args()
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    ensure_addon()
    s = bpy.context.scene.flatbundle
    s.source, s.preset = "PRESET", args.preset
    s.use_preset_resolution, s.resolution = False, args.resolution
    s.show_tube = s.show_box = True
    t0 = time.perf_counter()
    bpy.ops.flatbundle.compute()
    seconds = time.perf_counter() - t0
    coll = next(c for c in bpy.data.collections if c.get("flatbundle_source") == args.preset)
    box_obj = next(o for o in coll.objects if o.name.endswith(" box"))
    import numpy as np

    corners = np.array([v.co[:] for v in box_obj.data.vertices])
    t1 = time.perf_counter()
    stage_and_render((corners.min(0), corners.max(0)), out / f"{args.preset}.png",
                     args.samples, args.size)
    bpy.ops.wm.save_as_mainfile(filepath=str(out / f"{args.preset}.blend"))
    report = {"preset": args.preset, "resolution": args.resolution, "tets": s.mesh_tets,
              "eigenvalue": s.eigenvalues[s.eigen].value if len(s.eigenvalues) else math.nan,
              "euler_characteristic": s.euler_characteristic,
              "boundary_loops": s.boundary_loops, "orientable": s.orientable, "genus": s.genus,
              "compute_seconds": round(seconds, 2),
              "render_seconds": round(time.perf_counter() - t1, 2),
              "blend": str(out / f"{args.preset}.blend"), "png": str(out / f"{args.preset}.png")}
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    code = main()
    if not bpy.app.binary_path or "--python" not in sys.argv:
        sys.exit(code)
