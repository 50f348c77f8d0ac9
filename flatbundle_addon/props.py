"""Scene settings and last-run results of the Flat Bundle panel (``scene.flatbundle``)."""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from .session import SESSION
from .spec import RESOLUTION_DEFAULT, RESOLUTION_DESCRIPTION, RESOLUTION_ITEMS


def preset_items(_self=None, _context=None) -> list[tuple[str, str, str]]:
    """Enum items of the installed presets (:meth:`.session.Session.preset_items`: kept
    referenced, refreshed when the presets change)."""
    return SESSION.preset_items()


class FLATBUNDLE_PG_generator(bpy.types.PropertyGroup):
    """One generator of H^1(M; Z2) and whether the bundle flips sign around it."""

    label: StringProperty(
        name="Generator", description="Name of this Z2 cohomology generator (by its loop)")
    flip: BoolProperty(
        name="Flip", default=True,
        description="Holonomy -1 (the section changes sign) around this generator's loop")


class FLATBUNDLE_PG_phase(bpy.types.PropertyGroup):
    """One free generator of H_1 and the U(1) phase of the bundle around its loop."""

    label: StringProperty(
        name="Loop", description="The loop (free generator of H_1) this phase is measured on")
    value: FloatProperty(
        name="Phase", default=0.5, min=0.0, max=1.0, precision=3, step=1, subtype="FACTOR",
        description="Holonomy e^(2 pi i theta) around this loop, theta in turns: 0 is the "
                    "trivial bundle, 1/2 the real twisted one (a zero surface), anything else "
                    "a complex bundle whose eigenfunction vanishes on nodal curves")


class FLATBUNDLE_PG_torsion(bpy.types.PropertyGroup):
    """One invariant factor of the torsion of H_1 (a cyclic summand Z_t)."""

    value: IntProperty(name="Order", min=2, default=2,
                       description="Order t of the cyclic summand Z_t of H_1")


class FLATBUNDLE_PG_eigenvalue(bpy.types.PropertyGroup):
    """One eigenvalue of the last Compute (stored for display)."""

    value: FloatProperty(name="Eigenvalue", description="Laplacian eigenvalue", precision=5)


def _apply_preset(self, _context) -> None:
    """Choosing a preset adopts its element order, number of eigenpairs and eigen index."""
    try:
        from ..core.app.presets import load_preset

        p = load_preset(self.preset)
    except Exception:  # no presets installed: keep the current values
        return
    self.order = str(p.order) if p.order in (1, 2) else "1"
    self.k = max(1, min(100, int(p.k)))
    self.eigen = max(0, min(99, int(p.eigen_index)))


class FLATBUNDLE_PG_settings(bpy.types.PropertyGroup):
    """Settings of the Flat Bundle panel and the results of its last Analyze / Compute."""

    source: EnumProperty(
        name="Source", default="OBJECT",
        description="What to compute on: the active mesh or curve object, a built-in preset "
                    "or a mesh file",
        items=[("OBJECT", "Active Object", "The active mesh object (a closed surface) or "
                "curve object (closed splines: a knot or link)"),
               ("PRESET", "Preset", "A built-in knot, link or domain preset"),
               ("FILE", "Mesh File", "A tetrahedral mesh file (.vtu, .msh, .mesh or .npz)")])
    mesh_path: StringProperty(
        name="Mesh File", subtype="FILE_PATH",
        description="Tetrahedral mesh of a 3-manifold (.vtu, .msh, .mesh, or .npz with "
                    "points and tets)")
    preset: EnumProperty(
        name="Preset", items=preset_items, update=_apply_preset,
        description="Built-in preset: a knot, link, solid or closed manifold with its domain, "
                    "bundle choice, element order and eigen index")
    domain: EnumProperty(
        name="Domain", default="BOX",
        description="Which 3-manifold the surface bounds (for a curve: the complement of its "
                    "tube in a box or a ball)",
        items=[("SOLID", "Solid", "The solid bounded by the surface"),
               ("BOX", "Complement in Box", "A box around the surface minus its inside"),
               ("BALL", "Complement in Ball", "A ball around the surface minus its inside")])
    tube_radius: FloatProperty(
        name="Tube Radius", default=0.03, min=0.002, max=0.2, precision=3, step=0.1,
        description="Radius of the tube removed around an active curve object (a knot or "
                    "link), relative to the curve's bounding box diagonal; a curve with a "
                    "round bevel uses its bevel depth times the object's scale instead")
    resolution: EnumProperty(
        name="Resolution", default=RESOLUTION_DEFAULT, description=RESOLUTION_DESCRIPTION,
        items=RESOLUTION_ITEMS)
    edge_length: FloatProperty(
        name="Edge Length", default=0.05, min=0.005, max=0.5, precision=3, step=1,
        description="Target tetrahedron edge length relative to the domain's bounding box "
                    "diagonal (Custom resolution)")
    use_preset_resolution: BoolProperty(
        name="Preset Resolution", default=True,
        description="Use the resolution stored in the preset instead of the value above")
    order: EnumProperty(
        name="Accuracy", default="1",
        description="How the Laplacian is discretized: the finite element order, linear (P1) "
                    "or quadratic (P2)",
        items=[("1", "Linear", "Linear finite elements (P1): fast"),
               ("2", "Quadratic", "Quadratic finite elements (P2): more accurate, slower")])
    k: IntProperty(
        name="Eigenfunctions", default=10, min=1, max=100,
        description="How many of the lowest eigenpairs (eigenvalue and eigenfunction) of the "
                    "twisted Laplacian to compute")
    eigen: IntProperty(
        name="Surface From Eigenfunction", default=0, min=0, max=99,
        description="Which eigenfunction's zero set becomes the surface: 0 is the lowest (the "
                    "eigen index)")
    resolve_crossings: BoolProperty(
        name="Resolve Crossings", default=True,
        description="Where the zero set nearly crosses itself (a class flipping several loops "
                    "is close to the union of their surfaces), decide each near-crossing one "
                    "way, so the surface's topology does not change with the mesh; off: the "
                    "plain zero set")
    show_tube: BoolProperty(
        name="Tube", default=True,
        description="Add the preset's knot or link tube (for a solid preset: its boundary) to "
                    "the output collection")
    show_box: BoolProperty(
        name="Container", default=True,
        description="Add the box or ball the domain lies in as a wireframe to the output "
                    "collection")
    show_cut: BoolProperty(
        name="Harmonic Cut", default=False,
        description="Also compute the harmonic one-form cut of the chosen class (a level set "
                    "of the harmonic circle-valued potential of its integer lift, paper 10.3) "
                    "and add it for comparison; skipped when the class has no integer lift")
    show_cocycle: BoolProperty(
        name="Cocycle", default=False,
        description="Show the class's cocycle (triangles it crosses): the interior triangles "
                    "on which the chosen class's Z2 cochain is -1, the dual one-form of paper "
                    "Fig. 5, as one more output object")
    cut_phi: FloatProperty(
        name="Cut Level", default=0.5, min=0.0, max=1.0, precision=3, step=1, subtype="FACTOR",
        description="The level phi (mod 1) of the harmonic potential whose level set is the "
                    "harmonic cut: as phi varies the cuts sweep the domain")

    # results of the last Analyze (for the source named in analyzed_source)
    analyzed: BoolProperty(
        name="Analyzed", default=False, description="An Analyze result is shown below")
    analyzed_source: StringProperty(
        name="Analyzed Source", description="Source (object or preset) the results belong to")
    h1_rank: IntProperty(name="H1 Rank", description="Rank of the free part of H_1(M; Z)")
    h1_torsion: CollectionProperty(
        type=FLATBUNDLE_PG_torsion, name="H1 Torsion",
        description="Invariant factors of the torsion of H_1(M; Z)")
    mesh_tets: IntProperty(name="Tetrahedra", description="Tetrahedra in the last mesh")
    mesher: StringProperty(name="Mesher", description="Which mesher made the last mesh, and why")
    generators: CollectionProperty(
        type=FLATBUNDLE_PG_generator,
        description="Generators of H^1(M; Z2) with their holonomy choice")
    phases: CollectionProperty(
        type=FLATBUNDLE_PG_phase,
        description="Free generators of H_1 with the U(1) phase around each")
    use_phases: BoolProperty(
        name="U(1) Phases", default=False,
        description="Choose a complex flat bundle by its phase around each loop instead of "
                    "the sign flips: the output is the eigenfunction's nodal curves (as tubes), "
                    "or its zero surface when every phase is 0 or 1/2")
    curve_radius: FloatProperty(
        name="Curve Radius", default=0.004, min=0.0005, max=0.05, precision=4, step=0.1,
        description="Tube radius of the nodal curves, relative to the domain's bounding box "
                    "diagonal")

    # results of the last Compute
    computed: BoolProperty(
        name="Computed", default=False, description="A Compute result is shown below")
    eigenvalues: CollectionProperty(
        type=FLATBUNDLE_PG_eigenvalue, description="Eigenvalues of the last Compute")
    euler_characteristic: IntProperty(
        name="Euler Characteristic", description="Euler characteristic of the zero surface")
    boundary_loops: IntProperty(
        name="Boundary Loops", description="Number of boundary loops of the zero surface")
    components: IntProperty(
        name="Components", description="Connected components of the zero surface")
    orientable: BoolProperty(
        name="Orientable", description="Whether the zero surface is orientable")
    genus: IntProperty(
        name="Genus", description="Genus (orientable) or crosscap number (non-orientable)")
    eigen_near: IntProperty(
        name="Nearly Equal Eigenfunction", default=-1,
        description="Index of an eigenvalue nearly equal to the chosen one in the last Compute "
                    "(-1: none); then where the zero surface lands is arbitrary between them")
    eigen_gap: FloatProperty(
        name="Eigenvalue Gap", default=0.0,
        description="Relative gap between the chosen eigenvalue and the next one")
    section: StringProperty(
        name="Section", description="real (a zero surface) or complex (nodal curves) for the "
                                    "last Compute")
    nodal_loops: IntProperty(
        name="Nodal Loops", description="Closed nodal curves of the last complex section")
    nodal_arcs: IntProperty(
        name="Nodal Arcs", description="Nodal curves ending on the boundary of the domain")
    nodal_length: FloatProperty(
        name="Nodal Length", description="Total length of the nodal curves", precision=4)
    status: StringProperty(
        name="Status", description="Message of the last run")


CLASSES = (FLATBUNDLE_PG_generator, FLATBUNDLE_PG_phase, FLATBUNDLE_PG_torsion,
           FLATBUNDLE_PG_eigenvalue, FLATBUNDLE_PG_settings)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.flatbundle = PointerProperty(
        type=FLATBUNDLE_PG_settings, name="Flat Bundle",
        description="Flat Bundle settings and results")


def unregister() -> None:
    del bpy.types.Scene.flatbundle
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
