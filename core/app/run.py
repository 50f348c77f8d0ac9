"""``flatbundle run SOURCE --out DIR``: the whole pipeline on one source, written to files.

Opens the source (a preset — whose own class, order, k and eigen index are the defaults —, a
glued manifold or a mesh file), runs the one :class:`.pipeline.Pipeline`, and writes
``surface.ply``, ``mesh.npz`` and ``report.json`` into DIR. The three files are written under
temporary names first and renamed only when all are complete (:func:`write_all`), the report
last, so DIR never mixes a new surface with an old report.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..progress import Progress
from .report import dumps, topology_summary

#: the files of ``run --out DIR``
OUTPUT_FILES = {"surface": "surface.ply", "mesh": "mesh.npz", "report": "report.json"}


def run_source(name: str, out: Path, resolution: Any = None, order: int | None = None,
               k: int | None = None, eigen: int | None = None,
               holonomy: list[int] | None = None, flip: list[str] | None = None,
               progress: Progress | None = None, solver: str = "auto",
               domain: str | None = None, margin: float | None = None,
               mesher: str | None = None, tube_radius: float | None = None,
               write: bool = True, crossings: str = "resolve") -> dict:
    """Run ``name`` end to end and write its outputs into ``out``; returns the report.
    ``resolution``: a :class:`.meshplan.MeshPlan`, or what its ``parse`` takes (a level, a
    glued count, ``"adaptive"``). ``write=False``: compute only (a non-root MPI rank of
    ``--solver slepc``)."""
    from ..mesh.surface_io import write_surface
    from .query import Query
    from .source_spec import SourceSpec

    t0 = time.perf_counter()
    if progress:
        progress("mesh", 0.0)
    query = Query(holonomy, flip, order, k, eigen, crossings)
    src = SourceSpec.from_args(name, resolution, domain, margin, mesher, tube_radius,
                               query).open(progress, solver)
    t_mesh = time.perf_counter() - t0
    preset = src.preset
    q = query.settle(preset)
    pipe = src.pipeline(progress=progress, solver=solver, crossings=crossings)
    result = pipe.run(q.holonomy_list, q.order, q.k, q.eigen, flip=q.flip_list)
    rep = result.report()
    out = Path(out)
    files = {key: out / name for key, name in OUTPUT_FILES.items()}
    report = {
        "preset": src.name,
        "description": preset.description if preset else "",
        "domain": src.domain.summary(),
        "info": topology_summary(pipe.mesh, pipe.topology, pipe.basis),
        "holonomy": rep["holonomy"],
        "class": rep["class"],
        "flip": rep["flip"],
        "generators": pipe.generator_names,
        "loop_holonomy": pipe.basis.holonomy.tolist(),
        **{key: rep[key] for key in ("order", "dofs", "eigen", "eigenvalues", "eigenvalue",
                                     "solver") if key in rep},
        "surface": rep["surface"],
        "files": {key: str(p) for key, p in files.items()},
        "timings": {"mesh": round(t_mesh, 3), "load": round(t_mesh, 3),
                    **{k_: round(v, 3) for k_, v in result.timings.items()},
                    "total": round(time.perf_counter() - t0, 3)},
    }
    report.update(src.domain.info.get("adaptive", {}))
    for key in ("eigenvalue_gap", "eigenvalue_near", "eigenvalue_note"):
        if key in rep:
            report[key] = rep[key]
    text = dumps(report, indent=2)  # fails here, before any file is touched, on bad values
    if not write:
        return report
    write_all(files, {"surface": lambda p: write_surface(p, result.surface),
                      "mesh": lambda p: src.save(p),
                      "report": lambda p: p.write_text(text)})
    return report


def write_all(files: dict[str, Path], writers: dict[str, Callable[[Path], object]]) -> None:
    """Write every file under a temporary name beside it, then commit: the old report goes
    first, the data files are renamed into place, the new report last. A failed write leaves
    the old files as they were; a failure while committing leaves no report.json, never a
    new surface beside the old report of another class."""
    tmps: dict[str, Path] = {}
    try:
        for key, path in files.items():
            tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
            path.parent.mkdir(parents=True, exist_ok=True)
            tmps[key] = tmp
            writers[key](tmp)
        report = files.get("report")
        if report is not None:
            with contextlib.suppress(FileNotFoundError):
                report.unlink()
        for key in sorted(files, key=lambda k: k == "report"):
            os.replace(tmps[key], files[key])
    finally:
        for tmp in tmps.values():
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
