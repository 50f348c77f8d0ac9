"""Presets: one TOML file per paper figure or family (``presets/*.toml``), read with tomllib.

A preset names the domain, the mesh resolution, the bundle choice (the loops — meridians of link
components, handles of solids — around which the holonomy is −1, by name or index), the element
order, how many eigenpairs to compute (``k``) and which one to use (``eigen_index``, 0-based).

Schema::

    name = "trefoil"                       # must equal the file stem
    description = "one line for `flatbundle presets`"
    figure = "Fig. 4"
    [domain]
    type = "link-complement"               # | "solid-tube" | "solid-voxels" | "glued"
    # glued closed manifolds (gluing.glued_domain): name = "torus3" (gluing.list_glued()), and
    # for a carved dodecahedral space carve = { curve = "unknot", radius = 0.5,
    # tube_radius = 0.2 } (units of the dodecahedron's inradius)
    curve = "trefoil"                      # a name in knots.CURVES (or `points` = [[x,y,z],...]
    curve_params = { elongation = 1.0 }    #  or `components` = [[[x,y,z],...], ...])
    names = ["K"]                          # component names (default K, or A, B, C, ...)
    tube_radius = 0.4
    segments = 12
    container = "box"                      # | "ball"
    margin = 0.25                          # relative to the largest side; or margin_abs
    [mesh]
    resolution = "default"                 # coarse | preview | default | fine
    scale = 1.0                            # multiplies the level's edge length
    mesher = "auto"                        # auto (gmsh for tubes when it loads) | gmsh | tetwild
    [bundle]
    flip = ["K"]                           # loop names or indices with holonomy −1,
                                           # or "all" (every generator) | "none" (trivial)
    [solver]
    order = 1
    k = 8
    eigen_index = 0
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..mesh.domain import Domain
from ..mesh.tetmesh import MeshError
from ..mesh.trisurf import vertex_normals
from ..meshing import domains as dm
from ..meshing import knots as kn
from ..meshing.resolution import UNSET, Resolution
from ..meshing.surfaces import voxel_surface

PRESET_DIR = Path(__file__).resolve().parents[2] / "presets"


class PresetError(MeshError):
    """A preset file is missing or malformed."""


@dataclass(frozen=True)
class Preset:
    """A parsed preset file."""

    name: str
    description: str
    domain: dict
    resolution: str = "default"
    mesh_scale: float = 1.0
    mesher: str = "auto"
    flip: tuple = ()  #: loop names (str) or indices (int) with holonomy −1
    flip_mode: str = "names"  #: "names" (``flip``), "all" generators, "none" (trivial bundle)
    order: int = 1
    k: int = 8
    eigen_index: int = 0
    figure: str = ""
    path: Path | None = None
    raw: dict = field(default_factory=dict, repr=False)

    def summary(self) -> dict:
        """JSON-ready one-preset description."""
        return {"name": self.name, "description": self.description, "figure": self.figure,
                "domain": self.domain.get("type"), "resolution": self.resolution,
                "flip": list(self.flip), "flip_mode": self.flip_mode,
                "order": self.order, "k": self.k,
                "eigen_index": self.eigen_index, "path": str(self.path) if self.path else None}

    def flip_indices(self, domain: Domain) -> list[int]:
        """Resolve ``flip`` (names or indices) to loop indices of a built domain."""
        out = []
        for f in self.flip:
            if isinstance(f, int):
                if not 0 <= f < len(domain.loops):
                    raise PresetError(f"preset {self.name}: flip index {f} out of range "
                                      f"(0..{len(domain.loops) - 1})")
                out.append(f)
            elif f in domain.component_names:
                out.append(domain.component_names.index(f))
            else:
                raise PresetError(f"preset {self.name}: unknown component {f!r} in flip; "
                                  f"known: {domain.component_names}")
        return out


def _parse(path: Path) -> Preset:
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise PresetError(f"cannot read preset {path}: {exc}") from exc
    for key in ("name", "description", "domain"):
        if key not in raw:
            raise PresetError(f"preset {path} has no '{key}'")
    if raw["name"] != path.stem:
        raise PresetError(f"preset {path}: name {raw['name']!r} must equal the file name")
    mesh = raw.get("mesh", {})
    solver = raw.get("solver", {})
    res = mesh.get("resolution", "default")
    if res not in dm.RESOLUTIONS:
        raise PresetError(f"preset {path}: unknown resolution {res!r}")
    flip = raw.get("bundle", {}).get("flip", ())
    mode = "names"
    if isinstance(flip, str):
        if flip not in ("all", "none"):
            raise PresetError(f"preset {path}: flip must be a list of loop names, 'all' or "
                              f"'none', not {flip!r}")
        mode, flip = flip, ()
    return Preset(name=raw["name"], description=raw["description"], domain=dict(raw["domain"]),
                  resolution=res, mesh_scale=float(mesh.get("scale", 1.0)),
                  mesher=str(mesh.get("mesher", "auto")),
                  flip=tuple(flip), flip_mode=mode,
                  order=int(solver.get("order", 1)), k=int(solver.get("k", 8)),
                  eigen_index=int(solver.get("eigen_index", 0)),
                  figure=raw.get("figure", ""), path=path, raw=raw)


def list_presets(directory: Path | None = None) -> list[Preset]:
    """All presets in ``presets/`` (next to the package, so it works installed), by name."""
    d = directory or PRESET_DIR
    return [_parse(p) for p in sorted(d.glob("*.toml"))]


def load_preset(name: str | Path) -> Preset:
    """A preset by name, or a path to a ``.toml`` file."""
    p = Path(name)
    if p.suffix == ".toml" and p.exists():
        return _parse(p)
    path = PRESET_DIR / f"{name}.toml"
    if not path.exists():
        known = ", ".join(q.stem for q in sorted(PRESET_DIR.glob("*.toml")))
        raise PresetError(f"unknown preset {name!r}; known: {known}")
    return _parse(path)


def preset_curves(d: dict) -> list[np.ndarray]:
    """The curves of a preset domain: a named family, or explicit ``points`` / ``components``."""
    if "curve" in d:
        return kn.make_curves(d["curve"], **d.get("curve_params", {}))
    if "points" in d:
        return kn.as_curves([np.asarray(d["points"], float)], d.get("samples"))
    if "components" in d:
        return kn.as_curves([np.asarray(c, float) for c in d["components"]], d.get("samples"))
    raise PresetError("a curve domain needs 'curve', 'points' or 'components'")


def block_with_holes(cells: list[int], size: float, holes: list[list[int]]
                     ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Occupancy of a block of ``cells`` = [nx, ny, nz] cubes with through-holes along z, each
    hole ``[x0, x1, y0, y1]`` (cell ranges, half-open), and one loop per hole: the rectangle
    through the centres of the cells around it, at mid height."""
    occ = np.ones(cells, dtype=bool)
    loops = []
    zc = 0.5 * cells[2] * size
    for x0, x1, y0, y1 in holes:
        if x0 < 1 or y0 < 1 or x1 > cells[0] - 1 or y1 > cells[1] - 1:
            raise PresetError(f"hole {[x0, x1, y0, y1]} must leave a wall around it")
        occ[x0:x1, y0:y1, :] = False
        a, b = (x0 - 0.5) * size, (x1 + 0.5) * size
        c, e = (y0 - 0.5) * size, (y1 + 0.5) * size
        sq = np.array([[a, c, zc], [b, c, zc], [b, e, zc], [a, e, zc]])
        loops.append(kn.resample_closed(sq, 64))
    return occ, loops


def noisy_tube_surface(curves: list[np.ndarray], radius: float, segments: int, noise: float,
                       seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The tube surface (outward) with every vertex moved along its area-weighted normal by a
    uniform random amount in ±noise·radius (``np.random.default_rng(seed)``)."""
    curves = kn.as_curves(curves)
    kn.check_tube_clearance(curves, radius * (1 + noise))
    V, F = kn.tube_surface(curves, radius, segments)
    n = vertex_normals(V, F)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    rng = np.random.default_rng(seed)
    return V + n * (noise * radius * rng.uniform(-1.0, 1.0, len(V)))[:, None], F


def noisy_solid_tube(curves: list[np.ndarray], radius: float, segments: int, noise: float,
                     seed: int = 0, **kw) -> Domain:
    """Paper Fig. 8 (influence of noise): the solid tube with every surface vertex moved
    along its normal by a uniform random amount in ±noise·radius (fixed seed,
    :func:`noisy_tube_surface`), meshed as an arbitrary user surface (fTetWild; ``mesher=``
    in ``kw`` to choose). Loops and names as for the clean solid tube."""
    curves = kn.as_curves(curves)
    V, F = noisy_tube_surface(curves, radius, segments, noise, seed)
    kw.setdefault("mesher", "tetwild")
    names = [f"core-{k + 1}" for k in range(len(curves))]
    d = dm.solid_domain(V, F, loops=list(curves), component_names=names, **kw)
    return Domain(**{**d.__dict__, "curves": curves, "tube_radius": float(radius)})


def build_preset_domain(preset: Preset | str, resolution: Resolution = UNSET,
                        use_cache: bool = True, num_threads: int | None = None,
                        mesher: str | None = None, size_field: tuple | None = None) -> Domain:
    """Mesh a preset's domain (cached): ``resolution``, when given, overrides the preset's
    level, ``mesher`` the preset's mesher (``auto``: gmsh for link complements and solid tubes
    when it loads, fTetWild otherwise and for the voxel solids); the meshers get the preset's
    ``[mesh] scale`` on it.
    ``size_field`` (points, tets, sizes): a background size field for gmsh (link complements
    only, :mod:`.adaptive`)."""
    if isinstance(preset, str):
        preset = load_preset(preset)
    d = preset.domain
    res = resolution.over(preset.resolution)
    kind = d.get("type")
    if kind == "glued" and size_field is None:
        return _glued_preset(preset, res)
    params = res.scaled(preset.mesh_scale)
    threads = {} if num_threads is None else {"num_threads": int(num_threads)}
    name = preset.name
    mesher = mesher or preset.mesher
    if kind == "link-complement":
        curves = preset_curves(d)
        kw = {}
        for key in ("margin", "margin_abs", "radius", "center", "subdivisions"):
            if key in d:
                kw[key] = d[key]
        if "box" in d:
            kw["box"] = (d["box"][0], d["box"][1])
        if size_field is not None:
            kw["size_field"] = size_field
            mesher = "gmsh"
        return dm.link_complement(curves, float(d["tube_radius"]), int(d.get("segments", 12)),
                                  container=d.get("container", "box"), names=d.get("names"),
                                  resolution=params, use_cache=use_cache, name=name,
                                  mesher=mesher, **threads, **kw)
    if size_field is not None:
        raise PresetError(f"preset {preset.name}: adaptive meshing needs a generated knot or "
                          "link complement (its tubes are remeshed by gmsh)")
    if kind == "solid-tube":
        curves = preset_curves(d)
        if d.get("noise"):
            return noisy_solid_tube(curves, float(d["tube_radius"]), int(d.get("segments", 12)),
                                    float(d["noise"]), int(d.get("noise_seed", 0)),
                                    resolution=params, use_cache=use_cache, name=name, **threads)
        return dm.solid_tube(curves, float(d["tube_radius"]), int(d.get("segments", 12)),
                             resolution=params, use_cache=use_cache, name=name, mesher=mesher,
                             **threads)
    if kind == "solid-voxels":
        occ, loops = block_with_holes(d["cells"], float(d.get("size", 1.0)), d["holes"])
        V, F = voxel_surface(occ, float(d.get("size", 1.0)))
        names = d.get("names") or [f"hole-{k + 1}" for k in range(len(loops))]
        return dm.solid_domain(V, F, resolution=params, use_cache=use_cache, name=name,
                               loops=loops, component_names=names,
                               mesher="tetwild" if mesher == "auto" else mesher, **threads)
    raise PresetError(f"preset {preset.name}: unknown domain type {kind!r} "
                      "(link-complement, solid-tube, solid-voxels, glued)")


def _glued_preset(preset: Preset, res: Resolution) -> Domain:
    """A glued preset's domain at ``res`` (its level or count; custom sizes are refused)."""
    from ..manifolds.catalog import glued_domain, list_glued

    gname = preset.domain.get("name", preset.name)
    if gname not in list_glued():
        raise PresetError(f"preset {preset.name}: unknown glued manifold {gname!r}; known: "
                          f"{', '.join(list_glued())}")
    return glued_domain(gname, res.glued, carve_params=preset.domain.get("carve"))
