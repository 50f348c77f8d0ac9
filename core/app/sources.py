"""Where a domain comes from: a preset, a glued closed manifold, a mesh file or a surface.

Every entry point (CLI, ``run``, the Blender child job, Python) describes its input as one
:class:`.source_spec.SourceSpec`, whose ``open()`` calls one builder here per kind; each gives
a :class:`Source` — a :class:`..mesh.domain.Domain` (mesh + named loops + component names) and,
for presets, the preset with its own class — for one :class:`.pipeline.Pipeline`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..mesh.domain import Domain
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


def glued_names() -> list[str]:
    from ..manifolds.catalog import list_glued

    return list(list_glued())


def preset_names() -> list[str]:
    from .presets import list_presets

    return [p.name for p in list_presets()]


def known_names() -> list[str]:
    return sorted(set(glued_names()) | set(preset_names()))


def open_surface(path: Path, resolution: Resolution = UNSET, domain: str = "solid",
                 margin: float | None = None, mesher: str | None = None) -> Source:
    """The domain of a surface file: the solid it bounds, or its complement in a box or a
    ball, by ``domain``; ``margin`` and ``mesher`` as for
    :func:`..meshing.user_surfaces.surface_domain`."""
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
    """The complement of a knot or link read from a polyline file (its tubes of radius
    ``tube_radius``, default :data:`CURVE_TUBE_FRACTION`, in a box or a ball); the components
    are named A, B, … (K for a knot), their meridians are the loops.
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


def surface_arrays(path: str | Path) -> tuple:
    """(V, F) of a job's surface: an .npz with ``vertices`` and ``triangles``."""
    import numpy as np

    with np.load(path) as data:
        return (np.asarray(data["vertices"], dtype=np.float64),
                np.asarray(data["triangles"], dtype=np.int64))


def checked_domain(which: str) -> str:
    """``which`` if it is one of :data:`DOMAINS`, else a :class:`UsageError` naming them."""
    if which not in DOMAINS:
        raise UsageError(f"Unknown domain {which!r}: choose one of {', '.join(DOMAINS)}.")
    return which


def open_preset(name: str, resolution: Resolution = UNSET) -> Source:
    """A preset by name (or ``.toml`` path), meshed at ``resolution``, with its own class."""
    from .presets import PresetError, build_preset_domain, load_preset

    try:
        preset = load_preset(name)
    except (KeyError, PresetError) as exc:
        raise UsageError(f"There is no preset named {name!r}.") from exc
    return Source(build_preset_domain(preset, resolution=resolution), preset)


def open_glued(name: str, resolution: Resolution = UNSET) -> Source:
    """A glued closed manifold of the catalog (:func:`..manifolds.catalog.glued_domain`)."""
    from ..manifolds.catalog import glued_domain

    return Source(glued_domain(name, resolution.glued))


def open_surface_arrays(path: str | Path, name: str, domain: str,
                        resolution: Resolution = UNSET,
                        mesher: str | None = None) -> Source:
    """The domain of the job's surface (an .npz of :func:`surface_arrays`): the solid it
    bounds or its complement in a box or a ball (``domain``)."""
    from ..meshing.user_surfaces import surface_domain

    v, f = surface_arrays(path)
    return Source(surface_domain(v, f, checked_domain(domain), resolution=resolution,
                                 name=name, mesher=mesher or "auto"))


def open_curve_arrays(path: str | Path, name: str, names: list[str] | None,
                      tube_radius: float, domain: str, resolution: Resolution = UNSET,
                      mesher: str | None = None) -> Source:
    """The complement of a knot or link in a box or a ball from a Blender curve object:
    ``path`` an .npz with ``points`` (all components' points, in order) and ``counts``
    (points per component), ``names`` (one per component)."""
    import numpy as np

    from ..mesh.surface_files import checked_curve
    from ..meshing.domains import link_complement

    with np.load(path) as data:
        points = np.asarray(data["points"], dtype=np.float64)
        counts = np.asarray(data["counts"], dtype=np.int64)
    curves = [checked_curve(c, k + 1, f"the curve {name!r}")
              for k, c in enumerate(np.split(points, np.cumsum(counts)[:-1]))]
    if domain not in ("box", "ball"):
        raise UsageError(f"A curve is a knot: its domain is the complement of its tube in a box "
                         f"or a ball, not {domain!r}.")
    radius = float(tube_radius or 0)
    if not radius > 0:
        raise UsageError(f"The tube radius must be positive, got {radius:g}.")
    return Source(link_complement(curves, radius, container=domain, names=names, name=name,
                                  resolution=resolution, mesher=mesher or "auto"))
