"""Where a domain comes from: a preset, a glued closed manifold, a mesh file or a surface.

Every entry point (CLI, ``run``, the Blender child job, Python) turns its input into one
:class:`Source` — a :class:`..mesh.domain.Domain` (mesh + named loops + component names) and,
for presets, the preset with its own class — and hands it to one :class:`.pipeline.Pipeline`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..mesh.domain import Domain
from ..mesh.tetmesh import MeshError
from ..meshing import DOMAINS
from ..meshing.resolution import UNSET, Resolution
from .pipeline import Pipeline


class UsageError(ValueError):
    """Bad input from the user (reported as one line; the CLI exits with code 2)."""


@dataclass(frozen=True)
class Source:
    """A domain and, when it came from a preset, that preset (its class, order, k, eigen)."""

    domain: Domain
    preset: Any = None
    flip: tuple[str, ...] | str | None = None  #: a saved mesh's class (:meth:`save`)

    @property
    def name(self) -> str:
        return self.preset.name if self.preset is not None else self.domain.mesh.name

    @property
    def default_flip(self) -> tuple[str, ...] | str:
        """The class the source names: the preset's ``[bundle] flip`` as loop names, "all"
        or "none"; "all" (every generator) for other sources."""
        p = self.preset
        if p is None:
            return "all" if self.flip is None else self.flip
        if p.flip_mode != "names":
            return p.flip_mode
        names = self.domain.component_names
        return tuple(names[i] for i in p.flip_indices(self.domain)) or "all"

    def pipeline(self, **kw: Any) -> Pipeline:
        return Pipeline(self.domain, default_flip=self.default_flip, **kw)

    def save(self, path: str | Path) -> Path:
        """Write the mesh (:func:`..mesh.files.save_mesh`); an .npz keeps the named loops and
        the class, so :func:`open_mesh` of it names classes as this source does."""
        from ..mesh.files import save_mesh

        d = self.domain
        return save_mesh(d.mesh, path, d.loops, d.component_names, self.default_flip)


def open_mesh(path: str | Path) -> Source:
    """A mesh file as a source, with the named loops and class an .npz of :meth:`Source.save`
    keeps."""
    from dataclasses import replace

    from ..mesh.files import load_named_mesh

    mesh, loops, names, flip = load_named_mesh(path)
    return Source(replace(Domain.of_mesh(mesh), loops=loops, component_names=names), flip=flip)


def _glued_names() -> list[str]:
    from ..manifolds.catalog import list_glued

    return list(list_glued())


def _preset_names() -> list[str]:
    from .presets import list_presets

    return [p.name for p in list_presets()]


def known_names() -> list[str]:
    return sorted(set(_glued_names()) | set(_preset_names()))


def open_source(arg: str, resolution: Any = None, domain: str | None = None,
                margin: float | None = None, mesher: str | None = None,
                tube_radius: float | None = None) -> Source:
    """A mesh file path, a surface file (``.obj .stl .ply .off``: the solid it bounds, or its
    complement in a box or a ball, by ``domain``; ``margin`` and ``mesher`` as for
    :func:`..meshing.user_surfaces.surface_domain`), a preset name or a glued closed manifold
    name (presets first: a preset of a glued manifold names its loops and class). A polyline
    file (``.txt .xyz``) is a knot or link: the complement of its tubes (``tube_radius``) in a
    box (``domain``, default) or a ball. ``resolution``: a :class:`Resolution` or what
    :meth:`Resolution.parse` takes (the Python API's edge: parsed here, once)."""
    from ..mesh.surface_files import CURVE_SUFFIXES, SURFACE_SUFFIXES

    resolution = Resolution.parse(resolution)
    path = Path(arg)
    if path.suffix.lower() in CURVE_SUFFIXES:
        if not path.exists():
            raise MeshError(f"curve file not found: {arg}")
        return open_curves(path, resolution, domain or "box", margin, mesher, tube_radius)
    if tube_radius is not None:
        raise UsageError(f"--tube-radius applies to curve files ({', '.join(CURVE_SUFFIXES)}), "
                         f"not to {arg!r}")
    if path.suffix.lower() in SURFACE_SUFFIXES:
        if not path.exists():
            raise MeshError(f"surface file not found: {arg}")
        return open_surface(path, resolution, domain or "solid", margin, mesher)
    if domain is not None or margin is not None or mesher is not None:
        raise UsageError("--domain, --margin and --mesher apply to surface and curve files "
                         f"({', '.join(SURFACE_SUFFIXES + CURVE_SUFFIXES)}), not to {arg!r}")
    if not path.suffix and arg in _preset_names():  # a name without a suffix: a name first
        from .presets import build_preset_domain, load_preset

        preset = load_preset(arg)
        return Source(build_preset_domain(preset, resolution=resolution), preset)
    if not path.suffix and arg in _glued_names():
        from ..manifolds.catalog import glued_domain

        return Source(glued_domain(arg, resolution.glued))
    if path.exists():
        if resolution.given:
            raise UsageError(f"{arg!r} is a mesh already: the resolution {resolution.wire()!r} "
                             "applies to presets, glued names, surface and curve files")
        return open_mesh(path)
    if path.suffix:
        raise MeshError(f"mesh file not found: {arg}")
    raise UsageError(f"{arg!r} is neither a mesh file nor a known domain name; known names: "
                     f"{', '.join(known_names())}")


def open_surface(path: Path, resolution: Resolution = UNSET, domain: str = "solid",
                 margin: float | None = None, mesher: str | None = None) -> Source:
    """The domain of a surface file (see :func:`open_source`)."""
    from ..mesh.surface_files import read_surface_file
    from ..meshing.user_surfaces import surface_domain

    if domain not in DOMAINS:
        raise UsageError(f"unknown --domain {domain!r}: choose one of {', '.join(DOMAINS)}")
    V, F = read_surface_file(path)
    return Source(surface_domain(V, F, domain, resolution=resolution, name=path.stem,
                                 margin=0.25 if margin is None else margin,
                                 mesher=mesher or "auto"))


#: default tube radius of a curve file: this fraction of its bounding-box diagonal
CURVE_TUBE_FRACTION = 0.03


def open_curves(path: Path, resolution: Resolution = UNSET, domain: str = "box",
                margin: float | None = None, mesher: str | None = None,
                tube_radius: float | None = None, size_field: tuple | None = None) -> Source:
    """The complement of a knot or link read from a polyline file (see :func:`open_source`);
    the components are named A, B, … (K for a knot), their meridians are the loops.
    ``size_field``: gmsh's background size field (:mod:`.adaptive`)."""
    import numpy as np

    from ..mesh.surface_files import read_polylines
    from ..meshing.domains import link_complement

    if domain not in ("box", "ball"):
        raise UsageError(f"a curve file's --domain is box or ball, not {domain!r}")
    curves = read_polylines(path)
    if tube_radius is None:
        P = np.concatenate(curves)
        tube_radius = CURVE_TUBE_FRACTION * float(np.linalg.norm(np.ptp(P, axis=0)))
    if not tube_radius > 0:
        raise UsageError(f"--tube-radius must be positive, got {tube_radius}")
    kw: dict = {} if margin is None else {"margin": margin}
    if size_field is not None:
        kw.update(size_field=size_field)
    return Source(link_complement(curves, tube_radius, container=domain, name=path.stem,
                                  resolution=resolution, mesher=mesher or "auto", **kw))


def source_from_spec(spec: dict, resolution: Resolution = UNSET) -> Source:
    """The Blender job's source at ``resolution`` (the spec's, parsed by the job):
    ``{"kind": "preset", "name"}``, ``{"kind": "surface", "path" (an .npz with vertices,
    triangles), "name"}`` with ``spec["domain"]`` solid | box | ball,
    ``{"kind": "curves", "path", "name", "names", "tube_radius"}`` (a knot or link: box |
    ball) or ``{"kind": "mesh", "path"}``. Adaptive refinement is no resolution:
    :func:`.adaptive.adaptive_from_spec` runs it over these sources."""

    source = spec.get("source") or {}
    kind = source.get("kind")
    if kind == "preset":
        from .presets import PresetError, build_preset_domain, load_preset

        try:
            preset = load_preset(source["name"])
        except (KeyError, PresetError) as exc:
            raise UsageError(f"There is no preset named {source.get('name')!r}.") from exc
        return Source(build_preset_domain(preset, resolution=resolution), preset)
    if kind == "surface":
        from ..meshing.user_surfaces import surface_domain

        v, f = spec_surface(source)
        return Source(surface_domain(v, f, spec_domain(spec), resolution=resolution,
                                     name=str(source.get("name") or "surface"),
                                     mesher=spec.get("mesher") or "auto"))
    if kind == "curves":
        return _curves_from_spec(spec, source, resolution)
    if kind == "mesh":
        return open_mesh(source["path"])
    raise UsageError("The job names no source: give a preset, a surface, curves or a mesh "
                     "file.")


def spec_surface(source: dict):
    """(V, F) of a job's surface: an .npz with ``vertices`` and ``triangles``."""
    import numpy as np

    with np.load(source["path"]) as data:
        return (np.asarray(data["vertices"], dtype=np.float64),
                np.asarray(data["triangles"], dtype=np.int64))


def spec_domain(spec: dict) -> str:
    which = spec.get("domain", "box")
    if which not in DOMAINS:
        raise UsageError(f"Unknown domain {which!r}: choose one of {', '.join(DOMAINS)}.")
    return which


def _curves_from_spec(spec: dict, source: dict, resolution: Resolution) -> Source:
    """The complement of a knot or link in a box or a ball from a Blender curve object:
    ``source["path"]`` an .npz with ``points`` (all components' points, in order) and
    ``counts`` (points per component), ``tube_radius``, ``names`` (one per component)."""
    import numpy as np

    from ..meshing.domains import link_complement

    with np.load(source["path"]) as data:
        points = np.asarray(data["points"], dtype=np.float64)
        counts = np.asarray(data["counts"], dtype=np.int64)
    from ..mesh.surface_files import checked_curve

    curves = [checked_curve(c, k + 1, f"the curve {source.get('name') or 'curve'!r}")
              for k, c in enumerate(np.split(points, np.cumsum(counts)[:-1]))]
    which = spec.get("domain", "box")
    if which not in ("box", "ball"):
        raise UsageError(f"A curve is a knot: its domain is the complement of its tube in a box "
                         f"or a ball, not {which!r}.")
    radius = float(source.get("tube_radius") or 0)
    if not radius > 0:
        raise UsageError(f"The tube radius must be positive, got {radius:g}.")
    return Source(link_complement(curves, radius, container=which, names=source.get("names"),
                                  name=str(source.get("name") or "curve"),
                                  resolution=resolution, mesher=spec.get("mesher") or "auto"))
