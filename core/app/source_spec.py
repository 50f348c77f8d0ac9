"""One description of a source, whatever front end names it: :class:`SourceSpec`.

The CLI's argument (a mesh, surface or curve file, a preset or glued name:
:meth:`SourceSpec.from_args`) and the Blender job's ``"source"`` (a preset, a surface or curves
of a mesh object, a mesh file: :meth:`SourceSpec.from_json`, the wire format of :mod:`.job`)
become one frozen value. Its :meth:`~SourceSpec.key` is equal exactly when the mesh is the
same (the job server reuses a Pipeline by it) and :meth:`~SourceSpec.open` is the one
dispatch from a kind to its builder in :mod:`.sources`. How it is meshed is a
:class:`.meshplan.MeshPlan` (a :class:`..meshing.resolution.Resolution` and a strategy), parsed
here once from what the front end spelled; the adaptive strategy meshes, solves the spec's
:class:`.query.Query` and remeshes (:mod:`.adaptive`), so that query is part of the spec and of
its key.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..mesh.tetmesh import MeshError
from ..progress import Progress
from .meshplan import MeshPlan
from .query import Query
from .sources import (
    Source,
    UsageError,
    checked_domain,
    glued_names,
    known_names,
    open_curve_arrays,
    open_curves,
    open_glued,
    open_mesh,
    open_preset,
    open_surface,
    open_surface_arrays,
    preset_names,
    surface_arrays,
)

__all__ = ["KINDS", "SourceSpec", "open_source"]

#: the kinds of source: a preset or glued manifold by name, a tetrahedral mesh file, a surface
#: or polyline file (the CLI), a surface or curves as arrays in an .npz (the Blender job)
KINDS = ("preset", "glued", "mesh", "surface-file", "curve-file", "surface", "curves")
#: the arrays whose content identifies an .npz source (coordinates first, then integers)
ARRAY_KEYS = {"surface": ("vertices", "triangles"), "curves": ("points", "counts")}


@dataclass(frozen=True)
class SourceSpec:
    """A source by kind (:data:`KINDS`) and the fields that kind uses: ``name`` (a preset or
    glued name; the display name of the job's surface or curves), ``path`` (a file),
    ``names`` (the job's curve components), ``tube_radius``, ``domain`` (solid | box | ball),
    ``margin``, ``mesher``, ``resolution`` (a :class:`.meshplan.MeshPlan`; what its
    ``parse`` takes is parsed on construction) and ``query`` (the class the adaptive strategy
    follows; None otherwise)."""

    kind: str
    name: str = ""
    path: str = ""
    names: tuple[str, ...] | None = None
    tube_radius: float | None = None
    domain: str | None = None
    margin: float | None = None
    mesher: str | None = None
    resolution: MeshPlan = MeshPlan()
    query: Query | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"source kind {self.kind!r} is not one of {', '.join(KINDS)}")
        if self.names is not None:
            object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "resolution", MeshPlan.parse(self.resolution))

    @property
    def adaptive(self) -> bool:
        """Whether the adaptive strategy meshes this source."""
        return self.resolution.adaptive

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_args(cls, arg: str, resolution: Any = None, domain: str | None = None,
                  margin: float | None = None, mesher: str | None = None,
                  tube_radius: float | None = None, query: Query | None = None
                  ) -> SourceSpec:
        """The CLI's source: a polyline file (``.txt .xyz``: a knot or link, the complement of
        its tubes in a box, by default, or a ball), a surface file (``.obj .stl .ply .off``:
        the solid it bounds, by default, or its complement in a box or a ball), a preset name,
        a glued closed manifold name (presets first) or a mesh file. Options that do not apply
        to the kind are refused (:class:`UsageError`), a missing file is a :class:`MeshError`;
        an adaptive resolution leaves those checks to :mod:`.adaptive` and keeps ``query``."""
        from ..mesh.surface_files import CURVE_SUFFIXES, SURFACE_SUFFIXES

        plan = MeshPlan.parse(resolution)
        path, check = Path(arg), not plan.adaptive
        suffix = path.suffix.lower()
        opts = dict(domain=domain, margin=margin, mesher=mesher, resolution=plan,
                    query=None if check else (query or Query()))
        if suffix in CURVE_SUFFIXES:
            if check and not path.exists():
                raise MeshError(f"curve file not found: {arg}")
            return cls("curve-file", path=arg, tube_radius=tube_radius, **opts)
        if check and tube_radius is not None:
            raise UsageError(f"--tube-radius applies to curve files ({', '.join(CURVE_SUFFIXES)}"
                             f"), not to {arg!r}")
        if suffix in SURFACE_SUFFIXES:
            if check and not path.exists():
                raise MeshError(f"surface file not found: {arg}")
            return cls("surface-file", path=arg, tube_radius=tube_radius, **opts)
        if check and (domain is not None or margin is not None or mesher is not None):
            raise UsageError("--domain, --margin and --mesher apply to surface and curve files "
                             f"({', '.join(SURFACE_SUFFIXES + CURVE_SUFFIXES)}), not to {arg!r}")
        if not suffix and arg in preset_names():  # a name without a suffix: a name first
            return cls("preset", name=arg, tube_radius=tube_radius, **opts)
        if not suffix and arg in glued_names():
            return cls("glued", name=arg, tube_radius=tube_radius, **opts)
        if check and path.exists() and plan.resolution.given:
            raise UsageError(f"{arg!r} is a mesh already: the resolution "
                             f"{plan.resolution.wire()!r} "
                             "applies to presets, glued names, surface and curve files")
        if check and not path.exists():
            if suffix:
                raise MeshError(f"mesh file not found: {arg}")
            raise UsageError(f"{arg!r} is neither a mesh file nor a known domain name; known "
                             f"names: {', '.join(known_names())}")
        return cls("mesh", path=arg, tube_radius=tube_radius, **opts)

    @classmethod
    def from_json(cls, spec: dict) -> SourceSpec:
        """The job's source (:mod:`.job`; fields checked by :func:`.job.check_spec`):
        ``spec["source"]`` is ``{"kind": "preset", "name"}``, ``{"kind": "surface", "path"
        (an .npz of vertices, triangles), "name"}``, ``{"kind": "curves", "path" (points,
        counts), "name", "names", "tube_radius"}`` or ``{"kind": "mesh", "path"}``;
        ``spec["domain"]`` (default box), ``spec["mesher"]``, ``spec["resolution"]`` (a mesh
        file has its own: it is ignored). An adaptive resolution remeshes a preset or a
        surface for the spec's query (:meth:`.query.Query.from_json`)."""
        source = spec.get("source") or {}
        kind, resolution = source.get("kind"), MeshPlan.parse(spec.get("resolution"))
        adaptive = resolution.adaptive
        if adaptive and kind not in ("preset", "surface"):
            raise UsageError("Adaptive resolution remeshes a knot or link preset or a surface: "
                             "choose another resolution for a curve or a mesh file.")
        opts = dict(resolution=resolution, query=Query.from_json(spec) if adaptive else None)
        if kind == "preset":
            return cls("preset", name=str(source.get("name")), **opts)
        where = dict(path=str(source.get("path")), domain=spec.get("domain", "box"),
                     mesher=spec.get("mesher"), **opts)
        if kind == "surface":
            return cls("surface", name=str(source.get("name") or "surface"), **where)
        if kind == "curves":
            return cls("curves", name=str(source.get("name") or "curve"),
                       names=source.get("names"),
                       tube_radius=float(source.get("tube_radius") or 0), **where)
        if kind == "mesh":
            return cls("mesh", path=str(source["path"]))
        raise UsageError("The job names no source: give a preset, a surface, curves or a mesh "
                         "file.")

    # ------------------------------------------------------------------ identity
    def key(self) -> tuple:
        """What identifies the mesh this spec makes: the kind, its content (a preset's file
        stamp, a mesh, surface or curve file's resolved path and stamp, an .npz's arrays: the
        same arrays written twice are one source), every field but the path, the resolution
        and an adaptive spec's query. Equal keys mean the same mesh."""
        return (self.kind, self._content(), self.name, self.names, self.tube_radius,
                self.domain, self.margin, self.mesher,
                self.resolution.strategy,
                json.dumps(self.resolution.resolution.wire(), sort_keys=True),
                None if self.query is None else self.query.key())

    def _content(self) -> Any:
        if self.kind == "preset":
            from .presets import PRESET_DIR

            p = Path(self.name) if self.name.endswith(".toml") else PRESET_DIR / f"{self.name}.toml"
            return _stamp(p)
        if self.kind in ARRAY_KEYS:
            return array_hash(self.path, ARRAY_KEYS[self.kind])
        if self.path:
            p = Path(self.path).resolve()
            return (str(p), _stamp(p))
        return None

    # ------------------------------------------------------------------ opening
    def open(self, progress: Progress | None = None, solver: str = "auto") -> Source:
        """Mesh or load the source: the builder of :mod:`.sources` for its kind; an adaptive
        resolution meshes, solves the query (with ``solver``) and remeshes
        (:func:`.adaptive.adaptive_source`; ``progress`` sees its rounds)."""
        if self.adaptive:
            return self._open_adaptive(progress, solver)
        res = self.resolution.resolution
        if self.kind == "preset":
            return open_preset(self.name, res)
        if self.kind == "glued":
            return open_glued(self.name, res)
        if self.kind == "mesh":
            return open_mesh(self.path)
        if self.kind == "surface-file":
            return open_surface(Path(self.path), res, self.domain or "solid", self.margin,
                                self.mesher)
        if self.kind == "curve-file":
            return open_curves(Path(self.path), res, self.domain or "box", self.margin,
                               self.mesher, self.tube_radius)
        if self.kind == "surface":
            return open_surface_arrays(self.path, self.name, self.domain or "box", res,
                                       self.mesher)
        return open_curve_arrays(self.path, self.name,
                                 None if self.names is None else list(self.names),
                                 self.tube_radius or 0.0, self.domain or "box", res,
                                 self.mesher)

    def _open_adaptive(self, progress: Progress | None, solver: str) -> Source:
        from .adaptive import adaptive_source

        q = self.query or Query()
        surface = None
        if self.kind == "surface":  # the job's mesh object: its arrays, named by the object
            checked_domain(self.domain or "box")
            surface = surface_arrays(self.path)
        return adaptive_source(self.path if self.path and surface is None else self.name,
                               q.holonomy_list, q.flip_list, q.order, q.k, q.eigen,
                               solver=solver, mesher=self.mesher, tube_radius=self.tube_radius,
                               domain=self.domain, margin=self.margin, progress=progress,
                               crossings=q.crossings, surface=surface,
                               start=self.resolution.resolution)


def _stamp(path: Path) -> tuple[int, int] | None:
    """(mtime in ns, size) of a file, or None if it does not exist."""
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size


def array_hash(path: str, keys: tuple[str, str] = ARRAY_KEYS["surface"]) -> str:
    """Hash of an .npz source's arrays (not its bytes: an .npz records its write time); the
    first key holds coordinates, the second integers."""
    import numpy as np

    h = hashlib.sha256()
    with np.load(path) as data:
        for key in keys:
            a = np.ascontiguousarray(data[key], dtype=np.float64 if key == keys[0]
                                     else np.int64)
            h.update(f"{key}{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def open_source(arg: str, resolution: Any = None, domain: str | None = None,
                margin: float | None = None, mesher: str | None = None,
                tube_radius: float | None = None) -> Source:
    """The source a CLI argument names (:meth:`SourceSpec.from_args`), opened."""
    return SourceSpec.from_args(arg, resolution, domain, margin, mesher, tube_radius).open()
