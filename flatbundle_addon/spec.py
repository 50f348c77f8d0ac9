"""Panel settings -> the core's job spec, and what the settings allow (pure: no ``bpy``).

``settings`` is anything with the attributes of ``scene.flatbundle`` (the property group, or a
``SimpleNamespace`` in a test); the source entry of the spec (a preset's name, a mesh file's
path, a surface or curves written to the operator's folder) is read from the scene by
:mod:`.source` and handed in. The spec is what :func:`..core.app.job.run_job` reads.
"""

from __future__ import annotations

from typing import Any


class SourceError(ValueError):
    """The chosen source cannot be used; the message is one sentence for the user."""


#: the Resolution property's levels: (identifier, name, description); identifiers are the
#: core's level names (``core.meshing.resolution.LEVELS``), plus "adaptive" and "custom"
RESOLUTION_ITEMS = [
    ("coarse", "Coarse", "Very coarse mesh: seconds, for a first look"),
    ("preview", "Preview", "Coarse mesh for a quick, fairly faithful look"),
    ("default", "Default", "Optimized mesh of moderate size"),
    ("fine", "Fine", "Fine optimized mesh: slow"),
    ("adaptive", "Adaptive", "Knot and link presets and mesh objects (gmsh): a coarse mesh "
     "refined near the zero surface and the tubes until its topology is stable"),
    ("custom", "Custom", "Use the relative edge length below"),
]
RESOLUTION_DEFAULT = "preview"
RESOLUTION_DESCRIPTION = "Tetrahedral mesh resolution of the domain (finer is slower)"

EIGEN_PROBLEM = "The eigen index must be below the number of eigenpairs"
NO_CLASS_PROBLEM = "This domain has H^1(M; Z2) = 0, so there is no nontrivial real bundle"


def resolution_of(settings: Any) -> str | dict:
    """The job spec's ``"resolution"``: the panel's level, or for Custom the relative edge
    length over the Preview level's optimization (:meth:`..core.meshing.resolution.Resolution
    .custom_edge`), in the wire form the core parses back."""
    if settings.resolution == "custom":
        from ..core.meshing.resolution import Resolution

        return Resolution.custom_edge(settings.edge_length).wire()
    return settings.resolution


def holonomy_of(settings: Any, name: str | None) -> list[int] | None:
    """Per-generator holonomy from the panel toggles if they belong to this source."""
    if settings.analyzed and settings.analyzed_source == name and len(settings.generators):
        return [int(g.flip) for g in settings.generators]
    return None


def phases_of(settings: Any, name: str | None) -> list[float] | None:
    """The phase sliders' values if phases are chosen and belong to this source."""
    if (settings.use_phases and settings.analyzed and settings.analyzed_source == name
            and len(settings.phases)):
        return [float(p.value) for p in settings.phases]
    return None


def compute_problem(settings: Any, name: str | None) -> str | None:
    """Why Compute cannot run on the source ``name`` although the source is fine, or None:
    the eigen index is not below the number of eigenpairs, or the last Analyze of this source
    found H^1(M; Z2) = 0 (and no U(1) phases are chosen)."""
    if phases_of(settings, name) is not None:
        return None if settings.eigen < settings.k else EIGEN_PROBLEM
    if settings.analyzed and settings.analyzed_source == name and not len(settings.generators):
        return NO_CLASS_PROBLEM
    if settings.eigen >= settings.k:
        return EIGEN_PROBLEM
    return None


def output_options(settings: Any, shape: tuple[str | None, str | None],
                   active_type: str | None) -> tuple[bool, str | None]:
    """Which display options act on the current source: (the tube option, the container:
    "box", "ball" or None). ``shape`` is the preset's (domain type, container), ``active_type``
    the active object's type. The tube exists for presets with a tube or solid and for a curve
    object (its knot tube); a container for complements in a box or a ball (never for a
    solid, a mesh file or a closed manifold)."""
    if settings.source == "PRESET":
        kind, box = shape
        return kind in ("link-complement", "solid-tube", "solid-voxels"), box
    if settings.source == "OBJECT":
        return active_type == "CURVE", {"BOX": "box", "BALL": "ball"}.get(settings.domain)
    return False, None


def check_settings(settings: Any) -> None:
    """Raise :class:`SourceError` unless the eigen index is below the number of eigenpairs."""
    if settings.eigen >= settings.k:
        raise SourceError(f"The eigen index {settings.eigen} must be below the number of "
                          f"eigenpairs {settings.k}.")


def job_spec(settings: Any, action: str, name: str | None, source: dict) -> dict:
    """The job spec of ``action`` ("analyze" | "compute") for these settings and the source
    entry ``source`` (its ``kind``: preset, mesh, surface or curves). A preset's own
    resolution is ``None``; a mesh file has none. Raises :class:`SourceError` for settings
    that cannot run (:func:`check_settings`)."""
    check_settings(settings)
    compute = action == "compute"
    spec: dict = {"action": action, "order": int(settings.order), "k": int(settings.k),
                  "eigen": int(settings.eigen), "domain": settings.domain.lower(),
                  "crossings": "resolve" if settings.resolve_crossings else "raw",
                  "holonomy": holonomy_of(settings, name),
                  "cut": bool(settings.show_cut) and compute,
                  "cut_phi": float(settings.cut_phi),
                  "cocycle": bool(settings.show_cocycle) and compute,
                  "phases": phases_of(settings, name) if compute else None}
    spec["source"] = source
    if source["kind"] == "preset":
        spec["resolution"] = None if settings.use_preset_resolution else resolution_of(settings)
    elif source["kind"] != "mesh":
        spec["resolution"] = resolution_of(settings)
    return spec
