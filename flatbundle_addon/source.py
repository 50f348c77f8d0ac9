"""The scene's source: its name, why it cannot run (cheap: for ``poll`` and the panel), and
the job spec for it (its entry read from the scene, the rest from :mod:`.spec`)."""

from __future__ import annotations

import os

import bpy
import numpy as np

from .bridge import open_mesh_key, open_mesh_problem, source_surface
from .curve_source import curve_problem, curves_spec
from .session import SESSION
from .spec import SourceError, check_settings, compute_problem, job_spec, output_options
from .texts import RUNNING


def source_name(settings, context) -> str | None:
    """Name of the current source (active object name or preset name), or None."""
    if settings.source == "PRESET":
        return None if settings.preset in ("", "NONE") else settings.preset
    if settings.source == "FILE":
        path = bpy.path.abspath(settings.mesh_path)
        return os.path.splitext(os.path.basename(path))[0] or None
    obj = context.active_object
    return obj.name if obj is not None else None


def source_problem(settings, context) -> str | None:
    """Why the current source cannot run (cheap checks for poll/panel), or None."""
    if SESSION.active is not None:
        return RUNNING
    if settings.source == "PRESET":
        if settings.preset in ("", "NONE"):
            return "No presets are installed"
        return None
    if settings.source == "FILE":
        path = bpy.path.abspath(settings.mesh_path)
        if not settings.mesh_path:
            return "Choose a tetrahedral mesh file"
        if not os.path.isfile(path):
            return f"The mesh file {os.path.basename(path)!r} does not exist"
        return None
    obj = context.active_object
    if obj is None:
        return "Select a mesh or curve object first (there is no active object)"
    if obj.type == "CURVE":
        return curve_problem(obj, settings.domain)
    if obj.type != "MESH":
        return f"The active object {obj.name!r} is not a mesh or a curve"
    if not obj.modifiers and obj.mode != "EDIT":  # else the evaluated mesh is checked on run
        return SESSION.open_problem(open_mesh_key(obj), lambda: open_mesh_problem(obj))
    return None


def run_problem(settings, context, action: str) -> str | None:
    """Why ``action`` cannot run now (the source's problem, then Compute's own), or None."""
    problem = source_problem(settings, context)
    if problem is None and action == "compute":
        problem = compute_problem(settings, source_name(settings, context))
    return problem


def display_options(settings, context) -> tuple[bool, str | None]:
    """(tube option, container) that act on the current source (:func:`.spec.output_options`)."""
    obj = context.active_object
    shape = SESSION.preset_shape(settings.preset) if settings.source == "PRESET" else (None,
                                                                                        None)
    return output_options(settings, shape, None if obj is None else obj.type)


def scene_source(settings, context, name: str | None, workdir: str) -> dict:
    """The spec's source entry: a preset by name, a mesh file by path, or the active curve's
    polylines / mesh's closed surface written to ``workdir``; raises :class:`SourceError`."""
    if settings.source == "PRESET":
        return {"kind": "preset", "name": name}
    if settings.source == "FILE":
        return {"kind": "mesh", "path": bpy.path.abspath(settings.mesh_path), "name": name}
    obj = context.active_object
    if obj.type == "CURVE":
        return curves_spec(obj, settings.domain, float(settings.tube_radius), workdir)
    v, f = source_surface(context, obj)
    path = os.path.join(workdir, "surface.npz")
    np.savez(path, vertices=v, triangles=f)
    return {"kind": "surface", "path": path, "name": name}


def make_spec(context, action: str, workdir: str) -> tuple[dict, str]:
    """The job spec for the panel's settings and the source's name; raises SourceError."""
    settings = context.scene.flatbundle
    problem = source_problem(settings, context)
    if problem:
        raise SourceError(problem + ".")
    name = source_name(settings, context)
    check_settings(settings)  # before anything is written to workdir
    return job_spec(settings, action, name, scene_source(settings, context, name, workdir)), name
