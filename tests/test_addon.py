"""The Blender layer with the bpy module (issue 4, 'Must show').

bpy is imported only through the ``blender`` / ``bpy_module`` fixtures (conftest), so the core
tests never load it. In the bpy module INVOKE_DEFAULT runs execute() and timers never fire, so
the child-process runners are tested directly (start/submit, poll, cancel, stop).
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.bpy




ADDON_TYPES = ("FLATBUNDLE_OT_analyze", "FLATBUNDLE_OT_compute", "FLATBUNDLE_OT_clear_cache",
               "VIEW3D_PT_flatbundle")


# ---------------------------------------------------------------- helpers


@pytest.fixture(scope="module")
def ring_file(tmp_path_factory):
    """A box minus a square solid torus (structured, exact, no meshing): H_1 = Z."""
    from flatbundle.core.mesh.files import save_mesh
    from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells

    path = tmp_path_factory.mktemp("ring") / "ring.npz"
    save_mesh(carve_cells(box_mesh(9), 9, square_ring_cells(2, 6, 4)), path)
    return str(path)


@pytest.fixture(scope="module")
def ball_file(tmp_path_factory):
    """A structured cube: H_1 = 0."""
    from flatbundle.core.mesh.files import save_mesh
    from flatbundle.core.mesh.structured import box_mesh

    path = tmp_path_factory.mktemp("cube") / "cube.npz"
    save_mesh(box_mesh(4), path)
    return str(path)


def scene_state(bpy) -> tuple:
    """What a failed run must leave unchanged."""
    return (sorted(o.name for o in bpy.data.objects), sorted(c.name for c in bpy.data.collections),
            sorted(m.name for m in bpy.data.meshes), sorted(m.name for m in bpy.data.materials),
            sorted(c.name for c in bpy.data.curves))


def view3d_override(bpy) -> dict:
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    return {"window": win, "area": area}


def mesh_coords(obj) -> np.ndarray:
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    return co


def run_op(bpy, name: str):
    """Call an operator and return (result set, error text or None)."""
    op = getattr(bpy.ops.flatbundle, name)
    try:
        return op(), None
    except RuntimeError as exc:
        return None, str(exc)


class Layout:
    """A strict stand-in for bpy.types.UILayout: checks every prop, operator and icon name."""

    def __init__(self, bpy, log):
        self._bpy, self.log, self.enabled, self.active = bpy, log, True, True
        self._icons = bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items

    def _child(self, *a, **k):
        return Layout(self._bpy, self.log)

    row = column = box = grid_flow = split = _child

    def _icon(self, icon):
        assert icon == "NONE" or icon in self._icons, f"unknown icon {icon}"

    def label(self, text="", icon="NONE", **_):
        self._icon(icon)
        self.log.append(("label", text))

    def prop(self, data, name, icon="NONE", text=None, **_):
        self._icon(icon)
        assert name in data.bl_rna.properties, f"{data} has no property {name}"
        self.log.append(("prop", name))
        self.log.append(("prop-text", name, data.bl_rna.properties[name].name
                         if text is None else text))

    def operator(self, idname, icon="NONE", text=None, **_):
        from types import SimpleNamespace

        self._icon(icon)
        mod, op = idname.split(".")
        getattr(getattr(self._bpy.ops, mod), op).get_rna_type()  # raises if unknown
        self.log.append(("operator", idname, self.enabled))
        if text is not None:
            self.log.append(("operator-text", idname, text))
        return SimpleNamespace()  # the operator's properties, as the panel sets them


def draw_panel(bpy) -> list:
    log: list = []
    panel_cls = bpy.types.VIEW3D_PT_flatbundle
    fake = type("P", (), {"layout": Layout(bpy, log)})()
    with bpy.context.temp_override(**view3d_override(bpy)):
        panel_cls.draw(fake, bpy.context)
    return log


# ---------------------------------------------------------------- register / panel


def test_register_unregister_leaves_nothing(bpy_module):
    import flatbundle
    from flatbundle.flatbundle_addon import ops, props, registered_classes

    bpy = bpy_module
    classes = (*registered_classes(), *props.CLASSES)
    assert ops._stop_on_load in bpy.app.handlers.load_pre
    flatbundle.unregister()
    try:
        assert ops._stop_on_load not in bpy.app.handlers.load_pre
        assert not hasattr(bpy.types.Scene, "flatbundle")
        assert not any(cls.is_registered for cls in classes)
        for name in ADDON_TYPES:
            assert not hasattr(bpy.types, name), name
        with pytest.raises((KeyError, AttributeError, RuntimeError)):
            bpy.ops.flatbundle.compute.get_rna_type()
    finally:
        flatbundle.register()
    assert all(cls.is_registered for cls in classes)
    assert list(bpy.app.handlers.load_pre).count(ops._stop_on_load) == 1
    for name in ADDON_TYPES:
        assert hasattr(bpy.types, name), name
    assert bpy.ops.flatbundle.compute.get_rna_type().identifier == "FLATBUNDLE_OT_compute"
    # the operators push their own undo step (once, also headless): no UNDO flag
    assert "UNDO" not in bpy.types.FLATBUNDLE_OT_compute.bl_options


def test_every_property_has_a_tooltip(blender):
    from flatbundle.flatbundle_addon import props

    for cls in props.CLASSES:
        for prop in cls.bl_rna.properties:
            if prop.identifier not in ("rna_type", "name"):
                assert prop.description, f"{cls.__name__}.{prop.identifier} has no tooltip"


def test_choosing_a_preset_adopts_its_solver_settings(blender):
    """A preset names element order, eigenpairs and eigen index (DESIGN §6): the Poincaré
    sphere's surface comes from eigenfunction 1 (0 is the constant)."""
    s = blender.context.scene.flatbundle
    s.source = "PRESET"
    s.preset = "poincare-sphere"
    assert s.eigen == 1
    s.preset = "trefoil"
    assert s.eigen == 0 and s.order == "1"


def test_panel_draws_in_every_state(blender, ring_file):
    bpy = blender
    s = bpy.context.scene.flatbundle

    def ops_enabled(log):
        return {e[1]: e[2] for e in log
                if e[0] == "operator" and e[1] in ("flatbundle.analyze", "flatbundle.compute")}

    log = draw_panel(bpy)  # no active object
    assert ops_enabled(log) == {"flatbundle.analyze": False, "flatbundle.compute": False}
    assert any("no active object" in e[1] for e in log if e[0] == "label")

    bpy.ops.object.empty_add()
    log = draw_panel(bpy)
    assert any("not a mesh" in e[1] for e in log if e[0] == "label")

    bpy.ops.mesh.primitive_cube_add()
    assert all(ops_enabled(draw_panel(bpy)).values())

    s.source = "PRESET"
    draw_panel(bpy)
    s.source = "FILE"
    log = draw_panel(bpy)
    assert not any(ops_enabled(log).values())
    s.mesh_path = ring_file
    assert all(ops_enabled(draw_panel(bpy)).values())

    # after an analysis with no Z2 generator: Compute is disabled and says why
    s.analyzed, s.analyzed_source = True, "ring"
    s.h1_rank = 0
    s.h1_torsion.clear()
    log = draw_panel(bpy)
    assert ops_enabled(log)["flatbundle.compute"] is False
    assert any("no nontrivial real bundle" in e[1] for e in log if e[0] == "label")

    # with generators, torsion and a finished Compute
    s.h1_rank = 1
    s.h1_torsion.add().value = 2
    g = s.generators.add()
    g.label = "flip around component 1"
    s.computed = True
    s.eigenvalues.add().value = 1.5
    s.orientable, s.genus, s.euler_characteristic, s.boundary_loops = False, 1, 0, 1
    log = draw_panel(bpy)
    assert ("prop", "flip") in log
    texts = " ".join(e[1] for e in log if e[0] == "label")
    assert "H1 = Z + Z2" in texts and "Non-orientable" in texts and "1.5" in texts
    # no jargon in the visible texts (the mathematical names are in the tooltips)
    shown = texts + " " + " ".join(e[2] for e in log if e[0] == "prop-text")
    for word in ("chi =", "Z^1", "Eigenpairs", "Eigen Index", "Element Order", "P1", "P2"):
        assert word not in shown, word
    assert "Surface from eigenfunction" in shown and "Accuracy" in shown


# ---------------------------------------------------------------- bad input


def _object_source(bpy):
    bpy.context.scene.flatbundle.source = "OBJECT"


def _nonmanifold(bpy):
    me = bpy.data.meshes.new("fin")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1)], [],
                   [(0, 1, 2), (0, 1, 3), (0, 1, 4)])
    obj = bpy.data.objects.new("fin", me)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj


BAD_INPUTS = {
    "no active object": (lambda bpy: None, "no active object"),
    "non-mesh object": (lambda bpy: bpy.ops.object.camera_add(), "not a mesh"),
    "open mesh": (lambda bpy: bpy.ops.mesh.primitive_plane_add(), "is open"),
    "non-manifold mesh": (_nonmanifold, "not manifold"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_reports_and_leaves_scene_unchanged(blender, case):
    bpy = blender
    make, expect = BAD_INPUTS[case]
    _object_source(bpy)
    make(bpy)
    before = scene_state(bpy)
    for name in ("compute", "analyze"):
        result, err = run_op(bpy, name)
        assert result is None and err is not None
        assert expect in err, err
        assert err.count(". ") == 0 or len(err) < 200  # one sentence
    assert scene_state(bpy) == before


def test_b1_zero_reports_clearly(blender, ball_file):
    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k = "FILE", ball_file, 4
    before = scene_state(bpy)
    result, err = run_op(bpy, "compute")
    assert result is None and "H^1(M; Z2) = 0" in err
    assert scene_state(bpy) == before
    assert bpy.ops.flatbundle.analyze() == {"FINISHED"}
    assert s.analyzed and s.h1_rank == 0 and len(s.generators) == 0
    assert not bpy.ops.flatbundle.compute.poll()  # disabled, with the reason in the panel
    assert scene_state(bpy) == before


def test_object_with_b1_zero_reports_clearly(blender):
    bpy = blender
    bpy.ops.mesh.primitive_cube_add()
    s = bpy.context.scene.flatbundle
    s.source, s.domain, s.resolution, s.k = "OBJECT", "SOLID", "coarse", 4
    before = scene_state(bpy)
    result, err = run_op(bpy, "compute")
    assert result is None and "H^1(M; Z2) = 0" in err, err
    assert scene_state(bpy) == before


# ---------------------------------------------------------------- runs that add objects


def check_surface_output(bpy, source: str) -> object:
    from flatbundle.flatbundle_addon.output import find_output

    coll = find_output(source)
    assert coll is not None
    surfaces = [o for o in coll.objects if "surface" in o.name]
    assert len(surfaces) == 1
    surf = surfaces[0]
    assert source in surf.name and len(surf.data.polygons) > 0
    mat = surf.active_material
    assert mat is not None and mat.node_tree is not None
    links = {(lk.from_node.bl_idname, lk.from_socket.name, lk.to_node.bl_idname)
             for lk in mat.node_tree.links}
    assert ("ShaderNodeNewGeometry", "Backfacing", "ShaderNodeMixShader") in links
    front, back = (mat.node_tree.nodes[n].inputs["Base Color"].default_value[:]
                   for n in ("Front", "Back"))
    assert front != back
    assert all(p.use_smooth for p in surf.data.polygons[:10])
    return surf


def test_compute_on_mesh_file_builds_output_and_undo_removes_it(blender, ring_file):
    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k, s.show_cut = "FILE", ring_file, 4, True
    with bpy.context.temp_override(**view3d_override(bpy)):
        assert bpy.ops.flatbundle.analyze() == {"FINISHED"}
        assert s.h1_rank == 1 and len(s.generators) == 1
        assert s.generators[0].label == "flip around loop 1" and s.generators[0].flip  # own loop
        before = scene_state(bpy)
        assert bpy.ops.flatbundle.compute() == {"FINISHED"}
        surf = check_surface_output(bpy, "ring")
        assert len(s.eigenvalues) == 4 and s.eigenvalues[0].value > 0.5
        assert s.components == 1 and s.euler_characteristic in (0, 1) and s.orientable
        assert "box" in {o.name.split()[-1] for o in surf.users_collection[0].objects}
        cuts = [o for o in surf.users_collection[0].objects if " cut " in o.name]
        assert len(cuts) == 1 and len(cuts[0].data.polygons)  # lifted without named loops
        after = scene_state(bpy)

        # re-running replaces this source's previous output
        assert bpy.ops.flatbundle.compute() == {"FINISHED"}
        assert sum(c.get("flatbundle_source") == "ring" for c in bpy.data.collections) == 1
        bpy.ops.ed.undo()  # each run is one undo step
        assert scene_state(bpy) == after
        bpy.ops.ed.undo()
    assert scene_state(bpy) == before
    assert bpy.context.scene.flatbundle.computed is False


def test_each_run_is_one_undo_step_headless(blender, ring_file):
    """Without a window and without any undo_push of the caller's: Analyze and each Compute
    are one step each, and undoing them restores the scene and the panel step by step."""
    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k = "FILE", ring_file, 4
    empty = scene_state(bpy)
    assert bpy.ops.flatbundle.analyze() == {"FINISHED"}
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    first = scene_state(bpy)
    assert first != empty
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert scene_state(bpy) == first and bpy.context.scene.flatbundle.computed
    assert bpy.ops.ed.undo() == {"FINISHED"}
    s = bpy.context.scene.flatbundle
    assert scene_state(bpy) == empty and s.analyzed and not s.computed
    assert bpy.ops.ed.undo() == {"FINISHED"}
    assert not bpy.context.scene.flatbundle.analyzed


def test_rerun_removes_only_what_the_addon_made(blender, ring_file):
    """A rerun replaces the add-on's own objects of the last run; a user's object put into
    "FlatBundle <name>", a duplicate of an output object (same custom properties) and a child
    collection stay, with their mesh data."""
    from flatbundle.flatbundle_addon.output import find_output

    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k = "FILE", ring_file, 4
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    coll = find_output("ring")
    first = {o.name for o in coll.objects}
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    coll.objects.link(cube)
    surf = next(o for o in coll.objects if "surface" in o.name)
    dup = surf.copy()
    dup.data = surf.data.copy()
    dup.name = "my copy"
    coll.objects.link(dup)
    child = bpy.data.collections.new("mine")
    coll.children.link(child)
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    coll = find_output("ring")
    names = {o.name for o in coll.objects}
    assert {cube.name, "my copy"} <= names and child.name in coll.children
    assert len(bpy.data.objects["my copy"].data.polygons) > 0
    assert sum("surface" in n for n in names) == 1 and first - names == set()  # new ones
    assert sum(c.get("flatbundle_source") == "ring" for c in bpy.data.collections) == 1


def test_rerun_never_touches_the_source_object(blender):
    """The source object moved into its own output collection survives a rerun unchanged."""
    from flatbundle.flatbundle_addon.output import find_output

    bpy = blender
    bpy.ops.mesh.primitive_torus_add(major_segments=24, minor_segments=8, major_radius=1.0,
                                     minor_radius=0.3)
    src = bpy.context.active_object
    name, coords = src.name, mesh_coords(src)
    s = bpy.context.scene.flatbundle
    s.source, s.domain, s.resolution, s.k = "OBJECT", "BOX", "coarse", 4
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    coll = find_output(name)
    for c in list(src.users_collection):
        c.objects.unlink(src)
    coll.objects.link(src)
    for key, value in next(o for o in coll.objects if "surface" in o.name).items():
        src[key] = value  # even marked like an output object
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    src = bpy.data.objects[name]
    assert np.array_equal(mesh_coords(src), coords) and src.name in find_output(name).objects


def test_compute_on_user_torus_in_box(blender):
    bpy = blender
    bpy.ops.mesh.primitive_torus_add(major_segments=24, minor_segments=8, major_radius=1.0,
                                     minor_radius=0.3)
    src = bpy.context.active_object
    src_name, coords = src.name, mesh_coords(src)
    matrix = [list(r) for r in src.matrix_world]
    s = bpy.context.scene.flatbundle
    s.source, s.domain, s.resolution, s.k = "OBJECT", "BOX", "coarse", 4
    with bpy.context.temp_override(**view3d_override(bpy)):
        before = scene_state(bpy)
        assert bpy.ops.flatbundle.compute() == {"FINISHED"}
        check_surface_output(bpy, src_name)
        assert s.h1_rank == 1 and s.boundary_loops >= 1 and s.euler_characteristic in (0, 1)
        src = bpy.data.objects[src_name]
        assert np.array_equal(mesh_coords(src), coords)
        assert [list(r) for r in src.matrix_world] == matrix and not src.modifiers
        bpy.ops.ed.undo()
    assert scene_state(bpy) == before


def test_compute_on_preset(blender):
    from flatbundle.core.app.presets import list_presets

    bpy = blender
    names = [p if isinstance(p, str) else getattr(p, "name", None) or p["name"]
             for p in list_presets()]
    assert "unknot" in names
    s = bpy.context.scene.flatbundle
    s.source, s.preset, s.k = "PRESET", "unknot", 4
    s.use_preset_resolution = False
    s.resolution = "coarse"
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    check_surface_output(bpy, "unknot")
    assert s.boundary_loops >= 1


def test_link_preset_generators_named_flip_preset_cut_and_ball(blender):
    """Hopf link in a ball (coarse, mesh cached): generators "flip around A/B", the preset's
    flip = ["A"] as the initial toggles, the harmonic cut as its own object, a wire sphere."""
    from flatbundle.flatbundle_addon.output import find_output

    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.preset, s.k = "PRESET", "hopf-link", 3
    s.use_preset_resolution, s.resolution, s.show_cut = False, "coarse", True
    assert bpy.ops.flatbundle.analyze() == {"FINISHED"}
    assert [g.label for g in s.generators] == ["flip around A", "flip around B"]
    assert [g.flip for g in s.generators] == [True, False]  # presets/hopf-link.toml
    log = draw_panel(bpy)
    assert sum(e == ("prop", "flip") for e in log) == 2 and ("prop", "show_cut") in log

    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    surf = check_surface_output(bpy, "hopf-link")
    assert "(flip A)" in surf.name
    assert (s.euler_characteristic, s.boundary_loops, s.orientable) == (0, 2, True)  # annulus
    objs = {o.name: o for o in find_output("hopf-link").objects}
    cut = objs["hopf-link cut (flip A)"]
    assert len(cut.data.polygons) and cut.active_material.name.startswith("FlatBundle Cut")
    assert cut.active_material is not surf.active_material
    assert "boundary_on_dM': True" in cut["flatbundle_topology"]
    ball = objs["hopf-link ball"]
    assert "hopf-link box" not in objs and ball.modifiers[0].type == "WIREFRAME"
    co = mesh_coords(ball).reshape(-1, 3)
    r = np.linalg.norm(co - co.mean(0), axis=1)
    assert np.ptp(r) < 1e-4 * r.max()  # a sphere: every vertex at the ball's radius

    s.generators[0].flip, s.generators[1].flip = False, True  # the user's toggles win
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert [g.flip for g in s.generators] == [False, True]
    assert {"hopf-link surface (flip B)", "hopf-link cut (flip B)"} <= {
        o.name for o in find_output("hopf-link").objects}


def test_cut_of_a_class_without_integer_lift_is_skipped_with_a_note(blender, tmp_path):
    """Half-turn space, H_1 = Z + Z2 + Z2: flipping every generator has no integer lift."""
    from flatbundle.core.manifolds.platycosms import platycosm
    from flatbundle.core.mesh.files import save_mesh
    from flatbundle.flatbundle_addon.output import find_output

    bpy = blender
    path = save_mesh(platycosm("halfturn", 3), tmp_path / "halfturn.npz")
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k, s.show_cut = "FILE", str(path), 3, True
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert len(s.generators) == 3 and all(g.flip for g in s.generators)
    assert "does not lift to an integer class" in s.status
    objs = [o.name for o in find_output("halfturn").objects]
    assert any("surface" in n for n in objs) and not any(" cut " in n for n in objs)


# ---------------------------------------------------------------- the child-process runner


def test_job_runner_runs_in_a_child_process(ring_file):
    from flatbundle.flatbundle_addon.runner import JobRunner

    job = JobRunner({"action": "compute", "source": {"kind": "mesh", "path": ring_file},
                     "k": 4}).start()
    try:
        stages = set()
        deadline = time.monotonic() + 60
        while not job.poll():
            stages.add(job.stage)
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert job.error is None, job.error
        summary, arrays = job.result()
        assert summary["topology"]["h1"]["rank"] == 1
        assert arrays["surface_triangles"].shape[1] == 3 and len(arrays["surface_vertices"])
        assert arrays["surface_seam"].shape == (0, 2)  # the ring's disc is orientable
        assert job.fraction == 1.0 and job.stage == "done"
    finally:
        job.cleanup()
    assert not job.workdir.exists()


def test_job_runner_reports_bad_input_in_one_sentence(tmp_path):
    from flatbundle.flatbundle_addon.runner import JobRunner

    job = JobRunner({"action": "compute",
                     "source": {"kind": "mesh", "path": str(tmp_path / "missing.npz")}}).start()
    try:
        assert job.wait(60)
        assert job.error and "\n" not in job.error
        assert job.process.returncode == 2
    finally:
        job.cleanup()


def test_job_runner_cancel_leaves_no_process(tmp_path):
    from flatbundle.core.mesh.files import save_mesh
    from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells
    from flatbundle.flatbundle_addon.runner import JobRunner

    big = save_mesh(carve_cells(box_mesh(24), 24, square_ring_cells(6, 17, 12)),
                    tmp_path / "big.npz")  # ~80k tets, k = 60: seconds of work to interrupt
    job = JobRunner({"action": "compute", "source": {"kind": "mesh", "path": str(big)},
                     "k": 60}).start()
    pid = job.process.pid
    deadline = time.time() + 30
    while job.stage == "starting" and time.time() < deadline:  # the child is really running
        job.poll()
        time.sleep(0.05)
    job.cancel()
    assert job.done and job.cancelled and job.process.poll() is not None
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert not (job.workdir / "result.json").exists()
    job.cleanup()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_job_server_keeps_its_child_and_pipeline_between_jobs(ring_file):
    """One child for several jobs: the second reuses the pipeline; cancel kills the child
    (the next submit starts a new one); stop ends it and removes its directory."""
    from flatbundle.flatbundle_addon.runner import JobServer

    spec = {"action": "compute", "source": {"kind": "mesh", "path": ring_file}, "k": 4}
    server = JobServer()
    try:
        rid = server.submit({**spec, "action": "analyze"})
        pid = server.process.pid
        assert server.wait(60) and server.error is None, server.error
        assert server.result(rid)[0]["topology"]["h1"]["rank"] == 1
        assert server.stage == "done" and server.fraction == 1.0

        rid2 = server.submit({**spec, "eigen": 1})
        assert rid2 != rid and not (server.workdir / rid).exists()  # the old result is gone
        assert server.wait(60) and server.error is None, server.error
        summary, arrays = server.result()
        assert server.process.pid == pid and summary["reused"] is True
        assert "topology" not in summary["timings"]
        assert arrays["surface_triangles"].shape[1] == 3

        server.submit({"action": "compute", "source": {"kind": "mesh", "path": ring_file + "x"}})
        assert server.wait(60) and "not found" in server.error and "\n" not in server.error
        assert server.running  # a bad job does not end the child

        server.submit({**spec, "k": 40})
        server.cancel()
        assert server.done and server.cancelled and not _alive(pid)
        assert server.error is None and not server.workdir.exists()

        server.submit(spec)  # a new child, a new (empty) cache
        assert server.process.pid != pid and server.wait(60) and server.error is None
        assert server.result()[0]["reused"] is False
        pid, workdir = server.process.pid, server.workdir
    finally:
        server.stop()
    assert not _alive(pid) and not workdir.exists() and not server.running


def test_loading_a_file_stops_the_job_server(blender):
    from flatbundle.flatbundle_addon.session import SESSION

    server = SESSION.server().start()
    pid, workdir = server.process.pid, server.workdir
    assert _alive(pid)
    blender.ops.wm.read_homefile(use_empty=True)  # load_pre
    assert not _alive(pid) and not workdir.exists() and not SESSION.has_server


def test_modal_path_polls_the_child_and_adds_output_or_cancels(blender, ring_file):
    """The interactive path (invoke → modal) without a window: the timers that Blender would
    send are stand-in TIMER / ESC events; the child process, polling, progress and output
    code are the real ones. Esc leaves the scene unchanged and no process behind."""
    import tempfile
    from types import SimpleNamespace

    from flatbundle.flatbundle_addon import ops
    from flatbundle.flatbundle_addon.session import SESSION
    from flatbundle.flatbundle_addon.source import make_spec

    bpy = blender

    texts: list[str] = []

    class Modal(ops._FlatBundleJob):
        action = "compute"

        def __init__(self):
            self.reports = []

        def report(self, kind, msg):
            self.reports.append((next(iter(kind)), msg))

        def _status(self, context, text):
            texts.append(text)

    def start(ctx):
        op = Modal()
        op._tmp = tempfile.mkdtemp(prefix="flatbundle-test-")
        op._spec, op._name = make_spec(ctx, "compute", op._tmp)
        op._runner = SESSION.server()  # as invoke() does
        op._runner.submit(op._spec)
        op._timer = None
        return op

    def run(ctx, op):
        stages = set()
        SESSION.begin(op)
        for _ in range(1200):
            result = op.modal(ctx, SimpleNamespace(type="TIMER"))
            if result == {"PASS_THROUGH"}:  # the panel shows what the job does now
                lines = [e[1] for e in draw_panel(bpy) if e[0] == "label"]
                assert any(t.endswith("(Esc to cancel)") for t in lines), lines
            stages.add(op._runner.stage)
            if result != {"PASS_THROUGH"}:
                return result, stages
            time.sleep(0.05)
        raise AssertionError("the job did not end")

    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k = "FILE", ring_file, 4
    with bpy.context.temp_override(**view3d_override(bpy)):
        ctx = bpy.context
        before = scene_state(bpy)
        op = start(ctx)
        pid = op._runner.process.pid
        assert op.modal(ctx, SimpleNamespace(type="ESC")) == {"CANCELLED"}
        assert scene_state(bpy) == before and op.reports[-1][0] == "WARNING"
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
        op = start(ctx)
        result, stages = run(ctx, op)
        assert result == {"FINISHED"}, op.reports
        assert op.reports[-1][0] == "INFO" and "Surface" in op.reports[-1][1]
        assert len(stages) >= 2  # progress lines were read while the child ran
        # each line is a stage in words, with its real fraction (never "0%") or else its
        # elapsed seconds; which stages a 50 ms poll catches depends on the machine's speed
        from flatbundle.flatbundle_addon.runner import STAGES
        words = "|".join(map(re.escape, STAGES.values()))
        line = re.compile(rf"({words})(… \d+ s|: ([1-9]\d?)%)|Done")
        shown = [t for t in texts if t]
        assert shown and all(line.fullmatch(t) for t in shown), shown
        assert len({line.fullmatch(t).group(1) for t in shown}) >= 2, shown
        check_surface_output(bpy, "ring")
        assert op._runner.result()[0]["reused"] is False  # Esc killed the first child
        pid = op._runner.process.pid

        s.eigen = 1  # the next click: same child, same pipeline
        op = start(ctx)
        assert run(ctx, op)[0] == {"FINISHED"}, op.reports
        summary = op._runner.result()[0]
        assert op._runner.process.pid == pid and summary["reused"] is True
        assert not {"topology", "assembly"} & set(summary["timings"])
        check_surface_output(bpy, "ring")
        ops.cancel_active()  # as unregister does
    assert not _alive(pid) and not SESSION.has_server


class _Recorder:
    """An operator instance outside Blender's operator machinery: reports are recorded."""

    def __init__(self):
        self.reports = []

    def report(self, kind, msg):
        self.reports.append((next(iter(kind)), msg))


def _window_bpy(bpy):
    """``bpy`` as the ops module sees it, but with a window (``bpy.app.background`` False),
    so ``invoke()`` takes the interactive path."""
    from types import SimpleNamespace

    class WindowBpy:
        app = SimpleNamespace(background=False, handlers=bpy.app.handlers)

        def __getattr__(self, name):
            return getattr(bpy, name)

    return WindowBpy()


@pytest.mark.parametrize("failure", ["missing file", "disk full", "child cannot start"])
def test_invoke_failures_leave_no_temp_dir_and_no_running_state(blender, ring_file, tmp_path,
                                                                monkeypatch, failure):
    import tempfile

    from flatbundle.flatbundle_addon import ops, source
    from flatbundle.flatbundle_addon.session import SESSION

    bpy = blender
    s = bpy.context.scene.flatbundle
    if failure == "missing file":
        s.source, s.mesh_path = "FILE", str(tmp_path / "gone.npz")
    elif failure == "disk full":
        bpy.ops.mesh.primitive_cube_add()
        s.source = "OBJECT"

        def full(*_a, **_k):
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(source.np, "savez", full)
    else:
        s.source, s.mesh_path = "FILE", ring_file

        class NoChild:
            def submit(self, spec):
                raise OSError(2, "No such file or directory: 'python'")

        monkeypatch.setattr(SESSION, "server", NoChild)
    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    monkeypatch.setattr(ops, "bpy", _window_bpy(bpy))
    op = type("Op", (_Recorder, ops._FlatBundleJob), {"action": "compute"})()
    with bpy.context.temp_override(**view3d_override(bpy)):
        assert op.invoke(bpy.context, None) == {"CANCELLED"}
    assert op.reports[-1][0] == "ERROR" and "\n" not in op.reports[-1][1]
    assert list(temp.iterdir()) == [] and SESSION.active is None
    assert s.status == op.reports[-1][1]


def test_an_exception_in_modal_ends_the_running_state(blender, ring_file, monkeypatch):
    """A bug while polling (here: the runner raises) reports once, kills the child's request
    and leaves the operators usable: no 'already running', no temporary directory."""
    from types import SimpleNamespace

    from flatbundle.flatbundle_addon import ops
    from flatbundle.flatbundle_addon.session import SESSION
    from flatbundle.flatbundle_addon.source import make_spec

    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k = "FILE", ring_file, 4
    with bpy.context.temp_override(**view3d_override(bpy)):
        ctx = bpy.context
        op = type("Op", (_Recorder, ops._FlatBundleJob), {"action": "compute"})()
        import tempfile

        op._tmp = tempfile.mkdtemp(prefix="flatbundle-test-")
        op._spec, op._name = make_spec(ctx, "compute", op._tmp)
        op._runner, op._timer = SESSION.server(), None
        op._runner.submit(op._spec)
        SESSION.begin(op)
        assert not bpy.ops.flatbundle.compute.poll()  # "already running"

        def broken():
            raise KeyError("stage")

        monkeypatch.setattr(op._runner, "poll", broken)
        assert op.modal(ctx, SimpleNamespace(type="TIMER")) == {"CANCELLED"}
        assert op.reports[-1][0] == "ERROR" and "Internal error" in op.reports[-1][1]
        assert SESSION.active is None and not os.path.exists(op._tmp)
        assert bpy.ops.flatbundle.compute.poll()
        monkeypatch.undo()
        assert op._runner.done and not op._runner.running
    SESSION.stop_server()


def test_an_error_clears_the_previous_result(blender, ring_file, ball_file):
    """After a failed Compute the panel shows the error, not the last success's eigenvalues
    and surface; a failed Analyze also drops the old analysis."""
    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k = "FILE", ring_file, 4
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert s.computed and len(s.eigenvalues) == 4
    s.mesh_path = ball_file
    assert run_op(bpy, "compute")[0] is None
    assert not s.computed and not len(s.eigenvalues) and "H^1(M; Z2) = 0" in s.status
    texts = " ".join(e[1] for e in draw_panel(bpy) if e[0] == "label")
    assert "Eigenvalues" not in texts and "H^1(M; Z2) = 0" in texts
    s.mesh_path = ring_file
    assert bpy.ops.flatbundle.analyze() == {"FINISHED"} and s.analyzed
    with open(ring_file, "rb") as fh:
        head = fh.read(200)
    broken = os.path.join(os.path.dirname(ball_file), "broken.npz")
    with open(broken, "wb") as fh:
        fh.write(head)
    s.mesh_path = broken
    assert run_op(bpy, "analyze")[0] is None
    assert not s.analyzed and not len(s.generators)


@pytest.mark.parametrize("suffix", [".vtu", ".npz"])
def test_a_damaged_mesh_file_is_one_report_not_an_exit(blender, ring_file, tmp_path, suffix):
    """meshio calls sys.exit on a truncated .vtu: the operator reports instead (the process,
    here pytest, lives on), and the scene is unchanged."""
    from flatbundle.core.mesh.files import load_mesh, save_mesh

    bpy = blender
    good = save_mesh(load_mesh(ring_file), tmp_path / f"good{suffix}").read_bytes()
    bad = tmp_path / f"half{suffix}"
    bad.write_bytes(good[: len(good) // 2])
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path = "FILE", str(bad)
    before = scene_state(bpy)
    for name in ("analyze", "compute"):
        result, err = run_op(bpy, name)
        assert result is None and "cannot read this" in err and "\n" not in err.strip(), err
    assert scene_state(bpy) == before


_PARENT = """
import json, sys, time
from flatbundle.flatbundle_addon.runner import JobRunner, JobServer
spec = json.loads(sys.argv[2])
job = JobServer() if sys.argv[1] == "server" else JobRunner(spec)
job.submit(spec) if sys.argv[1] == "server" else job.start()
while job.stage != "meshing" and not job.poll():
    time.sleep(0.02)
print(json.dumps({"pid": job.process.pid, "workdir": str(job.workdir)}), flush=True)
time.sleep(600)
"""


@pytest.mark.skipif(os.name != "posix", reason="SIGKILL of the parent")
@pytest.mark.parametrize("mode, pdeathsig", [("server", True), ("runner", True),
                                             ("server", False)])
def test_a_killed_blender_stops_its_child_and_its_folder_is_cleaned(tmp_path, mode, pdeathsig):
    """Blender (here: a Python parent) is SIGKILLed while its child meshes with fTetWild,
    which holds the GIL: the child ends within seconds, not after the meshing, and its folder
    (with fTetWild's temporary folder inside) is gone within seconds too, with nothing left in
    the temporary directory. Without PR_SET_PDEATHSIG (as on macOS and Windows) the watchdog
    process does it alone."""
    import json
    import signal
    import subprocess
    import sys

    import flatbundle
    from flatbundle.core.meshing import knots
    from flatbundle.flatbundle_addon.runner import clean_stale_dirs

    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    v, f = knots.tube_surface(np.stack([np.cos(t), np.sin(t), 0 * t], 1), 0.3, 12)
    np.savez(tmp_path / "torus.npz", vertices=v, triangles=f)  # fine: ~12 s of fTetWild
    spec = {"action": "analyze", "domain": "box", "resolution": "fine", "mesher": "tetwild",
            "source": {"kind": "surface", "path": str(tmp_path / "torus.npz"), "name": "t"}}
    temp = tmp_path / "tmp"
    temp.mkdir()
    root = str(Path(flatbundle.__file__).parent.parent)
    env = {**os.environ, "TMPDIR": str(temp), "FLATBUNDLE_CACHE": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    if not pdeathsig:
        env["FLATBUNDLE_NO_PDEATHSIG"] = "1"
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, mode, json.dumps(spec)],
                              stdout=subprocess.PIPE, env=env)
    try:
        line = json.loads(parent.stdout.readline())
        time.sleep(1.0)  # inside fTetWild now
        assert _alive(line["pid"])
        parent.send_signal(signal.SIGKILL)
        parent.wait(5)
        t0 = time.monotonic()
        while _alive(line["pid"]) and time.monotonic() - t0 < 30:
            time.sleep(0.05)
        assert time.monotonic() - t0 < 3.0, "the child went on meshing"
        while Path(line["workdir"]).exists() and time.monotonic() - t0 < 30:
            time.sleep(0.05)
        assert time.monotonic() - t0 < 3.0, "the child's folder stayed"
    finally:
        parent.kill()
        parent.stdout.close()
    assert clean_stale_dirs(temp) == []
    assert [p.name for p in temp.iterdir() if "flatbundle" in p.name] == []  # (bpy's own stay)


def test_clean_stale_dirs_removes_only_dead_processes_folders(tmp_path):
    import subprocess
    import sys

    from flatbundle.flatbundle_addon.runner import clean_stale_dirs

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    names = [f"flatbundle-job-{dead.pid}-abc", f"flatbundle-{dead.pid}-def",
             f"flatbundle-job-{os.getpid()}-mine", f"flatbundle-{os.getppid()}-parent",
             "flatbundle-notes", "flatbundle-job-x"]
    for n in names:
        (tmp_path / n).mkdir()
        (tmp_path / n / "result.json").write_text("{}")
    removed = {p.name for p in clean_stale_dirs(tmp_path)}
    assert removed == set(names[:2])
    assert {p.name for p in tmp_path.iterdir()} == set(names[2:])


def test_clear_mesh_cache_button(blender, tmp_path, monkeypatch):
    """The panel's Clear Mesh Cache button empties $FLATBUNDLE_CACHE/meshes; its tooltip says
    where the cache is and how big."""
    from flatbundle.core.meshing.cache import store_entry

    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path))
    for i in range(2):
        store_entry(tmp_path / "meshes" / f"{i:032x}.npz", np.zeros((4, 3)),
                    np.zeros((1, 4), np.int64), 1.0)
    bpy = blender
    assert ("operator", "flatbundle.clear_cache", True) in draw_panel(bpy)
    tip = bpy.types.FLATBUNDLE_OT_clear_cache.description(bpy.context, None)
    assert "2 cached" in tip and str(tmp_path / "meshes") in tip
    assert bpy.ops.flatbundle.clear_cache() == {"FINISHED"}
    assert not list((tmp_path / "meshes").iterdir())


def test_progress_text_and_bar():
    """A stage with a real fraction shows it; one without shows its elapsed seconds; the bar
    moves by finished stages (not 0 % until the end)."""
    from flatbundle.flatbundle_addon.runner import overall_fraction, stage_text

    assert stage_text("meshing", 0.0, 12.4) == "Meshing the domain… 12 s"
    assert stage_text("spectrum", 0.25, 3.0) == "Solving for eigenfunctions: 25%"
    for tiny in (0.0, 0.004, 0.996):  # never "0%" (nor "100%" of a running stage)
        assert stage_text("spectrum", tiny, 2.2) == "Solving for eigenfunctions… 2 s"
    assert stage_text("done", 1.0, 0.0) == "Done"
    bar = [overall_fraction(s, 0.0) for s in ("starting", "meshing", "topology", "spectrum",
                                               "surface", "nodal", "done")]
    assert bar == sorted(bar) and bar[0] == 0.0 and bar[-1] == 1.0 and 0 < bar[2] < bar[3]
    assert bar[5] > bar[4] and stage_text("nodal", 0.0, 0.3) == "Extracting the nodal curves… 0 s"


def _split_cube(bpy, name="split cube"):
    """A cube of six separate quads (24 vertices): closed only after Merge by Distance."""
    corners = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    verts, faces = [], []
    for q in quads:
        faces.append(list(range(len(verts), len(verts) + 4)))
        verts += [tuple(corners[i]) for i in q]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    return obj


def test_open_meshes_disable_both_buttons_with_the_reason(blender):
    """An open mesh disables Analyze and Compute with the reason in the panel (not an error
    on click); duplicate vertices at seams get the Merge by Distance hint."""
    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source = "OBJECT"

    def state():
        log = draw_panel(bpy)
        enabled = {e[1]: e[2] for e in log if e[0] == "operator"}
        labels = " ".join(e[1] for e in log if e[0] == "label")
        return enabled["flatbundle.analyze"], enabled["flatbundle.compute"], labels

    bpy.ops.mesh.primitive_plane_add()
    analyze, compute, labels = state()
    assert not analyze and not compute and "is open (4 boundary edges)" in labels
    assert not bpy.ops.flatbundle.compute.poll()
    cube = _split_cube(bpy)
    analyze, compute, labels = state()
    assert not analyze and not compute
    assert "'split cube' is open along seams" in labels and "Merge by Distance" in labels
    cube.modifiers.new("tri", "TRIANGULATE")  # the evaluated mesh is checked on the run
    result, err = run_op(bpy, "compute")
    assert result is None and "Merge by Distance" in err, err
    bpy.ops.mesh.primitive_cube_add()
    assert state()[:2] == (True, True)


def test_custom_resolution_works_and_sets_the_size(blender, tmp_path, monkeypatch):
    """Custom edge lengths mesh (fTetWild with optimization) and change the mesh: halving
    the length multiplies the tets."""
    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path))
    bpy = blender
    bpy.ops.mesh.primitive_torus_add(major_segments=24, minor_segments=8, major_radius=1.0,
                                     minor_radius=0.3)
    s = bpy.context.scene.flatbundle
    s.source, s.domain, s.resolution = "OBJECT", "SOLID", "custom"
    tets = []
    for length in (0.1, 0.05):
        s.edge_length = length
        assert bpy.ops.flatbundle.analyze() == {"FINISHED"}, s.status
        assert s.h1_rank == 1
        tets.append(s.mesh_tets)
    assert tets[1] > 2 * tets[0], tets


def test_display_options_show_only_where_they_act(blender, ring_file):
    """Tube only for presets with a tube or solid; the container option only for a
    complement in a box ("Wire Box") or a ball ("Wire Ball"), never for a solid or a file."""
    bpy = blender
    s = bpy.context.scene.flatbundle

    def options():
        return {e[1]: e[2] for e in draw_panel(bpy) if e[0] == "prop-text"
                and e[1] in ("show_tube", "show_box", "show_cut")}

    bpy.ops.mesh.primitive_cube_add()
    s.source = "OBJECT"
    s.domain = "BOX"
    assert options() == {"show_box": "Wire Box", "show_cut": "Harmonic Cut"}
    s.domain = "BALL"
    assert options()["show_box"] == "Wire Ball"
    s.domain = "SOLID"
    assert options() == {"show_cut": "Harmonic Cut"}
    s.source, s.mesh_path = "FILE", ring_file
    assert set(options()) == {"show_cut"}
    s.source = "PRESET"
    s.preset = "hopf-link"  # in a ball
    assert options() == {"show_tube": "Tube", "show_box": "Wire Ball",
                         "show_cut": "Harmonic Cut"}
    s.preset = "trefoil"
    assert options()["show_box"] == "Wire Box"
    s.preset = "torus3"
    assert set(options()) == {"show_cut"}


def test_the_container_has_its_own_material_and_user_materials_are_left_alone(blender,
                                                                               ring_file):
    """The wire box is drawn with "FlatBundle Container" (not the tube's material), and a
    user's material that happens to be called "FlatBundle Tube" is not taken over."""
    from flatbundle.flatbundle_addon.output import find_output, tube_material

    bpy = blender
    mine = bpy.data.materials.new("FlatBundle Tube")
    mine.diffuse_color = (1, 0, 1, 1)
    assert tube_material() is not mine and tuple(mine.diffuse_color) == (1, 0, 1, 1)
    bpy.ops.mesh.primitive_torus_add(major_segments=24, minor_segments=8, major_radius=1.0,
                                     minor_radius=0.3)
    s = bpy.context.scene.flatbundle
    s.source, s.domain, s.resolution, s.k = "OBJECT", "BOX", "coarse", 4
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}, s.status
    box = next(o for o in find_output("Torus").objects if o.name.endswith(" box"))
    assert box.active_material.name == "FlatBundle Container"


def test_nearly_equal_eigenvalues_are_said_and_the_other_one_offered(blender, ring_file):
    """On the square ring, eigenvalues 2 and 3 differ by 0.7 %: the panel says the surface's
    place is arbitrary and offers eigenfunction 3, which the button computes."""
    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k, s.eigen = "FILE", ring_file, 6, 2
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert s.eigen_near == 3 and "nearly equal" in s.status
    log = draw_panel(bpy)
    labels = " ".join(e[1] for e in log if e[0] == "label")
    assert "Eigenvalues 2 and 3 are nearly equal" in labels and "arbitrary" in labels
    assert ("operator-text", "flatbundle.use_eigenfunction",
            "Compare With Eigenfunction 3") in log
    assert bpy.ops.flatbundle.use_eigenfunction(index=3) == {"FINISHED"}
    assert s.eigen == 3 and s.computed and s.eigen_near == 2
    s.eigen = 0
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert s.eigen_near == -1 and "nearly equal" not in s.status
    assert not any(e[0] == "operator-text" for e in draw_panel(bpy))


def test_a_self_intersecting_object_is_named_in_the_error(blender):
    """Two overlapping cubes in one object (closed and manifold, but crossing): the report
    starts with a capital, names the object, says where and what to do, and has no triangle
    numbers."""
    bpy = blender
    bpy.ops.mesh.primitive_cube_add(location=(0, 0, 0))
    a = bpy.context.active_object
    bpy.ops.mesh.primitive_cube_add(location=(1, 1, 1))
    b = bpy.context.active_object
    with bpy.context.temp_override(active_object=a, selected_editable_objects=[a, b],
                                   selected_objects=[a, b]):
        bpy.ops.object.join()
    a.name = "Overlap"
    bpy.context.view_layer.objects.active = a
    s = bpy.context.scene.flatbundle
    s.source, s.domain, s.resolution = "OBJECT", "BOX", "coarse"
    result, err = run_op(bpy, "analyze")
    assert result is None, err
    err = err.strip().removeprefix("Error: ")
    assert err.startswith("The surface of 'Overlap' intersects itself near ["), err
    assert "triangle" not in err and "separate or repair" in err


def test_phase_slider_gives_nodal_curves_then_the_surface_at_one_half(blender):
    """Trefoil preset (coarse): after Analyze the panel has one phase slider (around K) beside
    the Z2 toggle; at θ = 0.45 Compute adds the nodal curves as a bevelled curve object (one
    spline per nodal arc, a material of its own) and no surface; at θ = ½ the zero surface as
    with the flip toggle; at θ = 0.25 the ground state has no zeros and nothing but the tube
    and box is added. The pipeline of the source is kept between the clicks."""
    from flatbundle.flatbundle_addon.output import find_output

    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.preset, s.k = "PRESET", "trefoil", 4
    s.use_preset_resolution, s.resolution = False, "coarse"
    assert bpy.ops.flatbundle.analyze() == {"FINISHED"}
    assert [p.label for p in s.phases] == ["K"] and s.phases[0].value == 0.5
    assert ("prop", "use_phases") in draw_panel(bpy)
    s.use_phases = True
    s.phases[0].value = 0.45
    log = draw_panel(bpy)
    assert ("prop", "value") in log and ("prop", "flip") in log
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert s.section == "complex" and s.nodal_arcs == 3 and s.nodal_length > 0
    assert "Nodal curves" in s.status
    objs = {o.name: o for o in find_output("trefoil").objects}
    curve = objs["trefoil nodal curves (phase 0.45)"]
    assert curve.type == "CURVE" and curve.data.bevel_depth > 0
    assert len(curve.data.splines) == 3 and curve.active_material.name == "FlatBundle Nodal"
    assert not any("surface" in n for n in objs)
    assert [p.label for p in s.phases] == ["K"] and s.phases[0].value == pytest.approx(0.45)
    log = draw_panel(bpy)
    assert ("label", "Nodal curves") in log

    s.phases[0].value = 0.5
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert s.section == "real"
    objs = {o.name: o for o in find_output("trefoil").objects}
    assert "trefoil surface (phase 0.5)" in objs and not any("nodal" in n for n in objs)
    assert bpy.data.curves.get("trefoil nodal curves (phase 0.45)") is None  # data freed

    s.phases[0].value = 0.25
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    assert s.section == "complex" and "no zeros" in s.status
    assert {o.name.split()[-1] for o in find_output("trefoil").objects} == {"tube", "box"}
    s.use_phases = False  # back to the sign flips
    assert bpy.ops.flatbundle.compute() == {"FINISHED"} and s.section == "real"


# ---------------------------------------------------------------- curve objects (issue 10)


def trefoil_curve(bpy, name: str = "Trefoil", bevel: float = 0.4, cyclic: bool = True,
                  splines: int = 1, elongation: float = 2.5, points: int = 9):
    """A Bezier trefoil (sin t + 2 sin 2t, cos t − 2 cos 2t, −e sin 3t) through ``points``
    points with automatic handles, coarse (resolution_u 4), as the active object (e = 2.5: the
    elongated trefoil of paper Fig. 4, right); ``splines`` > 1 adds copies shifted along x."""
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions, cu.resolution_u, cu.bevel_depth = "3D", 4, bevel
    t = np.linspace(0, 2 * np.pi, points, endpoint=False)
    P = np.stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t),
                  -elongation * np.sin(3 * t)], 1)
    for k in range(splines):
        sp = cu.splines.new("BEZIER")
        sp.bezier_points.add(len(P) - 1)
        sp.bezier_points.foreach_set("co", (P + [8.0 * k, 0, 0]).ravel())
        for b in sp.bezier_points:
            b.handle_left_type = b.handle_right_type = "AUTO"
        sp.use_cyclic_u = cyclic
    obj = bpy.data.objects.new(name, cu)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    return obj


def test_bezier_trefoil_curve_gives_a_seifert_surface(blender):
    """A bevelled Bezier trefoil as the active object: the complement of its tube (radius =
    the bevel depth, world scale applied) has H_1 = Z, the meridian is named after the object,
    and the zero surface is a spanning surface of the elongated trefoil: one boundary loop, one
    component, orientable of genus 1 (a Seifert surface, as the trefoil-elongated preset)."""
    bpy = blender
    obj = trefoil_curve(bpy, bevel=0.4, points=12)
    obj.scale = (2.0, 2.0, 2.0)  # world radius 0.8 around a curve twice the preset's size
    obj.location = (3.0, 0.0, 0.0)
    bpy.context.view_layer.update()  # matrix_world follows (as before any redraw in Blender)
    s = bpy.context.scene.flatbundle
    s.source, s.domain, s.resolution, s.k = "OBJECT", "BOX", "coarse", 4
    log = draw_panel(bpy)
    assert ("prop", "tube_radius") in log
    assert any("Tube radius 0.8 (bevel depth 0.4" in e[1] for e in log if e[0] == "label")
    with bpy.context.temp_override(**view3d_override(bpy)):
        before = scene_state(bpy)
        assert bpy.ops.flatbundle.analyze() == {"FINISHED"}
        assert s.h1_rank == 1 and [g.label for g in s.generators] == ["flip around Trefoil"]
        assert bpy.ops.flatbundle.compute() == {"FINISHED"}
        check_surface_output(bpy, "Trefoil")
        assert s.boundary_loops == 1 and s.orientable and s.components == 1
        assert s.genus == 1 and s.euler_characteristic == -1
        from flatbundle.flatbundle_addon.output import find_output

        tube = next(o for o in find_output("Trefoil").objects if "tube" in o.name)
        co = mesh_coords(tube).reshape(-1, 3) @ np.array(tube.matrix_world)[:3, :3].T
        assert abs(co[:, 0].mean() + tube.matrix_world[0][3] - 3.0) < 0.5  # world space
        assert np.ptp(co[:, 2]) > 2 * 2.5 * 2  # the world scale is applied
        assert bpy.data.objects["Trefoil"].data.bevel_depth == pytest.approx(0.4)  # kept
        assert len(bpy.data.curves) == 1  # the sampling copy is gone
        bpy.ops.ed.undo()
        bpy.ops.ed.undo()
    assert scene_state(bpy) == before


@pytest.mark.parametrize("case, text", [
    ("open", "close the spline (Alt+C"),
    ("empty", "has no splines"),
    ("solid", "choose Complement in Box or Ball"),
    ("thick", "too large"),
])
def test_a_curve_that_cannot_bound_says_why(blender, case, text):
    """An open spline, no splines or the Solid domain disable the buttons with the reason
    (poll and panel); a tube that would touch itself fails the run with one message naming
    the object and the fix, and adds nothing."""
    bpy = blender
    obj = trefoil_curve(bpy, cyclic=case != "open", bevel=3.0 if case == "thick" else 0.4)
    if case == "empty":
        obj.data.splines.clear()
    s = bpy.context.scene.flatbundle
    s.source, s.domain, s.resolution, s.k = "OBJECT", "BOX", "coarse", 4
    s.domain = "SOLID" if case == "solid" else "BOX"
    with bpy.context.temp_override(**view3d_override(bpy)):
        before = scene_state(bpy)
        result, err = run_op(bpy, "analyze")
        assert result is None and text in err, err
        if case == "thick":
            assert "'Trefoil'" in err or "Trefoil" in err
        else:
            labels = [e[1] for e in draw_panel(bpy) if e[0] == "label"]
            assert any(text in t for t in labels)
        assert scene_state(bpy) == before


def test_the_panel_shows_the_world_scaled_bevel_radius_the_run_uses(blender):
    """A round bevel of depth 0.4 on a curve object scaled by 2 is a tube of radius 0.8: the
    panel says 0.8 (not the raw depth) and the run's source uses 0.8; without a round bevel
    the panel's Tube Radius fraction applies and is editable."""
    from flatbundle.flatbundle_addon.curve_source import bevel_radius, source_curves

    bpy = blender
    obj = trefoil_curve(bpy, bevel=0.4)
    obj.scale = (2.0, 2.0, 2.0)
    bpy.context.view_layer.update()  # matrix_world follows the scale
    s = bpy.context.scene.flatbundle
    s.source, s.domain = "OBJECT", "BOX"
    labels = [e[1] for e in draw_panel(bpy) if e[0] == "label"]
    assert any(t.startswith("Tube radius 0.8 ") for t in labels), labels
    assert bevel_radius(obj) == pytest.approx(0.8)
    assert source_curves(obj, "BOX", 0.03)[1] == pytest.approx(0.8)
    obj.data.bevel_mode = "PROFILE"  # not round: the fraction of the diagonal
    assert bevel_radius(obj) is None
    assert not any(t.startswith("Tube radius") for t in
                   (e[1] for e in draw_panel(bpy) if e[0] == "label"))


def test_several_splines_are_the_link_components(blender):
    """Two closed splines in one curve object are two components named after the object;
    the curve's sampling follows its resolution_u (9 spans × 4 points each)."""
    from flatbundle.flatbundle_addon.curve_source import source_curves

    bpy = blender
    obj = trefoil_curve(bpy, name="Link", bevel=0.0, splines=2)
    curves, radius, names = source_curves(obj, "BOX", 0.03)
    assert names == ["Link.1", "Link.2"] and [len(c) for c in curves] == [36, 36]
    assert np.allclose(curves[1] - curves[0], [8.0, 0, 0], atol=1e-5)
    diag = np.linalg.norm(np.ptp(np.concatenate(curves), axis=0))
    assert np.isclose(radius, 0.03 * diag)
    P = curves[0][::4]  # the Bezier points themselves are on the evaluated curve
    t = np.linspace(0, 2 * np.pi, 9, endpoint=False)
    assert np.allclose(P[:, 2], -2.5 * np.sin(3 * t), atol=1e-5)
def test_cocycle_option_adds_one_marked_object_and_a_rerun_replaces_it(blender, ring_file):
    """"Cocycle": one more output object, the triangles where the class's Z2 cochain is −1
    (as many as the cochain's support), with its own material, marked as the add-on's; a
    rerun replaces it; undo removes the run in one step."""
    from flatbundle.core.app.source_spec import open_source
    from flatbundle.flatbundle_addon.output import RUN_KEY, find_output

    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k, s.show_cocycle = "FILE", ring_file, 4, True
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    cocycles = [o for o in find_output("ring").objects if " cocycle " in o.name]
    assert len(cocycles) == 1
    obj = cocycles[0]
    pipe = open_source(ring_file, None).pipeline()
    support = int((pipe.bundle(pipe.default_class).phase == 0.5).sum())
    assert len(obj.data.polygons) == support > 0
    assert obj.get(RUN_KEY) and obj.data.get(RUN_KEY)
    mat = obj.active_material
    assert mat.name.startswith("FlatBundle Cocycle") and mat.get("flatbundle_cocycle")
    run = obj[RUN_KEY]
    before = scene_state(bpy)
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    cocycles = [o for o in find_output("ring").objects if " cocycle " in o.name]
    assert len(cocycles) == 1 and cocycles[0][RUN_KEY] != run  # the new run's object
    assert sum(" cocycle " in o.name for o in bpy.data.objects) == 1
    bpy.ops.ed.undo()
    assert scene_state(bpy) == before


def test_a_curve_closed_in_edit_mode_is_sampled_closed(blender):
    """A spline made cyclic in Edit Mode (not yet written to the curve) is sampled as the
    closed loop that the panel's check saw: as many polyline edges as points."""
    from flatbundle.flatbundle_addon import curve_source

    bpy = blender
    obj = trefoil_curve(bpy, cyclic=False)
    obj.select_set(True)
    with bpy.context.temp_override(**view3d_override(bpy)):
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.curve.select_all(action="SELECT")
        bpy.ops.curve.cyclic_toggle()
        V, E = curve_source._evaluated_points(obj)
        bpy.ops.object.mode_set(mode="OBJECT")
    assert len(V) > 20 and len(E) == len(V)  # closed: an open polyline has one edge fewer


def test_a_failed_output_build_leaves_none_of_its_objects(blender, monkeypatch):
    """An exception while the output objects are made (here: the box, after the surface)
    removes the objects, their meshes and the collection this run made, then propagates."""
    from flatbundle.flatbundle_addon import output

    bpy = blender
    before = scene_state(bpy)[:3]  # objects, collections, meshes
    arrays = {"surface_vertices": np.eye(3), "surface_triangles": np.array([[0, 1, 2]]),
              "box": np.array([[0.0, 0, 0], [1, 1, 1]])}

    def broken(*_args):
        raise RuntimeError("box failed")

    monkeypatch.setattr(output, "wire_box", broken)
    with pytest.raises(RuntimeError, match="box failed"):
        output.build_output(bpy.context.scene, "probe", {}, arrays, None)
    assert scene_state(bpy)[:3] == before and output.find_output("probe") is None


def test_the_orientation_seam_is_sharp_so_smooth_shading_keeps_both_normals(blender):
    """A Möbius strip (one crosscap: its triangles cannot all agree) as the add-on makes a
    surface (the job's ``surface_seam``: the core's mismatched edges): the edges its two
    triangles traverse the same way carry ``sharp_edge``, and every face corner's smooth
    normal points to its own face's side (averaging the two opposite normals at the seam
    would shade it black: the corner normals there are ⟂ their faces)."""
    from flatbundle.core.stages.surfaces.surftopo import mismatched_edges
    from flatbundle.flatbundle_addon.bridge import mesh_from_arrays

    bpy = blender
    n = 16
    t = 2 * np.pi * np.arange(n) / n
    a = np.stack([np.cos(t) * (1 - 0.2 * np.cos(t / 2)), np.sin(t) * (1 - 0.2 * np.cos(t / 2)),
                  -0.2 * np.sin(t / 2)], 1)
    b = np.stack([np.cos(t) * (1 + 0.2 * np.cos(t / 2)), np.sin(t) * (1 + 0.2 * np.cos(t / 2)),
                  0.2 * np.sin(t / 2)], 1)
    V = np.concatenate([a, b])
    i = np.arange(n)
    j = (i + 1) % n
    ai, bi = i, n + i
    aj = np.where(j == 0, n, j)  # across the half twist a meets b
    bj = np.where(j == 0, 0, n + j)
    F = np.concatenate([np.stack([ai, bi, bj], 1), np.stack([ai, bj, aj], 1)])
    me = mesh_from_arrays("moebius", V, F, sharp_edges=mismatched_edges(F))
    sharp = np.zeros(len(me.edges), bool)
    me.attributes["sharp_edge"].data.foreach_get("value", sharp)
    ev = np.empty(2 * len(me.edges), np.int32)
    me.edges.foreach_get("vertices", ev)
    ev = np.sort(ev.reshape(-1, 2), 1)
    # independent: the half-edges of F, an edge twice in one direction is a mismatch
    he = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    u, c = np.unique(he, axis=0, return_counts=True)
    expect = {tuple(sorted(e)) for e in u[c == 2].tolist()}
    assert expect and {tuple(e) for e in ev[sharp].tolist()} == expect
    cn = np.empty(3 * len(me.polygons) * 3)
    me.corner_normals.foreach_get("vector", cn)
    fn = np.empty(3 * len(me.polygons))
    me.polygons.foreach_get("normal", fn)
    dots = (cn.reshape(-1, 3, 3) * fn.reshape(-1, 1, 3)).sum(2)
    assert dots.min() > 0.3
    bpy.data.meshes.remove(me)


def test_registering_imports_no_core():
    """Enabling the add-on (register, which also cleans stale job folders) imports neither the
    core nor scipy: a broken scientific stack is reported when a job runs, and the add-on is
    never left half-registered."""
    import subprocess
    import sys
    from pathlib import Path

    import flatbundle

    root = str(Path(flatbundle.__file__).parent.parent)
    # os._exit: bpy 4.2 can crash in its own teardown at interpreter exit (SIGSEGV after the
    # answer is printed); what is measured is the import state after register
    code = ("import os, sys, bpy, flatbundle\nflatbundle.register()\n"
            "print(sorted(m for m in ('scipy', 'flatbundle.core') if m in sys.modules), "
            "flush=True)\nos._exit(0)\n")
    env = {**os.environ,
           "PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout


# ---------------------------------------------------------------- the job spec, pinned


def _pinned_settings(bpy, case: str, ring_file: str) -> None:
    """The panel settings (and scene) of one pinned case."""
    s = bpy.context.scene.flatbundle
    if case == "preset-own-resolution":
        s.source, s.preset = "PRESET", "trefoil"
    elif case == "preset-custom":
        s.source, s.preset, s.use_preset_resolution = "PRESET", "trefoil", False
        s.resolution, s.edge_length, s.resolve_crossings = "custom", 0.08, False
        s.show_cut, s.cut_phi, s.show_cocycle = True, 0.25, True
    elif case == "file-flips-phases":
        s.source, s.mesh_path, s.order, s.k, s.eigen = "FILE", ring_file, "2", 6, 2
        s.analyzed, s.analyzed_source = True, "ring"
        for flip in (True, False):
            s.generators.add().flip = flip
        s.phases.add().value = 0.3
        s.use_phases = True
    elif case == "object-solid":
        bpy.ops.mesh.primitive_cube_add()
        s.source, s.domain, s.resolution = "OBJECT", "SOLID", "coarse"
    else:  # "curve-ball-adaptive"
        trefoil_curve(bpy, bevel=0.0)
        s.source, s.domain, s.resolution, s.tube_radius = "OBJECT", "BALL", "adaptive", 0.05


#: the job spec JSON the add-on sends (issue 22: it stays byte-for-byte the same); <W> is the
#: operator's folder, <R> the ring file's
PINNED_SPECS = {
    ('preset-own-resolution', 'analyze'):
        '{"action": "analyze", "order": 1, "k": 8, "eigen": 0, "domain": "box", '
        '"crossings": "resolve", "holonomy": null, "cut": false, "cut_phi": 0.5, '
        '"cocycle": false, "phases": null, "source": {"kind": "preset", "name": "trefoil"}, '
        '"resolution": null}',
    ('preset-custom', 'analyze'):
        '{"action": "analyze", "order": 1, "k": 8, "eigen": 0, "domain": "box", '
        '"crossings": "raw", "holonomy": null, "cut": false, "cut_phi": 0.25, '
        '"cocycle": false, "phases": null, "source": {"kind": "preset", "name": "trefoil"}, '
        '"resolution": {"edge_length_fac": 0.07999999821186066, "optimize": true, '
        '"num_opt_iter": 5, "stop_energy": 20.0}}',
    ('file-flips-phases', 'analyze'):
        '{"action": "analyze", "order": 2, "k": 6, "eigen": 2, "domain": "box", '
        '"crossings": "resolve", "holonomy": [1, 0], "cut": false, "cut_phi": 0.5, '
        '"cocycle": false, "phases": null, "source": {"kind": "mesh", '
        '"path": "<R>/ring.npz", "name": "ring"}}',
    ('object-solid', 'analyze'):
        '{"action": "analyze", "order": 1, "k": 10, "eigen": 0, "domain": "solid", '
        '"crossings": "resolve", "holonomy": null, "cut": false, "cut_phi": 0.5, '
        '"cocycle": false, "phases": null, "source": {"kind": "surface", '
        '"path": "<W>/surface.npz", "name": "Cube"}, "resolution": "coarse"}',
    ('curve-ball-adaptive', 'analyze'):
        '{"action": "analyze", "order": 1, "k": 10, "eigen": 0, "domain": "ball", '
        '"crossings": "resolve", "holonomy": null, "cut": false, "cut_phi": 0.5, '
        '"cocycle": false, "phases": null, "source": {"kind": "curves", '
        '"path": "<W>/curves.npz", "name": "Trefoil", "tube_radius": 0.47757581548635036, '
        '"names": ["Trefoil"]}, "resolution": "adaptive"}',
    ('preset-own-resolution', 'compute'):
        '{"action": "compute", "order": 1, "k": 8, "eigen": 0, "domain": "box", '
        '"crossings": "resolve", "holonomy": null, "cut": false, "cut_phi": 0.5, '
        '"cocycle": false, "phases": null, "source": {"kind": "preset", "name": "trefoil"}, '
        '"resolution": null}',
    ('preset-custom', 'compute'):
        '{"action": "compute", "order": 1, "k": 8, "eigen": 0, "domain": "box", '
        '"crossings": "raw", "holonomy": null, "cut": true, "cut_phi": 0.25, '
        '"cocycle": true, "phases": null, "source": {"kind": "preset", "name": "trefoil"}, '
        '"resolution": {"edge_length_fac": 0.07999999821186066, "optimize": true, '
        '"num_opt_iter": 5, "stop_energy": 20.0}}',
    ('file-flips-phases', 'compute'):
        '{"action": "compute", "order": 2, "k": 6, "eigen": 2, "domain": "box", '
        '"crossings": "resolve", "holonomy": [1, 0], "cut": false, "cut_phi": 0.5, '
        '"cocycle": false, "phases": [0.30000001192092896], "source": {"kind": "mesh", '
        '"path": "<R>/ring.npz", "name": "ring"}}',
    ('object-solid', 'compute'):
        '{"action": "compute", "order": 1, "k": 10, "eigen": 0, "domain": "solid", '
        '"crossings": "resolve", "holonomy": null, "cut": false, "cut_phi": 0.5, '
        '"cocycle": false, "phases": null, "source": {"kind": "surface", '
        '"path": "<W>/surface.npz", "name": "Cube"}, "resolution": "coarse"}',
    ('curve-ball-adaptive', 'compute'):
        '{"action": "compute", "order": 1, "k": 10, "eigen": 0, "domain": "ball", '
        '"crossings": "resolve", "holonomy": null, "cut": false, "cut_phi": 0.5, '
        '"cocycle": false, "phases": null, "source": {"kind": "curves", '
        '"path": "<W>/curves.npz", "name": "Trefoil", "tube_radius": 0.47757581548635036, '
        '"names": ["Trefoil"]}, "resolution": "adaptive"}',
}


@pytest.mark.parametrize("case", ["preset-own-resolution", "preset-custom", "file-flips-phases",
                                  "object-solid", "curve-ball-adaptive"])
@pytest.mark.parametrize("action", ["analyze", "compute"])
def test_the_job_spec_is_pinned(blender, ring_file, tmp_path, case, action):
    """The spec for the same settings is the same JSON, byte for byte."""
    import json

    from flatbundle.flatbundle_addon.source import make_spec

    bpy = blender
    _pinned_settings(bpy, case, ring_file)
    with bpy.context.temp_override(**view3d_override(bpy)):
        spec, _name = make_spec(bpy.context, action, str(tmp_path))
    text = json.dumps(spec).replace(str(tmp_path), "<W>").replace(
        str(Path(ring_file).parent), "<R>")
    assert text == PINNED_SPECS[case, action]


# ---------------------------------------------------------------- session, texts, pure spec


def test_h1_torsion_is_stored_as_orders_and_shown_from_them(blender):
    """H_1 = Z + Z5 + Z5 (Analyze's summary: rank 1, torsion [5, 5]) is kept as the orders
    5, 5, and the status and the panel write it from them."""
    from flatbundle.flatbundle_addon.results import apply_result
    from flatbundle.flatbundle_addon.texts import h1_text

    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.preset = "PRESET", "trefoil"
    summary = {"topology": {"h1": {"rank": 1, "torsion": [5, 5]}}, "generators": [],
               "mesh": {"tets": 7}}
    msg = apply_result(bpy.context, "trefoil", {"action": "analyze", "phases": None}, summary,
                       {})
    assert [t.value for t in s.h1_torsion] == [5, 5]
    assert msg == "H1 = Z + Z5 + Z5: no loop to flip around, only the trivial bundle."
    labels = [e[1] for e in draw_panel(bpy) if e[0] == "label"]
    assert "H1 = Z + Z5 + Z5   (7 tetrahedra)" in labels, labels
    assert (h1_text(0, [2, 4]), h1_text(5, []), h1_text(0, ())) == ("Z2 + Z4", "Z^5", "0")


def test_a_failed_preset_read_is_not_kept(blender, monkeypatch):
    """A preset that cannot be read for a moment (here: load_preset raises) hides the display
    options only while it cannot: the next redraw reads it again and offers the tube and the
    box of this knot complement."""
    from flatbundle.core.app import presets

    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.preset = "PRESET", "knot-5-2"

    def unreadable(name):
        raise presets.PresetError(f"{name} is being written")

    monkeypatch.setattr(presets, "load_preset", unreadable)
    assert ("prop", "show_tube") not in draw_panel(bpy)
    monkeypatch.undo()
    log = draw_panel(bpy)
    assert ("prop", "show_tube") in log and ("prop", "show_box") in log


def test_the_preset_list_follows_the_presets_folder(blender, monkeypatch, tmp_path):
    """The Preset menu lists the presets folder as it is now: a preset added while Blender
    runs appears at the next redraw; back in the real folder, its presets are listed again."""
    import shutil

    from flatbundle.core.app import presets
    from flatbundle.flatbundle_addon.props import preset_items

    real, folder = [item[0] for item in preset_items()], presets.PRESET_DIR
    for name in ("trefoil", "hopf-link"):
        shutil.copy(folder / f"{name}.toml", tmp_path)
    monkeypatch.setattr(presets, "PRESET_DIR", tmp_path)
    assert [item[0] for item in preset_items()] == ["hopf-link", "trefoil"]
    shutil.copy(folder / "knot-5-2.toml", tmp_path)
    assert [item[0] for item in preset_items()] == ["hopf-link", "knot-5-2", "trefoil"]
    monkeypatch.undo()
    assert [item[0] for item in preset_items()] == real and "knot-5-2" in real


def test_the_spec_and_the_texts_need_no_blender():
    """The settings -> job spec module and the texts run in plain Python (bpy cannot be
    imported here): a settings stand-in gives the same spec as the panel's settings."""
    import subprocess
    import sys

    import flatbundle

    code = """if True:
        import json, sys
        sys.modules["bpy"] = None  # import bpy fails
        from types import SimpleNamespace as NS
        from flatbundle.flatbundle_addon import session, spec, texts
        s = NS(order="1", k=8, eigen=0, domain="BOX", resolve_crossings=True, analyzed=False,
               analyzed_source="", generators=[], show_cut=False, cut_phi=0.5,
               show_cocycle=False, use_phases=False, phases=[], use_preset_resolution=True,
               resolution="preview", edge_length=0.05, source="PRESET")
        print(json.dumps(spec.job_spec(s, "analyze", "trefoil",
                                       {"kind": "preset", "name": "trefoil"})))
        print(texts.h1_text(1, [5, 5]), session.SESSION.active)
        print(sorted(m for m in ("bpy", "scipy") if sys.modules.get(m)))
    """
    root = str(Path(flatbundle.__file__).parent.parent)
    env = {**os.environ,
           "PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    assert lines[0] == PINNED_SPECS["preset-own-resolution", "analyze"]
    assert lines[1:] == ["Z + Z5 + Z5 None", "[]"]


def test_core_errors_are_said_in_the_panels_words():
    """An error the core words for its command line names the panel's control instead (or,
    without one, the option as plain words): no '--' reaches the panel."""
    from flatbundle.flatbundle_addon.texts import mesher_text, panel_words

    cases = {
        "eigenfunction 0 of the trivial bundle is constant (on each connected piece) and has no "
        "zero set: choose a nontrivial class (--flip / --holonomy) or a higher --eigen":
        'eigenfunction 0 of the trivial bundle is constant (on each connected piece) and has no '
        'zero set: choose a nontrivial class ("Flip") or a higher "Surface from eigenfunction"',
        "raise --k": 'raise "Eigenfunctions"',
        "use --domain box or ball": 'use "Domain" box or ball',
        "no near-crossing; --crossings resolve decides": 'no near-crossing; "Resolve Crossings" '
                                                         "decides",
        "solver stalled; use --solver cvxopt-cholmod": "solver stalled; use the solver "
                                                       "cvxopt-cholmod",
        "a --phases / --roots character": 'a "U(1) Phases" / the roots character',
        "x --k-means y --kk": "x the k-means y the kk",  # a whole option, not a prefix
    }
    for message, said in cases.items():
        assert panel_words(message) == said
        assert "--" not in said
    assert mesher_text({"mesher": "fTetWild", "mesher_reason": "gmsh failed; use --mesher "
                        "gmsh"}) == "fTetWild: gmsh failed; use the mesher gmsh"


def test_the_controls_named_in_errors_are_the_panels_own(blender):
    """Each label the error texts use for an option is a property's name or a panel label."""
    from flatbundle.flatbundle_addon import props
    from flatbundle.flatbundle_addon.texts import CONTROLS

    names = {p.name for cls in props.CLASSES for p in cls.bl_rna.properties}
    names |= {e[1] for e in draw_panel(blender) if e[0] == "label"}
    assert set(CONTROLS.values()) <= names, set(CONTROLS.values()) - names


def test_an_error_from_the_core_names_no_option(blender, ring_file):
    """Compute of the trivial class (every Flip off) on eigenfunction 0: the core's error
    names its command-line options; the panel says it with its own controls."""
    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k = "FILE", ring_file, 4
    assert bpy.ops.flatbundle.analyze() == {"FINISHED"} and len(s.generators) == 1
    s.generators[0].flip = False
    result, err = run_op(bpy, "compute")
    assert result is None and "constant" in s.status, s.status
    assert "--" not in s.status and "--" not in err
    assert '"Flip"' in s.status and '"Surface from eigenfunction"' in s.status


def test_the_addon_modules_import_in_no_circle():
    """The add-on's modules import each other (at module level or inside a function) in no
    circle: each one's imports can be put in an order (ops -> results -> panel -> ops was one)."""
    import ast

    import flatbundle

    folder = Path(flatbundle.__file__).parent / "flatbundle_addon"
    graph = {}
    for path in folder.glob("*.py"):
        tree = ast.parse(path.read_text())
        graph[path.stem] = {node.module.split(".")[0] for node in ast.walk(tree)
                            if isinstance(node, ast.ImportFrom) and node.level == 1
                            and node.module} - {path.stem}
    done: set[str] = set()
    while len(done) < len(graph):
        ready = {m for m, deps in graph.items() if m not in done and deps <= done | {"__init__"}}
        assert ready, {m: graph[m] - done for m in graph if m not in done}
        done |= ready


def test_a_failed_preset_listing_is_not_kept(blender, monkeypatch, tmp_path):
    """While the presets cannot be listed the menu says "(no presets)"; the next redraw after
    the listing works again shows them (the failure is not remembered)."""
    import shutil

    from flatbundle.core.app import presets
    from flatbundle.flatbundle_addon.props import preset_items

    shutil.copy(presets.PRESET_DIR / "trefoil.toml", tmp_path)
    monkeypatch.setattr(presets, "PRESET_DIR", tmp_path)
    listing = presets.list_presets

    def broken(directory=None):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(presets, "list_presets", broken)
    assert [item[0] for item in preset_items()] == ["NONE"]
    monkeypatch.setattr(presets, "list_presets", listing)
    assert [item[0] for item in preset_items()] == ["trefoil"]
