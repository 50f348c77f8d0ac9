"""The 3D View sidebar panel, tab "Flat Bundle"."""

from __future__ import annotations

import bpy

from .curve_source import bevel_radius
from .results import torsion_of
from .session import SESSION
from .source import display_options, source_name, source_problem
from .spec import compute_problem
from .texts import eigenvalue_label, h1_line, near_lines, nodal_text, surface_lines


def draw_settings(layout, settings, context) -> None:
    """Source, domain and solver settings, then the buttons (disabled ones say why)."""
    col = layout.column()
    col.row().prop(settings, "source", expand=True)
    if settings.source == "PRESET":
        col.prop(settings, "preset")
        col.prop(settings, "use_preset_resolution")
        sub = col.column()
        sub.enabled = not settings.use_preset_resolution
        sub.prop(settings, "resolution")
        if settings.resolution == "custom":
            sub.prop(settings, "edge_length")
    elif settings.source == "FILE":
        col.prop(settings, "mesh_path")
    else:
        obj = context.active_object
        curve = obj is not None and obj.type == "CURVE"
        col.label(text=f"{'Curve' if curve else 'Object'}: {obj.name}" if obj
                  else "Object: (none)", icon="CURVE_DATA" if curve else "MESH_DATA")
        col.prop(settings, "domain")
        if curve:
            radius = bevel_radius(obj)
            sub = col.column()
            sub.enabled = radius is None
            sub.prop(settings, "tube_radius")
            if radius is not None:
                depth = obj.data.bevel_depth
                col.label(text=f"Tube radius {radius:.4g} (bevel depth {depth:.4g} × scale "
                               f"{radius / depth:.4g})")
        col.prop(settings, "resolution")
        if settings.resolution == "custom":
            col.prop(settings, "edge_length")
    col.prop(settings, "order")
    col.prop(settings, "k")
    row = col.row(align=True)
    row.label(text="Surface from eigenfunction")
    row.prop(settings, "eigen", text="")
    col.prop(settings, "resolve_crossings")
    row = col.row(align=True)
    tube, container = display_options(settings, context)  # only where it acts
    if tube:
        row.prop(settings, "show_tube", toggle=True)
    if container:
        row.prop(settings, "show_box", toggle=True,
                 text="Wire Ball" if container == "ball" else "Wire Box")
    row.prop(settings, "show_cut", toggle=True)
    row.prop(settings, "show_cocycle", toggle=True)
    if settings.show_cut:
        layout.prop(settings, "cut_phi", slider=True)

    problem = source_problem(settings, context)
    row = layout.row(align=True)
    row.enabled = problem is None
    row.operator("flatbundle.analyze", icon="VIEWZOOM")
    cproblem = problem or compute_problem(settings, source_name(settings, context))
    sub = row.row(align=True)
    sub.enabled = cproblem is None
    sub.operator("flatbundle.compute", icon="MOD_SMOOTH")
    if cproblem:
        layout.label(text=cproblem, icon="INFO")


def draw_analysis(layout, settings, context) -> None:
    """H_1 and the generators with a holonomy toggle each (after Analyze)."""
    if not settings.analyzed:
        layout.label(text="Analyze to see the domain's loops (H1) and the classes")
        return
    box = layout.box()
    stale = settings.analyzed_source != source_name(settings, context)
    box.label(text=f"Domain of {settings.analyzed_source}"
              + (" (other source)" if stale else ""), icon="OUTLINER_OB_MESH")
    box.label(text=h1_line(settings.h1_rank, torsion_of(settings), settings.mesh_tets))
    if settings.mesher:
        box.label(text=f"Meshed by {settings.mesher}", icon="MESH_ICOSPHERE")
    phases = settings.use_phases and len(settings.phases)
    if not len(settings.generators):
        box.label(text="No loop to flip around: only the trivial real bundle", icon="ERROR")
    else:
        box.label(text="Flip the sign around:")
    col = box.column()
    col.enabled = not phases
    for g in settings.generators:
        col.prop(g, "flip", text=g.label, toggle=False)
    if len(settings.phases):
        box.prop(settings, "use_phases")
        col = box.column()
        col.enabled = bool(phases)
        for p in settings.phases:
            col.prop(p, "value", text=f"Phase {p.label}", slider=True)
        col.prop(settings, "curve_radius")


def draw_results(layout, settings) -> None:
    """Eigenvalues and the zero surface's topology (after Compute)."""
    if not settings.computed:
        return
    box = layout.box()
    box.label(text="Eigenvalues", icon="SEQ_HISTOGRAM")
    flow = box.grid_flow(columns=2, even_columns=True, align=True)
    for i, ev in enumerate(settings.eigenvalues):
        flow.label(text=eigenvalue_label(i, ev.value, settings.eigen))
    if 0 <= settings.eigen_near < len(settings.eigenvalues):
        j = settings.eigen_near
        first, second = near_lines(j, settings.eigen)
        box.label(text=first, icon="ERROR")
        box.label(text=second)
        box.operator("flatbundle.use_eigenfunction",
                     text=f"Compare With Eigenfunction {j}").index = j
    if settings.section == "complex":
        box.label(text="Nodal curves", icon="CURVE_DATA")
        box.label(text=nodal_text(settings.nodal_loops, settings.nodal_arcs,
                                  settings.nodal_length))
        return
    box.label(text="Zero surface", icon="MESH_ICOSPHERE")
    for line in surface_lines(settings.euler_characteristic, settings.boundary_loops,
                              settings.orientable, settings.genus, settings.components):
        box.label(text=line)


class VIEW3D_PT_flatbundle(bpy.types.Panel):
    """Flat line bundles: spanning surfaces from twisted Laplacian eigenfunctions"""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Flat Bundle"
    bl_label = "Flat Bundle"

    def draw(self, context):
        settings = context.scene.flatbundle
        draw_settings(self.layout, settings, context)
        draw_analysis(self.layout, settings, context)
        draw_results(self.layout, settings)
        job = SESSION.active
        if job is not None:
            self.layout.label(text=job.running_text() + " (Esc to cancel)", icon="TIME")
        elif settings.status:
            self.layout.label(text=settings.status)
        self.layout.operator("flatbundle.clear_cache", icon="TRASH")


CLASSES = (VIEW3D_PT_flatbundle,)
