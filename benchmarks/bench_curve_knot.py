"""A knot drawn as a curve in Blender to its spanning surface (issue 10: ≤ 5 s at preview).

Headless ``bpy``: a 12-point Bezier trefoil (sin t + 2 sin 2t, cos t − 2 cos 2t, −2.5 sin 3t;
automatic handles, ``resolution_u`` 8, bevel depth 0.2) is the active object, the domain the
complement of its tube in a box, and ``bpy.ops.flatbundle.compute()`` runs twice: cold (an
empty mesh cache, a fresh ``$FLATBUNDLE_CACHE``) and with the mesh cached. With ``--preset``
the preset ``trefoil-elongated`` (the same knot, tube radius 0.4) runs the same way for
comparison. Prints wall and CPU seconds (the job runs in Blender's process), tets, the mesher,
and the surface's topology: a Seifert surface of the trefoil has one boundary loop, is
orientable, genus 1, χ = −1.

Run: ``OMP_NUM_THREADS=1 PYTHONPATH=... .venv/bin/python benchmarks/bench_curve_knot.py
[--resolution preview] [--bevel 0.2] [--preset] [--once]``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np


def trefoil_curve(bpy, bevel: float, points: int = 12, elongation: float = 2.5):
    """The benchmark's Bezier trefoil as the active object."""
    cu = bpy.data.curves.new("Trefoil", "CURVE")
    cu.dimensions, cu.resolution_u, cu.bevel_depth = "3D", 8, bevel
    t = np.linspace(0, 2 * np.pi, points, endpoint=False)
    P = np.stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t),
                  -elongation * np.sin(3 * t)], 1)
    sp = cu.splines.new("BEZIER")
    sp.bezier_points.add(len(P) - 1)
    sp.bezier_points.foreach_set("co", P.ravel())
    for b in sp.bezier_points:
        b.handle_left_type = b.handle_right_type = "AUTO"
    sp.use_cyclic_u = True
    obj = bpy.data.objects.new("Trefoil", cu)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    return obj


def run(bpy, source: str, resolution: str, bevel: float) -> dict:
    """One ``compute`` on a fresh scene: seconds, tets, mesher, topology."""
    bpy.ops.wm.read_homefile(use_empty=True)
    s = bpy.context.scene.flatbundle
    if source == "curve":
        trefoil_curve(bpy, bevel)
        s.source, s.domain = "OBJECT", "BOX"
    else:
        s.source, s.preset = "PRESET", source
        s.use_preset_resolution = False
    s.resolution, s.k = resolution, 4
    t0, c0 = time.perf_counter(), time.process_time()
    result = bpy.ops.flatbundle.compute()
    return {"source": source, "result": sorted(result),
            "wall_s": round(time.perf_counter() - t0, 2),
            "cpu_s": round(time.process_time() - c0, 2), "tets": s.mesh_tets,
            "mesher": s.mesher, "chi": s.euler_characteristic, "loops": s.boundary_loops,
            "orientable": s.orientable, "genus": s.genus, "components": s.components}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--resolution", default="preview")
    ap.add_argument("--bevel", type=float, default=0.2)
    ap.add_argument("--preset", action="store_true",
                    help="also the preset trefoil-elongated (tube radius 0.4)")
    ap.add_argument("--once", action="store_true",
                    help="the cold run only (to time the whole process from outside)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="flatbundle-bench-cache-") as cache:
        os.environ["FLATBUNDLE_CACHE"] = cache  # cold: an empty mesh cache
        import bpy

        import flatbundle

        flatbundle.register()
        sources = ["curve"] + (["trefoil-elongated"] if a.preset else [])
        for src in sources:
            for state in ("cold",) if a.once else ("cold", "cached"):
                row = run(bpy, src, a.resolution, a.bevel)
                print(json.dumps({"state": state, "resolution": a.resolution, **row}),
                      flush=True)
        flatbundle.unregister()


if __name__ == "__main__":
    main()
