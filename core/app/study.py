"""The resolution study (issue 11): is the zero surface of every class stable under the mesh?

For each preset, each uniform resolution level and each element order, one
:class:`.pipeline.Pipeline` solves every nonzero class of its
:class:`..stages.topology.naming.ClassBasis`
(all 2^n − 1 holonomy vectors) and measures the zero surface of eigenfunction ``eigen_index``;
optionally the same classes are solved with ``--resolution adaptive`` (:mod:`.adaptive`).

Row format (one dict per preset × resolution × order × class; the JSON file is
``{"rows": [...], "summary": [...]}``, the CSV the rows' scalar columns in this order)::

    preset, resolution ("coarse" | "preview" | "default" | "fine" | "adaptive"), order (1 | 2),
    class (the loops it flips around, e.g. "A+B"), holonomy ("1,0,1"), tets, vertices, dofs,
    euler_characteristic, boundary_loops, components, orientable, area (the zero set's:
    ``welded_area``, before any display smoothing), lambda0
    (the eigenvalue of the chosen eigenfunction, 0-based index eigen_index: λ0 for every link
    preset), product_corr (a class flipping several generators: :func:`product_correlation`;
    else None), crossings_resolved (near-crossing regions the surface decided:
    ``stages.surfaces.crossings``), raw_euler_characteristic, raw_boundary_loops, raw_components,
    raw_orientable (the plain zero set's topology: the same as the surface's when nothing was
    resolved), seconds, rounds (adaptive: number of rounds; else 0), converged (adaptive: the last
    two rounds agreed), error ("" or the one-line reason a row has no surface)

``summary``: one dict per preset × order × class with ``reference`` (the finest uniform level
in the study), ``stable_from`` (the coarsest level from which every finer uniform level has the
reference's topology, or None when the next coarser level already differs from it), and for
the adaptive row ``adaptive_matches`` (same topology as the reference) and ``tets_ratio``
(adaptive tets / reference tets).
"""

from __future__ import annotations

import csv
import io
import itertools
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .adaptive import TOPOLOGY_KEYS, adaptive_source
from .pipeline import flipped_loops
from .query import Query

if TYPE_CHECKING:
    from ..stages.topology.naming import ClassBasis
    from .pipeline import Pipeline

#: the link and knot presets of the study
STUDY_PRESETS = ("hopf-link", "whitehead-link", "borromean-rings", "torus-link-2-4", "trefoil",
                 "figure-eight", "cinquefoil", "knot-5-2")
COLUMNS = ("preset", "resolution", "order", "class", "holonomy", "tets", "vertices", "dofs",
           "euler_characteristic", "boundary_loops", "components", "orientable", "area",
           "lambda0", "product_corr", "crossings_resolved", "raw_euler_characteristic",
           "raw_boundary_loops", "raw_components", "raw_orientable", "seconds", "rounds",
           "converged", "error")
LEVEL_ORDER = ("coarse", "preview", "default", "fine")


def all_classes(n: int) -> list[tuple[int, ...]]:
    """Every nonzero 0/1 vector of length n (the nontrivial real line bundles)."""
    return [h for h in itertools.product((0, 1), repeat=n) if any(h)]


def short_name(basis: ClassBasis, h: tuple[int, ...]) -> str:
    """The loops a class flips around, joined by '+' ("A+B")."""
    return "+".join(flipped_loops(basis, h)) or basis.name_of(h)


def product_correlation(pipe: Pipeline, h: tuple[int, ...], order: int, k: int, eigen: int
                        ) -> float | None:
    """|corr(f_h, Π_i f_{e_i})| over the generators e_i that h flips (None for fewer than 2):
    the volume-weighted correlation of the vertex values in each tet's trivialization (ψ_h =
    Π ψ_{e_i}, so the product of sections of L_{e_i} is a section of L_h). Near 1 the zero
    set of f_h is close to ∪ Σ_{e_i}, which is singular where the Σ_{e_i} cross: its topology
    is then decided by the small remainder and changes with the mesh."""
    from ..stages.surfaces.crossings import product_fit

    gens = [i for i, x in enumerate(h) if x]
    if len(gens) < 2:
        return None

    def section(c: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        return pipe.spectrum(c, order, k).eigenvectors[:, eigen], pipe.bundle(c).psi(order)

    units = [tuple(int(j == i) for j in range(len(h))) for i in gens]
    return product_fit(pipe.mesh, *section(tuple(h)), [section(u) for u in units])[0]


def _row(preset: str, level: str, order: int, name: str, h: tuple, mesh: Any, spec: Any,
         surf: Any, eigen: int, seconds: float, **extra: Any) -> dict:
    top = surf.topology()
    raw = (top.get("crossings") or {}).get("raw") or top
    return {"preset": preset, "resolution": level, "order": int(order), "class": name,
            "holonomy": ",".join(map(str, h)), "tets": int(mesh.n_tets),
            "vertices": int(mesh.n_vertices), "dofs": int(spec.eigenvectors.shape[0]),
            **{k: top[k] for k in TOPOLOGY_KEYS}, "area": float(top["welded_area"]),
            "lambda0": float(spec.eigenvalues[eigen]), "seconds": round(seconds, 3),
            "product_corr": None, "rounds": 0, "converged": True, "error": "",
            "crossings_resolved": int((top.get("crossings") or {}).get("regions_resolved", 0)),
            **{f"raw_{k}": raw[k] for k in TOPOLOGY_KEYS}, **extra}


def _error_row(preset: str, level: str, order: int, name: str, h: tuple, exc: Exception) -> dict:
    return {**{c: None for c in COLUMNS}, "preset": preset, "resolution": level,
            "order": int(order), "class": name, "holonomy": ",".join(map(str, h)),
            "error": str(exc).splitlines()[0] if str(exc) else type(exc).__name__}


def study_rows(presets: Sequence[str] = STUDY_PRESETS, levels: Sequence[str] = ("coarse",),
               orders: Sequence[int] = (1,), adaptive: bool = False,
               on_row: Callable[[dict], None] | None = None) -> list[dict]:
    """The rows of the study (module doc); ``on_row`` sees each row as it is made."""
    from .presets import load_preset
    from .source_spec import SourceSpec

    rows: list[dict] = []

    def add(row: dict) -> None:
        rows.append(row)
        if on_row:
            on_row(row)

    for name in presets:
        preset = load_preset(name)
        q = Query().settle(preset)
        eigen, k = q.eigen, q.k
        basis = None
        for level in levels:
            src = SourceSpec("preset", name=name, resolution=level).open()
            pipe = src.pipeline()
            basis = pipe.basis
            for order in orders:
                for h in all_classes(basis.n):
                    t0 = time.perf_counter()
                    try:
                        spec = pipe.spectrum(h, order, k)
                        surf = pipe.surface(h, order, k, eigen)
                    except (ValueError, RuntimeError, MemoryError) as exc:
                        add(_error_row(name, level, order, short_name(basis, h), h, exc))
                        continue
                    add(_row(name, level, order, short_name(basis, h), h, pipe.mesh, spec, surf,
                             eigen, time.perf_counter() - t0,
                             product_corr=product_correlation(pipe, h, order, k, eigen)))
            del pipe, src
        if not adaptive:
            continue
        if basis is None:
            basis = SourceSpec("preset", name=name, resolution="coarse").open().pipeline().basis
        for order in orders:
            for h in all_classes(basis.n):
                t0 = time.perf_counter()
                try:
                    asrc = adaptive_source(name, holonomy=list(h), order=order, k=k, eigen=eigen)
                except (ValueError, RuntimeError, MemoryError) as exc:
                    add(_error_row(name, "adaptive", order, short_name(basis, h), h, exc))
                    continue
                pipe = asrc.solved
                info = asrc.domain.info["adaptive"]
                add(_row(name, "adaptive", order, short_name(basis, h), h, pipe.mesh,
                         pipe.spectrum(h, order, k), pipe.surface(h, order, k, eigen), eigen,
                         time.perf_counter() - t0, rounds=len(info["adaptive_rounds"]),
                         converged=bool(info["adaptive_converged"]),
                         adaptive_rounds=info["adaptive_rounds"]))
    return rows


def _same(a: dict, b: dict) -> bool:
    return not a["error"] and not b["error"] and all(a[k] == b[k] for k in TOPOLOGY_KEYS)


def summarize(rows: list[dict]) -> list[dict]:
    """Per preset × order × class: the reference (finest uniform level), the level from which
    the topology is stable, and how the adaptive row compares (module doc)."""
    out = []
    keys = sorted({(r["preset"], r["order"], r["class"]) for r in rows},
                  key=lambda t: (STUDY_PRESETS.index(t[0]) if t[0] in STUDY_PRESETS else 99,
                                 t[1], t[2]))
    for preset, order, cls in keys:
        group = [r for r in rows if (r["preset"], r["order"], r["class"]) == (preset, order, cls)]
        uniform = sorted((r for r in group if r["resolution"] in LEVEL_ORDER),
                         key=lambda r: LEVEL_ORDER.index(r["resolution"]))
        ada = [r for r in group if r["resolution"] == "adaptive"]
        s: dict[str, Any] = {"preset": preset, "order": order, "class": cls}
        if uniform:
            ref = uniform[-1]
            s["reference"] = ref["resolution"]
            stable_from = None
            for i in range(len(uniform) - 1, -1, -1):
                if not _same(uniform[i], ref):
                    break
                stable_from = uniform[i]["resolution"]
            alone = stable_from == ref["resolution"]  # the reference alone is no evidence
            s["stable_from"] = None if alone else stable_from
            if ada:
                s["adaptive_matches"] = _same(ada[0], ref)
                s["tets_ratio"] = (ada[0]["tets"] / ref["tets"] if ada[0]["tets"] and ref["tets"]
                                   else None)
        if ada:
            s["adaptive_converged"] = bool(ada[0]["converged"])
        out.append(s)
    return out


def format_row(r: dict) -> str:
    """One line of the printed table."""
    if r["error"]:
        return (f"{r['preset']:<16}{r['class']:<8}P{r['order']} {r['resolution']:<9}"
                f"  error: {r['error']}")
    orient = "yes" if r["orientable"] else "no"
    extra = ""
    if r["resolution"] == "adaptive":
        chis = ",".join(str(q["euler_characteristic"]) for q in r.get("adaptive_rounds", []))
        extra = (f"  rounds {r['rounds']} (chi {chis})"
                 f"{'' if r['converged'] else ' not converged'}")
    return (f"{r['preset']:<16}{r['class']:<8}P{r['order']} {r['resolution']:<9}"
            f"{r['tets']:>8} {r['euler_characteristic']:>4} {r['boundary_loops']:>5} "
            f"{r['components']:>5} {orient:>6} {r['area']:>9.4f} {r['lambda0']:>10.6f}"
            f" {r['seconds']:>7.1f}{extra}"
            + (f"  corr(f, prod) {r['product_corr']:.4f}" if r.get("product_corr") else "")
            + (f"  raw chi {r['raw_euler_characteristic']}"
               f"{'' if r['raw_orientable'] else ' no'}" if r.get("crossings_resolved") else ""))


HEADER = (f"{'preset':<16}{'class':<8}{'P':<3}{'level':<9}{'tets':>8} {'chi':>4} {'loops':>5} "
          f"{'comps':>5} {'orient':>6} {'area':>9} {'lambda0':>10} {'sec':>7}")


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(COLUMNS), extrasaction="ignore",
                       lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: "" if r.get(c) is None else r.get(c) for c in COLUMNS})
    return buf.getvalue()


def write_study(rows: list[dict], path: str | Path) -> Path:
    """Write the rows atomically: ``.json`` ({"rows", "summary"}) or ``.csv`` (the rows)."""
    from ..atomic import atomic_path
    from .report import dumps

    path = Path(path)
    text = to_csv(rows) if path.suffix.lower() == ".csv" else dumps(
        {"columns": list(COLUMNS), "rows": rows, "summary": summarize(rows)}, indent=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
    return path
